"""The executor layer: run_experiment and analyze give identical results on any
concurrent.futures.Executor (serial, local pool, threads, a Dask cluster), and the default local
pool ends its workers when interrupted."""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from planners.experiment import run_experiment
from tests.conftest import DATA
from toolkit.analysis.dataset import analyze
from toolkit.analysis.trial_metrics import trial_metrics
from toolkit.arm.subject import Subject
from toolkit.errors import PlannerError, SynergyInputError
from toolkit.recordings.trial import Trial
from toolkit.runtime.executor import default_workers, forked_workers, local_pool, map_tasks

SUBJECTS = [Subject.from_height(1.62, sex="female", name="A"), Subject.from_height(1.84, name="B")]


def _square(x: int) -> int:
    return x * x


def _sleep_then(x: float) -> float:
    time.sleep(x)
    return x


def assert_same_trials(a: list[Trial], b: list[Trial]) -> None:
    """Every array of every trial equal to the last bit, every label equal."""
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert (x.subject, x.modality, x.target, x.session, x.iteration) == \
            (y.subject, y.modality, y.target, y.session, y.iteration)
        for name in ("t", "hand", "hand_orientation", "elbow_angle", "elbow_velocity", "emg", "enable"):
            u, v = getattr(x, name), getattr(y, name)
            assert (u is None) == (v is None), name
            if u is not None:
                assert u.dtype == v.dtype and np.array_equal(u, v), name
        assert x.trackers.keys() == y.trackers.keys()
        for k in x.trackers:
            for f in ("position", "angles", "angular_velocity"):
                assert np.array_equal(getattr(x.trackers[k], f), getattr(y.trackers[k], f)), (k, f)


@pytest.fixture(scope="module")
def serial_trials() -> list[Trial]:
    return run_experiment(SUBJECTS, "far", "ab,ts,ep", 1, seed=11, processes=1)


def test_results_come_back_in_item_order_whatever_finishes_first():
    with ThreadPoolExecutor(3) as ex:
        assert map_tasks(_sleep_then, [0.05, 0.0, 0.02, 0.0], executor=ex, chunksize=1) == [0.05, 0.0, 0.02, 0.0]
    assert map_tasks(_square, range(50), workers=2, chunksize=7) == [x * x for x in range(50)]


def test_experiment_is_bit_identical_on_a_local_pool_and_on_threads(serial_trials):
    assert_same_trials(serial_trials, run_experiment(SUBJECTS, "far", "ab,ts,ep", 1, seed=11, processes=2))
    with ThreadPoolExecutor(2) as ex:
        assert_same_trials(serial_trials,
                           run_experiment(SUBJECTS, "far", "ab,ts,ep", 1, seed=11, executor=ex))


def _where_and_which(trial: Trial) -> tuple[int, int]:
    return os.getpid(), trial.iteration


def test_many_reaches_of_one_target_spread_over_the_workers(monkeypatch):
    """A task holds at most ITERATIONS_PER_TASK reaches of one subject, modality and target: more
    run on both workers, numbered i_1.. in order, the same trials as in one task."""
    import planners.experiment as experiment

    assert experiment.ITERATIONS_PER_TASK == 30  # the paper's protocol: one task per target, as before
    monkeypatch.setattr(experiment, "ITERATIONS_PER_TASK", 1000)
    whole = run_experiment(SUBJECTS[0], "far", "ts", 12, seed=2, processes=1)
    monkeypatch.setattr(experiment, "ITERATIONS_PER_TASK", 4)
    assert_same_trials(whole, run_experiment(SUBJECTS[0], "far", "ts", 12, seed=2, processes=2))
    got = run_experiment(SUBJECTS[0], "far", "ts", 40, seed=2, processes=2, measure=_where_and_which)
    assert [it for _, it in got] == list(range(1, 41))
    assert len({pid for pid, _ in got}) == 2


def test_a_measure_of_each_trial_comes_back_instead_of_the_trial(serial_trials):
    # what a large sweep keeps: the per-trial metrics, computed where each reach ran
    expected = [trial_metrics(t) for t in serial_trials]
    measured = run_experiment(SUBJECTS, "far", "ab,ts,ep", 1, seed=11, processes=2, measure=trial_metrics)
    assert len(measured) == len(expected)
    for (values, paths), (want, want_paths) in zip(measured, expected, strict=True):
        assert values.keys() == want.keys()
        np.testing.assert_array_equal(list(values.values()), list(want.values()))  # NaN (no flagged sample) == NaN
        assert np.array_equal(paths.hand, want_paths.hand) and np.array_equal(paths.joint, want_paths.joint)
    with pytest.raises(PlannerError, match="measure: expected a function of one Trial, got str"):
        run_experiment(SUBJECTS, "far", "ab", 1, measure="completion_time_s")


def _megabytes(k: int) -> np.ndarray:
    return np.full(2 * 2**20 // 8, float(k))  # 2 MB


@pytest.mark.parametrize("workers", [1, 2])
def test_results_not_kept_are_let_go_after_on_result(workers):
    """keep=False: each result reaches on_result and is not held afterwards (neither in the
    returned list nor by its future), so a sweep's memory does not grow with its results."""
    import tracemalloc

    seen = []
    tracemalloc.start()
    try:
        kept = map_tasks(_megabytes, range(16), workers=workers, chunksize=1,
                         on_result=lambda i, r: seen.append((i, float(r[0]))))
        _, peak_kept = tracemalloc.get_traced_memory()
        del kept
        tracemalloc.reset_peak()
        dropped = map_tasks(_megabytes, range(16), workers=workers, chunksize=1, keep=False,
                            on_result=lambda i, r: seen.append((i, float(r[0]))))
        _, peak_dropped = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert dropped is None
    assert sorted(seen[16:]) == sorted(seen[:16]) == [(k, float(k)) for k in range(16)]
    assert peak_kept > 16 * 2**21  # all 16 results at once
    assert peak_dropped < 6 * 2**21  # a few in flight at a time


def test_a_sink_gets_every_block_and_nothing_is_kept(serial_trials):
    blocks = []
    assert run_experiment(SUBJECTS, "far", "ab,ts,ep", 1, seed=11, processes=2, sink=blocks.append) is None
    got = sorted((t for b in blocks for t in b), key=lambda t: (t.subject, "ab,ts,ep".upper().split(",").index(
        t.modality), t.iteration))
    assert_same_trials(serial_trials, got)
    with pytest.raises(PlannerError, match="sink: expected a function of a list of trials, got list"):
        run_experiment(SUBJECTS, "far", "ab", 1, sink=[])


def test_the_log_of_a_trial_is_formatted_where_it_ran(serial_trials):
    """What synergy simulate asks for: the log text (exactly what write_trial writes) and the
    summary row of each trial, made in the workers."""
    import functools

    from planners.summary import summary_row, trial_log
    from toolkit.recordings.log_writer import format_trial

    by_name = {s.name: s for s in SUBJECTS}
    logs = run_experiment(SUBJECTS, "far", "ab,ts,ep", 1, seed=11, processes=2,
                          measure=functools.partial(trial_log, subjects=by_name))
    for log, trial in zip(logs, serial_trials, strict=True):
        assert (log.subject, log.modality, log.session, log.iteration) == \
            (trial.subject, trial.modality, trial.session, trial.iteration)
        assert log.text == format_trial(trial)
        assert log.summary == summary_row(trial, by_name[trial.subject])


def test_experiment_is_bit_identical_on_a_dask_local_cluster(serial_trials, dask_cluster):
    import distributed

    with distributed.Client(dask_cluster) as client:
        trials = run_experiment(SUBJECTS, "far", "ab,ts,ep", 1, seed=11, executor=client.get_executor())
        (address,) = client.scheduler_info()["workers"]
    assert address.startswith("tcp://127.0.0.1:")
    assert_same_trials(serial_trials, trials)


def test_cli_simulate_on_a_dask_cluster_writes_the_local_runs_logs(tmp_path, capsys, monkeypatch, dask_cluster):
    """--scheduler: the logs are formatted on the cluster's workers and written here, byte for
    byte those of the local run; a local disk error is reported as such, not as the cluster's."""
    import errno

    import toolkit.cli.simulate as simulate_cli
    from toolkit.cli import main

    argv = ["simulate", "--from-height", "1.7", "--name", "D", "--target", "far", "--modality", "ab,ts",
            "--iterations", "2", "--seed", "3"]
    assert main([*argv, "-o", str(tmp_path / "local")]) == 0
    local_text = capsys.readouterr().out
    assert main([*argv, "--scheduler", dask_cluster.scheduler_address, "-o", str(tmp_path / "dask")]) == 0
    dask_text = capsys.readouterr().out

    def full(path, data, force=False):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))
    monkeypatch.setattr(simulate_cli, "write_atomic", full)
    assert main([*argv, "--scheduler", dask_cluster.scheduler_address, "-o", str(tmp_path / "full")]) == 2
    err = capsys.readouterr().err
    assert "no space left on the device" in err and "cluster" not in err, err
    assert dask_text.replace(str(tmp_path / "dask"), "OUT") == local_text.replace(str(tmp_path / "local"), "OUT")
    local = sorted(p.relative_to(tmp_path / "local") for p in (tmp_path / "local").rglob("*") if p.is_file())
    assert len(local) == 5  # userInfo.json and 4 logs
    for rel in local:
        assert (tmp_path / "dask" / rel).read_bytes() == (tmp_path / "local" / rel).read_bytes(), rel


def test_analysis_is_identical_on_any_executor():
    serial = analyze(DATA / "vrproep", workers=1)
    with ThreadPoolExecutor(2) as ex:
        threaded = analyze(DATA / "vrproep", executor=ex)
    assert serial.trials.equals(threaded.trials)
    assert serial.summary.equals(threaded.summary)


def test_analysis_is_identical_on_a_dask_local_cluster(dask_cluster):
    """The batches of logs (``read_trials`` in the worker) travel to a Dask worker and back."""
    import distributed

    serial = analyze(DATA / "vrproep", workers=1)
    with distributed.Client(dask_cluster) as client:
        remote = analyze(DATA / "vrproep", executor=client.get_executor())
    assert serial.trials.equals(remote.trials)
    assert serial.summary.equals(remote.summary)


def test_wrong_executor_or_worker_count_is_refused():
    with pytest.raises(PlannerError, match="executor: expected a concurrent.futures.Executor"):
        run_experiment(SUBJECTS[0], "far", "ts", 1, executor="dask")
    with pytest.raises(SynergyInputError, match="workers: expected an integer >= 1, got 0"):
        analyze(DATA / "vrproep", workers=0)
    with pytest.raises(SynergyInputError, match="executor: expected"):
        analyze(DATA / "vrproep", executor=4)


def test_interrupted_local_pool_ends_its_workers_at_once(monkeypatch):
    import toolkit.runtime.executor as executor_module

    pools, workers = [], []
    monkeypatch.setattr(executor_module, "local_pool", lambda n: pools.append(local_pool(n)) or pools[-1])

    def interrupt():
        workers.extend(pools[0]._processes.values())  # the live workers, then Ctrl-C
        os.kill(os.getpid(), signal.SIGINT)

    timer = threading.Timer(1.5, interrupt)
    start = time.perf_counter()
    timer.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            map_tasks(_sleep_then, [4.0] * 6, workers=2, chunksize=1)
    finally:
        timer.cancel()
    assert time.perf_counter() - start < 3.0  # not the 12 s the queued sleeps take
    assert len(workers) == 2 and not any(p.is_alive() for p in workers)


@pytest.mark.parametrize("method, expected", [("fork", 3), ("spawn", 1), ("forkserver", 1)])
def test_work_for_forked_processes_stays_here_when_processes_are_not_forked(monkeypatch, method, expected):
    # statistics and figures in a spawned process would first import their libraries again
    monkeypatch.setattr(multiprocessing, "get_start_method", lambda *a, **k: method)
    assert forked_workers(3) == expected
    assert forked_workers() == (default_workers() if method == "fork" else 1)


_CTRL_C_AT_FORK: list[bool] = []  # armed by the test below; the fork hook cannot be unregistered
os.register_at_fork(after_in_parent=lambda: _CTRL_C_AT_FORK and signal.raise_signal(signal.SIGINT))


@pytest.mark.skipif(multiprocessing.get_start_method() != "fork", reason="a Ctrl-C during a fork needs a fork")
def test_ctrl_c_while_the_local_pool_forks_is_not_lost():
    # Handled during the fork, the KeyboardInterrupt would be raised inside Python's at-fork
    # callbacks, which print "Exception ignored" and go on: the work would run to its end.
    processes: list[dict] = []  # the pool's own table of its workers (the pool drops it on shutdown)
    import toolkit.runtime.executor as executor_module

    original = executor_module.local_pool

    def pool(n):
        made = original(n)
        processes.append(made._processes)
        return made
    executor_module.local_pool = pool
    _CTRL_C_AT_FORK.append(True)
    try:
        with pytest.raises(KeyboardInterrupt):
            map_tasks(_sleep_then, [0.5] * 8, workers=2, chunksize=1)
    finally:
        _CTRL_C_AT_FORK.clear()
        executor_module.local_pool = original
    assert len(processes[0]) == 2 and not any(p.is_alive() for p in processes[0].values())
