"""Settings of the two baselines: connected cruise control (``[ccc]``) and SUMO's GLOSA device (``[glosa]``).

Owned by the planner like :mod:`cosim.planner.settings` (``[mpc]``) and validated by :mod:`cosim.settings.config`,
which imports them; the controllers' context (:mod:`cosim.planner.context`) names them from here.
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.settings.schema import spec


@dataclass(frozen=True)
class CCCConfig:
    """Connected cruise control of Orosz et al. (range policy + V2V speed feedback)."""

    alpha_per_s: float = spec(0.4, 0.0, 5.0, "gain on (V(h) - v) [1/s]")
    beta_per_s: float = spec(0.5, 0.0, 5.0, "gain on (v_leader - v) [1/s]")
    h_stop_m: float = spec(5.0, 0.5, 50.0, "range policy: stand-still headway h_st [m]")
    h_go_m: float = spec(35.0, 1.0, 200.0, "range policy: headway where V(h) reaches v_max [m]")


@dataclass(frozen=True)
class GlosaConfig:
    """SUMO's GLOSA device (``device.glosa.*``) for the ``glosa`` and ``glosa_queue`` rows.

    cosim sets ``range`` (these keys), ``explicit`` (the connected vehicles), ``ignore-cfmodel`` (below)
    and, for ``glosa_queue`` only, ``use-queue`` with the queue sensors it reads (sumo_net.detectors);
    every other option keeps SUMO 1.28's default (min-speed 5 m/s, max-speedfactor 1.1,
    add-switchtime 0 s, override-safety false). Why: docs/glosa.md."""

    ranges_m: tuple[float, ...] = spec((100.0, 300.0, 500.0), 10.0, 5000.0, "device.glosa.range values to compare [m]")
    range_m: float = spec(300.0, 10.0, 5000.0, "range used by a single `glosa` run [m]")
    ignore_cfmodel: bool = spec(False, doc="device.glosa.ignore-cfmodel")
