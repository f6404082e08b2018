"""Map one pure function over items, in this process or on a Dask cluster.

:func:`map_tasks` is the one scheduler of mrid's parallel work (devices of a fleet,
closed-loop sweeps, cross-validation folds): ``Client.submit`` of chunks, gathered as they
finish; without a client the same function runs serially here, so every result is the same
either way.  This module knows no model and no arm: the work that warms a worker up (loading
the numba kernels of a fit or of the validator) is handed in by the modules that own it
(:func:`warm_up_on_workers`).

Workers: one BLAS and one numba thread each (a worker runs one task at a time, so threads
inside a task only compete with the other workers), and the warm-ups run once per worker at
its start (:class:`WorkerSetup`), not per task.

``dask[distributed]`` is the optional extra ``mrid[dask]``; :func:`map_tasks` without a
client needs nothing beyond mrid.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import Any

from .exceptions import InputError

log = logging.getLogger("mrid.parallel")

#: what to tell a user who has no dask
INSTALL_HINT = "pip install 'mrid[dask]'"
#: tasks per worker a sweep is cut into (enough to balance, few enough to keep overhead low)
TASKS_PER_WORKER = 4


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
    """One BLAS/OpenMP and one numba thread in this process; returns the threadpoolctl handle."""
    import numba
    from threadpoolctl import threadpool_limits

    numba.set_num_threads(1)
    return threadpool_limits(limits=1)


#: what each worker runs once at its start, in order (:func:`warm_up_on_workers`)
_WARM_UPS: list[Callable[[], None]] = []


def warm_up_on_workers(func: Callable[[], None]) -> Callable[[], None]:
    """Run ``func`` (a module-level function of no arguments, e.g. one that loads numba
    kernels from their cache) on every worker of the clients prepared from now on; returns it.

    The modules that own the work register it (:mod:`mrid.batch` a small fit,
    :mod:`mrid.validation.batch` a short closed loop), so this module imports neither.
    """
    if func not in _WARM_UPS:
        _WARM_UPS.append(func)
    return func


class WorkerSetup:
    """A Dask worker plugin: thread limits and kernel warm-up when a worker starts.

    Registered by :func:`prepare_client` on every client mrid uses, so it applies to
    workers of a local cluster, of an existing scheduler and of a batch queue alike,
    and again to a worker restarted after a crash.
    """

    name = "mrid-worker-setup"

    def __init__(self, warm_ups: Sequence[Callable[[], None]] = ()) -> None:
        self.warm_ups = tuple(warm_ups)
        self._limits: Any = None

    def setup(self, worker: Any = None) -> None:
        self._limits = _limit_threads()
        t0 = time.perf_counter()
        for warm_up in self.warm_ups:
            warm_up()
        if self.warm_ups:
            log.debug("worker warm-up: %.2f s", time.perf_counter() - t0)

    def teardown(self, worker: Any = None) -> None:
        self._limits = None


#: ids of the clients whose workers already have the setup plugin
_PREPARED: dict[str, tuple[bool, tuple[Callable[[], None], ...]]] = {}


def prepare_client(client: Any, *, warm_up: bool | None = None) -> Any:
    """Register :class:`WorkerSetup` on ``client``'s workers; returns the client.

    :func:`map_tasks` (hence :func:`mrid.batch.fit_many` and
    :func:`mrid.validation.batch.sweep_on`) calls it on any client it is given, so a Client
    made by hand (e.g. on a dask-jobqueue cluster) is set up too.  ``warm_up`` None keeps a
    known client's choice (True for a new one); a warm-up registered after the client was
    prepared (its module imported later) registers the plugin again, so the workers run it.
    """
    known = _PREPARED.get(client.id)
    flag = (known[0] if known is not None else True) if warm_up is None else warm_up
    warm_ups = tuple(_WARM_UPS) if flag else ()
    if known is not None and known == (flag, warm_ups):
        return client
    from distributed.diagnostics.plugin import WorkerPlugin

    plugin = type("MridWorkerSetup", (WorkerSetup, WorkerPlugin), {})(warm_ups)
    client.register_plugin(plugin, name=WorkerSetup.name)
    _PREPARED[client.id] = (flag, warm_ups)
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
        Run the registered warm-ups (:func:`warm_up_on_workers`) on each worker at its start.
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


#: transports of ``--scheduler`` addresses mrid connects to (tls:// needs a security
#: configuration, ucx:// a UCX installation, neither of which mrid takes)
SCHEDULER_SCHEMES = ("tcp",)


@contextlib.contextmanager
def connect(address: str, *, timeout: float = 10.0, warm_up: bool = True) -> Iterator[Any]:
    """A prepared Client of the running scheduler at ``address`` (e.g. ``tcp://host:8786``).

    Raises
    ------
    InputError
        An address of another transport than tcp://, or no Dask scheduler answers at
        ``address`` within ``timeout`` [s] (whatever else listens there: a web server
        that never replies, a service whose bytes Dask reads as a 3 EiB frame).
    """
    _require_dask("--scheduler")
    scheme = address.split("://", 1)[0].lower() if "://" in address else "tcp"
    if scheme not in SCHEDULER_SCHEMES:
        raise InputError(f"--scheduler {address}: mrid connects to {', '.join(SCHEDULER_SCHEMES)}:// schedulers, "
                         f"not {scheme}://")
    client = _client_within(address, timeout)
    with client:
        yield prepare_client(client, warm_up=warm_up)


def _client_within(address: str, timeout: float) -> Any:
    """``distributed.Client(address)`` given ``timeout`` [s] of wall time, not only Dask's own
    connect timeout (a peer that accepts and never answers the handshake holds Dask longer)."""
    import threading

    from distributed import Client

    box: dict[str, Any] = {}

    def attempt() -> None:
        try:
            box["client"] = Client(address, timeout=timeout)
        except Exception as exc:  # noqa: BLE001 - any failure to connect is "no scheduler there"
            box["error"] = exc

    thread = threading.Thread(target=attempt, name="mrid-connect", daemon=True)
    thread.start()
    thread.join(timeout + 2.0)
    if "client" in box:
        return box["client"]
    reason = box.get("error")
    detail = f"({' '.join(str(reason).split())[:200] or type(reason).__name__})" if reason is not None \
        else f"(no answer within {timeout:g} s)"
    raise InputError(f"--scheduler {address}: no Dask scheduler answers {detail}")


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

    The generic helper behind :func:`mrid.batch.fit_many` and
    :func:`mrid.validation.batch.sweep_on` (and the place for cross-validation folds and
    validation ensembles).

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
        serial: list[Any] = []
        for k, item in enumerate(items):
            serial.append(func(item, **common))
            done(k, serial[-1])
        return serial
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


def dask_map(client: Any = None, chunk: int | None = 1) -> Callable[[Callable[..., Any], Any], list[Any]]:
    """A ``map``-shaped function running on ``client`` through :func:`map_tasks`.

    For the callers that take a map function, e.g. cross-validation folds:
    ``mrid.cross_validate(records, map_function=dask_map(client))`` fits one fold per
    task (a fold is a whole fit: seconds of work, so one per task is cheap).
    """
    return lambda func, items: map_tasks(func, list(items), client=client, chunk=chunk)


__all__ = ["INSTALL_HINT", "TASKS_PER_WORKER", "WORKER_ENV", "WorkerSetup", "connect", "dask_available", "dask_map",
           "local_client", "map_tasks", "n_workers", "prepare_client", "task_size", "warm_up_on_workers"]
