"""mrid batch on a local Dask cluster of 2 workers: corrupt file, --scheduler, sweeps, a killed worker."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from batch_devices import write_fleet
from mrid import batch
from mrid.cli import main
from mrid.fleet import read_summary
from mrid.validation import sweep

distributed = pytest.importorskip("distributed", reason="the test extra includes mrid[dask]")


@pytest.fixture(scope="module")
def client():
    """A LocalCluster of 2 single-threaded worker processes, prepared as mrid prepares its own."""
    with batch.local_client(2) as c:
        yield c


def test_workers_have_one_thread_and_the_kernels_loaded(client):
    def probe():
        import numba
        from threadpoolctl import threadpool_info

        return numba.get_num_threads(), {p["num_threads"] for p in threadpool_info()}

    for numba_threads, blas_threads in client.run(probe).values():
        assert numba_threads == 1 and blas_threads <= {1}
    plugins = client.run(lambda dask_worker: sorted(dask_worker.plugins))
    assert all(batch.WorkerSetup.name in names for names in plugins.values())


def test_map_tasks_keeps_order_and_equals_the_serial_map(client):
    items = list(np.linspace(0.0, 3.0, 23) + 0.0123)
    arrived = []
    out = batch.map_tasks(np.round, items, client=client, chunk=4, common={"decimals": 2},
                          on_result=lambda k, r: arrived.append(k))
    assert out == [np.round(x, decimals=2) for x in items]
    assert sorted(arrived) == list(range(23))


def test_scheduler_batch_with_one_corrupt_file(client, tmp_path):
    paths = write_fleet(tmp_path / "in", 5, odd=1, corrupt="unit99.csv")
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["batch", *map(str, paths), "-o", str(out), "--scheduler",
                                    client.scheduler.address, "--starts", "2", "--json"])
    assert res.exit_code == 1, res.output
    assert "1 of 6 device(s) failed" in res.stderr
    rows = json.loads(res.stdout)
    assert [r["device"] for r in rows] == [p.stem for p in paths]
    bad = [r for r in rows if r["status"] == "error"]
    assert len(bad) == 1 and bad[0]["device"] == "unit99"
    assert "unit99.csv" in bad[0]["error"] and "line" in bad[0]["error"] and "\n" not in bad[0]["error"]
    for p in paths[:-1]:
        table = json.loads((out / f"{p.stem}.json").read_text())
        assert table["model"] == "bouc-wen" and len(table["rows"]) == 3
    assert not (out / "unit99.json").exists()
    summary = read_summary(out / "summary.csv")
    assert list(summary["device"]) == [p.stem for p in paths]
    assert summary.loc[summary["outlier"], "device"].tolist() == ["unit01"]  # the 1.6x unit, and only it
    assert "yield_torque@0.5A[N*m]" in summary.columns and "fit_time[s]" in summary.columns


def test_sweep_through_a_client_equals_the_serial_sweep(client):
    grid = {"kp": [1.5, 2.0, 2.5, 3.0], "current_large": [0.5, 0.8, 1.0], "inertia": [0.9, 1.2]}
    options = {"pid_units": "deg", "fc_units": "deg", "gearbox_units": "deg"}
    serial = sweep(None, "step", "PID+IVD", grid=grid, **options)
    parallel = batch.sweep_on(client, None, "step", "PID+IVD", grid=grid, chunk=5, **options)
    pd.testing.assert_frame_equal(parallel, serial)
    hooked = sweep(None, "step", "PID+IVD", grid=grid, client=client, **options)
    pd.testing.assert_frame_equal(hooked, serial)
    assert serial["overshoot_deg"].nunique() > 10  # the cases differ: the comparison means something


def test_killed_worker_tasks_are_retried_and_every_device_appears_once(client, tmp_path):
    paths = write_fleet(tmp_path / "in", 8, cycles=6.0, fs=800.0)
    pids = client.run(os.getpid)
    killed = []

    def kill_a_busy_worker(message):
        if killed:
            return
        busy = [addr for addr, keys in client.processing().items() if keys and addr in pids]
        if busy:
            os.kill(pids[busy[0]], signal.SIGKILL)
            killed.append(busy[0])

    summary = batch.fit_many(paths, client, out_dir=tmp_path / "out", n_starts=1, progress=kill_a_busy_worker)
    assert killed, "no worker was busy when the first device finished"
    assert sorted(summary["device"]) == sorted(p.stem for p in paths)
    assert summary["device"].is_unique and (summary["status"] == "ok").all()
    assert sorted(f.stem for f in (tmp_path / "out").glob("*.json")) == sorted(p.stem for p in paths)
    assert len(read_summary(tmp_path / "out" / "summary.csv")) == len(paths)
    assert np.all(summary["nrmse[-]"] < 0.02)


def _slurm_snippet() -> str:
    text = (Path(__file__).resolve().parents[1] / "docs" / "scaling.md").read_text()
    after = text.split("<!-- slurm-snippet", 1)[1]
    return after.split("```python\n", 1)[1].split("```", 1)[0]


def test_the_documented_slurm_snippet_runs_on_a_local_cluster(client, tmp_path, monkeypatch, capsys):
    dask_jobqueue = pytest.importorskip("dask_jobqueue", reason="the dask extra includes dask-jobqueue")
    real = dask_jobqueue.SLURMCluster
    seen = {}

    def local_in_place_of_slurm(**kwargs):
        # the real class takes these arguments and writes this job script (no dashboard: CI ports)
        with real(**kwargs, scheduler_options={"dashboard_address": ":0"}) as slurm:
            seen["script"] = slurm.job_script()
        monkeypatch.setattr(client.cluster, "scale", lambda n: seen.setdefault("scale", n))
        return client.cluster

    monkeypatch.setattr(dask_jobqueue, "SLURMCluster", local_in_place_of_slurm)
    write_fleet(tmp_path / "units", 3)  # unit00.csv, unit01.csv, unit02.h5 (the snippet takes *.csv)
    monkeypatch.chdir(tmp_path)
    exec(compile(_slurm_snippet(), "docs/scaling.md", "exec"), {})
    assert "#SBATCH" in seen["script"] and "--nthreads 1" in seen["script"]
    assert "export OMP_NUM_THREADS=1" in seen["script"] and seen["scale"] == 16
    assert sorted(p.name for p in (tmp_path / "fits").iterdir()) == [
        "summary.csv", "unit00.json", "unit01.json"]
    assert "unit01" in capsys.readouterr().out


def test_a_diverged_case_is_flagged_or_raised_as_in_the_serial_sweep(client):
    opts = {"kp": 0.0, "ki": 0.0, "kd": 0.0, "friction_comp_gain": 0.0, "max_position": 2.0,
            "initial_velocity": -1.0}
    grid = {"eq4": ["dissipative", "dissipative", "literal"]}  # the literal Eq. 4 runs away (see test_errors)
    flagged = sweep(None, "step", "PID", grid=grid, errors="flag", client=client, chunk=1, **opts)
    pd.testing.assert_frame_equal(flagged, sweep(None, "step", "PID", grid=grid, errors="flag", **opts))
    assert flagged["status"].tolist() == ["ok", "ok", "diverged"]
    with pytest.raises(Exception, match=r"^case 2 \(\{'eq4': 'literal'\}\) of the step sweep diverged at t = "):
        sweep(None, "step", "PID", grid=grid, client=client, chunk=1, **opts)


def test_an_ensemble_through_a_client_equals_the_serial_ensemble(client):
    from mrid.fitting import fit_global
    from mrid.loops import LoopRecord, RecordSet
    from mrid.models import BoucWen
    from mrid.validation import simulate_ensemble, step

    t = np.arange(0.0, 2.0, 1.0 / 500.0)
    x = np.deg2rad(10.0) * np.sin(2 * np.pi * t)
    rng = np.random.default_rng(0)
    records = [LoopRecord(t, x, (load := BoucWen(alpha=a, c=c, A=4.9999, beta=26882.807, gamma=1.0).torque(t, x))
                          + rng.normal(0.0, 0.05 * np.max(np.abs(load)), t.size), i, test=f"r{i}", frequency=1.0)
               for i, a, c in ((0.0, 100.0, 0.103), (1.0, 159.5, 0.322))]
    table = fit_global(RecordSet(records), n_starts=1).table()
    kwargs = dict(samples=59, seed=3, pid_units="deg", fc_units="deg")
    traj = step(target_deg=10.0, duration=1.0)
    spread = simulate_ensemble(table, traj, "PID+IVD", client=client, chunk=20, **kwargs)  # 3 tasks
    serial = simulate_ensemble(table, traj, "PID+IVD", **kwargs)
    pd.testing.assert_frame_equal(spread.to_pandas(), serial.to_pandas())
    assert spread.to_dict() == serial.to_dict()  # nominal, percentiles (NaN as None), counts


def test_cross_validation_folds_through_a_client_equal_the_serial_folds(client):
    import mrid

    records = mrid.load_seed_gearbox()  # 7 currents: 7 folds, one per task
    serial = mrid.cross_validate(records, "bouc-wen", by="current", workers=1)
    on_dask = mrid.cross_validate(records, "bouc-wen", by="current", map_function=batch.dask_map(client))
    assert [f.label for f in on_dask.folds] == [f.label for f in serial.folds]
    assert on_dask.rmse_over_max == pytest.approx(serial.rmse_over_max, rel=1e-12)
    assert on_dask.nrmse == pytest.approx(serial.nrmse, rel=1e-12)
