"""The example notebooks run top to bottom on the bundled data (outputs are not committed)."""

from __future__ import annotations

import json
from pathlib import Path

import ipykernel  # noqa: F401  (the kernel the notebooks run on; a test dependency)
import nbclient
import nbformat
import pytest

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = ["01_seed_gearbox_characterisation.ipynb", "02_utfsm_identification.ipynb", "03_closed_loop.ipynb",
         "04_semi_active_control.ipynb"]
CELL_TIMEOUT = 240  # [s] per cell, generous for a loaded CI machine


def test_every_notebook_is_listed_and_has_no_outputs():
    assert sorted(p.name for p in NOTEBOOKS.glob("*.ipynb")) == NAMES
    for name in NAMES:
        nb = json.loads((NOTEBOOKS / name).read_text(encoding="utf-8"))
        for cell in nb["cells"]:
            if cell["cell_type"] == "code":
                assert cell["outputs"] == [] and cell["execution_count"] is None, f"{name}: committed outputs"


def test_generator_matches_the_files():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_notebooks", NOTEBOOKS / "make_notebooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    for name, cells in module.NOTEBOOKS.items():
        built = module.build(cells)
        on_disk = nbformat.read(NOTEBOOKS / name, as_version=4)
        assert [c.source for c in built.cells] == [c.source for c in on_disk.cells], \
            f"{name} is stale: run python notebooks/make_notebooks.py"


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs(name, tmp_path):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=CELL_TIMEOUT, kernel_name="python3",
        resources={"metadata": {"path": str(NOTEBOOKS)}},
    )
    client.execute()  # raises CellExecutionError with the failing cell's traceback
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    warnings = [o.text for o in outputs if o.output_type == "stream" and o.name == "stderr" and "Warning" in o.text]
    assert not warnings, warnings[0]
