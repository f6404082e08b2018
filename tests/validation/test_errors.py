"""Bad input: unknown options, scenarios, presets, out-of-range currents, divergence."""

from __future__ import annotations

import pytest

from mrid.exceptions import ExtrapolationError, InputError, SimulationError
from mrid.models import BoucWen
from mrid.validation import Controller, run_scenarios, simulate, sweep
from mrid.validation.plant import gearbox_grid


def test_unknown_keyword_is_rejected(table_text):
    with pytest.raises(TypeError, match="unrecognised keyword argument.*kpp"):
        simulate(table_text, "step", "PID", kpp=3.0)


def test_unknown_scenario_mode_preset():
    with pytest.raises(InputError, match="unknown scenario 'ramp'"):
        simulate(None, "ramp", "PID")
    with pytest.raises(InputError, match="unknown controller mode"):
        Controller("PID+XYZ")
    with pytest.raises(InputError, match="unknown preset 'paper'"):
        run_scenarios(None, "step", preset="paper")
    with pytest.raises(InputError, match="unknown scenario"):
        run_scenarios(None, ["step", "zigzag"])


@pytest.mark.parametrize(("name", "value"), [("pid_units", "grad"), ("eq4", "printed"),
                                             ("dt", 1e-3), ("settle_band", 0.0)])
def test_bad_options(table_text, name, value):
    with pytest.raises(InputError, match=name):
        simulate(table_text, "step", "PID", **{name: value})


def test_current_outside_the_table_range(table_text):
    with pytest.raises(ExtrapolationError, match=r"outside the table's range"):
        simulate(table_text, "step", "PID+IVD", current_large=1.5)
    r = simulate(table_text, "step", "PID+IVD", current_large=1.5, clamp=True)
    assert r.current.max() == 1.5  # the coil current is as commanded ...
    grid = gearbox_grid(table_text, (0.0, 1.5), clamp=True)
    hi = table_text.parameters_at([1.0])
    assert grid.values[0, -1] == pytest.approx(float(hi["alpha"][0]))  # ... the model clamped


def test_divergence_raises_and_sweep_flags_it(table_text):
    opts = {"kp": 0.0, "ki": 0.0, "kd": 0.0, "friction_comp_gain": 0.0, "eq4": "literal",
            "max_position": 2.0, "initial_velocity": -1.0}
    with pytest.raises(SimulationError, match="diverged at t = "):
        simulate(table_text, "step", "PID", **opts)
    with pytest.raises(SimulationError, match="diverged"):
        sweep(table_text, "step", "PID", **opts)
    df = sweep(table_text, "step", "PID", errors="flag", grid={"eq4": ["literal", "dissipative"]},
               **{k: v for k, v in opts.items() if k != "eq4"})
    assert list(df["status"]) == ["diverged", "ok"]
    assert df["energy_j"].isna().tolist() == [True, False]
    # the dissipative arm without a controller coasts to a stop far from the target
    assert df["reached"].isna().tolist() == [True, False] and not df["reached"].iloc[1]
    assert df["overshoot_deg"].isna().all() and df["growing_oscillation"].isna().tolist() == [True, False]


def test_model_without_current_dependence(table_text):
    """One BoucWen model is used at every current; anything else is refused by type."""
    params = {k: float(v[0]) for k, v in table_text.parameters_at([1.0]).items()}
    r_model = simulate(BoucWen(**params), "step", "PID", pid_units="deg")
    r_table = simulate(table_text, "step", "PID", pid_units="deg", current_small=1.0,
                       current_large=1.0)
    assert r_model.metrics.overshoot_deg == pytest.approx(r_table.metrics.overshoot_deg, rel=1e-12)
    with pytest.raises(InputError, match="must be a ParameterTable or a BoucWen model, got object"):
        simulate(object(), "step", "PID")
    with pytest.raises(InputError, match="got dict"):
        simulate(params, "step", "PID")  # a mapping is not a model: no duck typing


def test_bouc_wen_model_from_the_table(table_swapped):
    """A model object (table.model(I)) is accepted; other exponents and models are refused."""
    model = table_swapped.model(1.0)
    r = simulate(model, "step", "PID", pid_units="deg")
    r_table = simulate(table_swapped, "step", "PID", pid_units="deg", current_small=1.0)
    assert r.metrics.overshoot_deg == pytest.approx(r_table.metrics.overshoot_deg, rel=1e-12)
    params = {k: float(v[0]) for k, v in table_swapped.parameters_at([1.0]).items()}
    with pytest.raises(InputError, match="n = 2"):
        simulate(BoucWen(**{**params, "n": 1.5}), "step", "PID")


def test_claims_logic():
    """'IVD settles fastest' needs IVD to settle before every mode that settles."""
    from types import SimpleNamespace

    from mrid.validation.scenarios import ScenarioResults, _claims

    def resp(os_deg, ts, e):
        m = SimpleNamespace(overshoot_deg=os_deg, settling_s=ts, motor_energy=e)
        return SimpleNamespace(metrics=m)

    nan = float("nan")
    res = ScenarioResults({("step", "PID"): resp(3.0, nan, 3.0), ("step", "PID+VD"): resp(2.0, 0.5, 2.0),
                           ("step", "PID+IVD"): resp(2.0, 0.6, 1.5)}, None)
    claims = {c["claim"]: c["holds"] for c in _claims(res)}
    assert claims == {"VD and IVD reduce overshoot equally": True, "IVD settles fastest": False,
                      "IVD uses less motor energy than VD": True}
