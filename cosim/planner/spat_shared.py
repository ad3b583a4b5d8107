"""SPaT-derived light programs shared by every vehicle of a step (and by every step of a process).

A light's program (:meth:`cosim.planner.mpc_schedule.LightProgram.from_windows`) depends only on its
stop line, its first green window and the next window's onset: the same for every vehicle that
receives the broadcast. So it is built once per process and key, and the list of programs of one
SPaT tuple (the loop hands the same :class:`~cosim.sim.observation.LightSpat` objects to every vehicle
heading to the same lights) is built once per step; each vehicle only drops the lines it has passed.
Exact: the per-vehicle code built the same programs from the same keys.
"""

from __future__ import annotations

from cosim.sim.observation import Observation
from cosim.planner.mpc_schedule import LightProgram

_MAX_PROGRAMS = 4096
_PROGRAMS: dict[tuple, LightProgram] = {}
_STEP: dict = {"time": None, "lists": {}, "lights": {}}


def program(stop_line_m: float, windows) -> LightProgram:
    """The program behind one light's green windows (``GreenWindow`` objects, ascending)."""
    key = (stop_line_m, windows[0].start_s, windows[0].end_s, windows[1].start_s if len(windows) > 1 else None)
    lp = _PROGRAMS.get(key)
    if lp is None:
        if len(_PROGRAMS) >= _MAX_PROGRAMS:
            _PROGRAMS.clear()
        lp = _PROGRAMS[key] = LightProgram.from_windows(stop_line_m, [(w.start_s, w.end_s) for w in windows[:2]])
    return lp


def programs(obs: Observation) -> list[LightProgram]:
    """Programs of every light in the observation's SPaT (``lights_ahead``, else its next light's
    signal view), shared by all observations of the same step that carry the same SPaT objects."""
    spat = obs.lights_ahead
    if not spat:
        sig = obs.signal
        return [program(sig.stop_line_m, sig.green_windows)] if sig is not None and sig.green_windows else []
    if _STEP["time"] != obs.time_s:
        _STEP["time"], _STEP["lists"], _STEP["lights"] = obs.time_s, {}, {}
    lists = _STEP["lists"]
    key = tuple(map(id, spat))
    hit = lists.get(key)
    if hit is None:
        # vehicles on different routes share some lights: each LightSpat's program once per step too.
        # The LightSpat objects are kept with the list and the program, so their ids stay theirs for
        # the whole step
        lights = _STEP["lights"]
        out = []
        for ls in spat:
            e = lights.get(id(ls))
            if e is None:
                e = lights[id(ls)] = (ls, program(ls.stop_line_m, ls.green_windows) if ls.green_windows else None)
            if e[1] is not None:
                out.append(e[1])
        hit = lists[key] = (spat, out)
    return hit[1]
