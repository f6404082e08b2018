"""Work sized for the machine (issue 25): tasks per worker, and the fit's record threads."""

import threading

import numpy as np
import pytest

from mrid.batch import TASKS_PER_WORKER, task_size
from mrid.exceptions import InputError
from mrid.fitting import jacobian


def test_tasks_balance_the_workers():
    assert task_size(13, 2) == 1  # 13 tasks: the last round idles one worker for one device
    assert task_size(100, 2) == 100 // (2 * TASKS_PER_WORKER)
    assert -(-100 // task_size(100, 2)) >= 2 * TASKS_PER_WORKER
    assert task_size(5, 8) == 1
    assert task_size(100, 2, chunk=7) == 7
    with pytest.raises(InputError, match="chunk must be at least 1"):
        task_size(10, 2, chunk=0)


class _Rec:
    def __init__(self, n):
        self.time = np.zeros(n)


def test_record_threads_follow_the_setting(monkeypatch):
    monkeypatch.setattr(jacobian, "_cores", lambda: 2)
    records = [_Rec(jacobian.PARALLEL_MIN_SAMPLES)] * 4
    names = lambda: {n for n in jacobian.map_records(lambda r: threading.current_thread().name, records)}  # noqa: E731
    try:
        jacobian.set_record_threads(1)  # a Dask worker: serial, the other workers have the other cores
        assert names() == {threading.current_thread().name}
        jacobian.set_record_threads(None)  # one per usable core
        assert all(n.startswith("mrid-records") for n in names())
    finally:
        jacobian.set_record_threads(None)
    with pytest.raises(InputError, match="record threads must be at least 1"):
        jacobian.set_record_threads(0)
