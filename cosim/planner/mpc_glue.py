"""The MPC's per-vehicle glue on the fast path (issue 29 item 3): the same doubles, fewer Python calls.

:class:`cosim.planner.mpc.MPCController` runs these when its C kernels are loaded
(``MPCController.fast_glue``, the default); with ``fast_glue = False`` it runs its own methods, the
reference implementation as issue 28 left them (``bench.bench_scaling.python_reference``). Each
function here repeats its reference method operation for operation, on the same numpy arrays in the
same order, so every parameter vector, warm start and command is bit-identical
(tests/test_reference_fast.py compares both paths on recorded closed-loop steps):

- :func:`warm_start`: ``MPCController._warm_start``, the shifted decision vector written as one
  block copy of the (N, NU + NX) rows plus the two corrected columns, no ``Layout.split``;
- :func:`safe_speed`: ``MPCController._safe_speed`` inlined (no closure built per call);
- :func:`command`: ``MPCController._command`` with the ``Command`` and ``SolveInfo`` built by
  :func:`cosim.sim.observation.frozen_new` and the plan's gates taken from the planner's cache
  (:meth:`cosim.planner.mpc_reference_fast.FastPlanner.plan_gates`).

Units as in :mod:`cosim.planner.mpc`: positions [m], speeds [m/s], times [s].
"""

from __future__ import annotations

import math

import numpy as np

from cosim.sim.observation import Command, SolveInfo, frozen_new
from cosim.planner.mpc_problem import NU

CHECK_TOL_M = 0.05       # slack of the first-move safety check [m] (mpc.CHECK_TOL_M)


def warm_start(ctl, obs) -> np.ndarray:
    """``MPCController._warm_start``: the previous decision vector shifted by one stage and re-based on
    the current position (rows of NU controls then s, v), else the constant-speed start."""
    n = ctl.n
    if ctl.w_prev is not None and ctl.plan_t0 is not None and \
            abs(obs.time_s - ctl.plan_t0 - ctl.dt) < 1e-6 and ctl.plan_x is not None:
        prev = ctl.w_prev.reshape(n, NU + 2)
        blk = np.empty((n, NU + 2))
        blk[:-1] = prev[1:]                       # u, s, v of stages 2..N into 1..N-1
        blk[-1] = prev[-1]
        s_new = blk[:, NU]
        s_new[:-1] = ctl.plan_x[1:] - obs.position_m
        s_new[-1] = s_new[-2] + blk[-1, NU + 1] * ctl.dt
        blk[-1, 0] = 0.0
        return blk.reshape(-1)
    v0 = min(max(obs.speed_mps, ctl.vmin), ctl.vmax)
    blk = np.zeros((n, NU + 2))
    blk[:, NU] = v0 * ctl.dt * np.arange(1, n + 1)
    blk[:, NU + 1] = v0
    return blk.reshape(-1)


def _largest(headway: float, room: float, b: float, c: float) -> float:
    """``MPCController._safe_speed``'s ``solve``: the largest v with headway v + D(v) <= room [m/s]."""
    if room < 0.0:
        return 0.0
    if headway * c > room:
        return room / headway
    q = (b * headway - c) ** 2 - c * c + 2.0 * b * room
    return max(-(b * headway - c) + math.sqrt(q), 0.0)


def safe_speed(ctl, obs, ref, lead, gap_tol_m: float = CHECK_TOL_M) -> float:
    """``MPCController._safe_speed``: the largest next speed that passes the braking condition and
    SUMO's red-light check [m/s]."""
    b, dt = ctl.decel, ctl.dt
    c = 0.5 * b * dt
    cap = ctl.vmax
    if lead is not None and ctl.cfg.sumo_follow_check:
        gap, brake_l = lead
        room = gap - ctl.s0_m + brake_l + gap_tol_m
        cap = min(cap, _largest(float(ctl.p[ctl.ix["tau"]]), room, b, c))
    if ref is not None:
        env = ref.stop_env
        if env[0] > 0:
            ub0 = ref.stop_ub[0]
            if math.isfinite(ub0):
                room = ub0 - obs.position_m + CHECK_TOL_M
                cap = min(cap, _largest(dt, room, b, c))
    return cap


def command(ctl, v1: float, info: SolveInfo, ref, mode: int | None = None) -> Command:
    """``MPCController._command``: the clamped speed, the stored plan and the reference's gates."""
    lo = max(ctl.vmin, 0.0)
    v1 = min(max(v1, lo), ctl.vmax)
    if ref is not None:
        target, window = ref.target_mps, ref.window_mps
        pg = getattr(ctl.planner, "plan_gates", None)
        gates = pg(ref.gates) if pg is not None else None
        if gates is None:
            gates = tuple((g.stop_line_m, g.number, g.lo_s) for g in ref.gates)
    else:
        target = window = None
        gates = ()
    return frozen_new(Command, v1, tuple(ctl.plan_x.tolist()), tuple(ctl.plan_v.tolist()), gates, info, target,
                      window, ctl.mode if mode is None else mode)


def solve_info(status: str, success: bool, iterations: int, solve_ms: float, fallback: str = "") -> SolveInfo:
    """``SolveInfo(...)`` without the generated ``__init__`` (the same object)."""
    return frozen_new(SolveInfo, status, success, iterations, solve_ms, fallback)
