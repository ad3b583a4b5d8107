"""The one local process pool of `cosim scenario` and of sweeps (:mod:`cosim.commands.scenario_pool`,
:mod:`cosim.sweep.execute`).

libsumo allows one simulation per process, so each worker runs one task at a time. Workers live for
the whole pool and are fed over a pipe: a task is a module-level function and its arguments (pickled
by reference), its result goes back pickled. Where workers come from is the caller's choice of
``multiprocessing`` context: `cosim scenario` forks them from its own process (they inherit what the
process holds, e.g. a controller row a program added to :data:`cosim.controllers.CONTROLLERS`), sweeps
fork them from a ``forkserver`` that imported the runner once.

Failures are data: a task that raises comes back as ``(task, False, "Type: message")``, and a worker
that dies (a crash inside SUMO or a solver) gives ``(task, False, "worker process died (exit code
N)")`` for the task it held and is replaced while tasks wait. Ctrl-C (:mod:`cosim.interrupts`): each
worker records SIGINT while idle and raises it inside a task (the run removes its temporary folder);
when the pool's ``with`` block ends with an exception, every worker is interrupted and waited for (2 s,
then terminated), so the command exits at once and leaves nothing half-written.

Usage::

    with WorkerPool(context, workers) as pool:
        for t in tasks:
            pool.submit(t)
        pool.start()                       # fork the workers (before any thread of the caller starts)
        for task, ok, value in pool.results():
            ...                            # pool.submit(follow_up) is allowed here
"""

from __future__ import annotations

import os
import time
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable, Iterator

STOP_WAIT_S = 2.0          # an interrupted worker gets this long to clean up and exit [s]


@dataclass(frozen=True)
class Task:
    """``fn(*args)`` in a worker; ``key`` identifies it to the caller. ``fn`` is a module-level function
    or its name ``"package.module:function"`` (imported in the worker, so that the caller need not)."""

    key: Any
    fn: Callable | str
    args: tuple = ()

    def function(self) -> Callable:
        if not isinstance(self.fn, str):
            return self.fn
        import importlib

        module, _, name = self.fn.partition(":")
        return getattr(importlib.import_module(module), name)


SOLVER_THREADS_ENV = "COSIM_SOLVER_THREADS"   # cosim.planner.mpc_batch_c.THREADS_ENV


def solver_threads_per_worker(workers: int) -> int:
    """Threads each worker's batched MPC solve may use: the usable cores shared by the workers, at least
    1 (a pool with a worker per core leaves none to spare: two solver threads per worker on a full
    machine only wait for each other, docs/planner_cost.md)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, cores // max(1, workers))


def worker_main(conn, solver_threads: int = 1) -> None:
    """A worker: run the tasks received over ``conn`` one at a time and send ``(ok, value)`` back; stop
    on ``None``, at end of file, on SIGINT or when the parent is gone. Its solver threads are
    ``solver_threads`` unless the user set ``$COSIM_SOLVER_THREADS``."""
    import multiprocessing as mp

    os.environ.setdefault(SOLVER_THREADS_ENV, str(solver_threads))

    from cosim import interrupts

    interrupts.install_for_worker()
    parent = mp.parent_process()
    try:
        while True:
            if interrupts.requested():
                return
            if not conn.poll(0.2):
                if parent is not None and not parent.is_alive():
                    return
                continue
            task = conn.recv()
            if task is None:
                return
            try:
                msg = (True, interrupts.task(lambda: task.function()(*task.args)))
            except Exception as exc:  # noqa: BLE001 - a failing task is data for the caller
                msg = (False, f"{type(exc).__name__}: {exc}")
            conn.send(msg)
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        return


class WorkerPool:
    """Up to ``workers`` processes of ``context`` (module doc)."""

    def __init__(self, context, workers: int):
        self.ctx, self.workers = context, max(1, int(workers))
        self.queue: deque[Task] = deque()
        self.live: dict[Any, list] = {}          # parent end of the pipe -> [process, task or None]
        self.started = False

    # ---- feeding --------------------------------------------------------------------------------
    def submit(self, task: Task) -> None:
        """Queue ``task``; an idle worker gets it at once (a new one is forked if there is room)."""
        self.queue.append(task)
        if not self.started:
            return
        idle = next((c for c, (_, t) in self.live.items() if t is None), None)
        if idle is not None:
            self._feed(idle)
        elif len(self.live) < self.workers:
            self._spawn()

    def start(self) -> None:
        """Fork min(workers, queued tasks) workers and hand each a task."""
        self.started = True
        for _ in range(min(self.workers, len(self.queue))):
            self._spawn()

    def _spawn(self) -> None:
        parent, child = self.ctx.Pipe()
        proc = self.ctx.Process(target=worker_main, args=(child, solver_threads_per_worker(self.workers)),
                                daemon=True, name="cosim-pool-worker")
        proc.start()
        child.close()
        self.live[parent] = [proc, None]
        self._feed(parent)

    def _feed(self, conn) -> None:
        if not self.queue:
            return
        task = self.queue.popleft()
        try:
            conn.send(task)
            self.live[conn][1] = task
        except OSError:              # the worker just died: its sentinel will tell; the task waits
            self.queue.appendleft(task)

    # ---- harvesting -----------------------------------------------------------------------------
    def results(self) -> Iterator[tuple[Task, bool, Any]]:
        """``(task, ok, value)`` as tasks finish, until none is queued or running."""
        from multiprocessing.connection import wait

        while any(t is not None for _, t in self.live.values()) or self.queue:
            if not self.live:                    # every worker died and tasks wait
                self._spawn()
            sentinels = {proc.sentinel: c for c, (proc, _) in self.live.items()}
            for obj in wait(list(self.live) + list(sentinels)):
                conn = sentinels.get(obj, obj)
                if conn not in self.live:
                    continue
                proc, task = self.live[conn]
                if obj is conn or conn.poll():
                    try:
                        ok, value = conn.recv()
                    except (EOFError, OSError):
                        ok = None                # end of file: the worker is gone
                    if ok is not None:
                        self.live[conn][1] = None
                        self._feed(conn)         # hand out the next task before the caller's work
                        yield task, ok, value
                        continue
                proc.join(timeout=5)
                self.live.pop(conn)
                conn.close()
                if self.queue:
                    self._spawn()
                if task is not None:
                    yield task, False, f"worker process died (exit code {proc.exitcode})"

    # ---- ending ---------------------------------------------------------------------------------
    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            for conn, (proc, _) in list(self.live.items()):
                try:
                    conn.send(None)
                except OSError:
                    pass
            deadline = time.monotonic() + 5.0
        else:                        # interrupted or failed: stop the workers (each run cleans up)
            from cosim.interrupts import interrupt_processes

            self.queue.clear()
            interrupt_processes([proc.pid for proc, _ in self.live.values() if proc.is_alive()])
            deadline = time.monotonic() + STOP_WAIT_S
        for conn, (proc, _) in list(self.live.items()):
            proc.join(timeout=max(0.0, deadline - time.monotonic()))
            if proc.is_alive():
                proc.terminate()
                proc.join(timeout=5)
            conn.close()
        self.live.clear()
