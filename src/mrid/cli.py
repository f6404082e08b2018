"""The ``mrid`` command line: parse, call the API, print.  No numerics here.

Errors: :class:`mrid.exceptions.InputError` (bad input) -> one line on stderr and
exit status 2; :class:`mrid.exceptions.ComputationError` -> one line, exit status 1.
"""

from __future__ import annotations

import contextlib
import errno
import functools
import json
import logging
import math
import re
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import click

from . import __version__
from .exceptions import ComputationError, ExtrapolationError, InputError, TableError

CONTEXT_SETTINGS = {"help_option_names": ["-h", "--help"]}
log = logging.getLogger("mrid")


def _fail(message: str, status: int) -> None:
    click.echo(f"mrid: error: {message}", err=True)
    sys.exit(status)


def _first_non_finite(obj: Any, path: str = "") -> str | None:
    """Where ``obj`` (JSON-like) holds a NaN or infinity, e.g. "record '0.5A': nrmse = inf"."""
    if isinstance(obj, float):
        return None if math.isfinite(obj) else f"{path or 'value'} = {obj}"
    if isinstance(obj, dict):
        where = f"record {obj['test']!r}: " if isinstance(obj.get("test"), str) else path
        for key, value in obj.items():
            found = _first_non_finite(value, f"{where}{key}" if where.endswith(": ") or not where
                                      else f"{where}.{key}")
            if found is not None:
                return found
    if isinstance(obj, list | tuple):
        for k, value in enumerate(obj):
            found = _first_non_finite(value, f"{path}[{k}]")
            if found is not None:
                return found
    return None


def _where(loops: str | tuple[str, ...] | list[str]) -> str:
    """The LOOPS argument as named in messages: ``a.csv`` or ``a.csv, b.csv``."""
    if not loops:  # read from a --manifest only
        manifest = (click.get_current_context(silent=True) or click.Context(main)).params.get("manifest")
        return str(manifest or "LOOPS")
    return loops if isinstance(loops, str) else ", ".join(map(str, loops))


def _check_finite(obj: Any, what: str) -> None:
    """A NaN or infinity among a command's figures is a failed computation (exit 1)."""
    bad = _first_non_finite(obj)
    if bad is not None:
        raise ComputationError(f"{what} {bad} is not finite")


def _fit_figures_raw(result: Any, scored: Any) -> dict[str, Any]:
    """The fit's figures before JSON conversion (which writes a NaN as null): quality and values."""
    out: dict[str, Any] = {"nrmse": result.nrmse, "records": [r.to_dict() for r in result.records],
                           "parameters": {n: [float(x) for x in v] for n, v in result.values.items()}}
    if scored is not None:
        out["holdout"] = scored.prediction.summary()
        out["holdout_nrmse"], out["holdout_rmse_over_max"] = scored.nrmse, scored.rmse_over_max
    return out


def _fit_summary(result: Any, scored: Any) -> dict[str, Any]:
    """``mrid fit --json``: the fit's :meth:`to_dict`, with the held-out scores under --holdout."""
    summary = result.to_dict()
    if scored is not None:
        held = scored.to_dict()
        summary["holdout"] = held["held_out"]
        summary["holdout_nrmse"] = held["held_out_nrmse"]
        summary["holdout_rmse_over_max"] = held["held_out_rmse_over_max"]
    return summary


def echo_json(obj: Any, what: str) -> None:
    """Print ``obj`` as strict JSON; a NaN or infinity in it is a failed computation (exit 1).

    Bare ``NaN``/``Infinity`` are not JSON, and a silent non-finite number is a wrong result.
    """
    _check_finite(obj, f"{what}:")
    click.echo(json.dumps(obj, indent=2, allow_nan=False))


def _one_line_warning(message: Any, category: type[Warning], filename: str, lineno: int,
                      file: Any = None, line: str | None = None) -> None:
    """Warnings on stderr as one ``mrid: warning: ...`` line (not numpy's two-line form)."""
    text = " ".join(str(message).split())
    click.echo(f"mrid: warning: {text}", err=True)


#: errors of a path given on the command line (bad input, exit 2), not of the run
_PATH_ERRNOS = frozenset({errno.ENAMETOOLONG, errno.ENOTDIR, errno.ELOOP, errno.ENOENT})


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
            name = str(exc.filename) if exc.filename is not None else ""
            if len(name) > 120:
                name = name[:100] + f"... ({len(name)} characters)"
            text = f"{name}: {exc.strerror}" if name else str(exc)
            # a path that cannot name a file (too long, a file where a folder is, a link loop) is bad input
            _fail(text, 2 if exc.errno in _PATH_ERRNOS else 1)
        except MemoryError:
            _fail("out of memory (an input larger than this machine can hold?)", 1)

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
        except KeyboardInterrupt:  # before click turns it into "Aborted!" and exit status 1
            _end_with_sigint()


def _end_with_sigint() -> None:
    """End the process by SIGINT, as it would have ended without Python (status 130 in a shell).

    Outputs are already safe: an interrupted write removed its temporary file on the way
    out (mrid._atomic).  Where the signal cannot end the process, exit with 130.
    """
    import os
    import signal

    click.echo("mrid: interrupted", err=True)
    sys.stdout.flush()
    sys.stderr.flush()
    if hasattr(signal, "SIGINT") and hasattr(os, "kill"):
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGINT)
    sys.exit(130)


@click.group(cls=_Group, context_settings=CONTEXT_SETTINGS)
@click.version_option(__version__, "--version", prog_name="mrid")
@click.option("-v", "--verbose", count=True, help="More detail on stderr (-v info, -vv debug).")
@click.option("-q", "--quiet", is_flag=True, help="No progress output.")
@click.pass_context
def main(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """mrid: identify models of magnetorheological (MR) devices from hysteresis loops."""
    level = logging.WARNING if verbose == 0 else (logging.INFO if verbose == 1 else logging.DEBUG)
    logging.basicConfig(level=level, format="mrid: %(message)s", stream=sys.stderr)
    warnings.showwarning = _one_line_warning
    ctx.ensure_object(dict)
    ctx.obj["quiet"] = quiet
    ctx.obj["verbose"] = verbose


# Commands are defined in the sections below, one per stage of the data flow.


# --- mrid ceq ---
# Shared loop-input options (every command that reads loops reuses them) and the
# ``ceq`` command: the damping table of seed Eq. 1.

_LOOP_OPTION_NAMES = ("pattern", "columns", "units", "kind", "decimal_mark", "sep", "decimal",
                      "rename", "current", "current_tolerance", "manifest", "flip", "command")


def loops_argument(func: Callable[..., Any]) -> Callable[..., Any]:
    """The LOOPS argument: files, folders or glob patterns (a tuple of str); none with --manifest."""
    return click.argument("loops", nargs=-1, required=False, type=click.Path(path_type=str))(func)


def without_manifest(loop_options: dict[str, Any]) -> dict[str, Any]:
    """The loop options for a second set of LOOPS (--test, --tested): the manifest is the first set's."""
    return {k: v for k, v in loop_options.items() if k != "manifest"}


def loop_input_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """Add the loop-reading options to a command; it receives them as ``loop_options``.

    ``loop_options`` is a dict for :func:`mrid.loops.read_loops` (options not given
    are left out): ``read_loops(loops, **loop_options)``.
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        kwargs["loop_options"] = {name: kwargs.pop(name) for name in _LOOP_OPTION_NAMES
                                  if kwargs.get(name) not in (None, ())}
        for name in _LOOP_OPTION_NAMES:
            kwargs.pop(name, None)
        if "loops" in kwargs and not kwargs["loops"] and "manifest" not in kwargs["loop_options"]:
            raise click.UsageError("Missing argument 'LOOPS...' (loop files, folders, or --manifest FILE)")
        return func(*args, **kwargs)

    options = [
        click.option("--sep", metavar="SEP",
                     help="Column separator: ',', ';', tab, '|' or whitespace (default: detected)."),
        click.option("--decimal", type=click.Choice([".", ","]),
                     help="Decimal mark of the numbers (default: detected; ',' for spreadsheet exports)."),
        click.option("--columns", metavar="LIST",
                     help="The files' columns in order, replacing the header, e.g. "
                          "'time,skip,current,displacement,torque' ('skip' ignores one); "
                          "required for headerless files."),
        click.option("--rename", metavar="OLD=NEW", multiple=True,
                     help="Map one header to a field, e.g. 'Mz [Nm]=torque[N*m]'; repeatable."),
        click.option("--units", metavar="LIST",
                     help="Units of columns without a unit, e.g. "
                          "'displacement=mm,velocity=mm/s,force=N' (default SI)."),
        click.option("--kind", type=click.Choice(["rotary", "linear"]),
                     help="Expected device kind (default: from the torque/force column)."),
        click.option("--current", type=float, metavar="I",
                     help="Coil current [A] of a single file without a current column."),
        click.option("--current-tolerance", "current_tolerance",
                     type=click.FloatRange(min=0, min_open=True), metavar="A",
                     help="Samples within this of a setpoint form one record [A] "
                          "(default: 2% of the current range, at least 0.005)."),
        click.option("--command", "command", type=click.Choice(["auto", "setpoints", "varying"]),
                     help="A current column held at setpoints (one record each) or varying within a test "
                          "(random or switching, fitted sample by sample); default auto: varying when it "
                          "wanders or switches."),
        click.option("--pattern", metavar="REGEX",
                     help="Regex matched against each file name, with named groups current, "
                          "amplitude, frequency, test (folders, files without a current column)."),
        click.option("--decimal-mark", "decimal_mark", metavar="CHARS",
                     help="Stands for '.' in numbers of file names (e.g. 'x' for 0x25 = 0.25)."),
        click.option("--manifest", metavar="FILE", type=click.Path(dir_okay=False, path_type=str),
                     help="CSV or spreadsheet (.xlsx, .ods) with one row per loop file: file (relative to "
                          "it), current[A] or voltage[V], optional test, frequency, amplitude and per-file "
                          "loop options (docs/formats.md); LOOPS may then be left out. In mrid batch: the "
                          "manifest's name inside each DEVICE folder."),
        click.option("--flip", metavar="CHANNEL",
                     help="Negate a channel whose sensor is mounted the other way round: force (torque) "
                          "or displacement; 'force,displacement' for both."),
    ]
    for opt in reversed(options):
        wrapper = opt(wrapper)
    return wrapper


def _warn_loop_sense(records: Any) -> None:
    """One ``mrid: warning:`` line when loops run the wrong way (negative EDC), with the fix."""
    from .energy import loop_sense_message

    message = loop_sense_message(records)
    if message is not None:
        click.echo(f"mrid: warning: {message}", err=True)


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
@loops_argument
@loop_input_options
@click.option("-o", "--output", metavar="OUT", help="Write the table (.csv, .json or .h5).")
@click.option("--json", "as_json", is_flag=True, help="Print the table as a JSON list of records.")
@click.option("--frequency-from", "frequency_from", type=click.Choice(["given", "cycles"]),
              default="given", show_default=True,
              help="Frequency in Eq. 1: the file's (when it gives one) or the measured cycles'.")
@click.option("--plot", metavar="FIG",
              help="Draw the loops and C_eq versus current (.png, .pdf or .svg).")
@handle_errors
def ceq_command(loops: tuple[str, ...], loop_options: dict[str, Any], output: str | None, as_json: bool,
                frequency_from: str, plot: str | None) -> None:
    """Energy dissipated per cycle and equivalent damping C_eq (seed Eq. 1) of every record.

    LOOPS are CSV/TSV or HDF5 loop files, folders or glob patterns (run_*.csv);
    headers, separators and decimal commas are detected (docs/formats.md).  C_eq = EDC / (2 pi^2 f A^2) in
    N*m*s/rad (rotary) or N*s/m (linear); A is the measured displacement amplitude.
    The first (transient), incomplete and ramp cycles are left out; -v lists them.
    """
    from .energy import damping_table
    from .loops import read_loops

    _check_output(output, (".csv", ".json", ".h5", ".hdf5"), "the table output", loops)
    _check_output(plot, (".png", ".pdf", ".svg"), "the figure")
    records = read_loops(list(loops), **loop_options)
    table = damping_table(records, frequency_from=frequency_from)
    for seg in table.segmentations:
        log.info(seg.report())
    _warn_loop_sense(table)
    if plot is not None:
        from .plotting import plot_damping

        plot_damping(table, plot)
    if output is not None:  # last: a failed figure or check leaves an existing table untouched
        table.write(output)
    if as_json:
        echo_json(table.to_records(), _where(loops))
    else:
        click.echo(table.report())


def _samples_value(ctx: click.Context, param: click.Parameter, value: int) -> int:
    """Check ``--samples`` against mrid.limits.MAX_SAMPLES before any work."""
    from .limits import sample_count

    try:
        return sample_count(value, "--samples")
    except InputError as exc:
        raise click.BadParameter(str(exc).split(": ", 1)[1]) from None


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
@click.option("--samples", type=click.IntRange(min=0), default=0, show_default=True, callback=_samples_value,
              help="Parameter sets drawn from the fit's covariance: p05/p50/p95 of every metric "
                   "(at most 10000).")
@click.option("--seed", type=click.IntRange(min=0), help="Seed of the --samples draws (a whole number >= 0).")
@click.pass_context
@handle_errors
def validate_command(ctx: click.Context, params: str | None, scenario: str, preset: str, as_json: bool,
                     plot_dir: str | None, compare_paper: bool, clamp: bool, samples: int = 0,
                     seed: int | None = None) -> None:
    """Closed-loop check of a gearbox table: the seed's arm under PID, PID+VD and PID+IVD.

    PARAMS is a parameter table file (mrid table, SI), validated under the si preset
    unless --preset says otherwise; without it the seed's Table 1 is used under the
    seed preset and its reading (which constants are A, beta, gamma; the displacement
    unit it was identified in).  Prints the preset in force and why, then overshoot
    [deg] ("not reached" when the arm stops short), settling time [s] and motor
    energy [J] in the layout of the seed's Table 2, and notes on moves not reached
    and growing oscillations.  --json records carry "preset" and "preset_reason".
    """
    from .envelope import EnvelopeWarning
    from .validation import compare_paper as _compare
    from .validation import run_scenarios

    _check_folder(plot_dir, "the figure folder")
    table = None
    if params is not None:
        from .tables import read_table

        table = read_table(params)
    draws = _ensemble_draws(params, table, samples, seed)
    with _progress((ctx.obj or {}).get("quiet", False) or as_json, "validate") as bar:
        bar(f"running {scenario} scenario(s) x 3 modes")
        try:
            with _one_line_warnings(EnvelopeWarning):
                results = run_scenarios(table, scenario, preset=preset or "auto", clamp=clamp)
        except InputError as exc:  # a table the arm cannot use: say which file
            if params is None:
                raise
            raise type(exc)(f"{params}: {exc}") from None
    comparison = _compare(results) if compare_paper else None
    ensembles = _run_ensembles(ctx, results, table, draws, seed, as_json)
    if plot_dir is not None:
        from .plotting import save_scenario_figures

        for path in save_scenario_figures(results, plot_dir):
            log.info("wrote %s", path)
        _save_ensemble_figures(ensembles, plot_dir)
    if as_json:
        records = results.records()
        if ensembles:
            from .validation.ensemble import add_percentiles

            records = add_percentiles(records, ensembles)
        if comparison is not None:
            paper = {(r["scenario"], r["mode"], r["metric"]): r["paper"] for r in comparison.rows}
            for rec in records:
                key = (rec["scenario"], rec["mode"])
                rec["paper_overshoot_deg"] = paper.get((*key, "overshoot_deg"))
                rec["paper_settling_s"] = paper.get((*key, "settling_s"))
        echo_json(records, params or "seed table")
        return
    click.echo(results.report())
    if ensembles:
        from .validation.ensemble import ensemble_lines

        click.echo("")
        click.echo("\n".join(ensemble_lines(list(ensembles.values()))))
    if comparison is not None:
        click.echo("")
        click.echo(comparison.report())


def _ensemble_draws(params: str | None, table: Any, samples: int, seed: int | None) -> list[Any] | None:
    """The parameter sets of ``validate --samples`` (None without it); the error names the file."""
    if not samples:
        return None
    from .validation.ensemble import draw_parameter_sets

    if table is None:
        raise InputError("--samples needs a fitted parameter table (PARAMS); the seed's Table 1 has no covariance")
    try:
        return draw_parameter_sets(table, samples, seed)
    except InputError as exc:
        raise type(exc)(f"{params}: --samples: {exc}") from None


def _run_ensembles(ctx: click.Context, results: Any, table: Any, draws: list[Any] | None, seed: int | None,
                   quiet: bool) -> dict[Any, Any]:
    """One ensemble per (scenario, mode) of ``results`` over ``draws`` ({} without --samples)."""
    if draws is None:
        return {}
    from .validation import scenario_ensembles

    with _progress((ctx.obj or {}).get("quiet", False) or quiet, "validate") as bar:
        bar(f"running {len(draws)} parameter sets x {len(results.responses)} case(s)")
        return scenario_ensembles(results, table, draws=draws, seed=seed)


def _save_ensemble_figures(ensembles: dict[Any, Any], directory: str) -> None:
    """``ensemble_<scenario>_<mode>.png`` per ensemble into ``directory``."""
    for (scen, mode), ens in ensembles.items():
        path = Path(directory) / f"ensemble_{scen}_{mode.replace('+', '-')}.png"
        ens.plot(path)
        log.info("wrote %s", path)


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


def _start_values(items: Sequence[str]) -> dict[str, float] | None:
    """``["sigma=2e4", "beta=1e6,gamma=1e6"]`` -> {"sigma": 20000.0, ...}; None when none given."""
    out: dict[str, float] = {}
    for item in (part for given in items for part in given.split(",") if part.strip()):
        name, sep, number = item.partition("=")
        try:
            value = float(number) if sep and name.strip() else math.nan
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise click.BadParameter(f"{item!r} is not NAME=VALUE with a finite number", param_hint="--start")
        out[name.strip()] = value
    return out or None


def _assignments(items: Sequence[str], hint: str) -> dict[str, str] | None:
    """``["gamma=beta", "c=2*alpha"]`` -> {"gamma": "beta", ...}; None when empty (the model's
    defaults), {} for ``none``."""
    out: dict[str, str] = {}
    if list(items) == ["none"]:
        return out
    for item in items:
        name, sep, rhs = item.partition("=")
        if not sep or not name.strip() or not rhs.strip():
            raise click.BadParameter(f"{item!r} is not NAME=EXPRESSION", param_hint=hint)
        out[name.strip()] = rhs.strip()
    return out or None


def fit_shape_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """Add the options that set what a fit fits (--fix, --per-current, --constrain, --law).

    The command receives them as ``model_options``, keyword arguments of
    :func:`mrid.fitting.fit_global` (``fixed``, ``per_current``, ``constraints``, ``laws``).
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        law = kwargs.pop("law")
        kwargs["model_options"] = {
            "fixed": _fixed_values(kwargs.pop("fix")), "per_current": _name_list(kwargs.pop("per_current")),
            "per_record": kwargs.pop("per_record"), "starts": _start_values(kwargs.pop("start")),
            "constraints": _assignments(kwargs.pop("constrain"), "--constrain"),
            "laws": _assignments(law.split(",") if law else (), "--law")}
        return func(*args, **kwargs)

    options = [
        click.option("--fix", "fix", metavar="NAME=VALUE,...",
                     help="Hold parameters at values [SI] (default A=1,n=2: the Bouc-Wen gauge); "
                          "NAME=free frees a default; f0=0 is the seed's Eq. 2 (no load offset)."),
        click.option("--per-current", "per_current", metavar="NAMES",
                     help="Parameters fitted per current although the model shares them (e.g. f0)."),
        click.option("--start", "start", metavar="NAME=VALUE", multiple=True,
                     help="A start of the search [SI], e.g. sigma=2e4 (the value at every current); "
                          "repeatable or comma-separated; the other parameters start from the model's grid."),
        click.option("--per-record", "per_record", metavar="ZEROS", default="auto", show_default=True,
                     help="Zeros fitted per record: f0 (the load zero of each file), x0 (its displacement "
                          "zero: a constant load where the model has a stiffness, nothing where it has "
                          "none), f0,x0, or none; auto: the default (docs/fitting.md, 'Zeros per record')."),
        click.option("--constrain", "constrain", metavar="NAME=EXPR", multiple=True,
                     help="Tie a nonlinear parameter to an expression of others (lmfit expr), e.g. "
                          "gamma=beta; repeatable; 'none' drops the model's default ties."),
        click.option("--law", "law", metavar="NAME=FORM,...",
                     help="Fit a parameter's law in current inside the fit: linear, poly1-3 or exp "
                          "(e.g. alpha=poly2,c=linear); 'none' drops the model's default laws."),
    ]
    for opt in reversed(options):
        wrapper = opt(wrapper)
    return wrapper


def _moving_average_value(ctx: click.Context, param: click.Parameter, value: str) -> str:
    """Check a --moving-average width early; the fit reads it again (``auto``/``none`` pass)."""
    if value.strip().lower() != "auto":
        from .exceptions import InputError as _InputError
        from .fitting.measurement_filter import parse_moving_average

        try:
            parse_moving_average(value, "--moving-average")
        except _InputError as exc:
            raise click.BadParameter(str(exc).split(": ", 1)[1]) from None
    return value


def moving_average_option() -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """--moving-average: the filter the rig applied to the loops, applied to the model's output too."""
    return click.option("--moving-average", "moving_average", metavar="WIDTH", default="auto", show_default=True,
                        callback=_moving_average_value,
                        help="Moving average the loops went through on the rig (both channels), e.g. "
                             "'0.1cycle' or '25ms'; the model's output is smoothed the same way before "
                             "it meets the data. 'auto' takes the width a file declares (the bundled "
                             "UTFSM tests do), 'none' ignores it.")


def _policy(clamp: bool, extrapolate: bool) -> str | None:
    if clamp and extrapolate:
        raise click.BadParameter("give --clamp or --extrapolate, not both")
    return "clamp" if clamp else ("extrapolate" if extrapolate else None)


# mrid.current_laws.METHODS, spelled out so that ``mrid -h`` does not import numpy (a test keeps them equal)
_LAWS = ("linear", "pchip", "poly1", "poly2", "poly3", "exp-sat")


_FIT_OPTION_NAMES = ("model", "shared", "velocity", "burn_in", "moving_average", "n_starts", "samples_per_cycle",
                     "max_nfev", "form", "command_filter")


def fit_model_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """Add the fit options of ``mrid fit`` (model, shared, fix, ..., method) to a command.

    The command receives ``method`` and ``fit_options``, a dict of keyword arguments
    of :func:`mrid.fitting.fit_global` (see :func:`_fit_options`).
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        shape = kwargs.pop("model_options")  # from fit_shape_options
        kwargs["fit_options"] = {**_fit_options(**{name: kwargs.pop(name) for name in _FIT_OPTION_NAMES}), **shape}
        return func(*args, **kwargs)

    options = [
        click.option("--model", default="bouc-wen", show_default=True,
                      help="bouc-wen, spencer, bingham, dahl or tanh."),
        click.option("--shared", metavar="NAMES",
                      help="Parameters shared by all currents, comma-separated (default: the model's; "
                           "Bouc-Wen: A,beta,gamma,n)."),
        click.option("--velocity", type=click.Choice(["auto", "measured", "savgol"]), default="auto",
                      show_default=True, help="Measured velocity when present, else Savitzky-Golay."),
        click.option("--burn-in", type=click.FloatRange(min=0), default=0.75, show_default=True,
                      help="Cycles of travel left out of the residual at the start of each record."),
        moving_average_option(),
        click.option("--starts", "n_starts", type=click.IntRange(min=1), default=3, show_default=True,
                      help="Local trust-region searches from the best points of the start grid."),
        click.option("--samples-per-cycle", type=click.IntRange(min=20),
                      help="Decimate records to about this many samples per cycle (slow models, oversampled data)."),
        click.option("--max-nfev", type=click.IntRange(min=1),
                      help="Residual evaluations allowed per local search (default: 100 per searched parameter)."),
        click.option("--method", type=click.Choice(_LAWS), default="pchip", show_default=True,
                      help="Current law written into the table."),
        click.option("--form", type=click.Choice(["spencer1997"]),
                      help="A published form: spencer1997 is Spencer et al. (1997)'s model (alpha, c0, c1 "
                           "linear in the command, the rest shared; eta with a varying command). Sets --model."),
        click.option("--filter", "command_filter", metavar="fit|none|ETA", default="fit", show_default=True,
                      help="Varying-command tests: the first-order filter between command and model, fitted, "
                           "none, or a fixed rate eta [1/s]."),
    ]
    for opt in reversed(options):
        wrapper = opt(wrapper)
    return fit_shape_options(wrapper)


def _filter_value(value: str) -> str | float:
    """--filter: 'fit', 'none' or a rate > 0 [1/s]."""
    if value in ("fit", "none"):
        return value
    try:
        rate = float(value)
    except ValueError:
        raise click.BadParameter(f"{value!r} is not 'fit', 'none' or a rate [1/s]", param_hint="--filter") from None
    if not (rate > 0 and rate < float("inf")):
        raise click.BadParameter(f"the rate must be > 0 and finite [1/s], got {value}", param_hint="--filter")
    return rate


def _fit_options(model: str | None, shared: str | None, velocity: str, burn_in: float, moving_average: str,
                 n_starts: int, samples_per_cycle: int | None, max_nfev: int | None, form: str | None = None,
                 command_filter: str = "fit") -> dict[str, Any]:
    """The fit command's search options as keyword arguments of :func:`mrid.fitting.fit_global`
    (what is fitted, --fix/--per-current/--constrain/--law, comes from :func:`fit_shape_options`)."""
    extra: dict[str, Any] = {}
    if form is not None:  # the form names its model (the --model default is not a choice)
        extra["form"], model = form, None if model == "bouc-wen" else model
    if command_filter != "fit":
        extra["command_filter"] = _filter_value(command_filter)
    return {**extra, "model": model, "shared": _name_list(shared), "velocity": velocity,
            "burn_in": burn_in, "moving_average": moving_average, "n_starts": n_starts,
            "samples_per_cycle": samples_per_cycle,
            "solver": None if max_nfev is None else {"max_nfev": max_nfev}}


@main.command("fit", context_settings=CONTEXT_SETTINGS)
@loops_argument
@loop_input_options
@fit_model_options
@click.option("--holdout", metavar="TEST[,TEST...]",
              help="Fit without these tests (test ids, or current=<A> for every test at a current) "
                   "and score them: held-out RMSE/max|F| and NRMSE per test.")
@click.option("-o", "--output", metavar="PARAMS", help="Write the parameter table (.json, .csv or .h5).")
@click.option("--json", "as_json", is_flag=True, help="Print the fit summary as JSON.")
@click.option("--plot", metavar="FIG", help="Measured and fitted loops per current (.png, .pdf, .svg).")
@click.option("--figures", "figures_dir", type=click.Path(file_okay=False),
              help="Write every fit figure into this folder (created if needed): loops, "
                   "torque/force-velocity loops, per-current parameters with the current law, residuals.")
@click.pass_context
@handle_errors
def fit_command(ctx: click.Context, loops: tuple[str, ...], loop_options: dict[str, Any], fit_options: dict[str, Any],
                method: str, output: str | None, as_json: bool, plot: str | None,
                figures_dir: str | None = None, holdout: str | None = None) -> None:
    """Fit a model to the loops of all currents at once (trust-region least squares).

    Prints the fit report (parameters with standard errors, per-record NRMSE, warnings)
    and writes the current-interpolated parameter table with -o.
    """
    from .fitting import fit_global
    from .loops import read_loops

    _check_output(output, (".json", ".csv", ".h5", ".hdf5"), "the parameter table", loops)
    _check_output(plot, (".png", ".pdf", ".svg"), "the figure")
    _check_folder(figures_dir, "the figure folder")
    if fit_options.get("model") is not None:  # an argument, checked before any file is read
        from .models import get_model

        get_model(fit_options["model"])
    records = read_loops(list(loops), **loop_options)
    _warn_loop_sense(records)
    scored = None
    with _progress(ctx.obj.get("quiet", False) or as_json) as bar, _naming(loops):
        if holdout is not None:
            from .crossval import fit_holdout

            scored = fit_holdout(records, holdout, **fit_options, progress=bar)
            result = scored.fit
        else:
            result = fit_global(records, **fit_options, progress=bar)
    table = result.table(method=method)
    summary = _fit_summary(result, scored)
    _check_finite(_fit_figures_raw(result, scored), f"{_where(loops)}: fit result")
    if plot is not None:
        from .plotting import plot_fit

        plot_fit(result, plot)
    if figures_dir is not None:
        for path in _fit_figures(result, table, figures_dir):
            log.info("wrote %s", path)
    if output is not None:  # last: a failed figure or check leaves an existing table untouched
        table.write(output)
    if as_json:
        echo_json(summary, _where(loops))
    else:
        click.echo(scored.report() if scored is not None else result.report())
        click.echo("")
        click.echo(table.report())


# --- mrid cv / compare ---

def _by_value(ctx: click.Context, param: click.Parameter, value: str) -> str:
    """--by: test, record, current or block:N (N >= 2)."""
    if value in ("test", "record", "current"):
        return value
    head, _, n = value.partition(":")
    if head == "block" and n.isdigit() and int(n) >= 2:
        return value
    raise click.BadParameter(f"{value!r} is not test, record, current or block:N (N >= 2)")


def cv_fit_options(func: Callable[..., Any]) -> Callable[..., Any]:
    """The fit options of ``mrid cv`` and ``mrid compare``; the command receives ``fit_options``."""
    names = ("shared", "velocity", "burn_in", "moving_average", "n_starts", "samples_per_cycle", "max_nfev")

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        fit_options = {**_fit_options(model="", **{n: kwargs.pop(n) for n in names}), **kwargs.pop("model_options")}
        fit_options.pop("model")  # cv and compare name their model(s) themselves
        kwargs["fit_options"] = fit_options
        return func(*args, **kwargs)

    options = [
        click.option("--by", callback=_by_value, default="test", show_default=True,
                     metavar="test|record|current|block:N",
                     help="Fold groups: test = one excitation (amplitude and frequency) at all its "
                          "currents; record = one record; current = every test at one current; block:N = "
                          "every record cut into N time blocks, one held out at a time (a long random test)."),
        click.option("--shared", metavar="NAMES", help="Parameters shared by all currents (as mrid fit)."),
        click.option("--velocity", type=click.Choice(["auto", "measured", "savgol"]), default="auto",
                     show_default=True),
        click.option("--burn-in", type=click.FloatRange(min=0), default=0.75, show_default=True),
        moving_average_option(),
        click.option("--starts", "n_starts", type=click.IntRange(min=1), default=3, show_default=True),
        click.option("--samples-per-cycle", type=click.IntRange(min=20),
                     help="Decimate records to about this many samples per cycle (slow models)."),
        click.option("--max-nfev", type=click.IntRange(min=1), help="Residual evaluations per local search."),
        click.option("--workers", type=click.IntRange(min=1),
                     help="Local worker processes for the folds (default: one per core, on a Dask local "
                          "cluster when dask is installed; 1: one after another in this process)."),
        click.option("-o", "--output", metavar="OUT.csv", help="Write the results as CSV."),
        click.option("--json", "as_json", is_flag=True, help="Print the results as JSON."),
    ]
    for opt in reversed(options):
        wrapper = opt(wrapper)
    return fit_shape_options(wrapper)


def _write_frame_csv(frame: Any, path: str, units: dict[str, str]) -> None:
    """Write a result frame atomically; columns with a unit get it in brackets (``fit_time_s`` -> ``fit_time[s]``)."""
    from ._atomic import atomic_path
    from .csvsafe import spreadsheet_safe

    frame = frame.rename(columns={c: f"{c.removesuffix('_' + u)}[{u}]" for c, u in units.items()
                                  if c in frame.columns})
    with atomic_path(path) as tmp:
        spreadsheet_safe(frame).to_csv(tmp, index=False, float_format="%.10g")


@main.command("cv", context_settings=CONTEXT_SETTINGS)
@loops_argument
@loop_input_options
@click.option("--model", default="bouc-wen", show_default=True,
              help="bouc-wen, spencer, bingham, dahl or tanh.")
@cv_fit_options
@click.pass_context
@handle_errors
def cv_command(ctx: click.Context, loops: tuple[str, ...], loop_options: dict[str, Any], model: str, by: str,
               workers: int | None, output: str | None, as_json: bool, fit_options: dict[str, Any]) -> None:
    """Leave-one-group-out cross-validation: fit without each group, score it.

    Prints per fold the training NRMSE and the held-out NRMSE and RMSE/max|F| (mean
    and worst record), then the means over all held-out records.  -o writes one row
    per held-out record.
    """
    from .crossval import cross_validate
    from .loops import read_loops
    from .models import get_model

    _check_output(output, (".csv",), "the results", loops)
    get_model(model)  # an unknown model name fails before any work
    records = read_loops(list(loops), **loop_options)
    if workers != 1:
        _quiet_dask()
    with _progress(ctx.obj.get("quiet", False) or as_json, "cv") as bar:
        bar(f"cross-validating {model} by {by}")
        result = cross_validate(records, model, by=by, workers=workers, **fit_options)
    _check_finite({"held_out_nrmse": result.nrmse, "held_out_rmse_over_max": result.rmse_over_max,
                   "folds": [{"train_nrmse": f.fit.nrmse, "held_out": f.prediction.summary()} for f in result.folds]},
                  f"{_where(loops)}: cross-validation")
    if output is not None:  # last, after every check
        command = "command" if records.command_unit == "V" else "current"
        _write_frame_csv(result.to_pandas().rename(columns={"current": command}), output,
                         {command: records.command_unit, "rmse": _load_unit(records.kind), "fit_time_s": "s"})
    click.echo(json.dumps(result.to_dict(), indent=2, allow_nan=False) if as_json else result.report())


@main.command("compare", context_settings=CONTEXT_SETTINGS)
@loops_argument
@loop_input_options
@click.option("--models", default="bouc-wen,spencer,tanh,dahl,bingham", show_default=True,
              help="Models to compare, comma-separated.")
@click.option("--test", "test_loops", multiple=True, metavar="LOOPS",
              help="Separate test loops no fit sees (e.g. faster tests), read with the same input "
                   "options: each model's fit on all LOOPS is scored on them too; repeatable.")
@cv_fit_options
@click.pass_context
@handle_errors
def compare_command(ctx: click.Context, loops: tuple[str, ...], loop_options: dict[str, Any], models: str, by: str,
                    test_loops: tuple[str, ...], workers: int | None, output: str | None, as_json: bool,
                    fit_options: dict[str, Any]) -> None:
    """Leaderboard of models: parameters, train NRMSE, cross-validated error, AIC/BIC, fit time.

    Every model is fitted on all the loops (train NRMSE, AIC, BIC, fit time) and
    cross-validated on the same folds (--by); best cross-validated RMSE/max|F| first.
    With --test, each all-loops fit is also scored on the test loops (test NRMSE and
    RMSE/max|F|); the order stays by cross-validated error.
    """
    from .crossval import compare_models
    from .loops import read_loops
    from .models import get_model

    _check_output(output, (".csv",), "the leaderboard", loops)
    names = _name_list(models) or []
    if not names:
        raise click.BadParameter("no model given", param_hint="--models")
    for name in names:
        get_model(name)  # an unknown model fails before any work
    if fit_options["shared"] is not None or fit_options["fixed"] is not None or fit_options["starts"] is not None:
        raise click.BadParameter("--shared, --fix and --start name one model's parameters; use mrid cv per model")
    records = read_loops(list(loops), **loop_options)
    test_records = read_loops(list(test_loops), **without_manifest(loop_options)) if test_loops else None
    if workers != 1:
        _quiet_dask()
    with _progress(ctx.obj.get("quiet", False) or as_json, "compare") as bar:
        bar(f"comparing {', '.join(names)} by {by}")
        result = compare_models(records, names, by=by, workers=workers, test_records=test_records, **fit_options)
    _check_finite(result.plain_rows(), f"{_where(loops)}: model comparison")
    if output is not None:  # last, after every check
        _write_frame_csv(result.to_pandas(), output, {"fit_time_s": "s", "cv_time_s": "s"})
    click.echo(json.dumps(result.to_dict(), indent=2, allow_nan=False) if as_json else result.report())


_ARGUMENT_ERROR = re.compile(r"^(?:[a-z_]+: |unknown (?:model|form|law) |form |[A-Za-z]+: parameter )")


@contextlib.contextmanager
def _naming(loops: Sequence[str]) -> Any:
    """Prefix an mrid error raised inside the block with the LOOPS it concerns, unless it names one."""
    try:
        yield
    except (InputError, ComputationError) as exc:
        text = str(exc)
        # an argument's error names its argument ("fixed: ...", "law: ...", "unknown model ..."), not a file
        if any(str(given) in text for given in loops) or _ARGUMENT_ERROR.match(text):
            raise
        raise type(exc)(f"{_where(tuple(loops))}: {text}") from None


def _load_unit(kind: str) -> str:
    return "N*m" if kind == "rotary" else "N"


@contextlib.contextmanager
def _one_line_warnings(category: type[Warning]) -> Any:
    """Show warnings of ``category`` as one stderr line each (``mrid: warning: ...``), not Python's two.

    Other warnings are re-emitted after the recording context has closed, so a
    re-emitted warning is never recorded (and re-emitted) again.
    """
    caught: list[warnings.WarningMessage] = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", category)
            yield
    finally:
        for w in caught:
            if issubclass(w.category, category):
                click.echo(f"mrid: warning: {w.message}", err=True)
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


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
@loops_argument
@loop_input_options
@click.option("--method", type=click.Choice(_LAWS), help="Current law (default: the table's).")
@click.option("--clamp", is_flag=True, help="Hold the end values outside the table's currents.")
@click.option("--extrapolate", is_flag=True, help="Continue the current law outside the table.")
@click.option("--velocity", type=click.Choice(["auto", "measured", "savgol"]), default="auto",
              show_default=True)
@click.option("--burn-in", type=click.FloatRange(min=0), default=0.75, show_default=True)
@moving_average_option()
@click.option("-o", "--output", metavar="OUT.csv",
              help="Write measured and predicted load per sample (long CSV, SI with units).")
@click.option("--json", "as_json", is_flag=True, help="Print per-record figures as JSON.")
@click.option("--plot", metavar="FIG", help="Measured and predicted loops per current (.png, .pdf, .svg).")
@click.option("--samples", type=click.IntRange(min=0), default=0, show_default=True, callback=_samples_value,
              help="Parameter sets drawn from the fit's covariance for p05/p50/p95 prediction bands "
                   "(at most 10000, and as many as hold 256 MiB of predictions).")
@click.option("--seed", type=click.IntRange(min=0), help="Seed of the --samples draws (a whole number >= 0).")
@click.option("--zeros", type=click.Choice(["auto", "estimate", "table"]), default="auto", show_default=True,
              help="Load zero of each record: estimate it from the record's own samples (a sensor zero "
                   "calibrated per test), or table (none); auto estimates when the table was fitted "
                   "with a zero per record.")
@handle_errors
def predict_command(params: str, loops: tuple[str, ...], loop_options: dict[str, Any], method: str | None,
                    clamp: bool, extrapolate: bool, velocity: str, burn_in: float, moving_average: str,
                    output: str | None, as_json: bool, plot: str | None = None, samples: int = 0,
                    seed: int | None = None, zeros: str = "auto") -> None:
    """Run a parameter table's model on each record's displacement and score the match.

    Reports RMSE [N*m or N], NRMSE (RMSE / peak-to-peak) and RMSE / max|measured| per record.
    """
    from .envelope import EnvelopeWarning
    from .fitting import predict
    from .loops import read_loops
    from .tables import read_table

    _check_output(output, (".csv",), "the prediction output", (params, *loops))
    _check_output(plot, (".png", ".pdf", ".svg"), "the figure")
    policy = _policy(clamp, extrapolate)
    table = read_table(params)
    records = read_loops(list(loops), **loop_options)
    if records.kind != table.kind:
        raise InputError(f"{', '.join(loops)}: {records.kind} loops, but {params} is a {table.kind} table")
    if samples:  # the ensemble's memory, named by its option (mrid.limits.MAX_ENSEMBLE_BYTES)
        from .limits import sample_count

        sample_count(samples, "--samples", values_per_set=sum(r.n_samples for r in records))
    try:
        with _one_line_warnings(EnvelopeWarning):
            result = predict(table, records, method=method, out_of_range=policy, velocity=velocity,
                             burn_in=burn_in, moving_average=moving_average, samples=samples, seed=seed,
                             zeros=zeros)
    except (ExtrapolationError, ComputationError) as exc:  # name the loop file the record comes from
        raise type(exc)(f"{_where(loops)}: {exc}") from None
    except TableError as exc:  # e.g. a covariance --samples cannot draw from: name the table
        raise type(exc)(f"{params}: {exc}") from None
    summary = result.summary()
    _check_finite(summary, f"{_where(loops)}: prediction")
    if plot is not None:
        from .plotting import plot_fit

        plot_fit(result, plot, kind=table.kind)
    if output is not None:  # last, after every check and figure
        result.write_csv(output)
    if as_json:
        echo_json(summary, _where(loops))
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
    policy = _policy(clamp, extrapolate) or table.out_of_range
    try:
        values = table.parameters_at(list(currents), method=method, out_of_range=policy)
    except InputError as exc:
        raise type(exc)(f"{params}: {exc}") from None
    except ComputationError as exc:
        raise ComputationError(f"{params}: {exc}") from None
    outside = table.outside(list(currents))
    rows = [{"current": i, **{n: float(v[k]) for n, v in values.items()},
             "outside_range": bool(outside[k]), "out_of_range": policy if outside[k] else None}
            for k, i in enumerate(currents)]
    if as_json:
        echo_json(rows, params)
        return
    units = table.units
    names = list(values)
    head = ["command[V]" if table.command_unit == "V" else "current[A]"] + [f"{n}[{units[n]}]" for n in names]
    cells = [[f"{r['current']:g}"] + [f"{r[n]:.8g}" for n in names] for r in rows]
    widths = [max(len(h), *(len(c[j]) for c in cells)) for j, h in enumerate(head)]
    click.echo(f"{table.model_name} ({table.kind}), law: {method or table.method}")
    click.echo("  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True)))
    for c, off in zip(cells, outside, strict=True):
        click.echo("  ".join(x.rjust(w) for x, w in zip(c, widths, strict=True)) + ("  *" if off else ""))
    if outside.any():
        lo, hi = table.current_range
        done = "clamped to the end values" if policy == "clamp" else "extrapolated by the current law"
        click.echo(f"* outside the table's range [{lo:g}, {hi:g}] A: {done} (out_of_range = {policy})")


# --- mrid plan ---

@main.command("plan", context_settings=CONTEXT_SETTINGS)
@click.argument("params", type=click.Path(path_type=str))
@loops_argument
@loop_input_options
@click.option("--candidates", "grid", metavar="GRID",
              help="Candidate sines, SI: 'amplitude=0.005,0.01;frequency=1,2,4;current=0,0.5' (keys left out: "
                   "the default grid's: the fitted amplitudes, the fitted frequencies up to 1.5 x the highest, "
                   "the table's currents).")
@click.option("--budget", type=click.IntRange(min=1), default=3, show_default=True, help="Tests to choose.")
@click.option("--for", "objective", metavar="envelope|params|NAMES",
              help="What the tests are for: params (D-optimal on every free value), envelope (reach --range "
                   "first) or parameter names, e.g. beta,gamma (A-optimal on them); default envelope with "
                   "--range, else params.")
@click.option("--range", "target", metavar="SPEC",
              help="Operating range to reach, SI: velocity [m/s], amplitude [m], stroke [m], frequency [Hz], "
                   "current [A], each a top value or low:high, e.g. 'velocity=0.15,amplitude=0.01'.")
@click.option("--extrapolate", is_flag=True,
              help="Allow candidates at currents outside the table (parameters from its current law continued).")
@click.option("--json", "as_json", is_flag=True, help="Print the plan as JSON (one row per test, SI).")
@click.option("-o", "--output", metavar="PLAN.csv",
              help="Write one row per proposed test (CSV, SI, units in the header).")
@handle_errors
def plan_command(params: str, loops: tuple[str, ...], loop_options: dict[str, Any], grid: str | None, budget: int,
                 objective: str | None, target: str | None, extrapolate: bool, as_json: bool,
                 output: str | None) -> None:
    """Which tests to run next: rank candidate sines by what they add to the table's fit.

    PARAMS is a fitted table and LOOPS the loops it was fitted on.  Each candidate is
    simulated with the fitted model and differentiated exactly; the plan is the greedy
    choice of --budget tests with the predicted effect of each (a linearised
    prediction; the notes say where it will be wrong).  Text in the rig's units (mm or
    deg, Hz, A); --json and -o in SI.
    """
    from .loops import read_loops
    from .planning import make_plan, parse_candidates, parse_range
    from .tables import read_table

    _check_output(output, (".csv",), "the plan", (params, *loops))
    candidates = parse_candidates(grid) if grid else None
    target_range = parse_range(target)
    table = read_table(params)
    records = read_loops(list(loops), **loop_options)
    try:
        plan = make_plan(table, records, candidates=candidates, budget=budget, objective=objective,
                         target=target_range, extrapolate=extrapolate)
    except InputError as exc:
        raise type(exc)(f"{params}: {exc}") from None
    _check_finite([{k: r[k] for k in ("information_gain", "se_ratio", "peak_velocity")} for r in plan.rows],
                  f"{params}: plan")
    summary = plan.to_dict()
    if output is not None:
        plan.write_csv(output)
    if as_json:
        echo_json(summary, params)
    else:
        click.echo(plan.report())


# --- mrid batch ---

@main.command("batch", context_settings=CONTEXT_SETTINGS)
@click.argument("devices", nargs=-1, required=True, type=click.Path(path_type=str))
@loop_input_options
@fit_model_options
@click.option("-o", "--output", "out_dir", metavar="OUTDIR", required=True,
              help="Folder for <device>.json per device and summary.csv (created if needed).")
@click.option("--workers", type=click.IntRange(min=1),
              help="Worker processes of a local Dask cluster (default: the machine's cores; 1: in this process).")
@click.option("--scheduler", metavar="ADDRESS", help="Use the running Dask scheduler at ADDRESS (tcp://host:8786).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as a JSON list of rows.")
@click.option("--force", is_flag=True, help="Refit devices whose table is already in OUTDIR.")
@click.option("--outlier-k", type=click.FloatRange(min=0, min_open=True), default=3.5, show_default=True,
              help="Flag invariants beyond median +- K x MAD (scaled MAD) of the fleet.")
@click.option("--plot", metavar="FIG", help="Invariants per device with the fleet band (.png, .pdf, .svg).")
@click.pass_context
@handle_errors
def batch_command(ctx: click.Context, devices: tuple[str, ...], loop_options: dict[str, Any],
                  fit_options: dict[str, Any], method: str, out_dir: str, workers: int | None,
                  scheduler: str | None, as_json: bool, force: bool, outlier_k: float, plot: str | None) -> None:
    """Fit many devices the same way, in parallel on Dask, and flag the ones unlike the fleet.

    Each DEVICE is a loop file or a folder read like LOOPS of mrid fit, and is fitted
    as mrid fit fits it: OUTDIR/<device>.json (parameter table) and one row of
    OUTDIR/summary.csv (status, error, NRMSE, gauge invariants per current, fit time,
    source checksum, outlier flags).  A device whose table is in OUTDIR from the same
    bytes and options is not fitted again (an interrupted batch resumes).  Exit status
    1 when any device failed.
    """
    from . import batch

    _check_folder(out_dir, "the output folder")
    _check_outside_inputs(out_dir, devices)
    if workers is not None and scheduler is not None:
        raise InputError("give --workers or --scheduler, not both")
    batch.check_fit_options(fit_options)
    n_todo = len(devices) if force else len(batch.pending(devices, out_dir, loop_options=loop_options,
                                                                method=method, **fit_options))
    Path(out_dir).mkdir(parents=True, exist_ok=True)  # before the figure check: FIG may go inside OUTDIR
    _check_output(plot, (".png", ".pdf", ".svg"), "the figure")
    quiet = (ctx.obj or {}).get("quiet", False) or as_json
    with _batch_client(workers, scheduler, n_todo) as client, \
            _progress(quiet, "batch", total=len(devices)) as bar:
        summary = batch.fit_many(devices, client, out_dir=out_dir, force=force, loop_options=loop_options,
                                 method=method, outlier_k=outlier_k,
                                 progress=lambda message: bar.advance(message=message), **fit_options)
    if plot is not None and (summary["status"] == "ok").any():
        from .fleet import plot_fleet

        plot_fleet(summary, plot, k=outlier_k)
    if as_json:
        click.echo(summary.to_json(orient="records", indent=2))
    else:
        click.echo(_batch_text(summary, out_dir))
    failed = int((summary["status"] != "ok").sum())
    if failed:
        _fail(f"{failed} of {len(summary)} device(s) failed (see {Path(out_dir) / batch.SUMMARY_NAME})", 1)


def _check_outside_inputs(out_dir: str, devices: Sequence[str]) -> None:
    """Refuse an output folder that is a device folder or holds a device file (exit 2).

    Tables and summary.csv written there would be read as loops by the next fit of
    that folder.
    """
    out = Path(out_dir)
    if not out.is_dir():
        return
    for given in devices:
        device = Path(given)
        folder = device if device.is_dir() else device.parent
        if folder.exists() and folder.samefile(out):
            what = "is the device folder" if device.is_dir() else "holds the device file"
            raise InputError(f"{out_dir}: the output folder {what} {given}; write the tables elsewhere")


def _quiet_dask() -> None:
    """A local cluster's own INFO chatter on stderr only with -vv (set after distributed's
    import, which configures its loggers)."""
    from .parallel import dask_available

    if dask_available():
        verbose = (click.get_current_context().obj or {}).get("verbose", 0)
        logging.getLogger("distributed").setLevel(logging.INFO if verbose >= 2 else logging.WARNING)


def _batch_client(workers: int | None, scheduler: str | None, n_devices: int) -> Any:
    """The Dask client of ``mrid batch`` for ``n_devices`` to fit (a context manager); a null
    context for in-process runs (dask missing, one worker or at most one device to fit)."""
    import contextlib

    from . import batch

    _quiet_dask()
    if scheduler is not None:
        return batch.connect(scheduler)
    if not batch.dask_available():
        click.echo(f"mrid: dask.distributed is not installed: fitting the devices one after another "
                   f"in this process ({batch.INSTALL_HINT} for parallel workers)", err=True)
        return contextlib.nullcontext()
    import os

    n = min(workers or os.cpu_count() or 1, n_devices)
    return contextlib.nullcontext() if n <= 1 else batch.local_client(n)


def _batch_text(summary: Any, out_dir: str) -> str:
    lines = [f"{'device':<24} {'status':<6} {'NRMSE':>8}  outlier in / error"]
    for row in summary.to_dict("records"):
        note = row["error"] if row["status"] != "ok" else row["outlier_in"]
        nrmse = f"{row['nrmse[-]']:.3%}" if row["status"] == "ok" else "-"
        lines.append(f"{row['device']:<24} {row['status']:<6} {nrmse:>8}  {note}".rstrip())
    ok = int((summary["status"] == "ok").sum())
    lines.append(f"{ok} of {len(summary)} ok, {int(summary['outlier'].sum())} outlier(s); "
                 f"tables and summary.csv in {out_dir}")
    return "\n".join(lines)


# --- mrid report ---

@main.command("report", context_settings=CONTEXT_SETTINGS)
@loops_argument
@loop_input_options
@click.option("--model", default="bouc-wen", show_default=True,
              help="bouc-wen, spencer, bingham, dahl or tanh.")
@click.option("--samples-per-cycle", "samples_per_cycle", type=click.IntRange(min=20),
              help="Decimate records to about this many samples per cycle before fitting "
                   "(faster for Spencer on oversampled data).")
@click.option("--starts", "n_starts", type=click.IntRange(min=1), default=3, show_default=True,
              help="Local trust-region searches from the best points of the start grid.")
@fit_shape_options
@click.option("--method", type=click.Choice(_LAWS), default="pchip", show_default=True,
              help="Current law of the parameter table.")
@click.option("--preset", type=click.Choice(_VALIDATE_PRESETS),
              help="Conventions of the closed-loop check (as mrid validate; default si for the fitted table).")
@click.option("--title", help="Report title (default: from the data file name).")
@click.option("--fleet", metavar="SUMMARY.csv",
              help="A mrid batch summary: add where this device's invariants sit in that fleet.")
@click.option("--compare", "compare_models_", metavar="MODELS",
              help="Add a cross-validated leaderboard of these models (as mrid compare; leave one "
                   "excitation out), e.g. bouc-wen,tanh,dahl.")
@click.option("--tested", "tested_paths", multiple=True, metavar="LOOPS",
              help="Further tests (loop files, read with the same options; repeatable), e.g. tests held "
                   "out of the fit: drawn on the operating-envelope figure, those outside it named.")
@click.option("-o", "--output", metavar="REPORT.html", required=True,
              help="Write the self-contained HTML report here.")
@click.pass_context
@handle_errors
def report_command(ctx: click.Context, loops: tuple[str, ...], loop_options: dict[str, Any], model: str,
                   samples_per_cycle: int | None, n_starts: int, model_options: dict[str, Any], method: str,
                   preset: str | None, title: str | None, output: str, fleet: str | None = None,
                   compare_models_: str | None = None, tested_paths: tuple[str, ...] = ()) -> None:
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
    if fleet is not None:
        from .fleet import fleet_section, read_summary

        fleet_summary = read_summary(fleet)
    candidates = _name_list(compare_models_) or []
    for name in candidates:
        get_model(name)
    with _progress((ctx.obj or {}).get("quiet", False), "report", total=len(STAGES) + 2) as bar:
        bar("reading loops")
        records = read_loops(list(loops), **loop_options)
        tested = read_loops(list(tested_paths), **without_manifest(loop_options)) if tested_paths else None
        _warn_loop_sense(records)
        bar.advance(message="loops read")
        comparison = None
        if candidates:
            from .crossval import compare_models

            bar(f"comparing {', '.join(candidates)}")
            comparison = compare_models(records, candidates, by="test", samples_per_cycle=samples_per_cycle,
                                        n_starts=n_starts)
        report = build_report(records, model, title=title, samples_per_cycle=samples_per_cycle,
                              fit_options={"n_starts": n_starts, **model_options}, method=method,
                              preset=preset or "auto", progress=bar,
                              advance=lambda stage: bar.advance(message=f"{stage} done"), comparison=comparison,
                              tested=tested)
        # never a report saying "NRMSE inf%"
        _check_finite(_fit_figures_raw(report.fit, None), f"{_where(loops)}: fit result")
        if fleet is not None:
            report.sections.append(fleet_section(fleet_summary, report.fit))
        path = report.write(output)
        bar.advance(message="written")
    fit = report.fit
    click.echo(f"wrote {path}: {len(records)} records, {fit.model} NRMSE {fit.nrmse:.3%}, "
               f"{len(fit.warnings)} warning(s); closed loop: "
               + ("run" if report.validation is not None else f"skipped ({report.validation_note})"))
