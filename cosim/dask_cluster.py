"""The one way cosim reaches a Dask cluster: sweeps (:mod:`cosim.sweep.execute`) and the IntersectionZoo
bench (:mod:`cosim.zoo.bench`) both submit their tasks through :func:`connect` and :func:`submit_all`.

A cluster is named as users of ``dask.distributed`` name it: a scheduler address (``tcp://HOST:PORT``),
a scheduler file (``dask scheduler --scheduler-file F``, for clusters started by a batch system), or
``"local"``: a ``LocalCluster`` on 127.0.0.1 only, one worker process per core asked for, one thread
each (libsumo allows one simulation per process), no dashboard. Workers of a cluster on several machines
write run folders themselves, so the output folder must be on a shared filesystem there.
"""

from __future__ import annotations

import os
import uuid
from contextlib import contextmanager
from typing import Any, Callable, Iterator


class ClusterError(Exception):
    """The cluster could not be reached (one line, naming it)."""


def local_cluster(n_workers: int):
    """A ``LocalCluster`` on loopback only: processes, one thread each (one SUMO per process), no dashboard."""
    from dask.distributed import LocalCluster

    return LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                        dashboard_address=None)


@contextmanager
def connect(scheduler: str | None, scheduler_file: str | None, workers: int | None) -> Iterator[Any]:
    """A ``dask.distributed.Client`` for ``scheduler`` (an address or ``"local"``, then ``workers``
    processes, default one per core) or ``scheduler_file``; closed (and the local cluster with it) on
    exit. :class:`ClusterError` if it cannot be reached within 10 s."""
    from dask.distributed import Client

    cluster = None
    try:
        if scheduler_file:
            client = Client(scheduler_file=scheduler_file, timeout="10s")
        elif scheduler == "local":
            cluster = local_cluster(workers or os.cpu_count() or 1)
            client = Client(cluster)
        else:
            client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError, ValueError) as exc:
        if cluster is not None:
            cluster.close()
        raise ClusterError(f"cannot reach the Dask scheduler {scheduler_file or scheduler}: {exc}") from None
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def worker_warnings(client) -> tuple[int, list[str]]:
    """(worker processes, warnings) of the cluster now: none, or workers with more than one thread (their
    tasks run one at a time anyway)."""
    info = client.scheduler_info()["workers"]
    out = [] if info else ["the Dask cluster had no workers at the start; tasks wait for workers"]
    for addr, w in info.items():
        if int(w.get("nthreads", 1)) > 1:
            out.append(f"Dask worker {addr} has {w['nthreads']} threads: its tasks run one at a time "
                       f"(libsumo: one simulation per process); start workers with --nthreads 1")
    return len(info), out


def submit_all(client, fn: Callable, tasks: dict[str, Any], on_done: Callable[[str, bool, Any], None],
               prefix: str = "cosim") -> None:
    """Run ``fn(task)`` for every ``name: task`` of ``tasks`` on the cluster; ``on_done(name, ok, value)``
    as each finishes (``value``: the result, or ``"Type: message"`` of what it raised). ``fn`` is a
    module-level function (sent by reference). Tasks still queued when this returns by an exception
    (Ctrl-C, a failing ``on_done``) are cancelled."""
    from dask.distributed import as_completed

    tag = uuid.uuid4().hex[:8]
    futures = {client.submit(fn, task, key=f"{prefix}-{name}-{tag}", pure=False): name
               for name, task in tasks.items()}
    try:
        for fut in as_completed(list(futures)):
            name = futures.pop(fut)
            if fut.status == "finished":
                ok, value = True, fut.result()
            else:
                exc = fut.exception()
                ok, value = False, f"{type(exc).__name__}: {' '.join(str(exc).split())}"
            fut.release()
            on_done(name, ok, value)
    finally:
        if futures:
            client.cancel(list(futures))
