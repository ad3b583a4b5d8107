"""Paired comparisons of run folders: every run is measured on the same finished vehicles (issue 30).

Two runs of one scenario and seed carry the same vehicles (same ids, departures and routes; for mixed
traffic the same connected ones), but not the same *finished* ones: a controller that is slower at a
light leaves more trips under way when the run ends. Means over each run's own finished vehicles then
compare different vehicles (on a 300 s run of a user's network: 97 finished trips under ``sumo``, 105
under ``mpc``). Here runs are grouped by what decides their vehicles (:func:`group_key`), and within a
group every run is measured on the *paired* vehicles, those that finished in every run of the group:

- finished (:func:`cosim.results.fleet.finished`: a finite ``travel_time_s``) = on a user's network, SUMO's
  tripinfo has the trip; on the generated corridor, the vehicle reached the end of the measured
  segment (its tripinfo arrival comes at the end of the runout, where no figure is measured);
- per class: the paired vehicles that have that class in every run of the group (a human's class
  depends on its leader when it entered, which a controller can change);
- ``left_out_vehicles`` = finished in this run but not paired (unfinished in another run, or of
  another class there); ``unfinished_vehicles`` = not finished in this run. With
  ``paired_vehicles`` they add up to the run's vehicles.

A group of one run pairs with nothing: its figures are its own (as in its ``summary.json``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

# the scenario sections that decide which vehicles a run carries (what a comparison varies is elsewhere)
VEHICLE_SECTIONS = ("network", "corridor", "platoon", "demand")


@dataclass(frozen=True)
class Paired:
    """The paired vehicles of one run folder (module docstring)."""

    run: Path
    group: tuple                  # (scenario name, seed, digest of the vehicle sections)
    group_runs: int               # runs in the group
    vehicles: int                 # vehicles in this run
    finished: frozenset           # ids finished in this run
    ids: frozenset                # ids finished in every run of the group
    class_ids: dict               # class -> ids paired in that class (same class in every run)

    @property
    def left_out(self) -> int:
        return len(self.finished) - len(self.ids)

    @property
    def unfinished(self) -> int:
        return self.vehicles - len(self.finished)


def finished_ids(veh: pd.DataFrame) -> frozenset:
    """The ids of the vehicles of ``vehicles.csv`` that finished (:func:`cosim.results.fleet.finished`)."""
    from cosim.results.fleet import finished

    return frozenset(finished(veh)["vehicle_id"].astype(str))


def group_key(run: Path) -> tuple:
    """(scenario name, seed, digest of :data:`VEHICLE_SECTIONS`) of a run folder, from its
    ``manifest.json`` (just name and seed when it has none)."""
    import hashlib

    summ = json.loads((Path(run) / "summary.json").read_text())
    man = Path(run) / "manifest.json"
    digest = ""
    if man.is_file():
        sc = json.loads(man.read_text()).get("scenario") or {}
        blob = json.dumps({k: sc.get(k) for k in VEHICLE_SECTIONS}, sort_keys=True)
        digest = hashlib.sha256(blob.encode()).hexdigest()[:12]
    return (str(summ.get("scenario", "")), summ.get("seed"), digest)


def read_vehicles(run: Path) -> pd.DataFrame:
    return pd.read_csv(Path(run) / "vehicles.csv", dtype={"vehicle_id": str})


def pair_runs(runs: list[Path]) -> dict[Path, Paired]:
    """The paired vehicles of each run folder, grouped by :func:`group_key`."""
    runs = [Path(r) for r in runs]
    tables = {r: read_vehicles(r) for r in runs}
    groups: dict[tuple, list[Path]] = {}
    for r in runs:
        groups.setdefault(group_key(r), []).append(r)
    out = {}
    for key, members in groups.items():
        fin = {r: finished_ids(tables[r]) for r in members}
        done = {r: tables[r][tables[r]["vehicle_id"].isin(fin[r])] for r in members}
        ids = frozenset.intersection(*fin.values())
        klass = {}
        if all("class" in d for d in done.values()):
            per_run = [d.set_index("vehicle_id")["class"] for d in done.values()]
            for vid in sorted(ids):
                cls = {str(s[vid]) for s in per_run}
                if len(cls) == 1:
                    klass.setdefault(cls.pop(), set()).add(vid)
        for r in members:
            out[r] = Paired(run=r, group=key, group_runs=len(members), vehicles=len(tables[r]),
                            finished=fin[r], ids=ids,
                            class_ids={c: frozenset(v) for c, v in klass.items()})
    return out


def paired_vehicles(veh: pd.DataFrame, pair: Paired) -> pd.DataFrame:
    """The rows of ``veh`` (a run's ``vehicles.csv``) on ``pair``'s paired vehicles."""
    return veh[veh["vehicle_id"].astype(str).isin(pair.ids)]


def describe(pairs: dict[Path, Paired]) -> list[str]:
    """One line per group of runs: how many vehicles were compared and how many each run left out."""
    lines = []
    seen: dict[tuple, list[Paired]] = {}
    for p in pairs.values():
        seen.setdefault(p.group, []).append(p)
    for (name, seed, _), ps in seen.items():
        head = f"{name} seed {seed}: "
        if len(ps) == 1:
            lines.append(head + f"one run, nothing to pair with: {len(ps[0].ids)} finished vehicles "
                                f"({ps[0].unfinished} unfinished)")
            continue
        left = ", ".join(f"{p.run.name} {p.left_out}" for p in ps)
        unf = ", ".join(f"{p.run.name} {p.unfinished}" for p in ps)
        lines.append(head + f"paired on the {len(ps[0].ids)} vehicles that finished in every run ({len(ps)} "
                            f"runs); left out (finished there but not in every run): {left}; unfinished: {unf}")
    return lines
