"""ParameterTable.to_iosys: the fitted device as a python-control system."""

import numpy as np
import pytest

control = pytest.importorskip("control")

from test_device import _record, _table  # noqa: E402


@pytest.mark.parametrize("model", ["bouc-wen", "bouc-wen-n", "dahl", "bingham", "tanh"])
def test_input_output_response_matches_simulate(model):
    table = _table(model)
    sys = table.to_iosys(name="mr")
    assert sys.input_labels == ["displacement", "velocity", "current"]
    assert sys.output_labels == ["load"]
    assert sys.nstates == (1 if model in ("bouc-wen", "bouc-wen-n", "dahl") else 0)
    t, _, _ = _record(model, 2001)
    x = 0.05 * np.sin(2 * np.pi * t)
    v = 0.05 * 2 * np.pi * np.cos(2 * np.pi * t)
    cur = 0.5 + 0.4 * np.sin(3 * t)
    resp = control.input_output_response(sys, t, [x, v, cur], X0=np.zeros(sys.nstates),
                                         solve_ivp_method="LSODA",
                                         solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10, "max_step": 1e-3})
    load = np.asarray(resp.outputs).ravel()
    ref = table.simulate(t, x, cur, velocity=v)
    rms = np.sqrt(np.mean((load - ref) ** 2)) / np.sqrt(np.mean(ref**2))
    assert rms <= 0.01


def test_spencer_states_are_y_and_z():
    sys = _table("spencer").to_iosys()
    assert sys.state_labels == ["y", "z"]
