"""MPC speed planner (issue 3): per-solve time, speed-up over plain Opti + IPOPT, closed-loop wall
time, JIT compile time, and what the V2V plan buys.

- **Per solve** at horizons 10, 20, 40: the observations of one corridor8 closed loop are replayed,
  in order, through fresh controllers (so warm starts are realistic); each step's ``solve_ms`` is
  the wall time of the solver call. Reference, same instances and same run: the same problem written
  with ``Opti`` and solved by IPOPT (:class:`cosim.planner.mpc_opti.OptiReference`), warm-started
  from its previous solution; and the production code with ``mpc.solver = ipopt``.
- **Closed loop**: wall time of one corridor8 run under ``mpc`` and, as the reference, under
  ``sumo`` (SUMO's own car-following), same scenario and seed.
- **JIT**: generating + compiling the C code into an empty cache, then loading it from the cache.
- **V2V**: corridor8 on 5 seeds with ``mpc.use_leader_plan`` true (the leader's broadcast plan) and
  false (conservative constant-acceleration prediction from the leader's state).
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from cosim.settings.config import load_scenario
from cosim.planner.context import ControllerContext
from cosim.runner import run_once

ROOT = Path(__file__).resolve().parents[1]
HORIZONS = (10, 20, 40)
REFERENCE_SOLVES = 150          # Opti solves per horizon (its ~10-30 ms each dominate the bench)


def _record(sc, out: Path) -> tuple[dict, object]:
    """One closed-loop corridor8 run (reference backend); every observation of each vehicle, in order."""
    from bench.bench_mpc_scaling import record_steps

    steps, res = record_steps(sc.with_overrides({"mpc.backend": "fatrop"}), out)
    rec: dict[str, list] = {}
    for obs in steps:
        for vid, o in obs.items():
            rec.setdefault(vid, []).append(o)
    return rec, res


def _replay(sc, rec: dict, n: int, solver: str, reference_every: int) -> dict:
    from cosim.planner.mpc import MPCController
    from cosim.planner.mpc_opti import OptiReference

    sc = sc.with_overrides({"mpc.horizon_steps": n, "mpc.solver": solver})
    ms, iters, fails, ref_ms, ref_fail, ref_gap = [], [], 0, [], 0, []
    opti, w_ref = None, {}
    count = 0
    for vid, seq in rec.items():
        ctl = MPCController(ControllerContext.from_scenario(sc), seq[0].index)
        for obs in seq:
            cmd = ctl.make_step(obs)
            ms.append(cmd.solve.solve_ms)
            iters.append(cmd.solve.iterations)
            fails += int(not cmd.solve.success)
            count += 1
            if reference_every and count % reference_every == 0 and len(ref_ms) < REFERENCE_SOLVES:
                if opti is None:
                    opti = OptiReference(n, ctl.vmin, ctl.vmax, ctl.decel, ctl.accel)
                t0 = time.perf_counter()
                w = opti.solve(ctl.p.copy(), w_ref.get(vid))
                ref_ms.append((time.perf_counter() - t0) * 1e3)
                if w is None:
                    ref_fail += 1
                else:
                    w_ref[vid] = w
                    if cmd.solve.success:
                        ref_gap.append(float(np.abs(ctl.layout.split(w)[1] - ctl.layout.split(ctl.w_prev)[1]).max()))
    out = {"solves": len(ms), "median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
           "mean_iterations": float(np.mean(iters)), "failures": fails}
    if ref_ms:
        out["opti_ipopt"] = {"solves": len(ref_ms), "median_ms": float(np.median(ref_ms)),
                             "p95_ms": float(np.percentile(ref_ms, 95)), "failures": ref_fail,
                             "max_speed_difference_mps": float(max(ref_gap)) if ref_gap else None}
    return out


def _jit(n: int) -> dict:
    from cosim.planner import mpc_cache
    from cosim.planner.mpc_problem import build_symbolic, solver_options

    with tempfile.TemporaryDirectory() as d:
        sym = build_symbolic(n)
        opts = solver_options("fatrop", sym, 1e-4, 100)
        key = mpc_cache.problem_key(n, "fatrop")
        lib, compile_s = mpc_cache._compile(sym, "fatrop", opts, Path(d), key)
        t0 = time.perf_counter()
        _, again = mpc_cache._compile(sym, "fatrop", opts, Path(d), key)
        import casadi as ca

        ca.nlpsol("mpc", "fatrop", str(lib), opts)
        load_s = time.perf_counter() - t0
    return {"horizon": n, "generate_and_compile_s": compile_s, "load_from_cache_s": load_s,
            "recompiled_on_reuse": again > 0.0}


def _v2v(sc, base: Path) -> dict:
    rows = {}
    for flag in (True, False):
        fuel, exit_, margin, gaps, fb, over = [], [], [], [], 0, 0
        for seed in (1, 2, 3, 4, 5):
            s = sc.with_overrides({"seed": seed, "mpc.use_leader_plan": flag})
            res = run_once(s, "mpc", base / f"v2v-{flag}-{seed}", reuse=False, keep_sumo_outputs=False)
            st = pd.read_parquet(res.out_dir / "steps.parquet")
            late = st[(st["time_s"] >= 10.0) & st["gap_m"].notna()]
            m = late["gap_m"] - (s.vehicle.min_gap_m + s.mpc.time_headway_s * late["speed_mps"])
            margin.append(float(m.min()))
            gaps.append(float(late["gap_m"].min()))
            fuel.append(float(res.vehicles["fuel_sumo_g"].mean()))
            exit_.append(float(res.vehicles["exit_time_s"].mean()))
            fb += int(res.vehicles["solver_failures"].sum())
            over += int(res.vehicles["overrides"].sum())
        rows["with_plan" if flag else "without_plan"] = {
            "mean_fuel_sumo_g": statistics.mean(fuel), "mean_exit_time_s": statistics.mean(exit_),
            "min_gap_after_10s_m": min(gaps), "min_safe_gap_margin_after_10s_m": min(margin),
            "solver_fallbacks": fb, "overrides": over}
    w, wo = rows["with_plan"], rows["without_plan"]
    rows["plan_minus_no_plan"] = {k: w[k] - wo[k] for k in w}
    return rows


def run() -> dict:
    sc = load_scenario(ROOT / "scenarios" / "corridor8.toml")
    figures: dict = {}
    with tempfile.TemporaryDirectory() as d:
        base = Path(d)
        figures["jit"] = _jit(20)
        t0 = time.perf_counter()
        rec, res = _record(sc, base / "record")
        record_wall = time.perf_counter() - t0
        # the plain closed loop (no observation recording), median of 3, beside the sumo run
        walls, ctrl = [], []
        for i in range(3):
            t0 = time.perf_counter()
            r = run_once(sc, "mpc", base / f"mpc-{i}", reuse=False, keep_sumo_outputs=False)
            walls.append(time.perf_counter() - t0)
            ctrl.append(r.timing["controller_s"])
        refs = [run_once(sc, "sumo", base / f"sumo-{i}", reuse=False, keep_sumo_outputs=False).wall_s
                for i in range(3)]
        mpc_wall, sumo_wall = statistics.median(walls), statistics.median(refs)
        figures["closed_loop"] = {
            "mpc_wall_s": mpc_wall, "mpc_wall_s_runs": walls, "mpc_controller_s": statistics.median(ctrl),
            "steps": res.summary["steps"], "sumo_wall_s": sumo_wall, "ratio_mpc_over_sumo": mpc_wall / sumo_wall,
            "recording_run_wall_s": record_wall, "target_wall_s": 10.0}
        per = {}
        for n in HORIZONS:
            entry = _replay(sc, rec, n, "fatrop", reference_every=max(1, sum(map(len, rec.values())) // REFERENCE_SOLVES))
            entry["ipopt_same_nlp"] = _replay(sc, {k: v[:120] for k, v in rec.items()}, n, "ipopt", 0)
            if "opti_ipopt" in entry:
                entry["speedup_vs_opti_ipopt"] = entry["opti_ipopt"]["median_ms"] / entry["median_ms"]
            per[str(n)] = entry
        figures["per_solve"] = per
        figures["target"] = {"median_ms_at_20": 1.0, "speedup_vs_opti": 10.0}
        figures["v2v"] = _v2v(sc, base)
    return figures
