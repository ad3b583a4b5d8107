"""cosim's one process pool (cosim/pool.py) on plain functions: results, a failing task, a dying
worker, follow-up tasks submitted while results come in, and tasks named by "module:function"."""

from __future__ import annotations

import multiprocessing as mp
import os

from cosim.pool import Task, WorkerPool


def square(x: int) -> tuple[int, int]:
    return x * x, os.getpid()


def fail(text: str) -> None:
    raise ValueError(text)


def die(code: int) -> None:
    os._exit(code)


def test_results_failures_a_dead_worker_and_follow_ups():
    got, failed = {}, {}
    with WorkerPool(mp.get_context("fork"), 2) as pool:
        for k in range(6):
            pool.submit(Task(("sq", k), square, (k,)))
        pool.submit(Task("bad", fail, ("no such point",)))
        pool.submit(Task("dead", die, (3,)))
        pool.start()
        for task, ok, value in pool.results():
            if not ok:
                failed[task.key] = value
                continue
            got[task.key] = value
            if task.key[0] == "sq" and task.key[1] < 2:      # follow-ups while results come in
                pool.submit(Task(("again", task.key[1]), square, (10 + task.key[1],)))
    assert {k: v[0] for k, v in got.items()} == {**{("sq", k): k * k for k in range(6)}, ("again", 0): 100,
                                                   ("again", 1): 121}
    assert failed == {"bad": "ValueError: no such point", "dead": "worker process died (exit code 3)"}
    assert len({pid for _, pid in got.values()}) <= 3           # 2 workers, one replaced after the death
    assert not pool.live                                        # every worker stopped


def test_a_task_named_by_module_and_function_runs_in_the_worker():
    with WorkerPool(mp.get_context("fork"), 1) as pool:
        pool.submit(Task("n", "math:factorial", (5,)))
        pool.start()
        assert [(t.key, ok, v) for t, ok, v in pool.results()] == [("n", True, 120)]


def _solver_threads_env():
    return os.environ.get("COSIM_SOLVER_THREADS")


def test_workers_share_the_cores_among_their_solver_threads(monkeypatch):
    from cosim.pool import solver_threads_per_worker

    cores = len(os.sched_getaffinity(0))
    assert solver_threads_per_worker(1) == cores
    assert solver_threads_per_worker(cores) == 1 and solver_threads_per_worker(4 * cores) == 1
    monkeypatch.delenv("COSIM_SOLVER_THREADS", raising=False)
    for workers in (1, 2):
        with WorkerPool(mp.get_context("fork"), workers) as pool:
            pool.submit(Task(workers, _solver_threads_env))
            pool.start()
            got = [value for _task, ok, value in pool.results() if ok]
        assert got == [str(max(1, cores // workers))]
    monkeypatch.setenv("COSIM_SOLVER_THREADS", "3")          # the user's own setting wins
    with WorkerPool(mp.get_context("fork"), 2) as pool:
        pool.submit(Task(0, _solver_threads_env))
        pool.start()
        assert [value for _task, _ok, value in pool.results()] == ["3"]
