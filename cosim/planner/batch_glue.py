"""The batch fleet's per-step glue on the fast path (issue 29 item 3): the same objects, fewer Python calls.

:class:`cosim.planner.mpc_fleet.BatchFleet` (``fast_glue``, the default) and
:meth:`cosim.planner.mpc.MPCController.prepare` (with its C kernels loaded, ``MPCController.fast_glue``)
run these; with either flag off the reference code runs, as it was before. Each function repeats its
reference operation for operation, so every command, plan and parameter vector is bit-identical
(tests/test_batch_glue.py compares both on real closed-loop steps of the arterial at 50 %):

- :func:`rolling_green`: :func:`cosim.planner.mpc_traffic.rolling_green` with each
  ``dataclasses.replace`` (~6 us: the generated ``__init__`` with every field through keyword
  arguments) done as a copy of the frozen object's field dict (:func:`replaced`, ~0.5 us);
- :func:`batch_views`: what :meth:`~cosim.planner.mpc.MPCController.finish` computes per vehicle from
  its solution (whether every value is finite, the positions and speeds as views, the absolute
  positions of the plan), computed once over the batch's (K, n_w) solutions;
- :func:`finish_solved`: ``MPCController.finish`` for a converged, finite solution, with those views;
- :func:`shift_index`: the gather that shifts a stored plan's speeds to the step's labels
  (``MPCController._shifted_speeds``).

Cost (arterial at 50 %, 1,986 real calls of 100-130 s, one process, best of 7): the rolling green
7.7 -> 2.8 us a call (22 -> 7.7 us where it changes the windows, a third of the calls); finish of a
converged vehicle 23.4 -> 14.6 us plus 0.3 us of :func:`batch_views`; the shifted speeds ~3.4 ->
0.6 us. Whole controller (``bench.cpu_split``, first 200 s, best of 3 interleaved, shared machine at
load 15-20): 0.346 -> 0.323 ms per connected vehicle-step, finish 0.036 -> 0.026 ms.

Units as in :mod:`cosim.planner.mpc`: positions [m], speeds [m/s], times [s].
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cosim.sim.observation import GreenWindow, LightSpat, Observation, SignalView, frozen_new
from cosim.planner import mpc_glue
from cosim.planner.mpc_problem import NU, NX
from cosim.planner.mpc_traffic import ROLLING_GREEN_S, is_actuated

_EPS = 1e-9             # mpc_traffic's tolerance on times [s] (tests/test_batch_glue.py checks they agree)
_new = object.__new__


def _copyable(cls) -> bool:
    """A frozen dataclass whose instances hold exactly their fields in ``__dict__`` and whose
    ``__init__`` only stores them (no ``__post_init__``, no slots, every field in ``__init__``)."""
    return (dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen and not hasattr(cls, "__post_init__")
            and not hasattr(cls, "__slots__") and all(f.init for f in dataclasses.fields(cls)))


_COPYABLE = frozenset(c for c in (Observation, LightSpat, SignalView) if _copyable(c))


def replaced(obj, **changes):
    """``dataclasses.replace(obj, **changes)`` for an :class:`Observation`, :class:`LightSpat` or
    :class:`SignalView` (frozen, no ``__post_init__``): a new object of the class with the old one's
    fields and ``changes``, without the generated ``__init__`` (the same object: equal, hashed and
    printed alike, still frozen); any other class goes through ``dataclasses.replace``."""
    cls = obj.__class__
    if cls not in _COPYABLE:
        return dataclasses.replace(obj, **changes)
    new = _new(cls)
    d = new.__dict__
    d.update(obj.__dict__)
    d.update(changes)
    return new


def rolling_green(obs: Observation) -> Observation:
    """:func:`cosim.planner.mpc_traffic.rolling_green` (rule 5: an open green the SPaT no longer lists,
    or an actuated one forecast to end within ``ROLLING_GREEN_S``, lasts that long), the same
    comparisons in the same order, with plain loops for its two generator expressions and
    :func:`replaced` for ``dataclasses.replace``."""
    sig, lights = obs.signal, obs.lights_ahead
    if sig is None or sig.state != "g" or not lights:
        return obs
    t = obs.time_s
    first = lights[0]
    wins = first.green_windows
    te = t + _EPS
    now = None
    for w in wins:
        if w.start_s <= te < w.end_s:
            now = w
            break
    actuated = is_actuated(first)
    end = max(t + ROLLING_GREEN_S, first.max_end_s) if actuated else t + ROLLING_GREEN_S
    if now is not None and (not actuated or now.end_s >= end - _EPS):
        return obs
    start = now.start_s if now is not None else t - obs.step_s
    later = tuple([w for w in wins if w.start_s > te])
    if later and later[0].start_s <= end + _EPS:          # the next listed green follows on: merge
        end, later = max(end, later[0].end_s), later[1:]
    new = (frozen_new(GreenWindow, start, end),) + later
    lights = (replaced(first, green_windows=new),) + tuple(lights[1:])
    return replaced(obs, lights_ahead=lights, signal=replaced(sig, green_windows=new))


def batch_views(W: np.ndarray, n: int, positions_m) -> tuple[list, np.ndarray, np.ndarray, np.ndarray]:
    """Of the batch's solutions ``W`` (K, n_w; rows of NU controls then s, v per stage) and the
    vehicles' positions now [m]: (whether each row is finite (K bools), s (K, n) [m, relative to now]
    and v (K, n) [m/s] as views of ``W`` (row i: ``Layout.split(W[i])``'s s and v), the plan's absolute
    positions (K, n) [m], row i = positions_m[i] + s[i])."""
    K = W.shape[0]
    blk = W.reshape(K, n, NU + NX)
    S, V = blk[:, :, NU], blk[:, :, NU + 1]
    X = np.asarray(positions_m, dtype=float)[:, None] + S
    return np.isfinite(W).all(axis=1).tolist(), S, V, X


def finish_solved(ctl, obs: Observation, ref, lead, w: np.ndarray, s: np.ndarray, v: np.ndarray,
                  x: np.ndarray, status: str, iters: int, solve_ms: float):
    """``ctl.finish(obs, ref, lead, w, status, iters, True, solve_ms)`` for a converged solution ``w``
    whose values are all finite, given its views ``s``, ``v`` and the plan's absolute positions ``x``
    (:func:`batch_views`): the same checks, state and command. A first move that fails (or raises in)
    the safety check, and a controller without its C kernels, go to ``ctl.finish`` itself."""
    if ctl.lib is None:
        return ctl.finish(obs, ref, lead, w, status, iters, True, solve_ms)
    try:
        safe = ctl._first_move_safe(obs, ref, lead, float(v[0]))
    except Exception:
        safe = False
    if not safe:                                          # the fallback, as finish decides it
        return ctl.finish(obs, ref, lead, w, status, iters, True, solve_ms)
    ctl.solves += 1
    s_net, v_net, clipped = ctl.clip_to_net(obs, s, v)   # SUMO's net (mpc_traffic.net_clip): IDM, the turn
    if clipped:
        v, status = v_net, f"{status}|{clipped}"
        x = obs.position_m + s_net
    ctl.w_prev = w
    ctl.plan_t0, ctl.plan_x, ctl.plan_v = obs.time_s, x, v
    return ctl._command(float(v[0]), mpc_glue.solve_info(status, True, iters, solve_ms), ref)


_SHIFT_INDEX: dict[tuple[int, int], np.ndarray] = {}


def shift_index(n: int, shift: int) -> np.ndarray:
    """Indices k + shift of an n-stage plan for k = 0..n-1, the stages past its end at its last one
    (its speed held): ``plan_v[shift_index(n, shift)]`` is ``MPCController._shifted_speeds``' two slice
    copies in one gather (read-only, shared)."""
    idx = _SHIFT_INDEX.get((n, shift))
    if idx is None:
        idx = _SHIFT_INDEX[(n, shift)] = np.minimum(np.arange(shift, shift + n), n - 1)
        idx.flags.writeable = False
    return idx
