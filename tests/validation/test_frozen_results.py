"""The closed loop's results are immutable too: read-only arrays and mappings."""

import pickle

import numpy as np
import pytest

from mrid.validation import run_scenarios, simulate


def test_a_response_and_its_scenarios_refuse_changes():
    results = run_scenarios(None, "step", modes=["PID"], record_every=10)
    response = results.responses[("step", "PID")]
    with pytest.raises(ValueError, match="read-only"):
        response.position[:] = 0.0
    with pytest.raises(TypeError, match="does not support item assignment"):
        results.responses[("step", "PID+VD")] = response
    with pytest.raises(TypeError, match="does not support item assignment"):
        results.options["kp"] = 0.0
    back = pickle.loads(pickle.dumps(response))
    np.testing.assert_array_equal(back.position, response.position)
    assert not back.position.flags.writeable


def test_a_simulated_response_is_read_only():
    response = simulate(None, "step", "PID", record_every=10)
    with pytest.raises(ValueError, match="read-only"):
        response.current[0] = 1.0
