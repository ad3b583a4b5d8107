"""The controller table: one row per controller family, read by everything that names controllers.

A row says what the family is called, which scenario section holds its settings, how the loop drives
it (SUMO options, speed mode, whether cosim commands speeds), the fleet factory that plans its
vehicles, where `cosim scenario` puts it in the pool, whether the offline energy stage runs on its
runs (Tables III/IV) and how figures draw it. The CLI's ``--controller`` choices, the scenario check of
``run.controllers``, sweeps' controller names, `cosim scenario`'s jobs and run order, the report's
display order and the figures' colours, line styles, markers and labels all read this table.

A new controller is two files: its module (a fleet with ``make_steps(observations) -> commands``, see
:class:`cosim.planner.per_vehicle.PerVehicleFleet`) and one row here. A family with settings of its own
also adds its settings dataclass as a section of the scenario schema (:mod:`cosim.settings.config`).

Rows are read at call time from :data:`CONTROLLERS`, so a program (or a test) may extend the tuple;
`cosim scenario`'s pool forks its workers, which inherit it. This module imports no other cosim
module at import time (the factories import theirs when called), so :mod:`cosim.settings.config` can import it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable


@dataclass(frozen=True)
class ControllerEntry:
    """One controller family (module doc)."""

    name: str
    """the name on the command line, in ``run.controllers`` and in run folder names"""
    label: str
    """its name in figure legends"""
    section: str | None
    """the scenario section of its settings (``mpc`` -> ``[mpc]``); None: it has none"""
    run_order: int
    """`cosim scenario` queues lower numbers first: the slowest families first, so the pool ends evenly"""
    spec: Callable[[Any, float | None], Any]
    """``spec(ctx, glosa_range_m) -> ControllerSpec``: how the loop drives it (cosim.sim.observation)"""
    fleet: Callable[[Any], Any] | None = None
    """``fleet(ctx)``: the object the loop asks for commands; None: SUMO drives its vehicles"""
    module: str | None = None
    """a module that must import for the family to run in this checkout (checked by `cosim scenario`)"""
    energy_stage: bool = False
    """the offline energy stage runs on its runs (the higher levels of Tables III/IV)"""
    ranges: Callable[[Any], tuple[float, ...]] | None = None
    """``ranges(sc)``: one `cosim scenario` run per value (GLOSA's device ranges [m]); None: one run"""
    color: str = "#333333"
    linestyle: str = "-"
    marker: str = "o"

    def variants(self, sc) -> list[tuple[str, str, float | None]]:
        """(label, folder stem, glosa_range_m) of each run `cosim scenario` makes of it per seed."""
        if self.ranges is None:
            return [(self.name, self.name, None)]
        return [(f"{self.name}@{r:g}m", f"{self.name}-{r:g}m", r) for r in self.ranges(sc)]


# ---- the five families ----------------------------------------------------------------------------
def _sumo_spec(ctx, glosa_range_m=None):
    from cosim.sim.observation import ControllerSpec

    return ControllerSpec("sumo", commands_speed=False)


def _glosa_spec(ctx, glosa_range_m=None, use_queue=False):
    from cosim.sim.observation import ControllerSpec

    rng = ctx.glosa.range_m if glosa_range_m is None else glosa_range_m
    # Which vehicles carry the device is decided per run (cosim.sim.equipment.glosa_device_options on
    # the connected ids), so GLOSA and the commanding controllers compare on the same vehicles. Every
    # other device.glosa.* option is SUMO's default (docs/glosa.md says which and why).
    opts = ("--device.glosa.range", f"{rng:g}")
    if ctx.glosa.ignore_cfmodel:
        opts += ("--device.glosa.ignore-cfmodel", "true")
    options = {"range_m": rng}
    if use_queue:     # the plant adds the queue sensors use-queue reads (sumo_net.detectors)
        opts += ("--device.glosa.use-queue", "true")
        options["use_queue"] = True
    # spec name "glosa" for both rows: the runner equips the connected vehicles with the device
    return ControllerSpec("glosa", sumo_options=opts, commands_speed=False, options=options)


def _glosa_queue_spec(ctx, glosa_range_m=None):
    """SUMO's queue-aware GLOSA (device.glosa.use-queue): the second GLOSA peer, at ``glosa.range_m``."""
    return _glosa_spec(ctx, glosa_range_m, use_queue=True)


def _ccc_spec(ctx, glosa_range_m=None):
    from cosim.sim.observation import ControllerSpec

    return ControllerSpec("ccc")


def _mpc_spec(ctx, glosa_range_m=None):
    from cosim.sim.observation import ControllerSpec

    # The MPC may keep SUMO's car-following safe speed as a net (31) or rely on its own hard gap (30).
    mode = 31 if getattr(ctx.mpc, "sumo_safe_speed", True) else 30
    return ControllerSpec("mpc", speed_mode=mode, options={"speed_mode": mode})


def _ccc_fleet(ctx):
    from cosim.planner.ccc import CCCController
    from cosim.planner.per_vehicle import PerVehicleFleet

    return PerVehicleFleet("ccc", ctx, CCCController)


def _mpc_fleet(ctx):
    from cosim.planner.per_vehicle import PerVehicleFleet

    if getattr(ctx.mpc, "backend", "fatrop") == "batch":      # every vehicle of a step in one call
        from cosim.planner.mpc_fleet import BatchFleet
        return BatchFleet(ctx)
    from cosim.planner.mpc import MPCController
    return PerVehicleFleet("mpc", ctx, MPCController)


# Okabe-Ito palette (Okabe & Ito 2008): distinguishable in every common colour-vision deficiency, and
# each controller has its own line style too, so that the lines stay apart in greyscale print.
# Row order is the display order (tables, legends): the baselines first, the proposed system last.
CONTROLLERS: tuple[ControllerEntry, ...] = (
    ControllerEntry("sumo", "SUMO Krauss", "traffic", 3, _sumo_spec, color="#000000", linestyle=":", marker="s"),
    ControllerEntry("glosa", "SUMO GLOSA", "glosa", 2, _glosa_spec, ranges=lambda sc: tuple(sc.glosa.ranges_m),
                    color="#56B4E9", linestyle="-.", marker="^"),
    ControllerEntry("glosa_queue", "SUMO GLOSA + queue", "glosa", 2, _glosa_queue_spec,
                    color="#E69F00", linestyle="-.", marker="D"),
    ControllerEntry("ccc", "CCC baseline", "ccc", 1, _ccc_spec, _ccc_fleet, module="cosim.planner.ccc",
                    energy_stage=True, color="#009E73", linestyle="--", marker="v"),
    ControllerEntry("mpc", "MPC (proposed)", "mpc", 0, _mpc_spec, _mpc_fleet, module="cosim.planner.mpc",
                    energy_stage=True, color="#D55E00", linestyle="-", marker="o"),
)


# ---- lookups ----------------------------------------------------------------------------------------
def names() -> tuple[str, ...]:
    """Every controller name, in display order."""
    return tuple(e.name for e in CONTROLLERS)


def find(name: str) -> ControllerEntry | None:
    """The row of ``name`` or of a label such as ``glosa@300m`` (None if there is none)."""
    base = name.split("@")[0]
    return next((e for e in CONTROLLERS if e.name == base), None)


def entry(name: str) -> ControllerEntry:
    """The row of ``name``; a ValueError naming the allowed names if there is none."""
    e = find(name)
    if e is None:
        raise ValueError(f"unknown controller {name!r}; allowed: {', '.join(names())}")
    return e


def display_rank(name: str) -> int:
    """Position of a name or label in the display order (unknown names last)."""
    return next((i for i, e in enumerate(CONTROLLERS) if e.name == name.split("@")[0]), len(CONTROLLERS))


def run_rank(name: str) -> int:
    """`cosim scenario`'s queue position of a name or label (unknown names last)."""
    e = find(name)
    return e.run_order if e is not None else max((r.run_order for r in CONTROLLERS), default=0) + 1
