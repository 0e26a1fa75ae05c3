"""Sweeps beyond one process (bench/harness/executors.py, bench/harness/runner.py): a real two-worker Dask LocalCluster,
``--jobs`` process pools, workers killed mid-case, BCD's own pool inside a worker, GPU resources.

Every solve is real (quick sizes). A helper module (written to a temporary folder on ``sys.path``
before any worker starts, so spawned workers import it too) provides task functions that SIGKILL
their own worker process.
"""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from skycache.bench.harness.executors import DaskExecutor, ExecutorError, lost_worker, make_executor, slots
from skycache.bench.harness.experiments import Options, build_cases
from skycache.bench.harness.runner import run_experiment
from skycache.bench.harness.store import ResultStore
from skycache.bench.harness.sweep_file import load_sweep
from skycache.bench.harness.tasks import CaseOutcome, run_task
from skycache.cli import main

pytest.importorskip("distributed")

SWEEP = """
name = "exec-sweep"
algorithms = ["bcd", "ga"]
seeds = 2
[grid]
T = [4.0, 6.0]
[fixed]
S = 8e6
[config.ga]
population = 8
max_generations = 4
[config.bcd]
max_outer = 1
max_inner = 1
workers = 1
"""
FAULTS = '''
"""Task functions that kill their own worker (SIGKILL), for the harness's lost-worker handling."""
import os
import signal
from pathlib import Path

from skycache.bench.harness.tasks import run_task

MARKER = Path({marker!r})


def kill_once(task, progress=None):
    """Solve the task, then die before returning its results: the first task to get here only."""
    outcomes = run_task(task, progress)
    try:
        os.close(os.open(MARKER, os.O_CREAT | os.O_EXCL))
    except FileExistsError:
        return outcomes
    os.kill(os.getpid(), signal.SIGKILL)


def broken(task, progress=None):
    """A task function that raises on the worker itself."""
    raise ImportError("no module named skycache on this worker")


def kill_at_T6(task, progress=None):
    """Die whenever the task holds a case at T = 6 s; solve every other task."""
    if any(c.x == 6.0 for c in task):
        os.kill(os.getpid(), signal.SIGKILL)
    return run_task(task, progress)
'''


@pytest.fixture(scope="module")
def faults(tmp_path_factory):
    folder = tmp_path_factory.mktemp("faults")
    marker = folder / "killed-once"
    (folder / "skc_faults.py").write_text(FAULTS.format(marker=str(marker)))
    sys.path.insert(0, str(folder))
    import skc_faults

    yield skc_faults
    sys.path.remove(str(folder))


@pytest.fixture(scope="module")
def cluster(faults):
    """A real LocalCluster of two worker processes, started by the harness's own make_executor."""
    with make_executor(cluster="local:2") as executor:
        yield executor


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "exec-sweep.toml"
    path.write_text(SWEEP)
    return load_sweep(path)


@pytest.fixture(scope="module")
def serial(sweep, tmp_path_factory):
    """The sweep solved in this process, one case after another: the reference."""
    store = ResultStore(tmp_path_factory.mktemp("serial") / "r.sqlite")
    log = run_experiment(sweep, Options(), store, show_progress=False)
    assert len(log.solved) == 6 and not log.failed
    rows = {r.case_key: r for r in store.rows(with_solution=True)}
    store.close()
    return rows


def _same_results(store: ResultStore, serial: dict) -> dict:
    rows = {r.case_key: r for r in store.rows(with_solution=True)}
    assert rows.keys() == serial.keys() and len(store.rows()) == len(serial)  # every case once
    for key, row in rows.items():
        ref = serial[key]
        assert row.ok, row.error
        assert row.throughput_mbit == ref.throughput_mbit
        for name in ("q", "tau", "Pu", "Ps"):
            assert np.array_equal(getattr(row.solution, name), getattr(ref.solution, name))
    return rows


def test_cases_and_outcomes_pickle_for_the_workers(sweep):
    case = build_cases(sweep, Options())[0]
    back = pickle.loads(pickle.dumps(case))
    assert back == case and back.key == case.key and back.scenario() == case.scenario()
    outcome = run_task((case,))[0]
    again = pickle.loads(pickle.dumps(outcome))
    assert isinstance(again, CaseOutcome) and again.values == outcome.values
    assert np.array_equal(again.solution.q, outcome.solution.q)


def test_jobs_2_stores_the_same_results_as_serial(sweep, serial, tmp_path, capsys):
    path = tmp_path / "r.sqlite"
    assert main(["bench", "sweep", sweep.path, "--jobs", "2", "--results", str(path)]) == 0
    assert "6 cases: 6 solved" in capsys.readouterr().out
    store = ResultStore(path)
    rows = _same_results(store, serial)
    assert store.runs()[-1]["options"]["executor"] == "process pool: 2 spawned processes"
    assert len({r.machine["host"] for r in rows.values()}) == 1
    store.close()


def test_a_local_cluster_stores_the_same_results_as_serial(cluster, sweep, serial, tmp_path):
    assert slots(cluster) == 2
    store = ResultStore(tmp_path / "r.sqlite")
    log = run_experiment(sweep, Options(), store, executor=cluster, show_progress=True)
    assert len(log.solved) == 6 and not log.failed and store.claims() == []
    _same_results(store, serial)
    assert store.runs()[-1]["options"]["executor"] == "Dask LocalCluster: 2 worker processes"
    store.close()


def test_a_worker_killed_mid_case_loses_nothing_and_stores_every_case_once(
    cluster, faults, sweep, serial, tmp_path
):
    faults.MARKER.unlink(missing_ok=True)
    store = ResultStore(tmp_path / "r.sqlite")
    log = run_experiment(
        sweep, Options(), store, executor=cluster, runner=faults.kill_once, show_progress=False
    )
    assert faults.MARKER.exists()  # a worker did die after solving its case, before returning it
    assert sorted(log.solved) == sorted(serial) and not log.failed
    _same_results(store, serial)
    store.close()


def test_a_case_that_keeps_killing_its_worker_is_a_stored_failure_after_the_retries(
    cluster, faults, sweep, tmp_path
):
    store = ResultStore(tmp_path / "r.sqlite")
    log = run_experiment(
        sweep,
        Options(algorithms=("bcd",)),
        store,
        executor=cluster,
        runner=faults.kill_at_T6,
        retries=1,
        show_progress=False,
    )
    rows = {r.params["x"]: r for r in store.rows()}
    assert len(store.rows()) == 2 and len(log.solved) == 1 and log.failed == [rows[6.0].case_key]
    assert rows[4.0].ok and rows[6.0].status == "failed"
    assert rows[6.0].error.startswith(
        "WorkerLost: the worker running this case died 2 times, the last time alone"
    )
    assert "KilledWorker" in rows[6.0].error and store.claims() == []
    store.close()
    cluster.client.wait_for_workers(2, timeout=120)  # the nannies restart the killed workers
    assert slots(cluster) == 2


def test_a_task_function_that_raises_on_its_worker_stores_its_cases_as_failed(
    cluster, faults, sweep, tmp_path
):
    store = ResultStore(tmp_path / "r.sqlite")
    log = run_experiment(sweep, Options(), store, executor=cluster, runner=faults.broken, show_progress=False)
    assert len(log.failed) == 6 and not log.solved
    assert {r.error for r in store.rows()} == {"ImportError: no module named skycache on this worker"}
    store.close()


def test_bcd_runs_its_own_process_pool_inside_a_cluster_worker(cluster, sweep, tmp_path):
    options = Options(algorithms=("bcd",), config={"bcd": {"workers": 2}}, T_values=(4.0,))
    daemonic = cluster.client.run(lambda: __import__("multiprocessing").current_process().daemon)
    assert set(daemonic.values()) == {False}
    here, there = ResultStore(tmp_path / "here.sqlite"), ResultStore(tmp_path / "there.sqlite")
    run_experiment(sweep, options, here, show_progress=False)
    log = run_experiment(sweep, options, there, executor=cluster, show_progress=False)
    assert len(log.solved) == 1
    ref = {r.case_key: r for r in here.rows()}
    for row in there.rows():
        assert row.ok and row.info["workers"] == 2  # two UAV processes under the worker process
        # BCD with a pool agrees with itself only to ~1e-8 from run to run (serially too): which process
        # solves which UAV varies
        assert row.throughput_mbit == pytest.approx(ref[row.case_key].throughput_mbit, rel=1e-6)
    here.close()
    there.close()


def _outcome_in_a_daemonic_process(case, queue):
    queue.put(run_task((case,))[0].values)


def test_in_a_daemonic_worker_a_bcd_case_with_a_pool_is_a_clear_failure(sweep):
    import multiprocessing

    case = build_cases(sweep, Options(algorithms=("bcd",), config={"bcd": {"workers": 2}}))[0]
    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_outcome_in_a_daemonic_process, args=(case, queue), daemon=True)
    proc.start()
    values = queue.get(timeout=300)
    proc.join()
    assert values["status"] == "failed" and values["error"].startswith(
        "ExecutorError: this worker process is daemonic and cannot start the BCD process pool (option workers = 2)"
    )


def test_gpu_tasks_need_a_gpu_worker_and_cluster_worker_starts_one_per_gpu(cluster):
    with pytest.raises(ExecutorError, match="needs a Dask worker with the resource GPU=1"):
        cluster.submit(os.getpid, gpu=True)
    address = cluster.client.scheduler.address
    cmd = subprocess.Popen([sys.executable, "-m", "skycache", "cluster", "worker", address, "--gpus", "0"])
    try:
        deadline = time.monotonic() + 120
        while not cluster.gpu_workers() and time.monotonic() < deadline:
            time.sleep(0.2)
        (gpu_worker,) = cluster.gpu_workers()
        env = cluster.submit(lambda: os.environ.get("CUDA_VISIBLE_DEVICES"), gpu=True).result(timeout=60)
        daemon = cluster.client.run(
            lambda: __import__("multiprocessing").current_process().daemon, workers=[gpu_worker]
        )
        assert env == "0" and daemon == {gpu_worker: False}
    finally:
        cmd.send_signal(signal.SIGTERM)
        assert cmd.wait(timeout=60) == 0
    deadline = time.monotonic() + 60
    while cluster.gpu_workers() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not cluster.gpu_workers()


def test_lost_worker_errors_are_told_apart_from_failures():
    from concurrent.futures import CancelledError
    from concurrent.futures.process import BrokenProcessPool

    from distributed import KilledWorker

    assert all(lost_worker(e) for e in (BrokenProcessPool("x"), CancelledError(), KilledWorker("k", "w", 0)))
    assert not any(lost_worker(e) for e in (RuntimeError("x"), ValueError("y")))


def test_any_concurrent_futures_executor_is_accepted(sweep, serial, tmp_path):
    store = ResultStore(tmp_path / "r.sqlite")
    with ThreadPoolExecutor(2) as pool:
        log = run_experiment(sweep, Options(algorithms=("ga",)), store, executor=pool, show_progress=False)
    rows = {r.case_key: r for r in store.rows()}
    assert len(log.solved) == len(rows) == 4 and all(
        rows[k].throughput_mbit == serial[k].throughput_mbit for k in rows
    )
    assert store.runs()[-1]["options"]["executor"] == "ThreadPoolExecutor"
    store.close()


def test_an_executor_runs_tasks_side_by_side(sweep, serial, tmp_path):
    """The window fills: a second task starts while the first runs (the first waits for it to start;
    a driver that ran one task at a time would fail the first after the guard's timeout)."""
    second, lock, started = threading.Event(), threading.Lock(), []

    def runner(task, progress=None):
        with lock:
            started.append(task)
            if len(started) >= 2:
                second.set()
        if not second.wait(timeout=120):
            raise RuntimeError("no second task started while the first ran")
        return run_task(task, progress)

    store = ResultStore(tmp_path / "r.sqlite")
    with ThreadPoolExecutor(2) as pool:
        log = run_experiment(
            sweep, Options(algorithms=("ga",)), store, executor=pool, runner=runner, show_progress=False
        )
    rows = {r.case_key: r for r in store.rows()}
    assert not log.failed and len(log.solved) == len(rows) == 4 and len(started) == 4
    assert all(rows[k].throughput_mbit == serial[k].throughput_mbit for k in rows)
    store.close()


@pytest.mark.parametrize(
    ("argv", "env", "message"),
    [
        (["--jobs", "0"], None, "--jobs must be an integer >= 1 (worker processes), got 0"),
        (["--cluster", "local:0"], None, "--cluster local:N needs a worker count N >= 1, got 'local:0'"),
        (
            ["--cluster", "somewhere"],
            None,
            "--cluster must be local:N or a scheduler address tcp://HOST:PORT",
        ),
        ([], "local:x", "--cluster local:N needs a worker count N >= 1, got 'local:x'"),
        (["--retries", "-1"], None, "--retries must be an integer >= 0, got -1"),
    ],
)
def test_bad_executor_options_are_one_line_and_leave_no_file(
    sweep, tmp_path, capsys, monkeypatch, argv, env, message
):
    if env is not None:
        monkeypatch.setenv("SKYCACHE_CLUSTER", env)
    path = tmp_path / "r.sqlite"
    assert main(["bench", "sweep", sweep.path, "--results", str(path), "--quiet", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and not path.exists()


def test_jobs_and_cluster_exclude_each_other():
    with pytest.raises(SystemExit):
        main(["bench", "gpu-table", "--jobs", "2", "--cluster", "local:2"])
    with pytest.raises(ExecutorError, match="not both"), make_executor(jobs=2, cluster="local:2"):
        pass


def test_the_dask_adapter_is_an_executor(cluster):
    assert isinstance(cluster, DaskExecutor)
    futures = [cluster.submit(pow, 2, k) for k in range(5)]
    assert [f.result(timeout=60) for f in futures] == [1, 2, 4, 8, 16]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--gpus", "0,x"], "--gpus must be distinct GPU indices separated by commas (e.g. 0,1), got '0,x'"),
        (["--gpus", "1,1"], "--gpus must be distinct GPU indices"),
        (["--cpus", "-1"], "--cpus must be an integer >= 0, got -1"),
        ([], "give --gpus IDS and/or --cpus N: no worker to start"),
    ],
)
def test_cluster_worker_options_are_checked_before_anything_starts(argv, message, capsys):
    assert main(["cluster", "worker", "tcp://127.0.0.1:1", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
