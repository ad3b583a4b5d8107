"""Why ``cosim sweep-report`` left out an output it can write (issue 30): one line each.

A sweep over ``traffic.connected_share`` promises per-class figures, ``class_effects.csv`` and
``wake_reach.csv``, but each needs certain points (:mod:`cosim.sweep.class_effects`,
:mod:`cosim.sweep.wake_reach`); a figure of a metric that no point has (e.g. solver failures of a
controller without a solver) is drawn empty. Here each missing output, or empty figure, gets one line
that says what it needs and what the sweep has, so that a report never leaves out a promised file
without a word. Also how a table of seeds reads with one seed (no interval).
"""

from __future__ import annotations

import math
from pathlib import Path

from cosim.sweep.class_effects import NETWORK_FUEL
from cosim.sweep.class_plots import SHARE


def spread_text(seeds: int) -> str:
    """What a mean and its band are, for a table title or a legend: "1 seed, no interval" with one."""
    return "mean over seeds ± 95 % CI" if seeds > 1 else "1 seed, no interval"


def _values(vals) -> str:
    return ", ".join(f"{v:g}" for v in vals) or "none"


def share_notes(ok, swept_keys: tuple[str, ...], out_dir: Path, written: set[str]) -> list[str]:
    """The lines for the share outputs of a connected-share sweep that are not in ``written`` (file
    names); [] for a sweep that does not vary ``traffic.connected_share``."""
    if SHARE not in swept_keys:
        return []
    shares = sorted({float(v) for v in ok[SHARE]})
    have = f"its finished points have {SHARE} = {_values(shares)}"
    out = []
    if "class_effects.csv" not in written:
        head = "no per-class figures and no class_effects.csv: "
        if 0.0 not in shares:
            out.append(head + f"they compare each share with the all-human network at share 0 of the same "
                              f"seed, and {have}; add 0.0 to the grid")
        elif NETWORK_FUEL not in ok or not ok[NETWORK_FUEL].map(_finite).any():
            out.append(head + f"the points carry no {NETWORK_FUEL} (a platoon without demand has no classes; "
                              f"points written by an older cosim name their columns otherwise: rerun them)")
        else:
            out.append(head + "no point pairs with a share-0 point of the same controller, other swept values "
                              "and seed")
    late = int((ok["unfinished_vehicles"].fillna(0) > 0).sum()) if "unfinished_vehicles" in ok else 0
    if "class_effects.csv" in written and late:
        out.append(f"class_effects.csv and the per-class figures compare each point's own finished vehicles, and "
                   f"{late} of {len(ok)} points ended with vehicles still on their way (column "
                   f"unfinished_vehicles): those comparisons are not on the same vehicles; a longer run end "
                   f"(sim.duration_s, or sim.end_s on a user's network) lets every vehicle finish")
    if "wake_reach.csv" not in written:
        head = "no wake_reach.csv: "
        runs = Path(out_dir) / "runs"
        kept = "point_id" in ok and any((runs / str(p) / "vehicles.csv").is_file() for p in ok["point_id"])
        if 0.0 not in shares or 1.0 not in shares:
            out.append(head + f"it measures a share against share 0 and share 1 of the same seed, and {have}; "
                              f"add {' and '.join(f'{v:.1f}' for v in (0.0, 1.0) if v not in shares)} to the grid")
        elif not any(0.0 < s < 1.0 for s in shares):
            out.append(head + f"it is measured at shares between 0 and 1, and {have}")
        elif not kept:
            out.append(head + "it reads the points' run folders, and this sweep kept only their metrics "
                              "(cosim sweep --keep runs keeps them)")
        else:
            out.append(head + "no share between 0 and 1 has both its share-0 and share-1 points of the same "
                              "controller, other swept values and seed")
    return out


# what a share sweep's report writes only when its points allow (share_notes says why not)
OPTIONAL_OUTPUTS = ("class_effects.csv", "wake_reach.csv", "forecast_errors.csv",
                    *(f"{stem}.{ext}" for stem in ("classes_fuel_saving_vs_share", "classes_delay_change_vs_share",
                                                   "wake_reach_vs_share") for ext in ("png", "pdf")))


def remove_stale(out_dir: Path, written: set[str]) -> list[str]:
    """Remove the optional outputs (:data:`OPTIONAL_OUTPUTS`) that an earlier report left in
    ``OUT/report/`` and this one did not write (they would read as this report's); one line for them."""
    gone = []
    for name in OPTIONAL_OUTPUTS:
        path = Path(out_dir) / "report" / name
        if name not in written and path.is_file():
            path.unlink()
            gone.append(name)
    return [f"removed {', '.join(gone)} from report/: an earlier report's, not made from these points"] if gone else []


def empty_metric_note(metric: str, stem: str) -> str:
    """The line for a figure that no point has a value for."""
    return (f"{stem}: no data, drawn empty: no finished point has a value of {metric} (a controller without "
            f"a solver has no solver columns, a user's network no gaps)")


def _finite(v) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False
