"""When SUMO drives a connected vehicle, continued from :mod:`cosim.sim.handover`: making room for a
vehicle that must change into its lane (issue 28; IntersectionZoo SLC 10 a1 at 100 % connected).

A vehicle whose lane does not lead on along its route (the handover module's rule 2: SUMO drives it
when it is connected) signals towards the lane it needs. SUMO's lane changer lets it change when the
follower on the target lane is at least that follower's secure gap behind it; while the follower is
closer, it "blocks", and SUMO's LC2013 model asks it to slow down and let the changer in (its
cooperative speed adaptation, ``lcCooperativeSpeed``). A speed command overrides that request: at high
penetration the connected followers of the target lane drove on at their planned speeds, and the changer
stood at the end of its lane and blocked it (SLC 10 a1 at 100 %: 22 vehicles short of plain SUMO).

So SUMO drives a connected vehicle while it blocks such a changer, as it drives its own drivers there:

- the changer signals (SUMO's blinker bits, ``getSignals``) towards the side its route needs (the sign of
  its lane's best-lanes offset, ``getBestLanes``), so a turn signal on a lane that leads on does not count;
- the connected vehicle is the changer's nearest follower on that side (``getNeighbors``, followers);
- the gap (its front minus its minGap to the changer's back, negative alongside) is under the vehicle's
  own secure gap behind the changer (``getSecureGap`` of its car-following model at their two speeds and
  the changer's decel): the test of SUMO's lane changer (MSLaneChanger::checkChange, with the default
  lcAssertive 1).

Once given, the hand-over holds while the changer still signals into the lane and the vehicle is still its
follower there, so that it does not flap at the secure gap; it ends when the changer is in, or the vehicle
has passed it. Only read-only calls: ``getLaneChangeState`` changes what SUMO's model does and is not used.
Nothing is fitted: the distance is SUMO's model's, for the vType at hand.
"""

from __future__ import annotations

from cosim.sim.handover import lane_offset

COOPERATE = "cooperation"            # the reason logged when this rule hands a vehicle over
BLINKER_RIGHT, BLINKER_LEFT = 1, 2   # SUMO's VEH_SIGNAL_BLINKER_RIGHT / _LEFT bits (getSignals)


def wanted_side(signals: int, offset: int) -> int:
    """+1 (left) or -1 (right) when a vehicle signals the side its route needs (``offset``: its lane's
    best-lanes offset, + to the left), else 0: no blinker, both (hazard lights), or a turn signal on a lane
    that leads on."""
    blink = signals & (BLINKER_RIGHT | BLINKER_LEFT)
    if blink == BLINKER_LEFT and offset > 0:
        return 1
    if blink == BLINKER_RIGHT and offset < 0:
        return -1
    return 0


def cooperating(plant, ids, connected, speed_mps: dict, holding) -> dict[str, str]:
    """Connected vehicle -> the changer it makes room for, this step (module docstring). ``plant``: the
    :class:`cosim.sim.plant.SumoPlant` (its read-only calls ``signals``, ``best_lanes``,
    ``side_followers``, ``secure_gap_m``); ``ids``: the vehicles on the road; ``connected``: those cosim
    commands; ``speed_mps``: vehicle -> speed [m/s] this step; ``holding``: the vehicles this rule handed
    over at the previous step."""
    out: dict[str, str] = {}
    if not connected:
        return out
    for vid in ids:
        signals = plant.signals(vid)
        if not signals & (BLINKER_RIGHT | BLINKER_LEFT) or vid not in speed_mps:
            continue
        side = wanted_side(signals, lane_offset(*plant.best_lanes(vid)))
        if side == 0:
            continue
        for fol, gap_m in plant.side_followers(vid, side > 0):
            if fol not in connected or fol not in speed_mps:
                continue
            if fol in holding or gap_m < plant.secure_gap_m(fol, vid, speed_mps[fol], speed_mps[vid]):
                out[fol] = vid
    return out


def cooperating_blinking(plant, blinking, connected, speed_mps: dict, holding) -> dict[str, str]:
    """:func:`cooperating` given ``blinking``, the ``(vehicle, signal bits)`` of the vehicles on the road
    that show a blinker, in the order of ``ids`` (:meth:`cosim.sim.plant.SumoPlant.blinking`; read only
    when ``connected`` is not empty, as :func:`cooperating` reads them): the same result, without a
    call per vehicle for those that do not signal."""
    out: dict[str, str] = {}
    if not connected:
        return out
    for vid, signals in blinking:
        if vid not in speed_mps:
            continue
        side = wanted_side(signals, lane_offset(*plant.best_lanes(vid)))
        if side == 0:
            continue
        for fol, gap_m in plant.side_followers(vid, side > 0):
            if fol not in connected or fol not in speed_mps:
                continue
            if fol in holding or gap_m < plant.secure_gap_m(fol, vid, speed_mps[fol], speed_mps[vid]):
                out[fol] = vid
    return out
