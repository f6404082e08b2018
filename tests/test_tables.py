import json

import numpy as np
import pytest

from mrid import seed
from mrid.current_laws import CurrentLaw
from mrid.exceptions import ExtrapolationError, InputError, TableError
from mrid.tables import ParameterTable, read_table, seed_table


def test_seed_table_holds_table1():
    t = seed_table()
    np.testing.assert_array_equal(t.currents, seed.TABLE1_CURRENT)
    np.testing.assert_array_equal(t.values["alpha"], seed.TABLE1_ALPHA)
    assert t.at(0.5)["alpha"] == seed.TABLE1_ALPHA[3]
    assert t.at(0.5)["A"] == 4.9999 and t.at(0.5)["gamma"] == 1.0
    assert seed_table("swapped").at(0.0)["gamma"] == 4.9999
    assert set(t.shared) >= {"A", "beta", "gamma"}


@pytest.mark.parametrize("method", ["linear", "pchip", "poly1", "poly2", "poly3", "exp-sat"])
def test_laws_pass_near_or_through_the_table(method):
    t = seed_table()
    a = t.parameters_at(t.currents, method=method)["alpha"]
    tol = 0 if method in ("linear", "pchip") else 0.03
    np.testing.assert_allclose(a, seed.TABLE1_ALPHA, rtol=tol, atol=1e-12)


def test_pchip_is_monotone_between_currents():
    t = seed_table()
    i = np.linspace(0, 1, 501)
    assert np.all(np.diff(t.parameters_at(i)["alpha"]) > 0)
    assert np.all(np.diff(t.parameters_at(i)["c"]) >= 0)


def test_poly1_recovers_a_linear_law_exactly():
    law = CurrentLaw("x", np.array([0.0, 0.5, 1.0]), np.array([1.0, 2.0, 3.0]), "poly1")
    np.testing.assert_allclose(law(np.array([0.25, 0.8])), [1.5, 2.6], rtol=1e-12)


def test_refuses_to_extrapolate_unless_asked():
    t = seed_table()
    with pytest.raises(InputError, match="current must be finite, got nan A"):
        t.parameters_at([0.5, float("nan")])
    with pytest.raises(ExtrapolationError, match=r"1.2 A is outside the table's range \[0, 1\] A"):
        t.at(1.2)
    assert t.at(1.2, clamp=True)["alpha"] == seed.TABLE1_ALPHA[-1]
    assert t.at(1.2, out_of_range="extrapolate", method="linear")["alpha"] > seed.TABLE1_ALPHA[-1]
    assert t.with_options(out_of_range="clamp").at(-1.0)["c"] == seed.TABLE1_C[0]


def test_model_at_a_current_and_gauge_change_keep_the_torque():
    t = seed_table()
    time = np.linspace(0, 2, 2001)
    x = 0.2 * np.sin(2 * np.pi * time)
    m = t.model(0.35)
    g = t.to_gauge(1.0)
    assert g.at(0.35)["A"] == 1.0
    np.testing.assert_allclose(g.model(0.35).torque(time, x), m.torque(time, x), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("suffix", [".json", ".csv", ".h5"])
def test_round_trip_is_exact(tmp_path, suffix):
    t = seed_table()
    stderr = {n: v * 1e-3 for n, v in t.values.items()}
    t = ParameterTable("bouc-wen", t.currents, t.values, stderr=stderr, quality={"nrmse": t.currents * 0 + 0.005},
                       metadata={"source_checksum": "sha256:abc", "solver": {"ftol": 1e-10}})
    path = t.write(tmp_path / f"p{suffix}")
    back = read_table(path)
    for n in t.values:
        np.testing.assert_array_equal(back.values[n], t.values[n])
        np.testing.assert_array_equal(back.stderr[n], t.stderr[n])
    np.testing.assert_array_equal(back.currents, t.currents)
    np.testing.assert_array_equal(back.quality["nrmse"], t.quality["nrmse"])
    assert back.metadata == t.metadata
    assert back.model_name == "bouc-wen" and back.method == t.method


def test_json_has_rows_with_paper_names(tmp_path):
    p = seed_table().write(tmp_path / "p.json")
    d = json.loads(p.read_text())
    assert set(d["rows"][0]) >= {"current", "alpha", "c", "A", "beta", "gamma"}
    assert d["units"]["c"] == "N*m*s/rad" and d["units"]["current"] == "A"
    assert d["mrid_version"] and d["format_version"] == 1
    assert d["model_equations"].startswith("seed Eq. 2-3 with a load offset: T = c*v + alpha*z + f0")


@pytest.mark.parametrize("model", ["bouc-wen", "spencer", "bingham", "dahl", "tanh"])
def test_every_model_states_its_equations(model):
    from mrid.models import get_model

    cls = get_model(model)
    assert cls.equations and all(p.name in cls.equations for p in cls.parameters if p.name != "n")


def test_csv_header_carries_units(tmp_path):
    p = seed_table().write(tmp_path / "p.csv")
    header = [ln for ln in p.read_text().splitlines() if not ln.startswith("#")][0]
    assert header.startswith("current[A],alpha[") and "c[N*m*s/rad]" in header


def test_hdf5_columns_carry_units(tmp_path):
    import h5py

    t = seed_table()
    t = ParameterTable("bouc-wen", t.currents, t.values, stderr={"c": t.values["c"] * 1e-3},
                       quality={"rmse": t.currents * 0 + 0.01})
    with h5py.File(t.write(tmp_path / "p.h5")) as f:
        units = {n: f[n].attrs["units"] for n in f}
    assert units["current"] == "A" and units["c"] == units["c_stderr"] == "N*m*s/rad"
    assert units["rmse"] == "N*m" and units["beta"] == "rad^-n"


def _write_json(tmp_path, **changes):
    d = seed_table().to_dict()
    d.update(changes)
    p = tmp_path / "t.json"
    p.write_text(json.dumps(d))
    return p


def test_bad_tables(tmp_path):
    with pytest.raises(TableError, match="newer than this mrid"):
        read_table(_write_json(tmp_path, format_version=99))
    with pytest.raises(TableError, match="not an mrid parameter table"):
        read_table(_write_json(tmp_path, format="something"))
    with pytest.raises(TableError, match="unknown model 'nope'"):
        read_table(_write_json(tmp_path, model="nope"))
    d = seed_table().to_dict()
    d["rows"][2]["alpha"] = None
    (tmp_path / "nan.json").write_text(json.dumps(d))
    with pytest.raises(TableError, match="alpha is NaN or missing in row 2"):
        read_table(tmp_path / "nan.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(TableError, match="not valid JSON"):
        read_table(tmp_path / "bad.json")
    with pytest.raises(TableError, match="no such file"):
        read_table(tmp_path / "missing.json")
    with pytest.raises(TableError, match="unknown table format"):
        read_table(_write_json(tmp_path).rename(tmp_path / "t.txt"))


def test_malformed_table_files_name_the_file(tmp_path):
    import h5py

    (tmp_path / "list.json").write_text("[1, 2, 3]")
    with pytest.raises(TableError, match=r"list.json: not an mrid parameter table \(a JSON list"):
        read_table(tmp_path / "list.json")
    d = seed_table().to_dict()
    d["rows"][2]["beta"] = -1e9  # beta + gamma < 0: no admissible model at that row
    (tmp_path / "inadmissible.json").write_text(json.dumps(d))
    with pytest.raises(TableError, match=r"inadmissible.json: BoucWen: beta \+ gamma = .* must be >= 0"):
        read_table(tmp_path / "inadmissible.json")
    (tmp_path / "cut.json").write_text(json.dumps(seed_table().to_dict())[:300])
    with pytest.raises(TableError, match=r"cut.json: not valid JSON \(.*: line 1 column \d+\)"):
        read_table(tmp_path / "cut.json")
    with h5py.File(tmp_path / "bad_header.h5", "w") as f:
        f.attrs["header"] = "{not json"
    with pytest.raises(TableError, match="bad_header.h5: not an mrid parameter table"):
        read_table(tmp_path / "bad_header.h5")


def test_a_loop_file_is_not_a_table(tmp_path):
    (tmp_path / "loops.csv").write_text("time,current,displacement,torque\n0,0,0,0\n")
    with pytest.raises(TableError, match=r"loops.csv: not an mrid parameter table \(no header loops.csv.json"):
        read_table(tmp_path / "loops.csv")
    (tmp_path / "empty.csv").write_text("")
    with pytest.raises(TableError, match="empty.csv: empty file"):
        read_table(tmp_path / "empty.csv")


def test_table_from_another_model_is_refused(tmp_path):
    d = seed_table().to_dict()
    d["model"] = "bingham"
    (tmp_path / "b.json").write_text(json.dumps(d))
    with pytest.raises(TableError, match="of model 'bingham' are missing"):
        read_table(tmp_path / "b.json")


def test_a_current_law_needs_two_currents():
    t = ParameterTable("bouc-wen", [0.5], {k: v[:1] for k, v in seed_table().values.items()})
    assert t.at(0.5)["alpha"] == seed.TABLE1_ALPHA[0]
    with pytest.raises(InputError, match="one-current table"):
        t.at(0.7)
    with pytest.raises(InputError, match="'poly2' needs at least 3 currents"):
        CurrentLaw("alpha", np.array([0.0, 1.0]), np.array([1.0, 2.0]), "poly2")


def test_to_gauge_keeps_the_standard_errors_scaled_by_the_gauge_map():
    """z -> s*z: alpha/s and beta, gamma * s**(1-n); their standard errors scale alike (a bug: they were dropped)."""
    from mrid.tables import ParameterTable

    values = {"alpha": [100.0, 200.0], "c": [0.1, 0.2], "A": [1.0, 1.0], "beta": [400.0, 400.0],
              "gamma": [0.0, 0.0], "n": [2.0, 2.0]}
    stderr = {"alpha": [2.0, 3.0], "c": [0.01, 0.02], "beta": [8.0, 8.0], "gamma": [5.0, 5.0]}
    table = ParameterTable("bouc-wen", [0.0, 1.0], values, stderr=stderr)
    g = table.to_gauge(4.0)  # s = 4
    np.testing.assert_allclose(g.values["alpha"], [25.0, 50.0])
    np.testing.assert_allclose(g.stderr["alpha"], [0.5, 0.75])
    np.testing.assert_allclose(g.stderr["beta"], [2.0, 2.0])
    np.testing.assert_allclose(g.stderr["gamma"], [1.25, 1.25])  # gamma = 0: the factor of the map, 1/4
    np.testing.assert_allclose(g.stderr["c"], [0.01, 0.02])
    assert np.all(np.isnan(g.stderr["A"]))
