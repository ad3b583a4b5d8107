"""The engine's on/off state: a start cost in grams and optional minimum on/off times.

Every strategy (DP, ``rl``, MPC-EMS, the rule) and the rollout share this finite-state machine, so the
DP stays the optimum of the same problem. Engine on means throttle th > 0 (th = 0 is engine off and
declutched, :mod:`cosim.energy.powertrain`). A *mode* is (on/off, steps held in that state, saturated):
  * off modes 0..n_off-1: engine off for 1..n_off steps (the last one: n_off or more),
  * on modes n_off..n_off+n_on-1: engine on for 1..n_on steps,
with n_on = max(1, min_on_steps) and n_off = max(1, min_off_steps). Switching on from an off mode held
for fewer than ``min_off_steps`` steps is forbidden (``next_on`` = -1), and switching off from an on mode
held for fewer than ``min_on_steps`` likewise. A forbidden switch *yields* when the other branch has no
feasible action at that step (the engine cannot run below ~1.8 m/s; the motor alone cannot cover a
demand): the minimum times are comfort rules, not physics. With no minimum times there are two modes,
off (0) and on (1). The run starts engine off, free to start (the saturated off mode).

Each off -> on switch costs ``start_g`` grams of fuel, added to the strategy's cost and to its fuel
account. ``EngineModes.stateless()`` (one mode, no cost) is the paper's problem: used by ``rl_paper``,
whose state is the paper's (SOC, demand) only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from cosim.energy.settings import EnergyConfig


@dataclass(frozen=True, eq=False)
class EngineModes:
    start_g: float            # fuel of one start [g]
    on: np.ndarray            # (M,) engine on in this mode
    next_on: np.ndarray       # (M,) mode after an engine-on action (th > 0); -1 = forbidden (minimum off time)
    next_off: np.ndarray      # (M,) mode after th = 0; -1 = forbidden (minimum on time)
    yield_on: np.ndarray      # (M,) mode after a forced (yielding) engine-on action
    yield_off: np.ndarray     # (M,) mode after a forced th = 0
    initial: int              # mode at the first step
    min_on_steps: int = 0
    min_off_steps: int = 0

    @classmethod
    def build(cls, start_g: float, min_on_steps: int = 0, min_off_steps: int = 0) -> "EngineModes":
        n_off, n_on = max(1, int(min_off_steps)), max(1, int(min_on_steps))
        m = n_off + n_on
        on = np.arange(m) >= n_off
        next_on = np.empty(m, dtype=np.int64)
        next_off = np.empty(m, dtype=np.int64)
        for i in range(n_off):                       # off, held i + 1 steps
            next_off[i] = min(i + 1, n_off - 1)
            next_on[i] = n_off if i + 1 >= min_off_steps else -1
        for i in range(n_on):                        # on, held i + 1 steps
            next_on[n_off + i] = n_off + min(i + 1, n_on - 1)
            next_off[n_off + i] = 0 if i + 1 >= min_on_steps else -1
        yield_on = np.where(next_on >= 0, next_on, n_off)
        yield_off = np.where(next_off >= 0, next_off, 0)
        return cls(float(start_g), on, next_on, next_off, yield_on, yield_off, n_off - 1,
                   int(min_on_steps), int(min_off_steps))

    @classmethod
    def from_config(cls, cfg: EnergyConfig, dt_s: float) -> "EngineModes":
        """The run's engine model: ``engine_cost = 'paper'`` is the paper's cost (no start cost, no minimum
        times; starts are still counted); ``'start'`` charges ``engine_start_g`` per start and applies the
        minimum times (rounded up to whole steps)."""
        if cfg.engine_cost == "paper":
            return cls.build(0.0)
        steps = (lambda s: int(math.ceil(s / dt_s - 1e-9)) if s > 0 else 0)
        return cls.build(cfg.engine_start_g, steps(cfg.engine_min_on_s), steps(cfg.engine_min_off_s))

    @classmethod
    def stateless(cls) -> "EngineModes":
        """One mode, no start cost, no constraint: the paper's (SOC, demand) state."""
        z = np.zeros(1, dtype=np.int64)
        return cls(0.0, np.zeros(1, dtype=bool), z, z.copy(), z.copy(), z.copy(), 0)

    @property
    def n(self) -> int:
        return self.on.size

    def start_cost_g(self) -> np.ndarray:
        """(M,) fuel of switching on from each mode [g]."""
        return np.where(self.on, 0.0, self.start_g)

    def next_modes(self, mode: int, engine_on_action: np.ndarray, forced: bool = False) -> np.ndarray:
        """Mode after each action from ``mode``; -1 where forbidden (``forced``: the yielding modes)."""
        if forced:
            return np.where(engine_on_action, self.yield_on[mode], self.yield_off[mode])
        return np.where(engine_on_action, self.next_on[mode], self.next_off[mode])

    def next_value(self, mode: int, engine_on_action: np.ndarray, soc_next: np.ndarray, soc_grid: np.ndarray,
                   values) -> np.ndarray:
        """Value of landing at ``soc_next`` after each action from ``mode``: ``values[t]`` (over
        ``soc_grid``) interpolated in the mode ``t`` each action leads to (a yielding mode where the
        allowed one is forbidden)."""
        nxt = self.next_modes(mode, engine_on_action)
        nxt = np.where(nxt >= 0, nxt, self.next_modes(mode, engine_on_action, forced=True))
        val = np.empty_like(soc_next)
        for t in np.unique(nxt).tolist():
            sel = nxt == t
            val[sel] = np.interp(soc_next[sel], soc_grid, values[t])
        return val

    def action_cost_g(self, mode: int, engine_on_action: np.ndarray) -> np.ndarray:
        """Start fuel of each action from ``mode`` [g]."""
        return np.where(engine_on_action & ~self.on[mode], self.start_g, 0.0)

    def combine(self, on_val: dict, off_val: dict, big: float) -> list:
        """One backward step over modes: V[m] = min(on branch + start cost, off branch), where
        ``on_val[t]`` / ``off_val[t]`` are the best on / off values leading to mode t (arrays of one
        shape). A forbidden branch is used only where the allowed one is >= ``big`` (yield). Returns,
        per mode, (V, took_on mask, target mode of the on branch, target mode of the off branch)."""
        out = []
        start = self.start_cost_g()
        for m in range(self.n):
            t_on = int(self.next_on[m]) if self.next_on[m] >= 0 else int(self.yield_on[m])
            t_off = int(self.next_off[m]) if self.next_off[m] >= 0 else int(self.yield_off[m])
            a = on_val[t_on] + start[m]
            b = off_val[t_off]
            if self.next_on[m] < 0:
                a = np.where(b >= big, a, big)
            if self.next_off[m] < 0:
                b = np.where(a >= big, b, big)
            took_on = a < b
            out.append((np.minimum(np.where(took_on, a, b), big), took_on, t_on, t_off))
        return out

    def targets(self) -> tuple[list[int], list[int]]:
        """Modes reachable by an on / an off action (including the yielding ones)."""
        on_t = sorted(set(self.yield_on.tolist()) | set(self.next_on[self.next_on >= 0].tolist()))
        off_t = sorted(set(self.yield_off.tolist()) | set(self.next_off[self.next_off >= 0].tolist()))
        return on_t, off_t


def count_starts(throttle: np.ndarray, initially_on: bool = False) -> int:
    """Off -> on switches of a throttle sequence (engine on = th > 0)."""
    on = np.asarray(throttle) > 0
    prev = np.concatenate([[initially_on], on[:-1]])
    return int((on & ~prev).sum())
