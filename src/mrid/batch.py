"""Many devices and big sweeps on Dask: :func:`fit_many`, :func:`map_tasks`, :func:`sweep_on`.

One pure function is mapped over items with ``dask.distributed`` (``Client.submit``
of chunks, gathered as they finish); without a client the same function runs
serially in this process, so every result is the same either way.

>>> df = fit_many(["unit01.csv", "unit02.csv"], out_dir="fits")     # doctest: +SKIP
>>> with local_client(2) as client:                                  # doctest: +SKIP
...     df = fit_many(paths, client=client, out_dir="fits", model="bouc-wen")

Workers: one BLAS and one numba thread each (a worker runs one task at a time, so
threads inside a task only compete with the other workers), and the numba kernels
are loaded once per worker at its start (:class:`WorkerSetup`), not per task.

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
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import InputError, MridError, SimulationError
from .limits import MAX_TABLE_BYTES, json_loads, regular_file

log = logging.getLogger("mrid.batch")

#: what to tell a user who has no dask
INSTALL_HINT = "pip install 'mrid[dask]'"
#: the summary file inside the output folder
SUMMARY_NAME = "summary.csv"
#: tasks per worker a sweep is cut into (enough to balance, few enough to keep overhead low)
TASKS_PER_WORKER = 4
#: fewest sweep cases per task (below this, scheduling costs more than the cases)
MIN_SWEEP_CHUNK = 200


# ---- Dask: availability, clients, workers --------------------------------------------------
def dask_available() -> bool:
    """Whether ``dask.distributed`` can be imported (the ``mrid[dask]`` extra)."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


def _require_dask(what: str) -> None:
    if not dask_available():
        raise InputError(f"{what} needs dask.distributed, which is not installed ({INSTALL_HINT})")


def _limit_threads() -> Any:
    """One BLAS/OpenMP, one numba and one record-pool thread in this process; returns the threadpoolctl handle."""
    import numba
    from threadpoolctl import threadpool_limits

    from .fitting.jacobian import set_record_threads

    numba.set_num_threads(1)
    set_record_threads(1)  # a fit's record pool too: the other workers use the other cores
    return threadpool_limits(limits=1)


def _warm_up() -> None:
    """Load the numba kernels of a Bouc-Wen fit and of the closed-loop validator (from the cache)."""
    from .fitting import fit_global
    from .loops import LoopRecord, RecordSet
    from .models import BoucWen
    from .validation import step, sweep

    t = np.arange(0.0, 2.0, 0.01)
    x = 0.1 * np.sin(2 * np.pi * t)
    records = []
    for current, alpha in ((0.0, 1.0), (1.0, 2.0)):
        load = BoucWen(alpha=alpha, c=0.5, A=1.0, beta=50.0, gamma=50.0, n=2.0).torque(t, x)
        records.append(LoopRecord(t, x, load, current, test=f"warm{current:g}", frequency=1.0))
    with contextlib.suppress(MridError):
        fit_global(RecordSet(records), n_starts=1, solver={"max_nfev": 5})
    sweep(None, step(duration=0.05), "PID")


class WorkerSetup:
    """A Dask worker plugin: thread limits and kernel warm-up when a worker starts.

    Registered by :func:`prepare_client` on every client mrid uses, so it applies to
    workers of a local cluster, of an existing scheduler and of a batch queue alike,
    and again to a worker restarted after a crash.
    """

    name = "mrid-worker-setup"

    def __init__(self, warm_up: bool = True) -> None:
        self.warm_up = warm_up
        self._limits: Any = None

    def setup(self, worker: Any = None) -> None:
        self._limits = _limit_threads()
        if self.warm_up:
            t0 = time.perf_counter()
            _warm_up()
            log.debug("worker warm-up: %.2f s", time.perf_counter() - t0)

    def teardown(self, worker: Any = None) -> None:
        self._limits = None


#: ids of the clients whose workers already have the setup plugin
_PREPARED: set[str] = set()


def prepare_client(client: Any, *, warm_up: bool = True) -> Any:
    """Register :class:`WorkerSetup` on ``client``'s workers, once per client; returns the client.

    :func:`map_tasks` (hence :func:`fit_many` and :func:`sweep_on`) calls it on any client
    it is given, so a Client made by hand (e.g. on a dask-jobqueue cluster) is set up too.
    """
    if client.id in _PREPARED:
        return client
    from distributed.diagnostics.plugin import WorkerPlugin

    plugin = type("MridWorkerSetup", (WorkerSetup, WorkerPlugin), {})(warm_up)
    client.register_plugin(plugin, name=WorkerSetup.name)
    _PREPARED.add(client.id)
    return client


#: environment of local worker processes: one thread for every BLAS/OpenMP/numba pool
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "NUMBA_NUM_THREADS": "1"}


@contextlib.contextmanager
def local_client(n_workers: int | None = None, *, warm_up: bool = True, **cluster_options: Any) -> Iterator[Any]:
    """A ``dask.distributed`` LocalCluster of worker processes and its prepared Client.

    Parameters
    ----------
    n_workers : int, optional
        Worker processes, one thread each; default: the machine's cores.
    warm_up : bool
        Load the numba kernels on each worker at its start.
    **cluster_options
        Passed to ``distributed.LocalCluster`` (e.g. ``memory_limit``).
    """
    _require_dask("a local cluster")
    from distributed import Client, LocalCluster

    n = n_workers or os.cpu_count() or 1
    if n < 1:
        raise InputError(f"--workers must be at least 1, got {n}")
    # the scheduler serves HTTP even without a dashboard: on a free port, never a clash on 8787
    opts = {"n_workers": n, "threads_per_worker": 1, "processes": True, "dashboard_address": ":0",
            "env": dict(WORKER_ENV), **cluster_options}
    with LocalCluster(**opts) as cluster, Client(cluster) as client:
        yield prepare_client(client, warm_up=warm_up)


@contextlib.contextmanager
def connect(address: str, *, timeout: float = 30.0, warm_up: bool = True) -> Iterator[Any]:
    """A prepared Client of the running scheduler at ``address`` (e.g. ``tcp://host:8786``).

    Raises
    ------
    InputError
        No scheduler answers at ``address`` within ``timeout`` [s].
    """
    _require_dask("--scheduler")
    from distributed import Client

    try:
        client = Client(address, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"--scheduler {address}: no Dask scheduler answers ({exc})") from None
    with client:
        yield prepare_client(client, warm_up=warm_up)


def n_workers(client: Any) -> int:
    """Threads the client's cluster offers (at least 1)."""
    return max(1, sum(client.nthreads().values()))


# ---- mapping a function over items ---------------------------------------------------------
def _run_chunk(func: Callable[..., Any], items: Sequence[Any], common: Mapping[str, Any]) -> list[Any]:
    return [func(item, **common) for item in items]


def task_size(n_items: int, workers: int, chunk: int | None = None) -> int:
    """Items per task: ``chunk``, or enough tasks for at least :data:`TASKS_PER_WORKER` per worker.

    Rounded down, so that the last round of tasks leaves a worker idle for at most a
    quarter of its share: 13 devices on 2 workers go as 13 tasks (the ideal 7/13 of the
    serial time), where tasks of 2 devices would leave one worker idle for two (8/13).
    """
    size = chunk if chunk is not None else max(1, n_items // (TASKS_PER_WORKER * max(1, workers)))
    if size < 1:
        raise InputError(f"chunk must be at least 1, got {size}")
    return size


def map_tasks(func: Callable[..., Any], items: Sequence[Any], *, client: Any = None, chunk: int | None = None,
              common: Mapping[str, Any] | None = None, retries: int = 2,
              on_result: Callable[[int, Any], None] | None = None) -> list[Any]:
    """``[func(item, **common) for item in items]``, on a Dask cluster when a client is given.

    The generic helper behind :func:`fit_many` and :func:`sweep_on` (and the place for
    cross-validation folds and validation ensembles).

    Parameters
    ----------
    func : callable
        A pure, picklable (module-level) function of one item and the ``common`` keywords.
    items : sequence
        The work, in order.
    client : distributed.Client, optional
        Where to run; None runs serially in this process.
    chunk : int, optional
        Items per task; default: at least :data:`TASKS_PER_WORKER` tasks per worker
        (the load is then balanced to within a quarter of a worker's share).  Each
        task should run for a second or more, so that the scheduler's few milliseconds
        per task do not count.
    common : mapping, optional
        Keyword arguments shared by every call; sent to the workers once, not per task.
    retries : int
        Times a task that raised is run again (a worker that dies is handled by the
        scheduler: its tasks move to the other workers).
    on_result : callable, optional
        Called as ``on_result(index, result)`` in this process as each item's result
        arrives (in completion order), e.g. to write it at once.

    Returns
    -------
    list
        The results in the order of ``items``.
    """
    items = list(items)
    common = dict(common or {})
    done = on_result or (lambda index, result: None)
    if client is None:
        out = []
        for k, item in enumerate(items):
            out.append(func(item, **common))
            done(k, out[-1])
        return out
    if not items:
        return []
    from distributed import as_completed

    prepare_client(client)
    size = task_size(len(items), n_workers(client), chunk)
    starts = list(range(0, len(items), size))
    [shared] = client.scatter([common], broadcast=True, hash=False)
    futures = {client.submit(_run_chunk, func, items[s:s + size], shared, retries=retries, pure=False): s
               for s in starts}
    out: list[Any] = [None] * len(items)
    for future in as_completed(futures):
        s = futures[future]
        for k, result in enumerate(future.result()):
            out[s + k] = result
            done(s + k, result)
    return out


# ---- fitting many devices ------------------------------------------------------------------
def device_name(path: str | os.PathLike[str]) -> str:
    """A device's name: its file name without the suffix, or its folder's name."""
    p = Path(path)
    return p.name if p.is_dir() else p.stem


def source_checksum(path: str | os.PathLike[str]) -> str:
    """``sha256:`` of a device's bytes: the file, or every file under the folder (sorted, with names)."""
    p = Path(path)
    h = hashlib.sha256()
    files = sorted(f for f in p.rglob("*") if f.is_file()) if p.is_dir() else [p]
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
    get_model(fit_options.get("model", "bouc-wen"))


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if isinstance(exc, MridError | OSError) else f"{type(exc).__name__}: {text}"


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
        row["source_checksum"] = checksum or source_checksum(path)
        records = read_loops(path, **dict(loop_options or {}))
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
    out, seen = [], {}
    for p in paths:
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


def _plan(devices: Sequence[str], folder: Path | None, key: str):
    """Rows of devices whose table in ``folder`` is current (else None), and (index, path, checksum) to fit."""
    rows: list[dict[str, Any] | None] = [None] * len(devices)
    todo = []
    for k, path in enumerate(devices):
        checksum = source_checksum(path)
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
    _, todo = _plan(check_devices(paths), folder if folder.is_dir() else None, key)
    return [path for _, path, _ in todo]


def fit_many(paths: Sequence[str | os.PathLike[str]], client: Any = None, *,
             out_dir: str | os.PathLike[str] | None = None, force: bool = False,
             loop_options: Mapping[str, Any] | None = None, method: str = "pchip",
             outlier_k: float = 3.5, progress: Callable[[str], None] | None = None,
             **fit_options: Any):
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
    rows, todo = _plan(devices, None if force else folder, key)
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
            table = outcome["table"]
            table.metadata["batch"] = {"source_checksum": checksum, "options_key": key, "row": _json_row(row)}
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


# ---- distributed closed-loop sweeps --------------------------------------------------------
def _sweep_chunk(cases: list[dict[str, Any]], *, table_or_model: Any, trajectory: Any, controller: Any,
                 options: Mapping[str, Any]):
    from .validation import sweep

    return sweep(table_or_model, trajectory, controller, cases=cases, **options)


def dask_map(client: Any = None, chunk: int | None = 1) -> Callable[[Callable[..., Any], Any], list[Any]]:
    """A ``map``-shaped function running on ``client`` through :func:`map_tasks`.

    For the callers that take a map function, e.g. cross-validation folds:
    ``mrid.cross_validate(records, map_function=dask_map(client))`` fits one fold per
    task (a fold is a whole fit: seconds of work, so one per task is cheap).
    """
    return lambda func, items: map_tasks(func, list(items), client=client, chunk=chunk)


def sweep_on(client: Any, table_or_model: Any, trajectory: Any, controller: Any = "PID+IVD", *,
             grid: Mapping[str, Sequence[Any]] | None = None, cases: Sequence[Mapping[str, Any]] | None = None,
             chunk: int | None = None, **options: Any):
    """:func:`mrid.validation.sweep` with its cases spread over a Dask cluster.

    The cases (explicit ones first, then the grid's) are cut into chunks of at least
    :data:`MIN_SWEEP_CHUNK`, about :data:`TASKS_PER_WORKER` per worker; each chunk is
    one serial sweep on a worker.  The rows come back in the serial order and equal
    the serial sweep's.  ``client=None`` runs the chunks in this process.

    Returns
    -------
    pandas.DataFrame
        As :func:`mrid.validation.sweep`.
    """
    import pandas as pd

    from .validation import expand_grid

    all_cases = [dict(c) for c in (cases or [])] + expand_grid(grid)
    if not all_cases:
        all_cases = [{}]
    errors = options.pop("errors", "raise")
    workers = n_workers(client) if client is not None else 1
    size = chunk or max(MIN_SWEEP_CHUNK, math.ceil(len(all_cases) / (TASKS_PER_WORKER * workers)))
    chunks = [all_cases[s:s + size] for s in range(0, len(all_cases), size)]
    # chunks flag divergence; raising is done here, so the message numbers the case in the whole sweep
    common = {"table_or_model": table_or_model, "trajectory": trajectory, "controller": controller,
              "options": {**options, "errors": "flag" if errors == "raise" else errors}}
    frames = map_tasks(_sweep_chunk, chunks, client=client, chunk=1, common=common)
    rows = pd.concat(frames, ignore_index=True)
    diverged = np.flatnonzero(rows["status"].to_numpy() != "ok")
    if errors == "raise" and diverged.size:
        first = int(diverged[0])
        try:  # the serial sweep of that one case gives the exact message (time of failure)
            _sweep_chunk([all_cases[first]], **{**common, "options": {**options, "errors": "raise"}})
        except SimulationError as exc:
            raise SimulationError(str(exc).replace("case 0 ", f"case {first} ", 1)) from None
    return rows


__all__ = ["INSTALL_HINT", "SUMMARY_NAME", "WORKER_ENV", "WorkerSetup", "check_fit_options", "connect", "dask_map",
           "check_devices", "dask_available", "device_name", "fit_device", "fit_many", "local_client", "map_tasks",
           "n_workers", "pending", "prepare_client", "source_checksum", "sweep_on", "task_size"]
