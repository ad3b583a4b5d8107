"""The batched interior-point method of :mod:`cosim.planner.mpc_batch` in C (``mpc_batch.c``).

The C file is the numpy method line by line (same rows, same elimination of the auxiliaries, same
Mehrotra steps, dense 20 x 20 Cholesky per vehicle), one vehicle after another inside one ctypes call
per step. The layout's horizon and parameter offsets are prepended as ``#define``s, and the library
is compiled once per machine into the MPC cache folder (:func:`cosim.planner.mpc_cache.cache_root`)
under a name that hashes the generated source and the compiler flags, renamed atomically like the
fatrop libraries, so a code change recompiles and concurrent workers never load half a file.

Each vehicle's limits (v_min, v_max, max decel, max accel) are data of the call, not of the library
or the solver object, so one call serves every vehicle of a step whatever its lane's speed limit.

Threads (issue 29, S7): a call's K vehicles are shared by T threads, the caller's and T - 1 of a
process-wide pool, each running ``mpc_batch_solve_shared`` (ctypes releases the GIL during the call),
which takes the next unsolved vehicle from one atomic counter. Every vehicle's solve reads and writes
only its own rows and keeps its scratch on its thread's stack, so the results are the same doubles as
one thread's. T = :func:`solver_threads`: the cores this process may use (``os.sched_getaffinity``),
at most K // :data:`MIN_CHUNK`, at least 1; ``$COSIM_SOLVER_THREADS`` (or the module attribute
:data:`THREADS`, which wins) caps it, and 1 forces the one-thread call (the bench's reference, tests).
Processes that already fill every core (a sweep with a worker per core) gain nothing from T > 1 and
should set ``COSIM_SOLVER_THREADS=1``.

Speed (issue 29 item 2): the Cholesky runs right-looking on the upper triangle, the forward solve column
by column and the fraction-to-boundary search four lanes at a time without branches, each double from the
same operations in the same order as the row-wise loops (``CBatch(rowwise=True)`` builds those, the
reference of tests/test_batch_speedups.py). The early stop (:func:`early_stop_mps`, off by default) ends a
solve once the commanded first-stage speed has settled; it changes the doubles, within 1e-6 m/s of the
command on recorded runs, 10-12 % fewer iterations, but the arterial at 50 % drifts +1.6 % in travel time
closed-loop (bench/solve_record.py; the helper's notes for docs/planner_cost.md).

Lanes (issue 29 item 1): ``mpc_batch_lanes.c``, compiled after mpc_batch.c into the same library, runs
four vehicles' solves at once, each double of ``solve_one`` a vector of four (one vehicle per lane, the
same operation lane by lane), so one vehicle's latency chains (Cholesky, triangular solves, reverse and
complementarity sums) overlap three others'. A lane whose vehicle stops takes the next one. The doubles,
flags and iterations are those of the one-vehicle solve (tests/test_batch_lanes.py); ~1.9x less CPU per
solve on the 200-vehicle platoon's recorded calls. :data:`CBatch.lanes` = False (or a call of fewer than
:data:`LANES_MIN` vehicles, where empty lanes would cost more than they save) keeps the one-vehicle loop.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from cosim.atomic import build_file
from cosim.planner import mpc_cache
from cosim.planner.mpc_batch import limits_array
from cosim.planner.mpc_problem import Layout

_C_SOURCE = Path(__file__).with_name("mpc_batch.c")
_C_LANES = Path(__file__).with_name("mpc_batch_lanes.c")
_LIBS: dict[tuple, object] = {}

THREADS: int | None = None      # None: $COSIM_SOLVER_THREADS, else the usable cores; 1 forces one thread
THREADS_ENV = "COSIM_SOLVER_THREADS"
MIN_CHUNK = 4                   # vehicles per thread below which a second thread does not pay (measured)
SETTLE_MPS: float | None = None  # None: $COSIM_SOLVER_SETTLE_MPS, else 0 (off); > 0: the early stop [m/s]
SETTLE_ENV = "COSIM_SOLVER_SETTLE_MPS"
LANES_MIN = 4                   # vehicles per call (per thread) from which the four-lane solve pays (measured)
_POOL: dict[str, object] = {}   # "pool", "pid", "size"
_POOL_LOCK = threading.Lock()


def solver_threads(K: int) -> int:
    """Threads for a call of ``K`` vehicles: the usable cores (capped by :data:`THREADS` or
    ``$COSIM_SOLVER_THREADS``), at most ``K // MIN_CHUNK``, at least 1. A bad environment value is one
    clear error naming the variable and the allowed range."""
    cap = THREADS
    if cap is None:
        raw = os.environ.get(THREADS_ENV, "").strip()
        if raw:
            try:
                cap = int(raw)
            except ValueError:
                cap = 0
            if cap < 1:
                raise ValueError(f"${THREADS_ENV} = {raw!r}: must be an integer >= 1")
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    t = cores if cap is None else min(cap, cores)
    return max(1, min(t, K // MIN_CHUNK))


def early_stop_mps() -> float:
    """The early stop of a solve (issue 29 item 2, off by default): stop as converged once the iterate is
    feasible, its mean complementarity is below this and its first-stage speed moved less than this in
    the last iteration [m/s]. :data:`SETTLE_MPS` wins, else ``$COSIM_SOLVER_SETTLE_MPS``, else 0 (off: every
    solve runs to the full tolerance, the doubles of the default). A bad value is one clear error."""
    if SETTLE_MPS is not None:
        return float(SETTLE_MPS)
    raw = os.environ.get(SETTLE_ENV, "").strip()
    if not raw:
        return 0.0
    try:
        val = float(raw)
    except ValueError:
        val = -1.0
    if not 0.0 <= val <= 1e-3:
        raise ValueError(f"${SETTLE_ENV} = {raw!r}: must be a number in [0, 1e-3] m/s (0: off)")
    return val


def _pool(workers: int) -> ThreadPoolExecutor:
    """The process-wide pool of at least ``workers`` threads (rebuilt after a fork: a child has none of
    the parent's threads)."""
    with _POOL_LOCK:
        pool = _POOL.get("pool")
        if pool is None or _POOL["pid"] != os.getpid() or _POOL["size"] < workers:
            pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="cosim-batch")
            _POOL.update(pool=pool, pid=os.getpid(), size=workers)
        return pool


def simd_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> tuple[str, ...]:
    """``-mavx2`` where this CPU has AVX2 (Linux), with ``-ffp-contract=off``: no multiply-add is fused
    and GCC reorders no floating-point sum without -ffast-math, so the solutions are the same doubles as
    the plain build's (checked on 8,000 recorded solves of a 200-vehicle platoon) at ~10 % less CPU.
    The flags are part of the library's name, so a machine without AVX2 sharing the cache folder builds
    and loads its own."""
    try:
        info = cpuinfo.read_text()
    except OSError:
        return ()
    flags = next((ln.split(":", 1)[1].split() for ln in info.splitlines() if ln.startswith("flags")), [])
    return ("-mavx2", "-ffp-contract=off") if "avx2" in flags else ()


CFLAGS = ("-O3", "-fPIC", "-shared") + simd_flags()


def c_source(layout: Layout) -> str:
    """mpc_batch.c and mpc_batch_lanes.c (one unit) with the layout's horizon and parameter offsets prepended
    as #defines."""
    lines = [f"#define N {layout.n}", f"#define NP {layout.n_p}", f"#define NW {layout.n_w}"]
    for name, idx in layout.index.items():
        start = idx.start if isinstance(idx, slice) else idx
        lines.append(f"#define I_{name.upper()} {start}")
    return "\n".join(lines) + "\n" + _C_SOURCE.read_text() + "\n" + _C_LANES.read_text()


ROWWISE_FLAGS = ("-DMPC_ROWWISE",)   # the reference build: the row-wise Cholesky and step loops before issue 29


def library_key(layout: Layout, extra: tuple[str, ...] = ()) -> str:
    return hashlib.sha256((c_source(layout) + " ".join(CFLAGS + extra)).encode()).hexdigest()[:16]


def compile_library(layout: Layout, cache_dir: str = "", extra: tuple[str, ...] = ()) -> tuple[Path, float]:
    """Compile (or find in the cache) the C solver for this layout (``extra``: flags added to
    :data:`CFLAGS`, part of the name): (library, seconds spent)."""
    folder = mpc_cache.cache_root(cache_dir)
    folder.mkdir(parents=True, exist_ok=True)
    lib = folder / f"mpc_batch_n{layout.n}_{library_key(layout, extra)}.so"
    if lib.is_file():
        return lib, 0.0
    t0 = time.perf_counter()

    def build(tmp: Path) -> Path:
        src = tmp / "mpc_batch.c"
        src.write_text(c_source(layout))
        out = tmp / "lib.so"
        cmd = [mpc_cache.compiler(), *CFLAGS, *extra, str(src), "-o", str(out), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"compiling the batch MPC failed: {' '.join(cmd)}\n{proc.stderr.strip()}")
        return out

    build_file(lib, build)
    return lib, time.perf_counter() - t0


class CBatch:
    """:class:`cosim.planner.mpc_batch.BatchIPM`'s method in C: one ctypes call for all K vehicles of a
    step; same ``solve(P, W0, limits) -> (W, ok, iterations, status)``. The limits given here are the
    default of a ``solve`` called without per-vehicle ``limits``. ``rowwise``: the reference build
    (:data:`ROWWISE_FLAGS`: the Cholesky, its solves and the step-length search as row-wise loops, as
    before issue 29 item 2), the same doubles as the default build (tests/test_batch_speedups.py).
    :attr:`lanes`: the four-lane solve (``mpc_batch_lanes.c``) for calls of at least :data:`LANES_MIN`
    vehicles per thread; False: the one-vehicle loop (the same doubles, tests/test_batch_lanes.py)."""

    lanes = True

    def __init__(self, layout: Layout, vmin_mps: float = float("nan"), vmax_mps: float = float("nan"),
                 decel_mps2: float = float("nan"), accel_mps2: float = float("nan"), tol: float = 1e-7,
                 max_iter: int = 60, cache_dir: str = "", rowwise: bool = False, settle_mps: float | None = None):
        self.lay = layout
        self.limits = (vmin_mps, vmax_mps, decel_mps2, accel_mps2)
        self.settle_mps = early_stop_mps() if settle_mps is None else float(settle_mps)
        self.args = (tol, max_iter)
        extra = ROWWISE_FLAGS if rowwise else ()
        key = (library_key(layout, extra), cache_dir)
        if key not in _LIBS:
            lib, secs = compile_library(layout, cache_dir, extra)
            dll = ctypes.CDLL(str(lib))
            ptr = ctypes.POINTER(ctypes.c_double)
            iptr = ctypes.POINTER(ctypes.c_int)
            dll.mpc_batch_solve.argtypes = [ctypes.c_int, ptr, ptr, ptr, iptr, iptr, ptr, ctypes.c_double,
                                            ctypes.c_int, ctypes.c_double]
            dll.mpc_batch_solve.restype = None
            dll.mpc_batch_solve_shared.argtypes = dll.mpc_batch_solve.argtypes + [iptr]
            dll.mpc_batch_solve_shared.restype = ctypes.c_int
            dll.mpc_batch_solve_lanes.argtypes = dll.mpc_batch_solve.argtypes
            dll.mpc_batch_solve_lanes.restype = None
            dll.mpc_batch_solve_lanes_shared.argtypes = dll.mpc_batch_solve_shared.argtypes
            dll.mpc_batch_solve_lanes_shared.restype = ctypes.c_int
            _LIBS[key] = (dll, {"library": str(lib), "compile_s": secs})
        self.dll, self.info = _LIBS[key]
        self.last_split: tuple[int, ...] = ()     # vehicles each thread solved in the last call (caller's first)

    def solve(self, P: np.ndarray, W0: np.ndarray, limits: np.ndarray | None = None,
              threads: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
        """Decision vectors (K, n_w), success flags, iterations, statuses; ``limits`` (K, 4): each
        vehicle's v_min, v_max [m/s], max decel, max accel [m/s^2] (None: the constructor's for all);
        ``threads``: how many threads share the K solves (None: :func:`solver_threads`; same doubles
        for any count)."""
        P = np.ascontiguousarray(np.atleast_2d(P), dtype=float)
        W0 = np.ascontiguousarray(np.atleast_2d(W0), dtype=float)
        K = P.shape[0]
        lim = limits_array(limits, self.limits, K)
        W = np.empty((K, self.lay.n_w))
        ok = np.zeros(K, dtype=np.intc)
        it = np.zeros(K, dtype=np.intc)
        dp = ctypes.POINTER(ctypes.c_double)
        ip = ctypes.POINTER(ctypes.c_int)
        args = (K, P.ctypes.data_as(dp), W0.ctypes.data_as(dp), W.ctypes.data_as(dp), ok.ctypes.data_as(ip),
                it.ctypes.data_as(ip), lim.ctypes.data_as(dp), *self.args, self.settle_mps)
        T = solver_threads(K) if threads is None else max(1, min(int(threads), K))
        lanes = self.lanes and K >= LANES_MIN * T
        if T == 1:
            (self.dll.mpc_batch_solve_lanes if lanes else self.dll.mpc_batch_solve)(*args)
            self.last_split = (K,)
        else:                                   # T - 1 pool threads and this one take vehicles from one counter
            nxt = ctypes.c_int(0)
            shared = (*args, ctypes.byref(nxt))
            fn = self.dll.mpc_batch_solve_lanes_shared if lanes else self.dll.mpc_batch_solve_shared
            futures = [_pool(T - 1).submit(fn, *shared) for _ in range(T - 1)]
            mine = fn(*shared)
            self.last_split = (mine, *(f.result() for f in futures))
        okb = ok.astype(bool)
        return W, okb, it.astype(int), ["Solve_Succeeded" if o else "Maximum_Iterations_Exceeded" for o in okb]
