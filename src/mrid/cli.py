"""The ``mrid`` command line: parse, call the API, print.  No numerics here.

Errors: :class:`mrid.exceptions.InputError` (bad input) -> one line on stderr and
exit status 2; :class:`mrid.exceptions.ComputationError` -> one line, exit status 1.
"""

from __future__ import annotations

import functools
import json
import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from . import __version__
from .exceptions import ComputationError, ExtrapolationError, InputError

CONTEXT_SETTINGS = {"help_option_names": ["-h", "--help"]}
log = logging.getLogger("mrid")


def _fail(message: str, status: int) -> None:
    click.echo(f"mrid: error: {message}", err=True)
    sys.exit(status)


def handle_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Turn mrid's exceptions into one-line messages and exit status 2 / 1."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except InputError as exc:
            _fail(str(exc), 2)
        except ComputationError as exc:
            _fail(str(exc), 1)
        except FileNotFoundError as exc:
            _fail(f"{exc.filename}: no such file", 2)
        except PermissionError as exc:
            _fail(f"{exc.filename}: permission denied", 2)
        except BrokenPipeError:  # stdout closed early (``mrid ... | head``): click exits quietly
            raise
        except OSError as exc:  # e.g. a full disk while writing: the run failed, say so in one line
            _fail(f"{exc.filename}: {exc.strerror}" if exc.filename else str(exc), 1)

    return wrapper


class _OneLineUsageError(click.ClickException):
    """A click usage error shown as mrid shows its own: one line ``mrid: error: ...``, exit 2."""

    def __init__(self, error: click.UsageError) -> None:
        super().__init__(error.format_message())
        self.exit_code = error.exit_code
        self.command_path = error.ctx.command_path if error.ctx is not None else "mrid"

    def show(self, file: Any = None) -> None:
        message = self.format_message().rstrip(".")
        click.echo(f"mrid: error: {message} (see '{self.command_path} -h')", err=True)


def _one_line(exc: click.UsageError) -> click.ClickException:
    # a bare ``mrid`` (or a group without its command) shows the help, as click does
    return exc if isinstance(exc, click.exceptions.NoArgsIsHelpError) else _OneLineUsageError(exc)


class _Group(click.Group):
    """The ``mrid`` group: usage errors (bad option values, missing arguments) in one line."""

    def make_context(self, *args: Any, **kwargs: Any) -> click.Context:
        try:
            return super().make_context(*args, **kwargs)
        except click.UsageError as exc:
            raise _one_line(exc) from None

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except click.UsageError as exc:
            raise _one_line(exc) from None


@click.group(cls=_Group, context_settings=CONTEXT_SETTINGS)
@click.version_option(__version__, "--version", prog_name="mrid")
@click.option("-v", "--verbose", count=True, help="More detail on stderr (-v info, -vv debug).")
@click.option("-q", "--quiet", is_flag=True, help="No progress output.")
@click.pass_context
def main(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """mrid: identify models of magnetorheological (MR) devices from hysteresis loops."""
    level = logging.WARNING if verbose == 0 else (logging.INFO if verbose == 1 else logging.DEBUG)
    logging.basicConfig(level=level, format="mrid: %(message)s", stream=sys.stderr)
    ctx.ensure_object(dict)
    ctx.obj["quiet"] = quiet
    ctx.obj["verbose"] = verbose


# Commands are defined in the sections below, one per stage of the data flow.


# --- mrid ceq ---
# Shared loop-input options (every command that reads loops reuses them) and the
# ``ceq`` command: the damping table of seed Eq. 1.

_LOOP_OPTION_NAMES = ("pattern", "columns", "units", "kind", "decimal_mark")


def loop_input_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """Add the loop-reading options to a command; it receives them as ``loop_options``.

    ``loop_options`` is a dict for :func:`mrid.loops.read_loops` (options not given
    are left out): ``read_loops(loops, **loop_options)``.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        kwargs["loop_options"] = {name: kwargs.pop(name) for name in _LOOP_OPTION_NAMES
                                  if kwargs.get(name) is not None}
        for name in _LOOP_OPTION_NAMES:
            kwargs.pop(name, None)
        return func(*args, **kwargs)

    options = [
        click.option("--pattern", metavar="REGEX",
                     help="Directory input: regex matched against each file name, with named "
                          "groups current, amplitude, frequency, test."),
        click.option("--columns", metavar="LIST",
                     help="Directory input: the files' columns in order, e.g. "
                          "'time,displacement,velocity,force' ('skip' ignores one)."),
        click.option("--units", metavar="LIST",
                     help="Units of columns without [unit], e.g. "
                          "'displacement=mm,velocity=mm/s,force=N' (default SI)."),
        click.option("--kind", type=click.Choice(["rotary", "linear"]),
                     help="Expected device kind (default: from the torque/force column)."),
        click.option("--decimal-mark", "decimal_mark", metavar="CHARS",
                     help="Directory input: stands for '.' in numbers of file names "
                          "(e.g. 'x' for 0x25 = 0.25)."),
    ]
    for opt in reversed(options):
        wrapper = opt(wrapper)
    return wrapper


def _check_output(path: str | None, suffixes: tuple[str, ...], what: str, inputs: tuple[str, ...] = ()) -> None:
    """Fail early (exit 2) on an output path with a bad suffix, a missing folder or one of the inputs."""
    if path is None:
        return
    for given in inputs:
        if Path(given).is_file() and Path(path).exists() and Path(path).samefile(given):
            raise InputError(f"{path}: {what} would overwrite the input {given}")
    p = Path(path)
    if p.suffix.lower() not in suffixes:
        raise InputError(f"{path}: {what} must end in {', '.join(suffixes)}")
    if not (p.parent if str(p.parent) else Path(".")).is_dir():
        raise InputError(f"{path}: folder {p.parent} does not exist")
    if p.is_dir():
        raise InputError(f"{path}: is a directory")


def _check_folder(path: str | None, what: str) -> None:
    """Fail early (exit 2) on an output folder that cannot be created (a file in its way)."""
    if path is None:
        return
    p = Path(path)
    while not p.exists() and p != p.parent:
        p = p.parent
    if p.exists() and not p.is_dir():
        raise InputError(f"{path}: {what} cannot be created ({p} is a file)")


@main.command("ceq", context_settings=CONTEXT_SETTINGS)
@click.argument("loops", type=click.Path(path_type=str))
@loop_input_options
@click.option("-o", "--output", metavar="OUT", help="Write the table (.csv, .json or .h5).")
@click.option("--json", "as_json", is_flag=True, help="Print the table as a JSON list of records.")
@click.option("--frequency-from", "frequency_from", type=click.Choice(["given", "cycles"]),
              default="given", show_default=True,
              help="Frequency in Eq. 1: the file's (when it gives one) or the measured cycles'.")
@click.option("--plot", metavar="FIG",
              help="Draw the loops and C_eq versus current (.png, .pdf or .svg).")
@handle_errors
def ceq_command(loops: str, loop_options: dict[str, Any], output: str | None, as_json: bool,
                frequency_from: str, plot: str | None) -> None:
    """Energy dissipated per cycle and equivalent damping C_eq (seed Eq. 1) of every record.

    LOOPS is a CSV or HDF5 loop file, or a folder of text files read with
    --pattern/--columns/--units/--decimal-mark.  C_eq = EDC / (2 pi^2 f A^2) in
    N*m*s/rad (rotary) or N*s/m (linear); A is the measured displacement amplitude.
    The first (transient), incomplete and ramp cycles are left out; -v lists them.
    """
    from .energy import damping_table
    from .loops import read_loops

    _check_output(output, (".csv", ".json", ".h5", ".hdf5"), "the table output", (loops,))
    _check_output(plot, (".png", ".pdf", ".svg"), "the figure")
    records = read_loops(loops, **loop_options)
    table = damping_table(records, frequency_from=frequency_from)
    for seg in table.segmentations:
        log.info(seg.report())
    if output is not None:
        table.write(output)
    if plot is not None:
        from .plotting import plot_damping

        plot_damping(table, plot)
    if as_json:
        click.echo(json.dumps(table.to_records(), indent=2))
    else:
        click.echo(table.report())


# --- mrid validate ---

_VALIDATE_SCENARIOS = ("step", "pick-and-place", "stair", "disturbance", "all")
_VALIDATE_PRESETS = ("seed", "si")


@main.command("validate")
@click.argument("params", required=False, type=click.Path(dir_okay=False))
@click.option("--scenario", type=click.Choice(_VALIDATE_SCENARIOS), default="all",
              show_default=True, help="Which of the seed's cases to run.")
@click.option("--preset", type=click.Choice(_VALIDATE_PRESETS),
              help="Conventions the seed leaves open (seed: closest to its Table 2; si: all rad). "
                   "Default: seed without PARAMS (the seed's own Table 1), si with a table.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON list of records.")
@click.option("--plot", "plot_dir", type=click.Path(file_okay=False),
              help="Write one figure per scenario (position and currents) into this folder (created if needed).")
@click.option("--compare-paper", is_flag=True,
              help="Print the seed's Table 2 beside mrid's numbers.")
@click.option("--clamp", is_flag=True,
              help="Clamp controller currents outside the table's range instead of failing.")
@click.pass_context
@handle_errors
def validate_command(ctx: click.Context, params: str | None, scenario: str, preset: str, as_json: bool,
                     plot_dir: str | None, compare_paper: bool, clamp: bool) -> None:
    """Closed-loop check of a gearbox table: the seed's arm under PID, PID+VD and PID+IVD.

    PARAMS is a parameter table file (mrid table, SI), validated under the si preset
    unless --preset says otherwise; without it the seed's Table 1 is used under the
    seed preset and its reading (which constants are A, beta, gamma; the displacement
    unit it was identified in).  Prints the preset in force and why, then overshoot
    [deg] ("not reached" when the arm stops short), settling time [s] and motor
    energy [J] in the layout of the seed's Table 2, and notes on moves not reached
    and growing oscillations.  --json records carry "preset" and "preset_reason".
    """
    from .validation import compare_paper as _compare
    from .validation import run_scenarios

    _check_folder(plot_dir, "the figure folder")
    table = None
    if params is not None:
        from .tables import read_table

        table = read_table(params)
    with _progress((ctx.obj or {}).get("quiet", False) or as_json, "validate") as bar:
        bar(f"running {scenario} scenario(s) x 3 modes")
        try:
            results = run_scenarios(table, scenario, preset=preset or "auto", clamp=clamp)
        except InputError as exc:  # a table the arm cannot use: say which file
            if params is None:
                raise
            raise type(exc)(f"{params}: {exc}") from None
    comparison = _compare(results) if compare_paper else None
    if plot_dir is not None:
        from .plotting import save_scenario_figures

        for path in save_scenario_figures(results, plot_dir):
            log.info("wrote %s", path)
    if as_json:
        records = results.records()
        if comparison is not None:
            paper = {(r["scenario"], r["mode"], r["metric"]): r["paper"] for r in comparison.rows}
            for rec in records:
                key = (rec["scenario"], rec["mode"])
                rec["paper_overshoot_deg"] = paper.get((*key, "overshoot_deg"))
                rec["paper_settling_s"] = paper.get((*key, "settling_s"))
        click.echo(json.dumps(records, indent=2))
        return
    click.echo(results.report())
    if comparison is not None:
        click.echo("")
        click.echo(comparison.report())


# --- mrid fit / predict / table ---

def _progress(quiet: bool, label: str = "fit", total: int | None = None) -> Any:
    """A progress display on stderr (drawn on a terminal only, never with -q); see mrid._progress.

    Use as a context manager; it is also the ``progress=`` callback of fit_global.
    Its stage messages go to the log at INFO level (``-v``).
    """
    from ._progress import Progress

    return Progress(label, total, quiet=quiet)


def _name_list(value: str | None) -> list[str] | None:
    return None if value is None else [v.strip() for v in value.split(",") if v.strip()]


def _fixed_values(value: str | None) -> dict[str, float | None] | None:
    """``"A=1,n=2"`` -> {"A": 1.0, "n": 2.0}; ``"A=free"`` frees a gauge default."""
    if value is None:
        return None
    out: dict[str, float | None] = {}
    for item in value.split(","):
        name, sep, number = item.partition("=")
        if not sep:
            raise click.BadParameter(f"{item!r} is not NAME=VALUE", param_hint="--fix")
        if number.strip().lower() == "free":
            out[name.strip()] = None
            continue
        try:
            out[name.strip()] = float(number)
        except ValueError:
            raise click.BadParameter(f"{number!r} is not a number", param_hint="--fix") from None
    return out


def _policy(clamp: bool, extrapolate: bool) -> str | None:
    if clamp and extrapolate:
        raise click.BadParameter("give --clamp or --extrapolate, not both")
    return "clamp" if clamp else ("extrapolate" if extrapolate else None)


# mrid.current_laws.METHODS, spelled out so that ``mrid -h`` does not import numpy (a test keeps them equal)
_LAWS = ("linear", "pchip", "poly1", "poly2", "poly3", "exp-sat")


@main.command("fit", context_settings=CONTEXT_SETTINGS)
@click.argument("loops", type=click.Path(path_type=str))
@loop_input_options
@click.option("--model", default="bouc-wen", show_default=True,
              help="bouc-wen, spencer, bingham, dahl or tanh.")
@click.option("--shared", metavar="NAMES",
              help="Parameters shared by all currents, comma-separated (default: the model's; "
                   "Bouc-Wen: A,beta,gamma,n).")
@click.option("--fix", "fix", metavar="NAME=VALUE,...",
              help="Hold parameters at values [SI] (default A=1,n=2: the Bouc-Wen gauge); "
                   "NAME=free frees a default.")
@click.option("--velocity", type=click.Choice(["auto", "measured", "savgol"]), default="auto",
              show_default=True, help="Measured velocity when present, else Savitzky-Golay.")
@click.option("--burn-in", type=click.FloatRange(min=0), default=0.75, show_default=True,
              help="Cycles of travel left out of the residual at the start of each record.")
@click.option("--starts", "n_starts", type=click.IntRange(min=1), default=3, show_default=True,
              help="Local trust-region searches from the best points of the start grid.")
@click.option("--samples-per-cycle", type=click.IntRange(min=20),
              help="Decimate records to about this many samples per cycle (slow models, oversampled data).")
@click.option("--max-nfev", type=click.IntRange(min=1),
              help="Residual evaluations allowed per local search (default: 100 per searched parameter).")
@click.option("--method", type=click.Choice(_LAWS), default="pchip", show_default=True,
              help="Current law written into the table.")
@click.option("-o", "--output", metavar="PARAMS", help="Write the parameter table (.json, .csv or .h5).")
@click.option("--json", "as_json", is_flag=True, help="Print the fit summary as JSON.")
@click.option("--plot", metavar="FIG", help="Measured and fitted loops per current (.png, .pdf, .svg).")
@click.option("--figures", "figures_dir", type=click.Path(file_okay=False),
              help="Write every fit figure into this folder (created if needed): loops, "
                   "torque/force-velocity loops, per-current parameters with the current law, residuals.")
@click.pass_context
@handle_errors
def fit_command(ctx: click.Context, loops: str, loop_options: dict[str, Any], model: str,
                shared: str | None, fix: str | None, velocity: str, burn_in: float, n_starts: int,
                samples_per_cycle: int | None, max_nfev: int | None, method: str, output: str | None,
                as_json: bool, plot: str | None, figures_dir: str | None = None) -> None:
    """Fit a model to the loops of all currents at once (trust-region least squares).

    Prints the fit report (parameters with standard errors, per-record NRMSE, warnings)
    and writes the current-interpolated parameter table with -o.
    """
    from .fitting import fit_global
    from .loops import read_loops

    _check_output(output, (".json", ".csv", ".h5", ".hdf5"), "the parameter table", (loops,))
    _check_output(plot, (".png", ".pdf", ".svg"), "the figure")
    _check_folder(figures_dir, "the figure folder")
    records = read_loops(loops, **loop_options)
    with _progress(ctx.obj.get("quiet", False) or as_json) as bar:
        result = fit_global(records, model, shared=_name_list(shared), fixed=_fixed_values(fix),
                            velocity=velocity, burn_in=burn_in, n_starts=n_starts,
                            samples_per_cycle=samples_per_cycle,
                            solver=None if max_nfev is None else {"max_nfev": max_nfev}, progress=bar)
    table = result.table(method=method)
    if output is not None:
        table.write(output)
    if plot is not None:
        from .plotting import plot_fit

        plot_fit(result, plot)
    if figures_dir is not None:
        for path in _fit_figures(result, table, figures_dir):
            log.info("wrote %s", path)
    if as_json:
        click.echo(json.dumps(result.to_dict(), indent=2, allow_nan=False))
    else:
        click.echo(result.report())
        click.echo("")
        click.echo(table.report())


def _fit_figures(result: Any, table: Any, directory: str) -> list[Any]:
    """Write the four fit figures into ``directory``; returns their paths."""
    from . import plotting

    folder = Path(directory)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name, draw in (("fit_loops.png", lambda p: plotting.plot_fit(result, p)),
                       ("fit_velocity_loops.png", lambda p: plotting.plot_velocity_loops(result, p)),
                       ("fit_parameters.png", lambda p: plotting.plot_parameters(table, p)),
                       ("fit_residuals.png", lambda p: plotting.plot_residuals(result, p))):
        draw(folder / name)
        out.append(folder / name)
    return out


@main.command("predict", context_settings=CONTEXT_SETTINGS)
@click.argument("params", type=click.Path(path_type=str))
@click.argument("loops", type=click.Path(path_type=str))
@loop_input_options
@click.option("--method", type=click.Choice(_LAWS), help="Current law (default: the table's).")
@click.option("--clamp", is_flag=True, help="Hold the end values outside the table's currents.")
@click.option("--extrapolate", is_flag=True, help="Continue the current law outside the table.")
@click.option("--velocity", type=click.Choice(["auto", "measured", "savgol"]), default="auto",
              show_default=True)
@click.option("--burn-in", type=click.FloatRange(min=0), default=0.75, show_default=True)
@click.option("-o", "--output", metavar="OUT.csv",
              help="Write measured and predicted load per sample (long CSV, SI with units).")
@click.option("--json", "as_json", is_flag=True, help="Print per-record figures as JSON.")
@click.option("--plot", metavar="FIG", help="Measured and predicted loops per current (.png, .pdf, .svg).")
@handle_errors
def predict_command(params: str, loops: str, loop_options: dict[str, Any], method: str | None,
                    clamp: bool, extrapolate: bool, velocity: str, burn_in: float,
                    output: str | None, as_json: bool, plot: str | None = None) -> None:
    """Run a parameter table's model on each record's displacement and score the match.

    Reports RMSE [N*m or N], NRMSE (RMSE / peak-to-peak) and RMSE / max|measured| per record.
    """
    from .fitting import predict
    from .loops import read_loops
    from .tables import read_table

    _check_output(output, (".csv",), "the prediction output", (params, loops))
    _check_output(plot, (".png", ".pdf", ".svg"), "the figure")
    policy = _policy(clamp, extrapolate)
    table = read_table(params)
    records = read_loops(loops, **loop_options)
    if records.kind != table.kind:
        raise InputError(f"{loops}: {records.kind} loops, but {params} is a {table.kind} table")
    try:
        result = predict(table, records, method=method, out_of_range=policy, velocity=velocity, burn_in=burn_in)
    except ExtrapolationError as exc:  # name the loop file the record comes from
        raise ExtrapolationError(f"{loops}: {exc}") from None
    if output is not None:
        result.write_csv(output)
    if plot is not None:
        from .plotting import plot_fit

        plot_fit(result, plot, kind=table.kind)
    if as_json:
        click.echo(json.dumps(result.summary(), indent=2))
    else:
        click.echo(result.report())


@main.command("table", context_settings=CONTEXT_SETTINGS)
@click.argument("params", type=click.Path(path_type=str))
@click.option("--current", "currents", type=float, multiple=True, required=True,
              help="Coil current [A]; repeat for several.")
@click.option("--method", type=click.Choice(_LAWS), help="Current law (default: the table's).")
@click.option("--clamp", is_flag=True, help="Hold the end values outside the table's currents.")
@click.option("--extrapolate", is_flag=True, help="Continue the current law outside the table.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON list of rows.")
@handle_errors
def table_command(params: str, currents: tuple[float, ...], method: str | None, clamp: bool,
                  extrapolate: bool, as_json: bool) -> None:
    """Model parameters at any current(s) [A] from a parameter table."""
    from .tables import read_table

    table = read_table(params)
    values = table.parameters_at(list(currents), method=method, out_of_range=_policy(clamp, extrapolate))
    rows = [{"current": i, **{n: float(v[k]) for n, v in values.items()}} for k, i in enumerate(currents)]
    if as_json:
        click.echo(json.dumps(rows, indent=2))
        return
    units = table.units
    names = list(values)
    head = ["current[A]"] + [f"{n}[{units[n]}]" for n in names]
    cells = [[f"{r['current']:g}"] + [f"{r[n]:.8g}" for n in names] for r in rows]
    widths = [max(len(h), *(len(c[j]) for c in cells)) for j, h in enumerate(head)]
    click.echo(f"{table.model_name} ({table.kind}), law: {method or table.method}")
    click.echo("  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True)))
    for c in cells:
        click.echo("  ".join(x.rjust(w) for x, w in zip(c, widths, strict=True)))


# --- mrid report ---

@main.command("report", context_settings=CONTEXT_SETTINGS)
@click.argument("loops", type=click.Path(path_type=str))
@loop_input_options
@click.option("--model", default="bouc-wen", show_default=True,
              help="bouc-wen, spencer, bingham, dahl or tanh.")
@click.option("--samples-per-cycle", "samples_per_cycle", type=click.IntRange(min=20),
              help="Decimate records to about this many samples per cycle before fitting "
                   "(faster for Spencer on oversampled data).")
@click.option("--starts", "n_starts", type=click.IntRange(min=1), default=3, show_default=True,
              help="Local trust-region searches from the best points of the start grid.")
@click.option("--method", type=click.Choice(_LAWS), default="pchip", show_default=True,
              help="Current law of the parameter table.")
@click.option("--preset", type=click.Choice(_VALIDATE_PRESETS),
              help="Conventions of the closed-loop check (as mrid validate; default si for the fitted table).")
@click.option("--title", help="Report title (default: from the data file name).")
@click.option("-o", "--output", metavar="REPORT.html", required=True,
              help="Write the self-contained HTML report here.")
@click.pass_context
@handle_errors
def report_command(ctx: click.Context, loops: str, loop_options: dict[str, Any], model: str,
                   samples_per_cycle: int | None, n_starts: int, method: str, preset: str | None,
                   title: str | None, output: str) -> None:
    """One self-contained HTML identification report of LOOPS.

    Data summary, damping table (seed Eq. 1), global fit with standard errors and
    warnings, parameter table, figures (embedded PNG) and the closed-loop check of
    the fitted table on the seed's arm (rotary Bouc-Wen tables covering 0-1 A).
    The file needs no network access to view.
    """
    from .loops import read_loops
    from .models import get_model
    from .report import STAGES, build_report

    _check_output(output, (".html", ".htm"), "the report")
    get_model(model)  # an unknown model name fails before any work
    with _progress((ctx.obj or {}).get("quiet", False), "report", total=len(STAGES) + 2) as bar:
        bar("reading loops")
        records = read_loops(loops, **loop_options)
        bar.advance(message="loops read")
        report = build_report(records, model, title=title, samples_per_cycle=samples_per_cycle,
                              fit_options={"n_starts": n_starts}, method=method, preset=preset or "auto", progress=bar,
                              advance=lambda stage: bar.advance(message=f"{stage} done"))
        path = report.write(output)
        bar.advance(message="written")
    fit = report.fit
    click.echo(f"wrote {path}: {len(records)} records, {fit.model} NRMSE {fit.nrmse:.3%}, "
               f"{len(fit.warnings)} warning(s); closed loop: "
               + ("run" if report.validation is not None else f"skipped ({report.validation_note})"))
