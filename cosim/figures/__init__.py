"""The paper's figures (Section IV, Figs. 6-12) and one it lacks, from run folders.

:func:`make_all` draws every figure the available runs support into one folder (PNG + PDF, 3.5 in
wide) in this one process with the Agg backend, closing each figure after saving. It returns what it
drew and, for each figure it could not draw, a line saying why (never silently).
"""

from __future__ import annotations

from pathlib import Path

from cosim.figures.figure import Figure


def _title(name: str) -> str:
    from cosim.figures import style

    return style.label(name)


def make_all(sc, runs: dict[str, Path], per_run, out_dir: Path, best_glosa: str | None) -> tuple[list[Figure], list[str]]:
    """Draw every figure the runs support; the notes name each figure the scenario asks for (through
    ``run.controllers``) that could not be drawn."""
    wanted = set(sc.run.controllers)
    """``runs``: controller label -> run folder of the representative seed (``sumo``, ``glosa@Rm``,
    ``ccc``, ``mpc``); ``per_run``: one row per run (see :func:`cosim.figures.summary.fuel_travel_vs_bound`)."""
    from cosim.figures import energy, summary, trajectories

    out_dir = Path(out_dir)
    figs: list[Figure] = []
    notes: list[str] = []
    seed = None
    from cosim.controllers import run_rank      # the proposed system first (the controller table's order)

    for name, d in sorted(runs.items(), key=lambda kv: run_rank(kv[0])):
        paper = "Fig. 6" if name == "mpc" else "Fig. 7"
        stem = f"fig06_{name}" if name == "mpc" else f"fig07_{name.split('@')[0]}"
        paths = trajectories.distance_time(d, out_dir, stem, f"{_title(name)}: distance-time", sc.segment_end_m)
        figs.append(Figure(stem, paper, f"Distance-time trajectories of all vehicles under {_title(name)} "
                           f"({Path(d).name}). Bars just past each stop line: red and green intervals of that "
                           f"light, as SUMO ran them. Inset: the first light where vehicles wait.", paths))
        seed = seed or Path(d).name
    if "mpc" not in runs and "mpc" in wanted:
        notes.append("Fig. 6 (mpc distance-time): no mpc run")
    if runs:
        paths = trajectories.speed_profiles(runs, out_dir, n_vehicles=sc.platoon.vehicles)
        chosen = trajectories.pick_vehicles(sc.platoon.vehicles)
        picks = ", ".join(f"v{i}" for i in chosen)
        paper = ", ".join(str(i + 1) for i in chosen)
        figs.append(Figure("fig08_speed_profiles", "Fig. 8", f"Speed profiles of vehicles {picks} (the paper's "
                           f"vehicles {paper}, counted from 1) under each controller (same seed; runs "
                           f"{', '.join(Path(d).name for d in runs.values())}).", paths))
    energy_run = runs.get("mpc")
    if energy_run is None or not energy.has_energy(energy_run):
        alt = runs.get("ccc")
        if alt is not None and energy.has_energy(alt):
            if "mpc" in wanted:
                notes.append("Figs. 9-12 use the ccc run: the mpc run has no energy stage output")
            energy_run = alt
        else:
            energy_run = None
            if wanted & {"mpc", "ccc"}:
                notes.append("Figs. 9-12 (energy): no run with energy/steps.parquet (energy stage unavailable "
                             "or failed)")
    if energy_run is not None:
        figs.extend(energy.make_energy_figures(sc, Path(energy_run), out_dir, notes))
    if per_run is not None and len(per_run):
        paths = summary.fuel_travel_vs_bound(per_run, out_dir, best_glosa)
        figs.append(Figure("fig13_fuel_travel_vs_bound", "new", "Fuel and travel time of every controller and "
                           "seed (small dots; large marker = mean over seeds) against the front vehicle's "
                           "travel-time lower bound (dashed; mean over seeds). Followers enter x = 0 later and "
                           "faster than the front, so a mean may lie below it; each vehicle's own bound is in "
                           "vehicles.csv. Hollow diamonds: GLOSA ranges not selected; "
                           "* = the selected range.", paths))
    return figs, notes
