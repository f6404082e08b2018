"""The identification report: structure, self-containment, units, and the CLI."""

from __future__ import annotations

import base64
import logging
import re
from html.parser import HTMLParser

import pytest
from click.testing import CliRunner

import mrid
from mrid.cli import main
from mrid.datasets import seed_gearbox_path
from mrid.report import build_report

SECTIONS = ("overview", "summary", "damping", "fit", "parameters", "envelope", "plan", "figures", "validation")


class _Collect(HTMLParser):
    def __init__(self):
        super().__init__()
        self.stack: list[str] = []
        self.ids: list[str] = []
        self.imgs: list[str] = []
        self.headers: list[str] = []
        self.tables = 0
        self._in_th = False
        self.errors: list[str] = []

    VOID = {"meta", "img", "br", "hr", "link", "input"}

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.append(a["id"])
        if tag == "img":
            self.imgs.append(a.get("src", ""))
        if tag == "table":
            self.tables += 1
        if tag == "th":
            self._in_th = True
            self.headers.append("")
        if tag not in self.VOID:
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if tag == "th":
            self._in_th = False
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"unbalanced </{tag}> (open: {self.stack[-3:]})")
        else:
            self.stack.pop()

    def handle_data(self, data):
        if self._in_th:
            self.headers[-1] += data


def _parse(text: str) -> _Collect:
    p = _Collect()
    p.feed(text)
    p.close()
    return p


class _ListHandler(logging.Handler):
    def __init__(self):
        super().__init__(logging.INFO)
        self.messages: list[str] = []

    def emit(self, record):
        self.messages.append(record.getMessage())


@pytest.fixture(scope="module")
def seed_report(tmp_path_factory):
    """The CLI's report of the bundled seed dataset, and the log records it wrote."""
    out = tmp_path_factory.mktemp("report") / "report.html"
    logger = logging.getLogger("mrid")
    handler, level = _ListHandler(), logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    try:
        result = CliRunner().invoke(main, ["report", str(seed_gearbox_path()), "-o", str(out)])
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)
    assert result.exit_code == 0, result.output
    result.log = handler.messages
    return out, result


def test_cli_writes_one_line_summary(seed_report):
    out, result = seed_report
    assert result.output.startswith(f"wrote {out}: 7 records, bouc-wen NRMSE")
    assert "closed loop: run" in result.output
    assert "\r" not in result.output  # no progress bar outside a terminal


def test_sections_present_and_html_balanced(seed_report):
    text = seed_report[0].read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    p = _parse(text)
    assert not p.errors, p.errors[:3]
    assert not p.stack
    for key in SECTIONS:
        assert key in p.ids
    assert p.tables >= 6


def test_self_contained(seed_report):
    text = seed_report[0].read_text(encoding="utf-8")
    assert not re.search(r"https?://", text)
    assert "<link" not in text and "<script" not in text and "@import" not in text
    p = _parse(text)
    # envelope, planned tests over it, damping, loops, velocity loops, parameters, residuals, closed loop
    assert len(p.imgs) == 8
    for src in p.imgs:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"


def test_tables_carry_units(seed_report):
    headers = _parse(seed_report[0].read_text(encoding="utf-8")).headers
    for h in ("current [A]", "C_eq [N*m*s/rad]", "EDC [J]", "alpha [N*m/rad]", "c [N*m*s/rad]",
              "RMSE [N*m]", "overshoot [deg]", "settling time [s]", "motor energy [J]"):
        assert h in headers, h
    unitless = [h for h in headers if not re.search(r"\[[^\]]+\]", h)]
    assert set(unitless) <= {"test", "samples", "steady cycles used", "velocity", "cycles", "parameter",
                             "unit", "role", "value", "std error", "scenario", "mode", "samples used",
                             "oscillation", "rank"}


def test_fit_warnings_and_uncertainties_shown(seed_report):
    text = seed_report[0].read_text(encoding="utf-8")
    assert "No warnings: no systematic residual" in text  # the bundled seed fit is clean
    assert "warning(s) about the fit" not in text
    assert "C(beta, gamma) = -0.99" in text  # the strong, harmless correlation is still reported
    assert "[[Per-current parameters]]" in text  # full fit report
    assert "+/-" in text


def test_closed_loop_under_si_beside_table1_under_the_same_preset(seed_report):
    body = seed_report[0].read_text(encoding="utf-8").split('id="validation"', 1)[1]
    assert "under the <b>si</b> preset (the default for a given table" in body
    assert "under exactly the same preset and conventions" in body
    # the bundled loops are Table 1's text-order reading in rad: the two stop short alike
    assert body.count("not reached (") >= 24
    # the seed's claims are graded on its own Table 1 (seed preset), never on the fitted table
    assert "The seed's claims, on its own Table 1" in body and "not on the fitted table" in body
    assert "IVD settles fastest" in body and body.count("<li>") == 11


def test_reference_under_other_conventions_is_left_out():
    from mrid.tables import seed_table
    from mrid.validation import run_scenarios

    sub = mrid.read_loops(seed_gearbox_path())
    report = build_report(mrid.RecordSet(list(sub)[:1] + list(sub)[-1:], sub.metadata), samples_per_cycle=200)
    assert report.validation.preset == "si"
    ours = run_scenarios(report.table, "step", preset="si", record_every=50)
    other = run_scenarios(seed_table(), "step", preset="seed", record_every=50)  # pid in deg
    again = mrid.report.Report.from_results(report.records, report.fit, report.table, validation=ours,
                                            validation_reference=other)
    body = again.section("validation").body
    assert "its columns are left out" in body and "reference overshoot" in body
    assert body.count("not reached (") == 3  # the table's three modes only, no reference cells


def test_linear_bouc_wen_skips_closed_loop():
    rs = mrid.load_utfsm()
    sub = mrid.RecordSet([r for r in rs if r.test.startswith("10mm1Hz")], rs.metadata)
    report = build_report(sub, samples_per_cycle=100)
    assert report.validation is None
    assert "rotary" in report.validation_note
    html = report.to_html()
    assert "Closed-loop validation skipped" in html
    assert "force [N]" in html or "RMSE [N]" in html
    assert report.section("damping").body.count("<tr>") == len(sub) + 1
    # the rig's nominal frequencies are ~1.6 % off the cycles': listed in the report, once per record
    assert "5 warning(s) about the loops" in report.section("summary").body


def test_dollar_in_test_names_is_literal_text(tmp_path):
    """Test ids with '$' (mathtext to matplotlib) draw and print literally (moved from the hostile
    suite, issue 15, to keep that suite within its minute)."""
    import dataclasses

    rs = mrid.load_utfsm()
    sub = mrid.RecordSet([dataclasses.replace(r, test=f"run $\\nosuch$ {r.test}") for r in rs
                          if r.test.startswith("10mm1Hz")], rs.metadata)
    html = build_report(sub, samples_per_cycle=100).to_html()
    assert "run $\\nosuch$ 10mm1Hz" in html


@pytest.mark.parametrize("args, message", [
    (["report", "missing.h5", "-o", "r.html"], "no such file"),
    (["report", "{seed}", "-o", "r.txt"], "must end in .html"),
    (["report", "{seed}", "--model", "nope", "-o", "r.html"], "unknown model"),
    (["report", "{seed}", "-o", "no_such_dir/r.html"], "does not exist"),
])
def test_bad_input_exits_2(tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    args = [a.replace("{seed}", str(seed_gearbox_path())) for a in args]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2
    assert message in result.output
    assert not list(tmp_path.glob("*.html"))


def test_failed_fit_one_error_line_and_existing_report_kept(tmp_path, caplog):
    # half a cycle: segmentation warns, the fit refuses; stderr holds the error only
    import numpy as np

    t = np.arange(0.0, 0.5, 1e-3)
    loops = tmp_path / "short.csv"
    loops.write_text("time,current,displacement,torque\n"
                     + "".join(f"{ti},0,{0.1 * np.sin(2 * np.pi * ti)},{np.cos(2 * np.pi * ti)}\n" for ti in t))
    out = tmp_path / "r.html"
    out.write_text("previous report")
    result = CliRunner().invoke(main, ["report", str(loops), "-o", str(out)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mrid: error: ") and str(loops) in lines[0]
    assert out.read_text() == "previous report"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.html", "short.csv"]
    assert not [r for r in caplog.records if "listed in the report" in r.getMessage()]  # no report to point to


# ---- progress display (mrid._progress) ------------------------------------------------------
class _TTY:
    def __init__(self, tty: bool):
        self.tty = tty
        self.text = ""

    def isatty(self):
        return self.tty

    def write(self, s):
        self.text += s

    def flush(self):
        pass


def test_progress_draws_only_on_a_terminal_and_not_when_quiet(caplog):
    import logging

    from mrid._progress import Progress

    for tty, quiet, drawn in ((True, False, True), (True, True, False), (False, False, False)):
        stream = _TTY(tty)
        with caplog.at_level(logging.INFO, logger="mrid"), Progress("report", 4, quiet=quiet, stream=stream) as bar:
            bar("fitting")
            bar.advance(2, "figures")
            assert ("[############............] 2/4" in bar.line()) and bar.line().endswith("figures")
        assert ("\r" in stream.text) is drawn
        if drawn:
            assert "mrid report [" in stream.text and stream.text.endswith("\r")  # line erased at the end
        assert "report: figures" in caplog.text  # -v detail through logging, always


def test_report_stages_are_logged(seed_report):
    log = "\n".join(seed_report[1].log)
    for stage in ("report: reading loops", "report: local search 1/", "report: figures done",
                  "report: closed loop done"):
        assert stage in log, log
    assert "\r" not in seed_report[1].stderr
