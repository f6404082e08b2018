"""Adding a model touches only models/: a toy model registered here is fitted by the unchanged fitter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrid.exceptions import ModelError
from mrid.fitting import fit_global
from mrid.loops import LoopRecord, RecordSet
from mrid.models import MODELS, BoucWen, HysteresisModel, ParameterSpec, SearchTransform, register_model


class LogScale(SearchTransform):
    """v_s > 0 searched in log(v_s), with a start grid over six decades."""

    params = ("v_s",)
    coordinates = ("log_v_s",)
    labels = ("v_s",)
    scales = (1.0,)

    def bounds(self, specs, x_scale):
        return [(math.log(specs["v_s"].lower), math.log(specs["v_s"].upper))]

    def to_values(self, u, x_scale):
        return (math.exp(u[0]),)

    def from_values(self, values, x_scale):
        return (math.log(values[0]),)

    def grid(self, bounds):
        return [(math.log(v),) for v in np.logspace(-3, 2, 6)]


class SmoothCoulomb(HysteresisModel):
    """T = c*v + f_c*g*tanh(v/v_s): a smoothed Coulomb friction with a gauge factor g."""

    name = "toy-smooth-coulomb"
    parameters = (
        ParameterSpec("c", "N*m*s/rad", 0.1, 0.0, 1e9, 0.1, True, "viscous coefficient"),
        ParameterSpec("f_c", "N*m", 1.0, 0.0, 1e9, 1.0, True, "friction torque per unit g"),
        ParameterSpec("g", "1", 1.0, 1e-6, 1e6, 1.0, False, "gauge factor (only f_c*g is identifiable)"),
        ParameterSpec("v_s", "rad/s", 1.0, 1e-2, 1e4, 1.0, False, "velocity of the tanh transition"),
    )
    linear = ("c", "f_c")
    gauge = {"g": 1.0}
    search = (LogScale(),)
    invariant_units = {"friction_torque": "N*m"}

    @classmethod
    def invariants_of(cls, params):
        return {"friction_torque": np.asarray(params["f_c"]) * np.asarray(params["g"])}

    @classmethod
    def _evaluate(cls, t, x, v, state0, p):
        return p["c"] * v + p["f_c"] * p["g"] * np.tanh(v / p["v_s"])

    @classmethod
    def design(cls, time, displacement, velocity=None, **nonlinear_params):
        p = cls._design_params(nonlinear_params)
        t, x, v = cls._inputs(time, displacement, velocity)
        return np.zeros(x.shape[0]), np.column_stack([v, p["g"] * np.tanh(v / p["v_s"])])


@pytest.fixture
def toy():
    register_model(SmoothCoulomb)
    try:
        yield SmoothCoulomb
    finally:
        MODELS.pop(SmoothCoulomb.name, None)


def _loops(truth, currents=(0.0, 1.0), noise=0.005, seed=4):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 3.0, 1e-3)
    x = 0.2 * np.sin(2 * np.pi * t)
    v = 0.2 * 2 * np.pi * np.cos(2 * np.pi * t)
    recs = []
    for k, i in enumerate(currents):
        y = truth["c"][k] * v + truth["f_c"][k] * np.tanh(v / truth["v_s"])
        recs.append(LoopRecord(t, x, y + rng.normal(0, noise * np.abs(y).max(), t.size), i, test=f"r{k}",
                               velocity=v, frequency=1.0))
    return RecordSet(recs)


def test_registered_toy_model_is_fitted_by_its_own_hooks(toy):
    truth = {"c": [0.2, 0.5], "f_c": [2.0, 6.0], "v_s": 0.03}
    res = fit_global(_loops(truth), toy.name)
    assert res.success
    assert res.fixed == {"g": 1.0}  # the model's gauge, applied by the fitter
    np.testing.assert_allclose(res.values["f_c"], truth["f_c"], rtol=0.01)
    np.testing.assert_allclose(res.values["c"], truth["c"], rtol=0.05)
    np.testing.assert_allclose(res.values["v_s"], truth["v_s"], rtol=0.05)
    inv = res.invariants()
    np.testing.assert_allclose(inv["friction_torque"]["value"], res.values["f_c"], rtol=1e-12)
    # f_c is linear and g fixed: the invariant's error is f_c's own
    np.testing.assert_allclose(inv["friction_torque"]["stderr"], res.stderr["f_c"], rtol=1e-4)
    table = res.table()
    assert table.model(0.5).params["v_s"] == pytest.approx(res.values["v_s"][0])


def test_toy_model_at_its_search_bound_is_reported_by_its_label(toy):
    # a sharp Coulomb device (transition at 1e-4 rad/s): v_s runs to its lower bound 1e-2 rad/s
    t = np.arange(0.0, 3.0, 1e-3)
    x = 0.2 * np.sin(2 * np.pi * t)
    v = 0.2 * 2 * np.pi * np.cos(2 * np.pi * t)
    y = 0.3 * v + 2.0 * np.tanh(v / 1e-4)
    rec = LoopRecord(t, x, y + np.random.default_rng(1).normal(0, 1e-3, t.size), 0.0, velocity=v, frequency=1.0)
    res = fit_global(RecordSet([rec]), toy.name)
    assert res.at_bounds == ("v_s",)
    assert "v_s is at a bound of its search range" in res.warnings


def test_register_model_refuses_a_taken_name(toy):
    class Other(SmoothCoulomb):
        pass

    with pytest.raises(ModelError, match="taken by SmoothCoulomb"):
        register_model(Other)
    with pytest.raises(ModelError, match="not a HysteresisModel"):
        register_model(dict)
    assert MODELS["bouc-wen"] is BoucWen
