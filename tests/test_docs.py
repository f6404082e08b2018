"""The Python blocks of docs/api.md run, in order, in one namespace, from an empty folder."""

from __future__ import annotations

import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def _blocks(name: str) -> list[str]:
    return BLOCK.findall((DOCS / name).read_text(encoding="utf-8"))


def test_api_doc_has_blocks():
    assert len(_blocks("api.md")) >= 6


def test_api_doc_runs(tmp_path, monkeypatch, capsys):
    import matplotlib
    import matplotlib.pyplot as plt

    matplotlib.use("Agg")

    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "docs_api"}
    for k, code in enumerate(_blocks("api.md")):
        try:
            exec(compile(code, f"docs/api.md block {k + 1}", "exec"), namespace)
        except Exception as exc:  # name the block in the failure
            raise AssertionError(f"docs/api.md block {k + 1} failed: {exc!r}\n{code}") from exc
    plt.close("all")
    out = capsys.readouterr().out
    assert "refused:" in out and "overshoot" in out
    assert "skyhook: RMS acceleration" in out and "torque band at peak" in out
    assert {p.name for p in tmp_path.iterdir()} >= {"params.json", "alpha_c.png", "loops.png", "closed_loop.png"}


def test_cli_doc_covers_every_command():
    from mrid.cli import main

    text = (DOCS / "cli.md").read_text(encoding="utf-8")
    for name in main.commands:
        assert f"## `mrid {name}" in text, f"docs/cli.md has no section for mrid {name}"
        assert f"$ mrid {name}" in text or f"$ mrid -q {name}" in text, f"docs/cli.md: no example of mrid {name}"


def test_readme_python_blocks_run(tmp_path, monkeypatch, capsys):
    """The README's API example runs as written, in one namespace, from an empty folder."""
    readme = DOCS.parent / "README.md"
    blocks = BLOCK.findall(readme.read_text(encoding="utf-8"))
    assert len(blocks) >= 2
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "readme"}
    for k, code in enumerate(blocks):
        exec(compile(code, f"README.md block {k + 1}", "exec"), namespace)
    assert (tmp_path / "params.json").exists()
    assert namespace["torque"].shape == (2001,)
    df = namespace["df"]
    assert len(df) == 6 and {"kp", "current_large", "overshoot_deg", "settling_s", "energy_j"} <= set(df.columns)
    assert "[[Fit Statistics]]" in capsys.readouterr().out
