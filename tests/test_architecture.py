"""The import graph of src/mrid keeps the layer order docs/architecture.md states, without cycles."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "docs" / "make_architecture.py"


@pytest.fixture(scope="module")
def arch():
    spec = importlib.util.spec_from_file_location("make_architecture", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


@pytest.fixture(scope="module")
def edges(arch):
    return arch.import_edges()


def test_every_module_has_a_layer(arch):
    table = arch.layers()
    assert [n for n, _, _ in table] == list(range(len(table)))  # numbered bottom-up, none skipped
    assert [m for m in arch.modules() if arch.layer_of(m, table) is None] == []


def test_no_import_cycle(arch, edges):
    assert arch.cycles(edges) == []


def test_no_import_against_the_layer_order(arch, edges):
    assert arch.against_the_layers(edges, arch.layers()) == []


def test_deferred_imports_are_read(arch, edges):
    """An import inside a function counts (the graph is not only the module-level one)."""
    deferred = {(e.importer, e.imported) for e in edges if e.deferred}
    assert ("mrid.fitting.result", "mrid.tables") in deferred  # FitResult.table()
    assert ("mrid.fitting.result", "mrid.plotting") in deferred  # FitResult.plot(): the one allowed exception
    assert not any(e.importer == "mrid.validation.response" and e.imported == "mrid.validation.simulate"
                   for e in edges)  # under `if TYPE_CHECKING:` only: never runs


def test_the_checks_catch_a_cycle_and_an_upward_import(arch, tmp_path):
    """A package whose low module imports a high one, inside a function: both faults are named."""
    pkg = tmp_path / "mrid"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "exceptions.py").write_text("def f():\n    from .cli import main\n")
    (pkg / "cli.py").write_text("from . import exceptions\n")
    edges = arch.import_edges(tmp_path)
    assert arch.cycles(edges) == [["mrid.cli", "mrid.exceptions"]]
    table = [(0, "ground", ["mrid", "mrid.exceptions"]), (1, "top", ["mrid.cli"])]
    assert arch.against_the_layers(edges, table) == [
        "mrid.exceptions:2 (layer 0) imports mrid.cli (layer 1) (in f())"]


def test_the_architecture_page_is_current(arch):
    """docs/architecture.md lists every module by layer (python docs/make_architecture.py rewrites the list)."""
    assert arch.regenerated() == arch.PAGE.read_text(encoding="utf-8"), \
        "docs/architecture.md is out of date: run python docs/make_architecture.py"
