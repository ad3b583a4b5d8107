"""IntersectionZoo's score, computed the way its authors compute it, on cosim run folders.

Which vehicles count (``code/env/environment.py``, ``_filtered_metrics`` and ``_collect_metrics``):
a vehicle counts when it *completed* its trip (SUMO arrival: it is in ``tripinfo.xml``) and was not
*present at warm-up*: seen on a main lane (an edge to or from ``TL``, or an internal lane) at any of
the first ``warmup_steps + 1`` states (the reset step and 50 warm-up steps; fcd labels
``0 .. warmup_steps * step_s``). A vehicle still on its ghost origin edge (``AA2A``, ``AB2A``) then
is not a warm-up vehicle.

Which CO2 (``regular_approach_vehicle_emission_<T>_<H>``, the column its notebooks score): grams per
counted vehicle emitted while on an *approach* lane (lane id starting ``A2TL`` .. ``F2TL``, the
``_intern`` half of a split approach included), not the whole trip; the mean over counted vehicles.
Throughput (``num_vehicle``) is the number of counted vehicles. Here the CO2 is SUMO's HBEFA4 of the
same steps: SUMO's HBEFA4 CO2 is its fuel times a constant of the fuel (3.11 petrol, 3.08 diesel;
checked per step on all 64 classes of :mod:`cosim.zoo.emissions`), so a vehicle's approach CO2 is its
approach fuel (the step log, ``steps.parquet``) times its trip ratio ``CO2_abs / fuel_abs``
(``tripinfo.xml``); the lane of each step comes from ``fcd.xml``. The MOVES surrogate of the same
group is scored on the same steps by :mod:`cosim.zoo.moves` when installed.

The benchmark's score (``benchmarking/slc_analysis.ipynb``, cells 6-10; ``atlanta_analysis.ipynb``
alike), implemented by :func:`benchmark_table` / :func:`paper_table`:

1. cell 6: per approach, the evaluations (3 per task, ``--eval_per_task`` in
   ``code/policy_evaluation.py``; here: the seeds) are *averaged first* (CO2 and throughput alike);
2. cell 7: the throughput rule on those means: the method *holds* when
   ``baseline_throughput <= method_throughput`` (a tie holds); otherwise it *falls* and the approach
   takes the baseline's CO2 and throughput (its benefit is 0);
3. cell 10: mean emission benefit = ``(sum_a E_base(a) - sum_a E_method(a)) / sum_a E_base(a)``: a
   ratio of sums over approaches of per-vehicle CO2, i.e. approaches weighted by their baseline CO2
   per vehicle, not a mean of per-approach percentages; throughput change likewise on the sums of
   throughput; held share = approaches held / approaches (cell 8).
4. cell 8's per-approach percentage ``(E_base - E_method) / E_base`` is what its histogram (and our
   CDF, :mod:`cosim.zoo.figures`) shows. Cell 9's "emission success percentage" counts approaches
   whose percentage is *negative* (the method emits more), despite its name.

Units: CO2 and fuel [g per vehicle], throughput [vehicles], times [s], benefits as fractions [-].
"""
from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from cosim.zoo.emissions import mix_name_of

APPROACH_LANE = re.compile(r"^[A-F]2TL")
"""IntersectionZoo's approach lanes (``_collect_metrics``: lane ids starting ``A2TL`` .. ``F2TL``)."""


@dataclass(frozen=True)
class ZooCounting:
    """How IntersectionZoo counts vehicles (``code/env/config.py`` defaults)."""

    warmup_steps: int = 50
    """steps after the reset step during which vehicles on main lanes are marked as warm-up [-]"""
    step_s: float = 0.5
    """simulation step [s]"""

    @property
    def warmup_end_s(self) -> float:
        """A vehicle seen on a main lane at an fcd label below this is a warm-up vehicle [s]."""
        return (self.warmup_steps + 1) * self.step_s


def edge_of(lane_id: str) -> str:
    """IntersectionZoo's ``get_edge_id``: the lane's edge, ``_intern`` removed (``A2TL_intern_0`` -> ``A2TL``)."""
    return lane_id.rsplit("_", 1)[0].split("_intern")[0]


def is_main_lane(lane_id: str) -> bool:
    """IntersectionZoo's ``is_main_lane``: an internal lane, or an edge from or to ``TL``."""
    return lane_id.startswith(":") or "TL" in edge_of(lane_id).split("2")


def read_fcd(path: Path) -> pd.DataFrame:
    """``fcd.xml`` -> one row per vehicle and step: time_s, vehicle_id, lane, speed_mps, accel_mps2,
    slope_deg (SUMO's slope in degrees)."""
    times, ids, lanes, speeds, accels, slopes = [], [], [], [], [], []
    t = 0.0
    for event, el in ET.iterparse(path, events=("start", "end")):
        if event == "start":
            if el.tag == "timestep":
                t = float(el.get("time"))
            continue
        if el.tag == "vehicle":
            times.append(t)
            ids.append(el.get("id"))
            lanes.append(el.get("lane", ""))
            speeds.append(float(el.get("speed", "nan")))
            accels.append(float(el.get("acceleration", "nan")))
            slopes.append(float(el.get("slope", "0")))
        elif el.tag == "timestep":
            el.clear()
    return pd.DataFrame({"time_s": times, "vehicle_id": ids, "lane": lanes, "speed_mps": speeds,
                         "accel_mps2": accels, "slope_deg": slopes})


def read_trips(path: Path) -> pd.DataFrame:
    """``tripinfo.xml`` -> one row per completed trip: vehicle_id, vtype, depart_s, arrival_s,
    duration_s, co2_trip_g, fuel_trip_g (the emissions device's absolute mg -> g)."""
    rows = []
    for _, el in ET.iterparse(path, events=("end",)):
        if el.tag != "tripinfo":
            continue
        em = el.find("emissions")
        co2 = float(em.get("CO2_abs")) / 1000.0 if em is not None else math.nan
        fuel = float(em.get("fuel_abs")) / 1000.0 if em is not None else math.nan
        rows.append((el.get("id"), el.get("vType", ""), float(el.get("depart")), float(el.get("arrival")),
                     float(el.get("duration")), co2, fuel))
        el.clear()
    return pd.DataFrame(rows, columns=["vehicle_id", "vtype", "depart_s", "arrival_s", "duration_s",
                                       "co2_trip_g", "fuel_trip_g"])


def vehicle_scores(run_dir: Path, counting: ZooCounting = ZooCounting(), moves=None) -> pd.DataFrame:
    """Per vehicle of a run folder (``fcd.xml``, ``tripinfo.xml``, ``steps.parquet``, ``vehicles.csv``):
    completed, warmup, counted, approach CO2 / fuel [g] (HBEFA4), trip CO2 / fuel [g], travel time [s],
    IntersectionZoo's stopping time (main-lane steps below 1 m/s x step [s]), cosim's stops,
    red-light violations and collisions, connected; ``approach_co2_moves_g`` when ``moves`` (a
    :class:`cosim.zoo.moves.MovesScorer`) is given."""
    run_dir = Path(run_dir)
    fcd = read_fcd(run_dir / "fcd.xml")
    trips = read_trips(run_dir / "tripinfo.xml").set_index("vehicle_id")
    steps = pd.read_parquet(run_dir / "steps.parquet", columns=["time_s", "vehicle_id", "fuel_sumo_mg"])
    cosim_veh = pd.read_csv(run_dir / "vehicles.csv").set_index("vehicle_id")
    fcd["main"] = [is_main_lane(lane) for lane in fcd["lane"]]
    fcd["approach"] = [bool(APPROACH_LANE.match(lane)) for lane in fcd["lane"]]
    fcd["time_key"] = np.round(fcd["time_s"].to_numpy() / counting.step_s).astype(np.int64)
    steps["time_key"] = np.round(steps["time_s"].to_numpy() / counting.step_s).astype(np.int64)
    fcd = fcd.merge(steps[["time_key", "vehicle_id", "fuel_sumo_mg"]], on=["time_key", "vehicle_id"], how="left")
    warm = set(fcd.loc[fcd["main"] & (fcd["time_s"] < counting.warmup_end_s - 1e-9), "vehicle_id"])
    seen_after = set(fcd.loc[fcd["main"] & (fcd["time_s"] >= counting.warmup_end_s - 1e-9), "vehicle_id"])
    appr = fcd[fcd["approach"]]
    fuel_appr_g = appr.groupby("vehicle_id")["fuel_sumo_mg"].sum() / 1000.0
    slow = fcd[fcd["main"] & (fcd["speed_mps"] < 1.0)].groupby("vehicle_id").size() * counting.step_s
    moves_g = moves.approach_co2_g(appr) if moves is not None else None
    rows = []
    for vid in pd.unique(fcd["vehicle_id"]):
        done = vid in trips.index
        tr = trips.loc[vid] if done else None
        ratio = float(tr["co2_trip_g"] / tr["fuel_trip_g"]) if done and tr["fuel_trip_g"] > 0 else math.nan
        fuel_a = float(fuel_appr_g.get(vid, 0.0))
        cv = cosim_veh.loc[vid] if vid in cosim_veh.index else None
        row = {"vehicle_id": vid, "mix_name": mix_name_of(vid), "completed": done, "warmup": vid in warm,
               "counted": bool(done and vid not in warm and vid in seen_after),
               "approach_fuel_g": fuel_a, "approach_co2_g": fuel_a * ratio if done else math.nan,
               "trip_co2_g": float(tr["co2_trip_g"]) if done else math.nan,
               "trip_fuel_g": float(tr["fuel_trip_g"]) if done else math.nan,
               "travel_time_s": float(tr["duration_s"]) if done else math.nan,
               "stopping_time_s": float(slow.get(vid, 0.0)),
               "stops": int(cv["stops"]) if cv is not None else 0,
               "red_light_violations": int(cv["red_light_violations"]) if cv is not None else 0,
               "collisions": int(cv["collisions"]) if cv is not None else 0,
               "connected": bool(cv["connected"]) if cv is not None and "connected" in cv else False}
        if moves_g is not None:
            row["approach_co2_moves_g"] = float(moves_g.get(vid, math.nan)) if done else math.nan
        rows.append(row)
    return pd.DataFrame(rows)


RUN_METRICS = ("throughput_veh", "co2_per_vehicle_g", "fuel_per_vehicle_g", "trip_co2_per_vehicle_g",
               "travel_time_s", "stopping_time_s", "stops_per_vehicle", "red_light_violations", "collisions",
               "co2_moves_per_vehicle_g", "vehicles", "completed", "warmup_vehicles", "connected_vehicles",
               "counted_connected")
"""The columns of one run's score (:func:`run_score`)."""


def run_score(run_dir: Path, counting: ZooCounting = ZooCounting(), moves=None) -> dict:
    """One run's score as IntersectionZoo's ``get_metrics`` aggregates it: throughput (counted vehicles),
    CO2 / fuel per counted vehicle on the approach [g], whole-trip CO2 [g], mean travel and stopping
    time [s], stops per vehicle, and, over *every* vehicle of the run, red-light violations and
    collisions (a safety count leaves nobody out)."""
    veh = vehicle_scores(run_dir, counting, moves)
    c = veh[veh["counted"]]

    def mean(col: str) -> float:
        return float(c[col].mean()) if len(c) and col in c else math.nan

    return {"throughput_veh": int(len(c)), "co2_per_vehicle_g": mean("approach_co2_g"),
            "fuel_per_vehicle_g": mean("approach_fuel_g"), "trip_co2_per_vehicle_g": mean("trip_co2_g"),
            "travel_time_s": mean("travel_time_s"), "stopping_time_s": mean("stopping_time_s"),
            "stops_per_vehicle": mean("stops"), "red_light_violations": int(veh["red_light_violations"].sum()),
            "collisions": int(veh["collisions"].sum()), "co2_moves_per_vehicle_g": mean("approach_co2_moves_g"),
            "vehicles": int(len(veh)), "completed": int(veh["completed"].sum()),
            "warmup_vehicles": int(veh["warmup"].sum()), "connected_vehicles": int(veh["connected"].sum()),
            "counted_connected": int(c["connected"].sum())}


# ---- the benchmark's score over approaches ------------------------------------------------------

KEYS = ("intersection", "approach")


def apply_throughput_rule(base: pd.DataFrame, method: pd.DataFrame, co2: str = "co2_per_vehicle_g",
                          throughput: str = "throughput_veh") -> pd.DataFrame:
    """Cell 7 of ``slc_analysis.ipynb`` on per-approach *means over evaluations* (one row per
    intersection x approach in each table): ``held`` when base throughput <= method throughput; a
    fallen approach takes the baseline's CO2 and throughput. Returns per approach: base_co2_g,
    method_co2_g (after the rule), base_throughput, method_throughput (after the rule), raw_co2_g,
    raw_throughput (before it), held, benefit (``(base - method) / base``, cell 8)."""
    b = base.set_index(list(KEYS))[[co2, throughput]]
    m = method.set_index(list(KEYS))[[co2, throughput]]
    missing = b.index.difference(m.index)
    if len(missing):
        raise ValueError(f"the method has no runs for {len(missing)} approaches of the baseline, e.g. {missing[0]}")
    m = m.loc[b.index]
    held = b[throughput].to_numpy() <= m[throughput].to_numpy()
    out = pd.DataFrame({"base_co2_g": b[co2].to_numpy(), "raw_co2_g": m[co2].to_numpy(),
                        "base_throughput": b[throughput].to_numpy(), "raw_throughput": m[throughput].to_numpy(),
                        "held": held}, index=b.index)
    out["method_co2_g"] = np.where(held, out["raw_co2_g"], out["base_co2_g"])
    out["method_throughput"] = np.where(held, out["raw_throughput"], out["base_throughput"])
    out["benefit"] = (out["base_co2_g"] - out["method_co2_g"]) / out["base_co2_g"]
    return out.reset_index()


def summarize(rule: pd.DataFrame) -> dict:
    """Cells 8 and 10: mean emission benefit (ratio of sums), approaches held (share), throughput
    change (ratio of sums), approaches that emit more (cell 9's count), number of approaches."""
    if rule.empty:
        return {"approaches": 0, "emission_benefit": math.nan, "throughput_held": math.nan,
                "throughput_change": math.nan, "emits_more": math.nan}
    base_e, meth_e = rule["base_co2_g"].sum(), rule["method_co2_g"].sum()
    base_n, meth_n = rule["base_throughput"].sum(), rule["method_throughput"].sum()
    n = len(rule)
    return {"approaches": n,
            "emission_benefit": float((base_e - meth_e) / base_e) if base_e > 0 else math.nan,
            "throughput_held": float(rule["held"].mean()) if n else math.nan,
            "throughput_change": float((meth_n - base_n) / base_n) if base_n > 0 else math.nan,
            "emits_more": float((rule["benefit"] < 0).mean()) if n else math.nan}


def eval_means(runs: pd.DataFrame, co2: str = "co2_per_vehicle_g") -> pd.DataFrame:
    """Cell 6: per controller, penetration and approach, the mean over evaluations (seeds) of CO2 and
    throughput. Runs with no counted vehicle (CO2 NaN) are dropped from the CO2 mean as pandas does."""
    cols = ["controller", "penetration", *KEYS]
    return runs.groupby(cols, as_index=False)[[co2, "throughput_veh"]].mean()


def benchmark_table(runs: pd.DataFrame, baseline: str = "sumo", co2: str = "co2_per_vehicle_g") -> pd.DataFrame:
    """Per controller (not the baseline), penetration and approach: the rule applied to the means over
    seeds, the baseline being ``baseline`` at the same penetration (the same route files, nobody
    controlled), both over the (approach, seed) units that both have finished. Columns of
    :func:`apply_throughput_rule` plus controller and penetration."""
    parts = []
    unit = [*KEYS, "seed"]
    for (ctrl, pen), m in runs.groupby(["controller", "penetration"]):
        if ctrl == baseline:
            continue
        b = runs[(runs["controller"] == baseline) & (runs["penetration"] == pen)]
        pairs = b[unit].merge(m[unit].drop_duplicates(), on=unit)        # units run by both (same route file)
        if pairs.empty:
            continue
        b, m = b.merge(pairs, on=unit), m.merge(pairs, on=unit)
        r = apply_throughput_rule(eval_means(b, co2), eval_means(m, co2), co2)
        r.insert(0, "penetration", pen)
        r.insert(0, "controller", ctrl)
        parts.append(r)
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def paper_table(runs: pd.DataFrame, baseline: str = "sumo", co2: str = "co2_per_vehicle_g",
                confidence: float = 0.95) -> pd.DataFrame:
    """The paper's table per controller and penetration: mean emission benefit, approaches with
    throughput held, throughput change (all as the notebooks compute them on the means over seeds),
    and, for each, a ``confidence`` t-interval half-width over seeds (the score recomputed on each
    seed alone: the spread of one evaluation; NaN with fewer than 2 seeds). Also the run totals of
    red-light violations and collisions, and the seeds and approaches covered."""
    from scipy import stats

    rows = []
    table = benchmark_table(runs, baseline, co2)
    if table.empty:
        return pd.DataFrame()
    for (ctrl, pen), rule in table.groupby(["controller", "penetration"]):
        s = summarize(rule)
        sub = runs[(runs["penetration"] == pen) & runs["controller"].isin([ctrl, baseline])]
        seeds = sorted(set(sub.loc[sub["controller"] == ctrl, "seed"]) & set(sub.loc[sub["controller"] == baseline, "seed"]))
        per_seed = []
        for sd in seeds:
            t = benchmark_table(sub[sub["seed"] == sd], baseline, co2)
            per_seed.append(summarize(t[t["controller"] == ctrl] if len(t) else t))
        row = {"controller": ctrl, "penetration": pen, **s, "seeds": len(seeds)}
        for key in ("emission_benefit", "throughput_held", "throughput_change"):
            vals = np.array([p[key] for p in per_seed], dtype=float)
            vals = vals[np.isfinite(vals)]
            if len(vals) >= 2:
                half = stats.t.ppf(0.5 + confidence / 2, len(vals) - 1) * vals.std(ddof=1) / math.sqrt(len(vals))
            else:
                half = math.nan
            row[f"{key}_ci"] = float(half)
        own = runs[(runs["controller"] == ctrl) & (runs["penetration"] == pen)]
        row["red_light_violations"] = int(own["red_light_violations"].sum())
        row["collisions"] = int(own["collisions"].sum())
        rows.append(row)
    return pd.DataFrame(rows)


PUBLISHED = (
    {"method": "DDPG", "penetration": 1 / 3, "approaches": 1048, "emission_benefit": -0.018470477731575428,
     "throughput_held": 0.801526717557252, "throughput_change": 0.06475386025736324},
    {"method": "PPO", "penetration": 1 / 3, "approaches": 1048, "emission_benefit": -0.09586707020784825,
     "throughput_held": 0.12881679389312978, "throughput_change": 0.015395758904151042},
)
"""IntersectionZoo's published Salt Lake City rows (``benchmarking/slc_analysis.ipynb``, outputs of cells 8
and 10; MOVES surrogate at 68 °F / 46 %, 3 evaluations per approach, 1/3 connected)."""


STATS_PREFIX = "evaluation_sampler_results_custom_metrics_"
"""Column prefix of IntersectionZoo's ``eval_results/<city>/<method>/stats.csv`` (RLlib's flattened results)."""


def stats_csv_runs(path: Path, controller: str, temperature_humidity: str = "68_46") -> pd.DataFrame:
    """One of IntersectionZoo's ``stats.csv`` as rows for :func:`benchmark_table`: per evaluation, the
    intersection and approach ids, its CO2 column ``regular_approach_vehicle_emission_<T>_<H>_mean``
    and ``num_vehicle_mean`` (cells 3-5 of ``slc_analysis.ipynb``)."""
    cols = {f"{STATS_PREFIX}regular_approach_vehicle_emission_{temperature_humidity}_mean": "co2_per_vehicle_g",
            f"{STATS_PREFIX}num_vehicle_mean": "throughput_veh",
            f"{STATS_PREFIX}intersection_id_mean": "intersection", f"{STATS_PREFIX}single_approach_mean": "approach"}
    df = pd.read_csv(path, usecols=list(cols)).rename(columns=cols)
    df["intersection"] = df["intersection"].astype(str)
    df["approach"] = df["approach"].astype(str)
    df["seed"] = df.groupby(["intersection", "approach"]).cumcount()
    df["controller"], df["penetration"] = controller, 1 / 3
    return df


def published_score(idm_csv: Path, method_csv: Path, temperature_humidity: str = "68_46") -> dict:
    """The notebook's score of a method from two ``stats.csv`` files (IDM and the method), as cells 6-10
    compute it: evaluations averaged per approach first, then the rule and the ratio of sums."""
    runs = pd.concat([stats_csv_runs(idm_csv, "sumo", temperature_humidity),
                      stats_csv_runs(method_csv, "method", temperature_humidity)], ignore_index=True)
    means = eval_means(runs)
    base, meth = means[means["controller"] == "sumo"], means[means["controller"] == "method"]
    return summarize(apply_throughput_rule(base, meth))
