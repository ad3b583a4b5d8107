"""Who is connected: the one decision, for the generated corridor and for users' networks alike.

:func:`choose_connected` takes the vehicles of a run in depart order, as ``(vehicle_id, vtype, ...)``
tuples, and returns the ids that are connected (equipped: commanded by ``ccc``/``mpc``, advised by
SUMO's GLOSA device under ``glosa``):

- only vehicles whose vType is in ``traffic.connected_vtypes`` can be connected (empty = all);
- ``pattern = "random"``: vehicle ``i`` is connected when ``u(seed, id) < share``, with ``u`` a uniform
  number in [0, 1) hashed from the seed and the vehicle id (sha256). A vehicle's draw depends on
  nothing else, so the sets are nested across shares (the vehicles connected at 10 % are connected at
  25 % too, for the same seed), which pairs the points of a penetration sweep as well as its
  controllers; share 0 gives none and share 1 every eligible vehicle;
- ``pattern = "every_k"``: the ``j``-th eligible vehicle (0-based, depart order) is connected when
  ``floor((j + 1) share) > floor(j share)``; for share 1/k that is every k-th (the k-th, 2k-th, ...),
  otherwise the ``floor(n share)`` connected vehicles are spread evenly.

:func:`scenario_connected` adds the paper's platoon rule: only the first ``platoon.connected``
vehicles of the platoon (``-1`` = all) are eligible, so share 1 is exactly today's platoon.
:func:`glosa_device_options` equips exactly those ids with SUMO's GLOSA device (``explicit`` list,
no ``probability``), so GLOSA and the commanding controllers compare on the same equipped vehicles.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Collection, Sequence
from typing import TYPE_CHECKING

from cosim.settings.traffic import TrafficConfig

if TYPE_CHECKING:
    from cosim.settings.config import Scenario


def equipment_draw(seed: int, vehicle_id: str) -> float:
    """Uniform number in [0, 1) of one vehicle, a pure function of (seed, id) [-]."""
    digest = hashlib.sha256(f"cosim-equipment:{seed}:{vehicle_id}".encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2.0**64


def choose_connected(vehicles: Sequence[tuple], traffic: TrafficConfig, seed: int,
                     ineligible: Collection[str] = ()) -> frozenset[str]:
    """Connected ids among ``vehicles`` = ``(vehicle_id, vtype, ...)`` in depart order (see module doc)."""
    allowed = set(traffic.connected_vtypes)
    skip = set(ineligible)
    eligible = [v[0] for v in vehicles if v[0] not in skip and (not allowed or v[1] in allowed)]
    share = traffic.connected_share
    if traffic.connected_pattern == "every_k":
        return frozenset(vid for j, vid in enumerate(eligible)
                         if math.floor((j + 1) * share + 1e-9) > math.floor(j * share + 1e-9))
    return frozenset(vid for vid in eligible if equipment_draw(seed, vid) < share)


def platoon_ineligible(platoon_ids: Sequence[str], connected: int) -> frozenset[str]:
    """Platoon vehicles behind the first ``connected`` (``-1`` = all are eligible)."""
    n = len(platoon_ids) if connected < 0 else connected
    return frozenset(platoon_ids[n:])


def scenario_connected(sc: Scenario, vehicles: Sequence[tuple], platoon_ids: Sequence[str] = ()) -> frozenset[str]:
    """:func:`choose_connected` with the scenario's traffic settings, seed and platoon rule."""
    return choose_connected(vehicles, sc.traffic, sc.seed, platoon_ineligible(platoon_ids, sc.platoon.connected))


def glosa_device_options(connected_ids: Collection[str]) -> tuple[str, ...]:
    """SUMO options that give exactly ``connected_ids`` a GLOSA device (none when empty).

    ``--device.glosa.explicit`` names the vehicles; no ``probability`` is given, so SUMO equips no one
    else (and draws nothing from its equipment RNG)."""
    ids = sorted(connected_ids)
    return ("--device.glosa.explicit", ",".join(ids)) if ids else ()
