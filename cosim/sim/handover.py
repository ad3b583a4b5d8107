"""Links SUMO shows as ``s``: stop, then go when the way is clear (a right turn on red).

SUMO's link state ``s`` ("green right-turn arrow requires stop", sumo.dlr.de/docs/Simulation/Traffic_Lights)
lets a vehicle pass the stop line after it has come to a halt, when SUMO's junction model finds a gap
in the conflicting streams. The planners see it as closed (the V2I windows open on ``G``/``g`` only),
which is right up to the halt: they bring the vehicle to a stop at the line as the rule demands. From
there the crossing is a gap-acceptance decision that SUMO makes for its human drivers; a planner that
keeps the vehicle standing until the next green gives up the capacity every human behind it would
use (IntersectionZoo's right-turn lanes: the connected vehicles waited through the whole ``s`` phase,
38 s a cycle, while plain SUMO's drivers left every 5.5 s).

So SUMO drives such a vehicle (its own car-following, junction model and safety checks, speed mode
31) **while its next link shows** ``s``, as it drives every human there, and hands it back when the
link shows anything else or the light is behind it. A first version handed over only once the vehicle
halted first in line; the MPC then glided towards the next green instead of halting, and its
followers lost the ``s`` phase all the same (on the test junction of tests/test_handover.py: 1
hand-over, 2 connected crossings on ``s`` against plain SUMO's 8, +4.9 s of connected travel).
Nothing else is decided here: SUMO does what SUMO does.
"""

from __future__ import annotations

STOP_STATE = "s"            # SUMO's link state: stop, then go when clear


def stop_link_ahead(next_tls: tuple) -> str | None:
    """The light's id if the vehicle's next link shows ``s`` now, else None. ``next_tls`` is SUMO's
    ``getNextTLS`` of the vehicle, ``((tls_id, link, distance_m, state), ...)`` nearest first."""
    if not next_tls:
        return None
    tls_id, _link, _distance_m, state = next_tls[0]
    return tls_id if state[:1] == STOP_STATE else None
