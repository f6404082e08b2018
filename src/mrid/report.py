"""The identification report: one self-contained HTML file.

:func:`build_report` runs the whole chain on a set of loops — data summary, damping
table (seed Eq. 1), global fit, parameter table, figures, and the closed-loop check
of the fitted table on the seed's arm — and returns a :class:`Report`;
:meth:`Report.write` writes it atomically.  Figures are embedded as base64 PNG and
the CSS is inline, so the file opens in any browser without network access.

>>> import mrid
>>> from mrid.report import build_report
>>> report = build_report(mrid.load_seed_gearbox())      # doctest: +SKIP
>>> report.write("report.html")                            # doctest: +SKIP
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import logging
import math
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from ._atomic import write_text_atomic
from .envelope import EnvelopeWarning
from .exceptions import MridError
from .loops.velocity_source import velocity_label
from .plotting import figure_png
from .units import KIND_UNITS, LOAD_NAME

log = logging.getLogger("mrid.report")

#: the stages of :func:`build_report`, for a progress bar
STAGES = ("data summary", "damping table", "fit", "figures", "closed loop")

_CSS = """
body { font-family: -apple-system, "Segoe UI", Roboto, "DejaVu Sans", Arial, sans-serif;
       margin: 0 auto; max-width: 1180px; padding: 0 24px 48px; color: #222; line-height: 1.45; }
header { border-bottom: 2px solid #c0392b; margin-bottom: 8px; }
h1 { font-size: 1.7em; margin: 24px 0 4px; }
h2 { font-size: 1.3em; margin-top: 36px; border-bottom: 1px solid #ddd; padding-bottom: 3px; }
h3 { font-size: 1.05em; margin-top: 22px; }
p.meta { color: #555; margin: 2px 0 12px; font-size: 0.92em; }
nav ol { columns: 2; font-size: 0.95em; }
table { border-collapse: collapse; margin: 8px 0 14px; font-size: 0.86em; }
th, td { border: 1px solid #d5d5d5; padding: 3px 8px; }
th { background: #f3f3f3; font-weight: 600; text-align: center; }
td.num { text-align: right; font-variant-numeric: tabular-nums; font-family: "DejaVu Sans Mono", monospace; }
td.text { text-align: left; white-space: nowrap; }
pre { background: #f8f8f8; border: 1px solid #e2e2e2; padding: 8px 10px; font-size: 0.8em;
      overflow-x: auto; line-height: 1.3; }
figure { margin: 12px 0 20px; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { color: #555; font-size: 0.88em; margin-top: 3px; }
.warn { background: #fff6e0; border-left: 4px solid #e6a100; padding: 6px 12px; margin: 10px 0; }
.note { background: #eef4fb; border-left: 4px solid #3c78b4; padding: 6px 12px; margin: 10px 0; }
.ok { color: #1e7b34; font-weight: 600; }
.fail { color: #b22222; font-weight: 600; }
details summary { cursor: pointer; color: #3c78b4; }
footer { margin-top: 40px; color: #777; font-size: 0.85em; border-top: 1px solid #ddd; padding-top: 6px; }
"""


# ---- small HTML helpers -------------------------------------------------------------------
def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _num(v: Any, fmt: str = ".6g") -> str:
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    x = float(v)
    return format(x, fmt) if math.isfinite(x) else "-"


def _sig(x: float, digits: int = 4) -> str:
    """``x`` with at least ``digits`` significant digits and no exponent between 1e-3 and 1e7."""
    if not math.isfinite(x) or x == 0 or not 1e-3 <= abs(x) < 1e7:
        return f"{x:.{digits}g}"
    before = int(math.floor(math.log10(abs(x)))) + 1
    return f"{x:.{max(digits - before, 0)}f}"


def _is_number(v: Any) -> bool:
    if isinstance(v, bool):
        return False
    if isinstance(v, int | float | np.floating | np.integer):
        return True
    if isinstance(v, str):
        if v == "-":
            return True
        try:
            float(v.split(" +/- ")[0])
        except ValueError:
            return False
        return True
    return False


def html_table(header: Sequence[str], rows: Sequence[Sequence[Any]], *, caption: str | None = None) -> str:
    """An HTML table; numbers right-aligned, strings left-aligned (all escaped)."""
    out = ["<table>"]
    if caption:
        out.append(f"<caption>{_e(caption)}</caption>")
    out.append("<thead><tr>" + "".join(f"<th>{_e(h)}</th>" for h in header) + "</tr></thead><tbody>")
    for row in rows:
        cells = []
        for v in row:
            if _is_number(v):
                cells.append(f'<td class="num">{_e(_num(v))}</td>')
            else:
                cells.append(f'<td class="text">{_e(v)}</td>')
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</tbody></table>")
    return "\n".join(out)


def _img(png: bytes, alt: str, caption: str) -> str:
    data = base64.b64encode(png).decode("ascii")
    return (f'<figure><img alt="{_e(alt)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{_e(caption)}</figcaption></figure>")


# ---- the report object --------------------------------------------------------------------
@dataclass
class Section:
    """One titled section of the report (``body`` is HTML)."""

    key: str
    title: str
    body: str


@dataclass
class Report:
    """An identification report: sections of HTML plus the objects they were built from.

    Attributes
    ----------
    title : str
    sections : list of Section
    records : RecordSet
        The loops.
    damping : DampingTable or None
        None when the loops could not be segmented (the section says why).
    fit : FitResult
    table : ParameterTable
        The fitted table.
    validation : ScenarioResults or None
        None when the closed-loop check was skipped (``validation_note`` says why).
    """

    title: str
    sections: list[Section]
    records: Any
    damping: Any
    fit: Any
    table: Any
    validation: Any = None
    validation_note: str = ""
    created: str = field(default_factory=lambda: _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"))

    @classmethod
    def from_results(cls, records: Any, fit: Any, table: Any, **kwargs: Any) -> Report:
        """Render a report from results already computed (no fitting or simulation here).

        Parameters
        ----------
        records : RecordSet
            The loops.
        fit : FitResult
            Their fit.
        table : ParameterTable
            The fitted table.
        **kwargs
            ``damping`` (DampingTable or None), ``damping_error`` (why there is none),
            ``energy_warnings`` (messages about the loops), ``validation`` and
            ``validation_reference`` (ScenarioResults of the table and of the seed's
            Table 1 under the same preset and conventions, or None; a reference run
            under other conventions is left out), ``validation_paper``
            (PaperComparison of the seed's own Table 1, whose claims are listed),
            ``validation_note`` (why the check was skipped),
            ``title``, ``method`` (the table's current law, for captions),
            ``validation_warnings`` (the closed loop leaving the operating envelope),
            ``comparison`` (a model comparison, :func:`mrid.compare_models`),
            ``tested`` (test records or a :func:`mrid.fitting.predict` result, drawn over
            the operating envelope with the fitted records and the closed-loop runs),
            ``plan`` (a :class:`mrid.planning.TestPlan`, or the text of why there is none:
            the section "Tests to run next"), ``progress`` (receives stage messages).
        """
        return _from_results(cls, records, fit, table, **kwargs)

    def to_html(self) -> str:
        """The complete, self-contained HTML document."""
        nav = "".join(f'<li><a href="#{s.key}">{_e(s.title)}</a></li>' for s in self.sections)
        body = "\n".join(f'<section id="{s.key}">\n<h2>{_e(s.title)}</h2>\n{s.body}\n</section>'
                         for s in self.sections)
        source = self.records.metadata.get("source") if self.records is not None else None
        meta = (f"{_e(self.fit.model)} model of a {_e(self.fit.kind)} device; "
                f"data: {_e(Path(source).name if source else 'in memory')}; "
                f"mrid {_e(__version__)}; {_e(self.created)}")
        return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
                f"<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
                f"<title>{_e(self.title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
                f"<header><h1>{_e(self.title)}</h1><p class=\"meta\">{meta}</p></header>\n"
                f"<nav><ol>{nav}</ol></nav>\n{body}\n"
                f"<footer>Generated by mrid {_e(__version__)} (mrid report). SI units throughout; "
                "figures embedded; this file needs no network access.</footer>\n</body>\n</html>\n")

    def write(self, path: str | Path) -> Path:
        """Write the HTML atomically (UTF-8); returns the path."""
        path = Path(path)
        write_text_atomic(path, self.to_html())
        return path

    def section(self, key: str) -> Section:
        """The section with this key (``overview``, ``summary``, ``damping``, ``fit``,
        ``parameters``, ``envelope``, ``plan``, ``figures``, ``validation``)."""
        for s in self.sections:
            if s.key == key:
                return s
        raise KeyError(key)


# ---- building -----------------------------------------------------------------------------
def _unit(obj: Any) -> str:
    """``"A"`` or ``"V"``: what the currents of a record set, damping table, fit or table hold."""
    return getattr(obj, "command_unit", "A")


def _command_label(obj: Any) -> str:
    """``"current [A]"`` or ``"command [V]"``, for table headers."""
    return "command [V]" if _unit(obj) == "V" else "current [A]"


def _units(kind: str) -> dict[str, str]:
    u = KIND_UNITS[kind]
    return {"x": u["displacement"], "v": u["velocity"], "load": LOAD_NAME[kind], "F": u["load"]}


class _ListHandler(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


@contextmanager
def _captured_warnings(name: str) -> Iterator[list[str]]:
    """Collect the WARNING records of logger ``name`` (for the report) instead of printing each."""
    logger = logging.getLogger(name)
    handler = _ListHandler()
    propagate = logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        yield handler.messages
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


def _summary_section(records: Any, damping: Any, damping_error: str | None,
                     warnings: Sequence[str] = ()) -> str:
    u = _units(records.kind)
    segs = {id(s.record): s for s in (damping.segmentations if damping is not None else [])}
    rows = []
    excluded: list[tuple[str, str]] = []
    for r in records:
        dt = float(np.median(np.diff(r.time)))
        seg = segs.get(id(r))
        n_cyc = f"{len(seg.steady)} of {len(seg.cycles)}" if seg is not None else "-"
        if seg is not None:
            excluded += [(r.test, e) for e in seg.exclusions]
        freq = r.frequency if r.frequency is not None else (seg.frequency if seg is not None else None)
        amp = seg.amplitude if seg is not None else r.amplitude
        rows.append([r.test, r.current, r.n_samples, float(r.time[-1] - r.time[0]), 1.0 / dt,
                     _num(freq, ".4g"), _num(amp, ".4g"), n_cyc,
                     velocity_label(r)])
    currents = ", ".join(f"{c:g}" for c in np.unique(records.currents))
    out = [f"<p>{len(records)} records of a <b>{_e(records.kind)}</b> device at {np.unique(records.currents).size} "
           f"{'command voltages' if records.command_unit == 'V' else 'currents'} ({_e(currents)} "
           f"{records.command_unit}); {_e(u['load'])} in {_e(u['F'])}, displacement in {_e(u['x'])}.</p>"]
    out.append(html_table(["test", records.command_label, "samples", "duration [s]", "sampling [Hz]",
                           "frequency [Hz]", f"amplitude [{u['x']}]", "steady cycles used", "velocity"], rows))
    if damping_error:
        out.append(f'<div class="warn">Cycle segmentation failed: {_e(damping_error)}</div>')
    if warnings:
        items = "".join(f"<li>{_e(w)}</li>" for w in warnings)
        out.append(f'<div class="warn"><b>{len(warnings)} warning(s) about the loops</b>'
                   f"<details><summary>show</summary><ul>{items}</ul></details></div>")
    if excluded:
        items = "".join(f"<li><b>{_e(t)}</b>: {_e(e)}</li>" for t, e in excluded)
        out.append(f"<details><summary>{len(excluded)} excluded cycles or stretches (transients, "
                   f"incomplete or ramp cycles)</summary><ul>{items}</ul></details>")
    return "\n".join(out)


def _overview_section(records: Any, damping: Any, fit: Any, table: Any) -> str:
    """A few sentences with the device's headline numbers."""
    u = _units(records.kind)
    cur = np.unique(records.currents)
    lines = []
    peaks = {}
    for r in records:
        peaks.setdefault(float(r.current), []).append(float(np.max(np.abs(r.load))))
    lo_i, hi_i = min(peaks), max(peaks)
    lo_f, hi_f = np.mean(peaks[lo_i]), np.mean(peaks[hi_i])
    conditions = len({(f"{r.frequency or 0.0:.2g}", f"{r.amplitude or 0.0:.2g}") for r in records})
    over = f" (mean over {conditions} test conditions)" if conditions > 1 else ""
    lines.append(f"Peak {u['load']}{over} rises from <b>{_sig(lo_f)} {u['F']}</b> at {lo_i:g} {_unit(records)} to "
                 f"<b>{_sig(hi_f)} {u['F']}</b> at {hi_i:g} {_unit(records)} (&times;{hi_f / lo_f:.3g}).")
    if damping is not None:
        groups: dict[tuple[float, float], dict[float, float]] = {}
        for row in damping.rows:
            key = (float(f"{row.frequency:.2g}"), float(f"{row.amplitude:.2g}"))  # nominal test condition
            groups.setdefault(key, {})[row.current] = row.ceq
        ratios = [g[max(g)] / g[min(g)] for g in groups.values() if len(g) > 1 and g[min(g)] > 0]
        unit = _e(damping.units["ceq"])
        if len(groups) == 1:
            (g,) = groups.values()
            lines.append(f"Equivalent damping C_eq goes from <b>{_sig(g[min(g)])}</b> to <b>{_sig(g[max(g)])} "
                         f"{unit}</b> (&times;{g[max(g)] / g[min(g)]:.3g}) over the same currents.")
        elif ratios:
            lo_c = min(min(g.values()) for g in groups.values())
            hi_c = max(max(g.values()) for g in groups.values())
            lines.append(f"Equivalent damping C_eq spans {_sig(lo_c)}-{_sig(hi_c)} {unit} over the "
                         f"{len(groups)} amplitude/frequency conditions; from the lowest to the highest current "
                         f"it rises by &times;{min(ratios):.3g} to &times;{max(ratios):.3g}.")
    quality = "matches the loops to" if fit.nrmse < 0.05 else "leaves an error of"
    lines.append(f"The {_e(fit.model)} model fitted to all {len(records)} records at once {quality} "
                 f"<b>{fit.nrmse:.2%}</b> NRMSE (RMSE / peak-to-peak, rms over records) with "
                 f"{len(fit.warnings)} warning(s).")
    lo, hi = table.current_range
    lines.append(f"Its parameter table covers {lo:g}-{hi:g} {_unit(table)} ({cur.size} currents) with a {table.method} "
                 "current law.")
    return _fit_warnings_html(fit) + "<p>" + " ".join(lines) + "</p>"


def _fit_warnings_html(fit: Any) -> str:
    """The fit's warnings (what the model misses, degenerate shapes, bounds), first thing in the report."""
    if not fit.warnings:
        return ""
    items = "".join(f"<li>{_e(w)}</li>" for w in fit.warnings)
    return f'<div class="warn"><b>{len(fit.warnings)} warning(s) about the fit</b><ul>{items}</ul></div>'


def _damping_section(damping: Any, damping_error: str | None) -> str:
    if damping is None:
        return f'<div class="warn">No damping table: {_e(damping_error)}</div>'
    u = damping.units
    rows = [[r.test, r.current, r.frequency, r.amplitude, r.cycles_used, r.edc, r.edc_std, r.ceq, r.ceq_std]
            for r in damping.rows]
    head = ["test", _command_label(damping), "f [Hz]", f"amplitude [{u['amplitude']}]", "cycles", "EDC [J]",
            "EDC std [J]", f"C_eq [{u['ceq']}]", f"C_eq std [{u['ceq']}]"]
    return ("<p>Energy dissipated per cycle (EDC, shoelace area of each steady loop) and the "
            "equivalent viscous damping C_eq = EDC / (2 &pi;<sup>2</sup> f A<sup>2</sup>) (seed Eq. 1); "
            "std is the spread over the steady cycles of a record.</p>\n" + html_table(head, rows))


def _fit_section(fit: Any) -> str:
    u = _units(fit.kind)
    out = []
    status = "converged" if fit.success else "did not converge"
    out.append(f"<p>Global fit of <b>{_e(fit.model)}</b> to all {len(fit.records)} records at once "
               f"({status}; NRMSE {fit.nrmse:.3%} rms over records; {fit.elapsed:.1f} s). Fixed: "
               + _e(", ".join(f"{k} = {v:g}" for k, v in fit.fixed.items()) or "none")
               + ". Standard errors from the Jacobian at the optimum.</p>")
    if fit.warnings:
        items = "".join(f"<li>{_e(w)}</li>" for w in fit.warnings)
        out.append(f'<div class="warn"><b>Warnings</b><ul>{items}</ul></div>')
    else:
        out.append('<div class="note">No warnings: no systematic residual, no degenerate shape, no parameter '
                   "at a bound, no poorly fixed correlated pair, every standard error below its value, "
                   "every smoothing or yield scale inside the data's range.</div>")
    # parameters with uncertainties
    rows = []
    for n, v in fit.values.items():
        se = fit.stderr[n]
        unit = fit.units[n]
        if n in fit.fixed or n in fit.shared:
            tag = "fixed" if n in fit.fixed else "shared"
            rows.append([n, unit, tag, "all", float(v[0]), _num(se[0], ".3g"),
                         _num(abs(se[0] / v[0]) * 100 if v[0] and math.isfinite(se[0]) else None, ".3g")])
        else:
            for g, i in enumerate(fit.currents):
                rows.append([n, unit, "per current", f"{i:g}", float(v[g]), _num(se[g], ".3g"),
                             _num(abs(se[g] / v[g]) * 100 if v[g] and math.isfinite(se[g]) else None, ".3g")])
    out.append("<h3>Parameters</h3>")
    out.append(html_table(["parameter", "unit", "role", _command_label(fit), "value", "std error", "rel. error [%]"],
                          rows))
    inv = fit.invariants()
    if inv is not None:
        stiff = f"{u['F']}/{u['x']}"
        from .tables import concrete_name

        units = {concrete_name("yield_torque", fit.kind): u["F"], "pre_yield_stiffness": stiff, "shape_ratio": "1"}
        rows = [[f"{i:g}"] + [f"{inv[k]['value'][g]:.6g} +/- {inv[k]['stderr'][g]:.2g}" for k in units]
                for g, i in enumerate(fit.currents)]
        out.append("<h3>Gauge invariants</h3><p>Bouc-Wen parameters are defined only up to a scaling of z "
                   "(Ma et al., J. Appl. Mech. 2004, doi:10.1115/1.1668082); these combinations are not.</p>")
        out.append(html_table([_command_label(fit), f"yield {u['load']} [{u['F']}]",
                               f"pre-yield stiffness [{stiff}]", "shape ratio gamma/beta [1]"], rows))
    rows = [[r.test, r.current, int(r.mask.sum()), r.rmse, r.nrmse * 100, r.rmse_over_max * 100, r.r2]
            for r in fit.records]
    out.append("<h3>Per-record quality</h3>")
    out.append(html_table(["test", _command_label(fit), "samples used", f"RMSE [{u['F']}]", "NRMSE [%]",
                           f"RMSE/max|{u['load'][0].upper()}| [%]", "R^2 [1]"], rows))
    out.append(f"<details><summary>Full fit report (text)</summary><pre>{_e(fit.report())}</pre></details>")
    return "\n".join(out)


def _parameter_table_section(table: Any) -> str:
    units = table.units
    names = table.parameter_names
    quality = [q for q in ("nrmse", "r2") if q in table.quality]
    head = [_command_label(table)] + [f"{n} [{units[n]}]" for n in names] + [f"{q} [1]" for q in quality]
    rows = [[float(i)] + [float(table.values[n][k]) for n in names] + [float(table.quality[q][k]) for q in quality]
            for k, i in enumerate(table.currents)]
    lo, hi = table.current_range
    return (f"<p>The table control studies load (<code>mrid.read_table(path).model(current)</code>): "
            f"{_e(table.model_name)}, current law <b>{_e(table.method)}</b> between {lo:g} and {hi:g} {_unit(table)}, "
            f"outside: {_e(table.out_of_range)}. Write it with <code>mrid fit LOOPS -o params.json</code>.</p>\n"
            + html_table(head, rows))


def envelope_section(table: Any, inputs: Sequence[Any] = ()) -> str:
    """The fitted operating envelope per current (what the table may be trusted on): an HTML
    table and a figure (:func:`mrid.plotting.plot_envelope`) with ``inputs``
    (:class:`mrid.envelope.TestedInput`) drawn over it."""
    env = table.envelope
    if env is None:
        return "<p>This table carries no operating envelope.</p>"
    from . import plotting as P

    units = table.to_dict()["units"]
    names = list(env)
    head = [_command_label(table)] + [f"{n.removeprefix('envelope_').replace('_', ' ')} [{units[n]}]" for n in names]
    rows = [[float(i)] + [float(env[n][k]) for n in names] for k, i in enumerate(table.currents)]
    outside = [p for p in inputs if not p.inside]
    listed = "".join(f"<li>{_e(p.source)} {_e(p.label)} at {p.current:g} {_unit(table)}</li>" for p in outside)
    figure = _img(figure_png(P.plot_envelope(table, inputs)), "operating envelope",
                  "Per current, the fitted envelope (squares; the line is what the check reads, between "
                  "tabulated currents the larger neighbour) and its 10 % margin (shaded), with the inputs "
                  "over it: circles the fitted records, diamonds tests, triangles the closed-loop runs "
                  "(open blue: inside, filled red: outside).")
    return ("<p>The excitations the table was fitted on; <code>mrid predict</code>, "
            "<code>table.model(I).torque</code> and the validator warn (and <code>predict --json</code> "
            "flags <code>in_envelope: false</code>) for an input beyond them by more than 10 %.</p>\n"
            + html_table(head, rows) + "\n" + figure
            + (f'<div class="warn">{len(outside)} of {len(inputs)} inputs leave the envelope '
               f"(the model extrapolates there):<ul>{listed}</ul></div>" if outside else ""))


def plan_section(table: Any, plan: Any, fit: Any = None) -> str:
    """The three tests that would add most (:func:`mrid.planning.make_plan`), in the rig's units,
    with the envelope figure they extend; ``plan`` may be the text of why there is none."""
    if plan is None or isinstance(plan, str):
        return f"<p>{_e(plan or 'No test plan was made.')}</p>"
    from . import plotting as P
    from .planning import planned_inputs

    x = "deg" if plan.kind == "rotary" else "mm"
    factor = 180.0 / math.pi if plan.kind == "rotary" else 1e3
    head = ["rank", f"amplitude [{x}]", "frequency [Hz]", "current [A]", f"peak velocity [{x}/s]",
            "gain [nats]", "SE ratio [1]", "fixes most: standard error / value, before -> after [%]"]
    rows = [[r["rank"], _sig(r["amplitude"] * factor), _sig(r["frequency"]), _sig(r["current"]),
             _sig(r["peak_velocity"] * factor), _sig(r["information_gain"], 3), _sig(r["se_ratio"], 3),
             plan._effects_text(r)] for r in plan.rows[:3]]
    body = (f"<p>Of {plan.n_candidates} candidate sines, the three that would add most to this fit "
            f"(objective: {_e(plan.objective)}), each given the ones before it; "
            "<code>mrid plan PARAMS LOOPS</code> gives more.</p>\n" + html_table(head, rows))
    if table.envelope is not None:
        inputs = (planned_inputs(table, plan) if fit is None else
                  [*_envelope_inputs(table, fit, None, None), *planned_inputs(table, plan)])
        body += "\n" + _img(figure_png(P.plot_envelope(table, inputs)), "planned tests over the envelope",
                            "The fitted envelope with the fitted records (circles) and the planned tests (stars).")
    return body + "".join(f'<div class="note">{_e(n)}</div>' for n in plan.notes)


def _envelope_inputs(table: Any, fit: Any, tested: Any, validation: Any) -> list[Any]:
    """What the report has run the table on: the fitted records, tests given, the closed-loop runs."""
    if table.envelope is None:
        return []
    from .envelope import tested_inputs

    out = tested_inputs(table, fit.records, kind="fitted")
    if tested is not None:
        out += tested_inputs(table, tested)
    if validation is not None:
        out += tested_inputs(table, validation)
    return out


def comparison_section(comparison: Any) -> str:
    """A model comparison (:func:`mrid.compare_models`) as an HTML leaderboard."""
    head = ["model", "parameters", "train NRMSE", "CV NRMSE", "CV RMSE/max", "AIC", "BIC", "fit [s]"]
    rows = [[r["label"], r["n_parameters"], _sig(r["train_nrmse"]), _sig(r["cv_nrmse"]),
             _sig(r["cv_rmse_over_max"]), r["aic"], r["bic"], r["fit_time_s"]] for r in comparison.rows]
    return (f"<p>Cross-validated leaving one {_e(comparison.by)} out (each fold fitted without its "
            "held-out records); best cross-validated RMSE/max first.</p>\n" + html_table(head, rows))


def _validation_skip_reason(table: Any) -> str | None:
    """Why the closed-loop check is skipped (the validator's own rules, at the seed's controller
    currents, not clamped); None when the table can be the seed's gearbox."""
    from .validation.controllers import Controller
    from .validation.plant import gearbox_refusal

    if getattr(table, "command_unit", "A") != "A":
        return "the seed's controllers switch coil currents [A]; this table's commands are voltages [V]"
    refusal = gearbox_refusal(table, Controller().currents)
    return None if refusal is None else str(refusal)


def _same_conventions(results: Any, reference: Any) -> bool:
    """Whether every run of ``reference`` used the conventions of the same run of ``results``."""
    ours = {(r["scenario"], r["mode"]): r["conventions"] for r in results.records()}
    return all(ours.get((r["scenario"], r["mode"])) == r["conventions"] for r in reference.records())


def _settle_cell(rec: Mapping[str, Any] | None) -> Any:
    if rec is None:
        return "-"
    return rec["settling_s"] if rec["settled"] else "not settled"


def _overshoot_cell(rec: Mapping[str, Any] | None) -> Any:
    if rec is None:
        return "-"
    if not rec["reached"]:
        return f"not reached ({rec['shortfall_deg']:.3g} deg short)"
    return rec["overshoot_deg"]


def _validation_section(results: Any, reference: Any, note: str, paper: Any, figure: str) -> str:
    if results is None:
        return f'<div class="note">Closed-loop validation skipped: {_e(note)}.</div>'
    out = [f"<p>The fitted table drives the seed's robotic arm (Eq. 4-8) under PID, PID+VD and PID+IVD on "
           f"the four scenarios, under the <b>{_e(results.preset)}</b> preset ({_e(results.preset_reason)}; "
           "see docs/validation.md); the gearbox is the fitted table, in SI. Overshoot in deg (\"not "
           "reached\" when the arm stops short of the target's settling band, with how far short), settling "
           "time in s (from the start until the position stays within +/-1 % of the target; \"not settled\" "
           "when it never does), motor energy in J; reductions are against PID.</p>"]
    if reference is not None and not _same_conventions(results, reference):
        out.append("<p>The seed's Table 1 was run under other conventions than the fitted table, so its "
                   "columns are left out (the two are compared only under the same preset).</p>")
        reference = None
    if reference is not None:
        from .validation.conventions import preset_options

        reading = preset_options(results.preset).get("reading", "text-order")
        out.append(f"<p>The reference columns run the seed's own Table 1 ({_e(reading)} reading of its "
                   f"constants, as a parameter table in SI) under exactly the same preset and conventions. "
                   "Loops measured on a device with Table 1's parameters in that reading give matching "
                   "columns (the bundled seed dataset is Table 1's text-order reading in rad: it matches "
                   "under the si preset).</p>")
    ref = {(r["scenario"], r["mode"]): r for r in reference.records()} if reference is not None else {}
    rows = []
    for rec in results.records():
        r0 = ref.get((rec["scenario"], rec["mode"]))
        red = rec.get("overshoot_reduction")
        rows.append([rec["scenario"], rec["mode"], _overshoot_cell(rec), _settle_cell(rec), rec["energy_j"],
                     "-" if red is None else _num(100 * red, ".3g"),
                     "growing" if rec["growing_oscillation"] else "no",
                     _overshoot_cell(r0), _settle_cell(r0), r0["energy_j"] if r0 else "-"])
    out.append(html_table(["scenario", "mode", "overshoot [deg]", "settling time [s]", "motor energy [J]",
                           "overshoot reduction [%]", "oscillation", "reference overshoot [deg]",
                           "reference settling [s]", "reference energy [J]"], rows))
    out.append(_claims_html(paper))
    out.append(figure)
    return "\n".join(out)


def _claims_html(paper: Any) -> str:
    """The seed's claims, graded on its own Table 1 (never on the fitted table)."""
    if paper is None or not paper.claims:
        return ""
    mark = {True: ("ok", "holds"), False: ("fail", "fails"), None: ("fail", "undecided")}
    items = "".join(f'<li><span class="{mark[c["holds"]][0]}">{mark[c["holds"]][1]}</span> '
                    f"{_e(c['scenario'])}: {_e(c['claim'])} ({_e(c['detail'])})</li>" for c in paper.claims)
    return (f"<h3>The seed's claims, on its own Table 1</h3><p>Graded on the seed's Table 1 under the "
            f"<b>{_e(paper.preset)}</b> preset (the reading closest to its Table 2; docs/reproduction.md), "
            "not on the fitted table: they are statements about the seed's gearbox.</p><ul>" + items + "</ul>")


def build_report(records: Any, model: str = "bouc-wen", *, title: str | None = None,
                 samples_per_cycle: int | None = None, fit_options: Mapping[str, Any] | None = None,
                 method: str = "pchip", preset: str = "auto",
                 progress: Callable[[str], None] | None = None,
                 advance: Callable[[str], None] | None = None, comparison: Any = None,
                 tested: Any = None) -> Report:
    """Run the identification chain on loops, then render it with :meth:`Report.from_results`.

    Parameters
    ----------
    records : RecordSet or sequence of LoopRecord
        Measured loops (:func:`mrid.loops.read_loops`).
    model : str
        Model to fit (:func:`mrid.models.get_model`), e.g. ``"bouc-wen"`` or ``"spencer"``.
    title : str, optional
        Report title; default from the data source.
    samples_per_cycle : int, optional
        Decimate records before fitting (see :func:`mrid.fitting.fit_global`).
    fit_options : mapping, optional
        Further keyword arguments of :func:`mrid.fitting.fit_global`.
    method : str
        Current law of the parameter table.
    preset : str
        Conventions of the closed-loop check (:func:`mrid.validation.run_scenarios`);
        ``"auto"``: si, the default for a fitted table.
    progress : callable, optional
        Receives stage messages (also the fit's).
    advance : callable, optional
        Called with the stage name after each of :data:`STAGES`.
    comparison : Comparison, optional
        A model comparison (:func:`mrid.compare_models`) to show as a leaderboard.
    tested : RecordSet or Prediction, optional
        Tests beyond the fitted loops (records, or :func:`mrid.fitting.predict` of
        them), drawn over the operating envelope so a reader sees where one leaves it.

    Returns
    -------
    Report

    Raises
    ------
    InputError
        Bad options or loops.
    FitError
        The fit did not converge.
    """
    from .energy import damping_table, loop_sense_message
    from .fitting import fit_global
    from .loops import RecordSet

    say = progress or (lambda msg: None)
    step = advance or (lambda stage: None)
    if not isinstance(records, RecordSet):
        records = RecordSet(list(records))
    say("segmenting cycles")
    damping, damping_error = None, None
    with _captured_warnings("mrid") as energy_warnings:
        try:
            damping = damping_table(records)
        except MridError as exc:  # a record without usable cycles: report it, still fit
            damping_error = str(exc)
            log.warning("damping table: %s", exc)
        sense = loop_sense_message(damping if damping is not None else records)
        if sense is not None:
            log.warning(sense)
    step(STAGES[0])
    step(STAGES[1])
    say(f"fitting {model}")
    fit = fit_global(records, model, samples_per_cycle=samples_per_cycle, progress=say, **dict(fit_options or {}))
    table = fit.table(method=method)
    step(STAGES[2])
    say("planning the next tests")
    plan = _plan(table, records)
    say("closed-loop validation")
    results, reference, paper, note, beyond = _closed_loop(table, preset)
    report = Report.from_results(records, fit, table, damping=damping, damping_error=damping_error,
                                 energy_warnings=energy_warnings, validation=results,
                                 validation_reference=reference, validation_paper=paper,
                                 validation_note=note, validation_warnings=beyond, comparison=comparison,
                                 tested=tested, title=title,
                                 method=method, progress=say, plan=plan)
    step(STAGES[3])
    step(STAGES[4])
    if energy_warnings:  # said once the report exists (a failed fit writes no report to point to)
        log.warning("%d warning(s) about the loops, listed in the report's data summary", len(energy_warnings))
    return report


def _plan(table: Any, records: Any) -> Any:
    """The report's test plan (:func:`mrid.planning.make_plan`), or the text of why there is none."""
    from .planning import make_plan

    try:
        return make_plan(table, records, budget=3)
    except MridError as exc:
        return f"No test plan: {exc}"


def _closed_loop(table: Any, preset: str) -> tuple[Any, Any, Any, str, list[str]]:
    """The closed-loop check: (the table's scenarios, the seed Table 1's under the same preset and
    conventions, the seed's claims graded on its own Table 1, a note, envelope warnings); None
    when skipped."""
    reason = _validation_skip_reason(table)
    if reason is not None:
        return None, None, None, reason, []
    from .tables import seed_table
    from .validation import compare_paper, run_scenarios
    from .validation.conventions import preset_options

    try:
        with warnings.catch_warnings(record=True) as caught:  # the arm may drive the gearbox beyond its fit
            warnings.simplefilter("always", EnvelopeWarning)
            results = run_scenarios(table, "all", preset=preset, record_every=10)
        for w in caught:  # any other warning goes on as it came
            if not issubclass(w.category, EnvelopeWarning):
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        beyond = [str(w.message) for w in caught if issubclass(w.category, EnvelopeWarning)]
        reading = preset_options(results.preset).get("reading", "text-order")
        # Table 1 as a table: the very options the fitted table ran with
        reference = run_scenarios(seed_table(reading), "all", preset=results.preset, record_every=10)
        paper = compare_paper(run_scenarios(None, "all", preset="seed", record_every=100))
    except MridError as exc:
        return None, None, None, f"the simulation failed: {exc}", []
    return results, reference, paper, "", beyond


def _figures_section(damping: Any, fit: Any, method: str, u: dict[str, str], records: Any = ()) -> str:
    """The embedded figures of the identification (PNG)."""
    from . import plotting as P

    figs = []
    if any(getattr(r, "varying_command", False) for r in records):  # random tests are read in time
        figs.append(_img(figure_png(P.plot_time_history(fit, records)), "force and command against time",
                         f"Measured (grey) and fitted (red) {u['load']} against time, the command beneath it, "
                         "for the tests whose command varies (a window of each)."))
    if damping is not None:
        figs.append(_img(figure_png(P.plot_damping(damping)), "loops, EDC and C_eq",
                         "Steady loops coloured by current; EDC and C_eq against current (error bars: "
                         "spread over the steady cycles)."))
    figs.append(_img(figure_png(P.plot_fit(fit)), "measured and fitted loops",
                     f"Measured {u['load']}-displacement loops (grey) and the fitted model (red), per current."))
    figs.append(_img(figure_png(P.plot_velocity_loops(fit)), f"{u['load']}-velocity loops",
                     f"{u['load'].capitalize()} against velocity: the MR device's characteristic pre-yield "
                     "and post-yield branches."))
    figs.append(_img(figure_png(P.plot_parameters(fit)), "per-current parameters",
                     f"Per-current parameters with one standard error and the table's {method} current law."))
    figs.append(_img(figure_png(P.plot_residuals(fit)), "residuals",
                     "Residual (measured - model) against time; the shaded burn-in is left out of the fit."))
    return "\n".join(figs)


def _closed_loop_html(results: Any, reference: Any, paper: Any, note: str) -> str:
    """The closed-loop section: the table, the seed's claims and the responses figure."""
    cl_fig = ""
    if results is not None:
        from . import plotting as P

        cl_fig = _img(figure_png(P.plot_closed_loop(results)), "closed-loop responses",
                      "Arm position (reference dashed) and coil current of the VD/IVD modes.")
    return _validation_section(results, reference, note, paper, cl_fig)


def _from_results(cls: type, records: Any, fit: Any, table: Any, *, damping: Any = None,
                  damping_error: str | None = None, energy_warnings: Sequence[str] = (),
                  validation: Any = None, validation_reference: Any = None, validation_paper: Any = None,
                  validation_note: str = "", validation_warnings: Sequence[str] = (), comparison: Any = None,
                  tested: Any = None, title: str | None = None, method: str = "pchip",
                  progress: Callable[[str], None] | None = None, plan: Any = None) -> Report:
    say = progress or (lambda msg: None)
    u = _units(records.kind)
    source = records.metadata.get("source")
    title = title or f"mrid identification report: {Path(source).name if source else 'loops'}"
    summary = _summary_section(records, damping, damping_error, list(energy_warnings))
    say("drawing figures")
    sections = [
        Section("overview", "At a glance", _overview_section(records, damping, fit, table)),
        Section("summary", "Data summary", summary),
        Section("damping", "Damping table", _damping_section(damping, damping_error)),
        Section("fit", "Fit report", _fit_section(fit)),
        Section("parameters", "Parameter table", _parameter_table_section(table)),
        Section("envelope", "Operating envelope",
                envelope_section(table, _envelope_inputs(table, fit, tested, validation))),
        *([Section("plan", "Tests to run next", plan_section(table, plan, fit))] if plan is not None else []),
        *([Section("comparison", "Model comparison", comparison_section(comparison))] if comparison else []),
        Section("figures", "Figures", _figures_section(damping, fit, method, u, records)),
        Section("validation", "Closed-loop validation",
                "".join(f'<div class="note">{_e(m)}</div>' for m in validation_warnings)
                + _closed_loop_html(validation, validation_reference, validation_paper, validation_note)),
    ]
    return cls(title, sections, records, damping, fit, table, validation, validation_note)


__all__ = ["STAGES", "Report", "Section", "build_report", "html_table"]
