"""Every CSV mrid writes is a plain table (issue 23): ``pandas.read_csv`` reads it as it is.

No ``#`` preamble, one header row with units in brackets, one row per record, sample,
current, fold or device, so a spreadsheet opens it as a table too.  Each output is
written by the command line as a user would (ceq, fit, predict, cv, compare, batch,
and the loop writer), on a Bingham damper of known yield force, and read back by pandas.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from mrid.cli import main
from mrid.loops import LoopRecord, RecordSet, read_loops, write_csv
from mrid.tables import read_table

CURRENTS = (0.0, 0.5, 1.0)  # [A]


def _records(stroke: float = 0.01) -> RecordSet:
    t = np.arange(0.0, 5.5, 0.01)
    x = stroke * np.sin(2 * np.pi * t)
    v = stroke * 2 * np.pi * np.cos(2 * np.pi * t)
    return RecordSet([LoopRecord(t, x, (200 + 600 * i) * np.tanh(v / 0.01) + 900 * v, i, kind="linear",
                                 velocity=v, test=f"{i:g}A", frequency=1.0) for i in CURRENTS])


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    """Every CSV output, by name, written through the CLI."""
    d = tmp_path_factory.mktemp("csv")
    loops = d / "loops.csv"
    write_csv(_records(), loops)
    for k, stroke in enumerate((0.008, 0.012)):  # a small fleet of two devices
        (d / f"unit{k}").mkdir()
        write_csv(_records(stroke), d / f"unit{k}" / "loops.csv")
    fast = ["--model", "bingham", "--fix", "v_smooth=0.01"]
    runs = {
        "damping": ["ceq", str(loops), "-o", str(d / "damping.csv")],
        "table": ["fit", str(loops), *fast, "-o", str(d / "table.csv")],
        "prediction": None,  # after the table
        "cv": ["cv", str(loops), *fast, "--by", "current", "-o", str(d / "cv.csv")],
        "compare": ["compare", str(loops), "--models", "bingham,tanh", "--by", "current", "-o",
                    str(d / "compare.csv")],
        "batch": ["batch", str(d / "unit0"), str(d / "unit1"), *fast, "--workers", "1", "-o", str(d / "fleet")],
    }
    runner = CliRunner()
    paths = {"loops": loops}
    for name, args in runs.items():
        if name == "prediction":
            args = ["predict", str(d / "table.csv"), str(loops), "-o", str(d / "prediction.csv")]
        res = runner.invoke(main, args)
        assert res.exit_code == 0, (name, res.output)
        paths[name] = d / "fleet" / "summary.csv" if name == "batch" else d / f"{name}.csv"
    return paths


@pytest.mark.parametrize(("name", "rows", "first"), [
    ("loops", 3 * 550, "test"), ("damping", 3, "test"), ("table", 3, "current[A]"),
    ("prediction", 3 * 550, "test"), ("cv", 3, None), ("compare", None, None), ("batch", 2, "device")])
def test_pandas_reads_every_csv_as_written(outputs, name, rows, first):
    path = outputs[name]
    assert not path.read_text().startswith("#")
    df = pd.read_csv(path)
    assert df.shape[1] > 2 and not df.empty
    assert not any(str(c).startswith("Unnamed") for c in df.columns)
    if rows is not None:
        assert len(df) == rows
    if first is not None:
        assert df.columns[0] == first


def test_table_csv_round_trips_exactly_with_its_header_beside_it(outputs):
    path = outputs["table"]
    side = path.with_name(path.name + ".json")
    assert side.exists() and '"mrid-parameter-table"' in side.read_text()
    table = read_table(path)
    df = pd.read_csv(path)
    np.testing.assert_array_equal(df["f_c[N]"].to_numpy(), table.values["f_c"])
    np.testing.assert_allclose(table.values["f_c"], [200, 500, 800], rtol=1e-6)
    with pytest.raises(Exception, match="is a parameter table, not loops"):
        read_loops(path)


def test_old_table_csv_with_a_comment_preamble_still_reads(outputs, tmp_path):
    import json

    table = read_table(outputs["table"])
    lines = [f"# {k}: {json.dumps(v)}" for k, v in json.loads(
        outputs["table"].with_name("table.csv.json").read_text()).items()]
    old = tmp_path / "old.csv"
    old.write_text("\n".join(lines) + "\n" + outputs["table"].read_text())
    back = read_table(old)
    for n, v in table.values.items():
        np.testing.assert_array_equal(back.values[n], v)
