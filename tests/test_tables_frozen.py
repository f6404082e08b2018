"""Tables are immutable: a changed table is a new table, so no cached current law goes stale."""

import pickle
from dataclasses import FrozenInstanceError

import numpy as np
import pytest

from mrid.energy import damping_table
from mrid.exceptions import TableError
from mrid.loops import LoopRecord, RecordSet
from mrid.tables import ParameterTable, seed_table


def test_a_table_refuses_changes_in_place():
    t = seed_table()
    before = t.at(0.35)["alpha"]
    with pytest.raises(ValueError, match="read-only"):
        t.values["alpha"][:] *= 10
    with pytest.raises(ValueError, match="read-only"):
        t.currents[0] = -1.0
    with pytest.raises(TypeError, match="does not support item assignment"):
        t.values["alpha"] = np.zeros(t.currents.size)
    with pytest.raises(TypeError, match="does not support item assignment"):
        t.metadata["source"] = "elsewhere"
    with pytest.raises(FrozenInstanceError, match="'method'.*immutable"):
        t.method = "linear"
    with pytest.raises(FrozenInstanceError, match="immutable"):
        del t.envelope
    assert t.at(0.35)["alpha"] == before


def test_a_table_does_not_share_the_callers_arrays():
    alpha = np.array([100.0, 300.0])
    t = ParameterTable("bouc-wen", [0.0, 1.0], {"alpha": alpha, "c": [0.1, 0.2], "A": [1.0, 1.0],
                                                "beta": [4000.0, 4000.0], "gamma": [1000.0, 1000.0],
                                                "n": [2.0, 2.0]}, method="linear")
    alpha *= 10  # the caller's array, after the table was built
    assert t.at(0.5)["alpha"] == pytest.approx(200.0)


def test_with_values_makes_a_new_table_and_leaves_the_old_one():
    t = seed_table()
    new = t.with_values({"alpha": 10 * np.asarray(t.values["alpha"])})
    assert new.at(0.35)["alpha"] == pytest.approx(10 * t.at(0.35)["alpha"], rel=1e-12)
    assert new.at(0.35)["c"] == t.at(0.35)["c"]
    assert new.metadata["source"] == t.metadata["source"]
    with pytest.raises(ValueError, match="read-only"):
        new.values["alpha"][0] = 0.0
    with pytest.raises(TableError, match="delta is not a parameter of model 'bouc-wen'"):
        t.with_values({"delta": [1.0]})


def test_with_values_drops_the_fitted_errors_of_what_it_changes():
    base = seed_table()
    cov = {"parameters": ["alpha[0]", "beta"], "matrix": np.eye(2)}
    args = dict(stderr={"alpha": np.full(base.currents.size, 1.0), "c": np.full(base.currents.size, 0.01)},
                covariance=cov, kind=base.kind)
    t = ParameterTable(base.model_name, base.currents, base.values, **args)
    new = t.with_values({"alpha": np.asarray(t.values["alpha"]) * 2})
    assert np.isnan(new.stderr["alpha"]).all() and np.all(new.stderr["c"] == 0.01)
    assert new.covariance is None and t.covariance is not None
    kept = t.with_values({"c": t.values["c"]})  # c is not in the covariance: it stays
    assert kept.covariance["parameters"] == ("alpha[0]", "beta") and np.isnan(kept.stderr["c"]).all()


def test_with_metadata_and_a_pickled_table():
    t = seed_table().with_metadata(batch={"row": 3})
    assert t.metadata["batch"]["row"] == 3
    back = pickle.loads(pickle.dumps(t))
    assert back.to_dict() == t.to_dict()
    with pytest.raises(ValueError, match="read-only"):
        back.values["c"][0] = 0.0


def _viscous(current, c=50.0, n=4000):
    t = np.linspace(0.0, 4.0, n, endpoint=False)
    x = 0.1 * np.sin(2 * np.pi * t)
    return LoopRecord(t, x, c * np.gradient(x, t), current, frequency=1.0, amplitude=0.1, test=f"r{current}")


def test_a_damping_table_is_immutable_and_pickles():
    d = damping_table(RecordSet([_viscous(0.0), _viscous(1.0, c=80.0)], metadata={"source": "here"}))
    with pytest.raises(FrozenInstanceError, match="immutable"):
        d.rows = ()
    with pytest.raises(TypeError, match="does not support item assignment"):
        d.metadata["source"] = "there"
    assert isinstance(d.rows, tuple) and isinstance(d.segmentations, tuple)
    back = pickle.loads(pickle.dumps(d))
    assert back.to_dict() == d.to_dict() and back.column("ceq") == pytest.approx([50.0, 80.0], rel=1e-3)
