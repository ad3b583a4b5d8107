"""A seeded V2X channel without a network simulator: per message loss, bursts, range, latency, beacons.

Every sender (a vehicle broadcasting its plan, a roadside unit broadcasting its SPaT) sends one
message every ``v2x.beacon_s`` seconds (absolute times k * beacon_s; ``beacon_s = 0``: one message per
simulation step, at the step's label). For each (sender, receiver) *link* and message:

- **loss**: independent drops with probability ``v2x.loss``, or (``v2x.burst_loss``) a Gilbert-Elliott
  chain whose bad state loses every message and whose good state loses none, with stationary loss
  ``loss`` and mean bad-state duration ``burst_length_s``: per message P(bad -> good) = r = interval /
  burst_length (at most 1), P(good -> bad) = q = loss r / (1 - loss) (at most 1); the first state is
  drawn from the stationary law (Gilbert's model as fitted to V2V traces, ../shared/NOTES.md);
- **range**: a message that survives is delivered with probability 1 up to half ``v2x.range_m``,
  falling linearly to 0 at ``range_m`` (the sender-receiver distance at the receiving step);
- **latency**: constant ``latency_s``; uniform on [0, 2 latency_s]; or gamma with shape 2 and mean
  ``latency_s`` (MOSAIC's simple network simulator uses a gamma law).

Draws never depend on the order in which vehicles are processed: each link has its own random stream
seeded by (scenario seed, sender, receiver) (``random.Random`` of a string: stable across processes),
and draws its messages in send order. A receiver keeps the newest message that has arrived; the
caller looks up the sender's content as of that message's send time (:class:`History`).
"""

from __future__ import annotations

import math
import random
from collections import deque
from dataclasses import dataclass, field

from cosim.settings.v2x import V2XConfig

GAMMA_SHAPE = 2.0
BACKLOG_S = 5.0          # a new link starts with the messages of this past window [s]


@dataclass
class _Link:
    rng: random.Random
    bad: bool
    next_k: int                                       # index of the next message to draw
    flight: list = field(default_factory=list)        # (arrival_s, send_s) in flight
    newest_s: float = -math.inf                       # send time of the newest message received


class Channel:
    """All links of one run. ``receive(sender, receiver, t, distance)`` -> send time of the newest
    message of ``sender`` that ``receiver`` holds at ``t`` (or None)."""

    def __init__(self, cfg: V2XConfig, seed: int, step_s: float):
        self.cfg, self.seed, self.step_s = cfg, seed, step_s
        self.interval_s = cfg.beacon_s if cfg.beacon_s > 0 else step_s
        p = cfg.loss
        if cfg.burst_loss and 0.0 < p < 1.0:
            self.r = min(1.0, self.interval_s / cfg.burst_length_s)
            self.q = min(1.0, p * self.r / (1.0 - p))
        else:
            self.r = self.q = math.nan
        self.links: dict[tuple[str, str], _Link] = {}
        self.sent = self.delivered = 0

    def _link(self, sender: str, receiver: str, t_s: float) -> _Link:
        link = self.links.get((sender, receiver))
        if link is None:
            rng = random.Random(f"{self.seed}|{sender}|{receiver}")
            first = math.ceil((t_s - BACKLOG_S) / self.interval_s - 1e-9)
            link = self.links[(sender, receiver)] = _Link(rng, rng.random() < self.cfg.loss, first)
        return link

    def _survives(self, link: _Link) -> bool:
        c = self.cfg
        if c.loss <= 0.0:
            return True
        if c.loss >= 1.0:
            return False
        if not c.burst_loss:
            return link.rng.random() >= c.loss
        u = link.rng.random()
        link.bad = (u >= self.r) if link.bad else (u < self.q)
        return not link.bad

    def _latency(self, link: _Link) -> float:
        c = self.cfg
        if c.latency_s <= 0.0:
            return 0.0
        if c.latency_model == "uniform":
            return link.rng.uniform(0.0, 2.0 * c.latency_s)
        if c.latency_model == "gamma":
            return link.rng.gammavariate(GAMMA_SHAPE, c.latency_s / GAMMA_SHAPE)
        return c.latency_s

    def delivery_ratio(self, distance_m: float) -> float:
        rng = self.cfg.range_m
        if rng <= 0.0:
            return 1.0
        return min(1.0, max(0.0, 2.0 * (1.0 - distance_m / rng)))

    def receive(self, sender: str, receiver: str, t_s: float, distance_m: float) -> float | None:
        link = self._link(sender, receiver, t_s)
        ratio = self.delivery_ratio(distance_m)
        k, last = link.next_k, math.floor(t_s / self.interval_s + 1e-9)
        while k <= last:
            send = k * self.interval_s
            self.sent += 1
            ok = self._survives(link)
            if ratio < 1.0:
                ok = (link.rng.random() < ratio) and ok
            if ok:
                link.flight.append((send + self._latency(link), send))
            k += 1
        link.next_k = k
        if link.flight:
            keep = []
            for arr, send in link.flight:
                if arr <= t_s + 1e-9:
                    self.delivered += 1
                    link.newest_s = max(link.newest_s, send)
                else:
                    keep.append((arr, send))
            link.flight = keep
        return link.newest_s if math.isfinite(link.newest_s) else None

    def forget(self, name: str) -> None:
        """Drop every link of a vehicle that left."""
        for key in [k for k in self.links if name in k]:
            del self.links[key]


class History:
    """What each sender broadcast, by the label it was produced at: ``at(sender, s)`` is the newest
    content produced at or before send time ``s`` (the content of a message sent at ``s``)."""

    def __init__(self, keep_s: float):
        self.keep_s = keep_s
        self._h: dict[str, deque] = {}
        self._first: dict[str, float] = {}

    def put(self, sender: str, t_s: float, content) -> None:
        self._first.setdefault(sender, t_s)
        d = self._h.setdefault(sender, deque())
        d.append((t_s, content))
        while len(d) > 1 and d[1][0] < t_s - self.keep_s:
            d.popleft()

    def at(self, sender: str, send_s: float, strict: bool = False, before_first: bool = False):
        """Content of a message sent at ``send_s``: produced at or before it (``strict``: before it, for
        a vehicle's plan, which is produced after the observation of its step). ``before_first``: a
        message sent before the first content carries the first content (a roadside unit that was on
        before the simulation began), else None."""
        d = self._h.get(sender)
        if not d:
            return None
        lim = send_s - 1e-9 if strict else send_s + 1e-9
        for t, c in reversed(d):
            if t <= lim:
                return c
        return d[0][1] if before_first and len(d) and d[0][0] == self._first.get(sender) else None

    def has(self, sender: str) -> bool:
        return bool(self._h.get(sender))

    def forget(self, sender: str) -> None:
        self._h.pop(sender, None)
