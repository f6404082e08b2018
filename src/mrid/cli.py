"""The ``mrid`` command line: parse, call the API, print.  No numerics here.

Errors: :class:`mrid.exceptions.InputError` (bad input) -> one line on stderr and
exit status 2; :class:`mrid.exceptions.ComputationError` -> one line, exit status 1.
"""

from __future__ import annotations

import functools
import logging
import sys
from collections.abc import Callable
from typing import Any

import click

from . import __version__
from .exceptions import ComputationError, InputError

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

    return wrapper


@click.group(context_settings=CONTEXT_SETTINGS)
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
