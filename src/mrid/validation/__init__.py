"""Closed-loop validator: the seed robotic arm with the MR gearbox under PID, VD and IVD control.

Modules, one job each: :mod:`.plant` (arm, gearbox parameters from a table),
:mod:`.controllers` (PID, friction compensation, current laws), :mod:`.trajectories`,
:mod:`.conventions` (unstated units and forms, presets), :mod:`._kernel` (the numba
integrator with online metrics), :mod:`.response` (metrics and the response object),
:mod:`.simulate`, :mod:`.batch` (sweeps), :mod:`.ensemble` (the fit's uncertainty in the
loop), :mod:`.scenarios` (Table 2, comparison with the seed); its figures are in
:mod:`mrid.plotting`.  See ``docs/validation.md``.
"""

from .batch import expand_grid, sweep
from .controllers import MODES, Controller
from .conventions import PRESETS, Conventions
from .ensemble import ArmEnsemble, scenario_ensembles, simulate_ensemble
from .plant import Arm, gearbox_grid
from .response import ArmMetrics, ArmResponse
from .scenarios import PaperComparison, ScenarioResults, compare_paper, run_scenarios
from .simulate import simulate
from .trajectories import SCENARIOS, Trajectory, build, disturbance, pick_and_place, stair, step

__all__ = [
    "MODES", "PRESETS", "SCENARIOS", "Arm", "ArmEnsemble", "ArmMetrics", "ArmResponse", "Controller",
    "Conventions", "PaperComparison", "ScenarioResults", "Trajectory", "build",
    "compare_paper", "disturbance", "expand_grid", "gearbox_grid", "pick_and_place",
    "run_scenarios", "scenario_ensembles", "simulate", "simulate_ensemble", "stair", "step", "sweep",
]
