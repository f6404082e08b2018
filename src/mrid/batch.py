"""Many devices on Dask: :func:`fit_many` (resumable), one fit per device.

The scheduling (clients, workers, :func:`map_tasks`) is :mod:`mrid.parallel`'s, whose
names are re-exported here; the distributed closed-loop sweep is
:func:`mrid.validation.batch.sweep_on` (also readable as ``mrid.batch.sweep_on``).

>>> df = fit_many(["unit01.csv", "unit02.csv"], out_dir="fits")     # doctest: +SKIP
>>> with local_client(2) as client:                                  # doctest: +SKIP
...     df = fit_many(paths, client=client, out_dir="fits", model="bouc-wen")

Workers load the numba kernels of a fit once at their start (this module's warm-up,
registered with :func:`mrid.parallel.warm_up_on_workers`), not per task.

``dask[distributed]`` is the optional extra ``mrid[dask]``; :func:`fit_many` and
:func:`map_tasks` without a client need nothing beyond mrid.
"""

from __future__ import annotations

import contextlib
import hashlib
import inspect
import logging
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .exceptions import InputError, LoopFormatError, MridError
from .limits import MAX_TABLE_BYTES, json_loads, regular_file
from .parallel import (
    INSTALL_HINT,
    TASKS_PER_WORKER,
    WORKER_ENV,
    WorkerSetup,
    connect,
    dask_available,
    dask_map,
    local_client,
    map_tasks,
    n_workers,
    prepare_client,
    task_size,
    warm_up_on_workers,
)

if TYPE_CHECKING:  # pragma: no cover
    import pandas as pd

log = logging.getLogger("mrid.batch")

#: the summary file inside the output folder
SUMMARY_NAME = "summary.csv"


@warm_up_on_workers
def _warm_up() -> None:
    """Load the numba kernels of a Bouc-Wen fit (from the cache) on a worker; one record thread
    in its fits (the other workers use the other cores)."""
    from .fitting import fit_global
    from .fitting.jacobian import set_record_threads

    set_record_threads(1)
    from .loops import LoopRecord, RecordSet
    from .models import BoucWen

    t = np.arange(0.0, 2.0, 0.01)
    x = 0.1 * np.sin(2 * np.pi * t)
    records = []
    for current, alpha in ((0.0, 1.0), (1.0, 2.0)):
        load = BoucWen(alpha=alpha, c=0.5, A=1.0, beta=50.0, gamma=50.0, n=2.0).torque(t, x)
        records.append(LoopRecord(t, x, load, current, test=f"warm{current:g}", frequency=1.0))
    with contextlib.suppress(MridError):
        fit_global(RecordSet(records), n_starts=1, solver={"max_nfev": 5})


# ---- fitting many devices ------------------------------------------------------------------
def device_name(path: str | os.PathLike[str]) -> str:
    """A device's name: its file name without the suffix, or its folder's name."""
    p = Path(path)
    return p.name if p.is_dir() else p.stem


def source_checksum(path: str | os.PathLike[str], pattern: str | None = None) -> str:
    """``sha256:`` of a device's bytes: the file, or the folder's files the fit reads (with names).

    For a folder, the files :func:`mrid.loops.directory.data_files` lists for ``pattern``
    (the batch's ``--pattern``): never subfolders or hidden files, so a 50 GB file in
    ``dev/.cache/`` is not read.
    """
    from .loops.directory import data_files

    p = Path(path)
    h = hashlib.sha256()
    if p.is_dir():
        try:
            files = data_files(p, pattern)
        except LoopFormatError:  # no data file: the fit says so in the device's row
            files = []
    else:
        files = [p]
    for f in files:
        if p.is_dir():
            h.update(f.relative_to(p).as_posix().encode() + b"\0")
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return "sha256:" + h.hexdigest()


def _fit_signature() -> inspect.Signature:
    from .fitting import fit_global

    return inspect.signature(fit_global)


def check_fit_options(fit_options: Mapping[str, Any]) -> None:
    """Refuse options :func:`mrid.fitting.fit_global` does not take, and an unknown model."""
    from .models import get_model

    accepted = set(_fit_signature().parameters) - {"records", "progress"}
    unknown = sorted(set(fit_options) - accepted)
    if unknown:
        raise InputError(f"fit_many: unknown fit option(s) {', '.join(unknown)}")
    get_model(fit_options.get("model") or "bouc-wen")


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if isinstance(exc, MridError | OSError) else f"{type(exc).__name__}: {text}"


def device_input(path: str, loop_options: Mapping[str, Any] | None) -> tuple[Any, dict[str, Any]]:
    """(paths, options) of :func:`mrid.loops.read_loops` for one device: with a ``manifest``
    option, the manifest of that name inside the device's folder lists its files."""
    options = dict(loop_options or {})
    manifest = options.pop("manifest", None)
    if manifest is None:
        return path, options
    if not Path(path).is_dir():
        raise InputError(f"{path}: --manifest {manifest} names a file inside each DEVICE folder; "
                         f"{path} is not a folder")
    return [], {**options, "manifest": str(Path(path) / manifest)}


def fit_device(path: str, *, loop_options: Mapping[str, Any] | None = None, method: str = "pchip",
               checksum: str | None = None, **fit_options: Any) -> dict[str, Any]:
    """Fit one device as ``mrid fit`` does; never raises for the device's own failure.

    Returns
    -------
    dict
        ``row`` (the summary row: device, status, error, model, NRMSE, invariants, fit
        time [s], source checksum) and ``table`` (the ParameterTable, None on error).
    """
    from .fitting import fit_global
    from .fleet import invariant_cells
    from .loops import read_loops

    t0 = time.perf_counter()
    row: dict[str, Any] = {"device": device_name(path), "status": "ok", "error": "",
                           "model": fit_options.get("model", "bouc-wen"), "kind": "", "n_records": 0,
                           "nrmse[-]": math.nan}
    table = None
    try:
        row["source_checksum"] = checksum or source_checksum(path, (loop_options or {}).get("pattern"))
        paths, options = device_input(path, loop_options)
        records = read_loops(paths, **options)
        result = fit_global(records, **fit_options)
        table = result.table(method=method)
        row.update(kind=result.kind, n_records=len(result.records), **{"nrmse[-]": result.nrmse},
                   **invariant_cells(result))
    except Exception as exc:  # noqa: BLE001 - one device's failure is its row, the others go on
        log.debug("%s failed", path, exc_info=True)
        row.update(status="error", error=_one_line(exc))
        table = None
    row["fit_time[s]"] = time.perf_counter() - t0
    return {"row": row, "table": table}


def _options_key(loop_options: Mapping[str, Any], method: str, fit_options: Mapping[str, Any]) -> str:
    text = repr(sorted({"loops": dict(loop_options), "method": method, **fit_options}.items()))
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def _previous_row(table_path: Path, checksum: str, key: str) -> dict[str, Any] | None:
    """The summary row kept in an existing table when it was fitted from the same bytes and options."""
    if not table_path.exists():
        return None
    try:  # a FIFO, a huge or deeply nested file in OUTDIR is no previous table: refit
        regular_file(table_path, InputError, MAX_TABLE_BYTES)
        text = table_path.read_text(encoding="utf-8")
        meta = json_loads(text, str(table_path)).get("metadata", {}).get("batch", {})
    except (InputError, OSError, ValueError, AttributeError):
        return None
    if meta.get("source_checksum") != checksum or meta.get("options_key") != key:
        return None
    row = meta.get("row")
    return dict(row) if isinstance(row, dict) else None


def _json_row(row: Mapping[str, Any]) -> dict[str, Any]:
    """The row with non-finite numbers as None (table files are strict JSON)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}


def check_devices(paths: Sequence[str | os.PathLike[str]]) -> list[str]:
    """Absolute device paths; refuse a missing one and two devices of one name."""
    out: list[str] = []
    seen: dict[str, str | os.PathLike[str]] = {}
    for p in paths:
        if not os.fspath(p).strip():  # Path("") is ".": never the current folder by accident
            raise InputError(f"{os.fspath(p)!r}: an empty path names no device file or folder")
        path = Path(p)
        if not path.exists():
            raise InputError(f"{p}: no such file or directory")
        if not path.is_dir():
            regular_file(path, InputError)  # before its checksum is read: a FIFO would block
        name = device_name(path)
        if name in seen:
            raise InputError(f"{p} and {seen[name]} are both device {name!r} (their tables would collide)")
        seen[name] = p
        out.append(str(path.resolve()))
    return out


def _plan(devices: Sequence[str], folder: Path | None, key: str,
          pattern: str | None = None) -> tuple[list[dict[str, Any] | None], list[tuple[int, str, str]]]:
    """Rows of devices whose table in ``folder`` is current (else None), and (index, path, checksum) to fit."""
    rows: list[dict[str, Any] | None] = [None] * len(devices)
    todo = []
    for k, path in enumerate(devices):
        checksum = source_checksum(path, pattern)
        previous = None if folder is None else _previous_row(folder / f"{device_name(path)}.json", checksum, key)
        if previous is not None:
            rows[k] = {**previous, "reused": True}
        else:
            todo.append((k, path, checksum))
    return rows, todo


def pending(paths: Sequence[str | os.PathLike[str]], out_dir: str | os.PathLike[str], *,
            loop_options: Mapping[str, Any] | None = None, method: str = "pchip", **fit_options: Any) -> list[str]:
    """The devices :func:`fit_many` would fit (not ``force``): those without a current table in ``out_dir``.

    ``mrid batch`` sizes its cluster with it, and starts none for a batch that is done.
    """
    loop_options = {k: v for k, v in dict(loop_options or {}).items() if v is not None}
    key = _options_key(loop_options, method, fit_options)
    folder = Path(out_dir)
    _, todo = _plan(check_devices(paths), folder if folder.is_dir() else None, key, loop_options.get("pattern"))
    return [path for _, path, _ in todo]


def fit_many(paths: Sequence[str | os.PathLike[str]], client: Any = None, *,
             out_dir: str | os.PathLike[str] | None = None, force: bool = False,
             loop_options: Mapping[str, Any] | None = None, method: str = "pchip",
             outlier_k: float = 3.5, progress: Callable[[str], None] | None = None,
             **fit_options: Any) -> pd.DataFrame:
    """Fit many devices the same way, on a Dask cluster when a client is given.

    Parameters
    ----------
    paths : sequence of path-like
        Devices: a loop file each, or a folder read by :func:`mrid.loops.read_loops`.
    client : distributed.Client, optional
        Where to fit (see :func:`local_client`, :func:`connect`); None fits serially here.
        The workers read the paths, so they must see the same files.
    out_dir : path-like, optional
        Write ``<device>.json`` (the parameter table) per fitted device and
        ``summary.csv``; a device whose table there came from the same bytes and options
        is not fitted again unless ``force``.
    force : bool
        Refit every device.
    loop_options : mapping, optional
        Options of :func:`mrid.loops.read_loops` (``pattern``, ``columns``, ``units``, ...).
    method : str
        Current law of the tables.
    outlier_k : float
        Fleet outlier band, median +- k x MAD (see :func:`mrid.fleet.flag_outliers`).
    progress : callable, optional
        Called with a message as each device finishes.
    **fit_options
        Keyword arguments of :func:`mrid.fitting.fit_global` (``model``, ``shared``,
        ``fixed``, ``n_starts``, ...).

    Returns
    -------
    pandas.DataFrame
        One row per device in the order given (see :func:`mrid.fleet.write_summary`
        for the columns and their units); ``status`` is ``ok``, ``error`` or, for one
        not refitted, ``ok`` with ``reused = True``.
    """
    import pandas as pd

    from .fleet import flag_outliers, write_summary

    loop_options = {k: v for k, v in dict(loop_options or {}).items() if v is not None}
    check_fit_options(fit_options)
    devices = check_devices(paths)
    folder = None if out_dir is None else Path(out_dir)
    if folder is not None:
        if folder.exists() and not folder.is_dir():
            raise InputError(f"{out_dir}: is a file, not an output folder")
        folder.mkdir(parents=True, exist_ok=True)
    key = _options_key(loop_options, method, fit_options)
    rows, todo = _plan(devices, None if force else folder, key, loop_options.get("pattern"))
    say = progress or (lambda message: None)
    for row in rows:
        if row is not None:
            say(f"{row['device']}: unchanged, not refitted")
    say = progress or (lambda message: None)

    def finished(index: int, outcome: dict[str, Any]) -> None:
        k, path, checksum = todo[index]
        row = {**outcome["row"], "reused": False}
        row["error"] = row["error"].replace(path, str(paths[k]))  # the path as the user gave it
        if folder is not None and outcome["table"] is not None:
            table = outcome["table"].with_metadata(
                batch={"source_checksum": checksum, "options_key": key, "row": _json_row(row)})
            table.write(folder / f"{row['device']}.json")
        rows[k] = row
        say(f"{row['device']}: {row['status']}")

    tasks = [{"path": path, "checksum": checksum} for _, path, checksum in todo]
    map_tasks(_fit_task, tasks, client=client, chunk=1,
              common={"loop_options": loop_options, "method": method, **fit_options}, on_result=finished)
    summary = flag_outliers(pd.DataFrame(rows), k=outlier_k)
    if folder is not None:
        write_summary(summary, folder / SUMMARY_NAME, k=outlier_k)
    return summary


def _fit_task(task: Mapping[str, Any], **options: Any) -> dict[str, Any]:
    return fit_device(task["path"], checksum=task["checksum"], **options)


def __getattr__(name: str) -> Any:
    """``sweep_on`` and ``MIN_SWEEP_CHUNK`` live with the validator (:mod:`mrid.validation.batch`);
    read from here on first use, so ``import mrid.batch`` loads no validator."""
    if name in ("sweep_on", "MIN_SWEEP_CHUNK"):
        from .validation import batch as validation_batch

        return getattr(validation_batch, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["INSTALL_HINT", "SUMMARY_NAME", "TASKS_PER_WORKER", "WORKER_ENV", "WorkerSetup", "check_fit_options",
           "connect", "dask_map", "check_devices", "dask_available", "device_name", "fit_device", "fit_many",
           "local_client", "map_tasks", "n_workers", "pending", "prepare_client", "source_checksum", "task_size"]
