"""Green windows of every signal link, read from SUMO's programs once per phase and shared by all
vehicles of a step (:class:`SpatBoard`, owned by :class:`cosim.sim.loop.CoSimLoop`).

Times are SUMO seconds [s]; a window is a :class:`~cosim.sim.observation.GreenWindow` (start_s, end_s).
"""

from __future__ import annotations

import math

from cosim.sim.observation import GreenWindow
from cosim.sim.plant import SumoPlant
from cosim.sim.v2x import WINDOW_HORIZON_S


class SpatBoard:
    """Green windows of every signal link, from SUMO's programs, shared by all vehicles of a step.

    A link's windows are re-read when its light changes phase (or its switch time moves, as in an
    actuated green) or when the first window has ended."""

    def __init__(self, plant: SumoPlant):
        self.plant = plant
        self._cache: dict[tuple[str, int], tuple] = {}
        self._keys: dict[str, tuple] = {}
        self._t = math.nan

    def new_step(self, t_s: float) -> None:
        self._t, self._keys = t_s, {}

    def phase_key(self, tls_id: str) -> tuple[int, float]:
        """:meth:`SumoPlant.phase_key` of a light, read once per step."""
        key = self._keys.get(tls_id)
        if key is None:
            key = self._keys[tls_id] = self.plant.phase_key(tls_id)
        return key

    def windows(self, tls_id: str, link: int) -> tuple[GreenWindow, ...]:
        key = self.phase_key(tls_id)
        cur = self._cache.get((tls_id, link))
        t = self._t
        if cur is None or cur[0] != key or not cur[1] or cur[1][0].end_s <= t:
            prog = self.plant.link_program(tls_id, link)
            horizon = WINDOW_HORIZON_S + 2.0 * prog.cycle_s
            wins = tuple(GreenWindow(a, b) for a, b in prog.green_windows(t, horizon) if b > t)
            cur = self._cache[(tls_id, link)] = (key, wins)
        return cur[1]
