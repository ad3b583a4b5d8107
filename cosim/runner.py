"""One co-simulation run into a run folder, written atomically (complete or absent).

``run_once`` builds the SUMO inputs, drives the loop, computes the metrics and writes everything into
a temporary sibling folder that is renamed into place at the end. A complete folder whose
``input_hash`` matches is reused instead of recomputed. Only a folder that cosim wrote itself is ever
replaced (:mod:`cosim.outdir`); temporary folders left by a killed run of the same target are removed.
Wall-clock figures go to ``timing.json``; ``vehicles.csv`` and ``summary.json`` depend only on the inputs.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from dataclasses import dataclass
from fnmatch import fnmatch
from functools import lru_cache
from pathlib import Path

import pandas as pd

from cosim import interrupts
from cosim.settings.config import Scenario, ScenarioError
from cosim.results.classes import add_classes, class_summary
from cosim.sim.equipment import glosa_device_options
from cosim.results.network_metrics import network_summary, network_vehicle_metrics, read_tripinfo, red_crossings
from cosim.sim.spat_files import write_spat
from cosim.sim.loop import CROSSING_COLUMNS, LOG_COLUMNS, SIGNAL_COLUMNS, add_power_demand, run_loop
from cosim.results.metrics import json_safe, solve_percentiles, solver_timing, summary, vehicle_metrics
from cosim.atomic import replace_folder, tmp_name
from cosim.outdir import check_run_dir, clean_stale_tmp, make_dirs, read_manifest, run_files, unwritable
from cosim.sim.plant import SumoPlant, glosa_explicit_fits
from cosim.planner.context import ControllerContext
from cosim.planner.registry import controller_spec, make_fleet
from cosim.sim.sumo_inputs import build_any

MANIFEST = "manifest.json"
TIMING = "timing.json"


@dataclass(frozen=True)
class RunResult:
    out_dir: Path
    vehicles: pd.DataFrame
    summary: dict
    wall_s: float
    reused: bool = False
    timing: dict | None = None                  # timing.json: wall-clock figures of the run
    removed_tmp: tuple[Path, ...] = ()          # stale temporary folders of this target that were removed


# The cache key of a run folder is every source file of the packages (``.py`` and ``.c``: the default MPC
# solver is C) except those that cannot change a run: commands, tables, reports, figures, replay, sweeps
# (they call run_once or read finished folders), the offline energy stage and gym. A new or forgotten
# module is therefore keyed (it fails safe: runs are recomputed). Patterns are fnmatch globs relative to
# the repository; a leading "!" keys a file that an earlier pattern left out. tests/test_run_cache_key.py
# checks that every module a run imports is keyed and that each pattern still matches a file.
KEY_PACKAGES = ("cosim", "sumo_net")
KEY_SUFFIXES = (".py", ".c", ".h")
NOT_RUN_SOURCES = (
    "cosim/cli.py", "cosim/commands/console.py", "cosim/results/class_table.py",            # CLI only
    "cosim/commands/scenario.py", "cosim/commands/scenario_pool.py", "cosim/results/bound_joint.py",
    "cosim/results/report_md.py", "cosim/results/traffic_report.py", "cosim/figures/*",   # reports and figures
    "cosim/replay/export.py", "cosim/replay/*",                                # replay of finished runs
    "cosim/sweep/*", "cosim/gym/*", "cosim/zoo/*",
    "cosim/energy/*", "!cosim/energy/__init__.py", "!cosim/energy/settings.py",   # offline energy stage;
    # its settings (and so the package) load with every scenario
)
# Scenario sections that do not change a run: what to run, the offline energy stage, free text.
NON_RUN_KEYS = ("run", "energy", "description", "name")


def _not_run_source(rel: str) -> bool:
    out = False
    for pattern in NOT_RUN_SOURCES:
        if fnmatch(rel, pattern.lstrip("!")):
            out = not pattern.startswith("!")
    return out


def keyed_files(root: Path | None = None) -> tuple[Path, ...]:
    """The files whose bytes key cached runs (see :data:`NOT_RUN_SOURCES`), sorted, under ``root`` (the
    repository holding ``cosim/`` and ``sumo_net/``; default: this installation's)."""
    root = Path(__file__).resolve().parents[1] if root is None else Path(root)
    files = []
    for pkg in KEY_PACKAGES:
        for p in (root / pkg).rglob("*"):
            rel = p.relative_to(root).as_posix()
            if p.suffix in KEY_SUFFIXES and "__pycache__" not in p.parts and p.is_file() and not _not_run_source(rel):
                files.append(p)
    return tuple(sorted(files, key=lambda p: p.relative_to(root).as_posix()))


def code_hash_of(root: Path) -> str:
    """Hash of :func:`keyed_files` under ``root`` (relative paths and contents) [hex, 16 chars]."""
    h = hashlib.sha256()
    root = Path(root)
    for p in keyed_files(root):
        h.update(p.relative_to(root).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


@lru_cache(maxsize=1)
def code_hash() -> str:
    """Hash of the sources a run depends on (:func:`keyed_files`): a change there invalidates cached runs."""
    return code_hash_of(Path(__file__).resolve().parents[1])


@lru_cache(maxsize=1)
def versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("cosim", "libsumo", "eclipse-sumo", "casadi", "numpy", "pandas"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "n/a"
    return out


def input_hash(sc: Scenario, controller: str, options: dict) -> str:
    """What a run's results depend on: the scenario's run-relevant keys, controller, options, code."""
    scen = {k: v for k, v in sc.to_dict().items() if k not in NON_RUN_KEYS}
    files = ""
    if sc.network.external:         # a user's files may change while the Scenario does not
        from cosim.sim.sumo_inputs import input_digest

        try:
            files = input_digest(sc)
        except (OSError, ValueError, SyntaxError):   # unreadable (ParseError): the build says why
            files = "unreadable"
    blob = json.dumps({"scenario": scen, "controller": controller, "options": options,
                       "code": code_hash(), "user_files": files}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def load_run(out_dir: Path) -> RunResult:
    m = json.loads((out_dir / MANIFEST).read_text())
    try:
        timing = json.loads((out_dir / TIMING).read_text())
    except (OSError, ValueError):
        timing = None
    return RunResult(out_dir, pd.read_csv(out_dir / "vehicles.csv"),
                     json.loads((out_dir / "summary.json").read_text()), m["wall_s"], reused=True, timing=timing)


def run_inputs(sc: Scenario, controller: str, options: dict) -> dict:
    """What the user chose for a run (scenario keys that affect it, controller, options), without the
    code: two runs with equal inputs differ only by the version of cosim that made them."""
    return {"scenario": {k: v for k, v in sc.to_dict().items() if k not in NON_RUN_KEYS},
            "controller": controller, "options": options}


def check_replace(out_dir: Path, sc: Scenario, controller: str, options: dict) -> None:
    """Raise if ``out_dir`` holds a run made from other inputs (pass ``replace=True`` to replace it)."""
    prev = read_manifest(out_dir)
    if prev is None:
        return
    old = {"scenario": {k: v for k, v in prev.get("scenario", {}).items() if k not in NON_RUN_KEYS},
           "controller": prev.get("controller"), "options": prev.get("controller_options")}
    new = json.loads(json.dumps(run_inputs(sc, controller, options)))
    if old != new:
        diff = _first_difference(old, new)
        raise ScenarioError(f"{out_dir}: holds a run with other inputs ({diff}); use --force to replace it, or "
                            f"--out for another folder")


def _first_difference(old, new, prefix: str = "") -> str:
    if isinstance(old, dict) and isinstance(new, dict):
        for k in sorted(set(old) | set(new), key=str):
            if old.get(k) != new.get(k):
                return _first_difference(old.get(k), new.get(k), f"{prefix}{k}.")
    return f"{prefix.rstrip('.')} was {json.dumps(old)}, now {json.dumps(new)}"


def is_complete(out_dir: Path, ihash: str | None = None) -> bool:
    try:
        m = json.loads((Path(out_dir) / MANIFEST).read_text())
    except (OSError, ValueError):
        return False
    return bool(m.get("complete")) and (ihash is None or m.get("input_hash") == ihash)


class _FreshProcess(Exception):
    """This run must go to a fresh process (libsumo keeps the GLOSA device's explicit ids per process)."""


def run_once(sc: Scenario, controller: str, out_dir: Path, glosa_range_m: float | None = None,
             reuse: bool = True, keep_sumo_outputs: bool = True, replace: bool = True) -> RunResult:
    """Run ``controller`` on ``sc`` into ``out_dir`` and return its metrics (see :func:`_run_once`).

    A GLOSA run whose equipped vehicles differ from those this process already gave SUMO runs in a
    fresh interpreter (``cosim.sim.plant.glosa_explicit_fits``): same inputs, same result, about a second
    more."""
    args = (sc, controller, out_dir, glosa_range_m, reuse, keep_sumo_outputs, replace)
    try:
        return _run_once(*args)
    except _FreshProcess:
        return _in_fresh_interpreter(args)


def _in_fresh_interpreter(args: tuple) -> RunResult:
    """``_run_once(*args)`` in a new Python process. A subprocess, not multiprocessing: sweep and scenario
    pool workers are daemonic and may not have children of their own."""
    import pickle
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory(prefix="cosim-run-") as d:
        job = Path(d) / "job.pkl"
        job.write_bytes(pickle.dumps(args))
        proc = subprocess.run([sys.executable, "-c", "import sys; from cosim.runner import _child; _child(sys.argv[1])",
                               str(job)], capture_output=True, text=True)
        out = Path(d) / "result.pkl"
        if not out.is_file():
            raise RuntimeError(f"a run in a fresh process failed (exit {proc.returncode}): "
                               f"{proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else 'no output'}")
        ok, value = pickle.loads(out.read_bytes())
    if not ok:
        raise value
    return value


def _child(job_path: str) -> None:
    """Entry of :func:`_in_fresh_interpreter`'s process: run the job, pickle (ok, result or error)."""
    import pickle

    job = Path(job_path)
    try:
        result = (True, _run_once(*pickle.loads(job.read_bytes())))
    except Exception as exc:          # the parent re-raises it (as text if it does not pickle)
        try:
            pickle.dumps(exc)
            result = (False, exc)
        except Exception:
            result = (False, RuntimeError(f"{type(exc).__name__}: {exc}"))
    (job.parent / "result.pkl").write_bytes(pickle.dumps(result))


def _run_once(sc: Scenario, controller: str, out_dir: Path, glosa_range_m: float | None = None,
             reuse: bool = True, keep_sumo_outputs: bool = True, replace: bool = True) -> RunResult:
    """Run ``controller`` on ``sc`` into ``out_dir`` and return its metrics.

    ``reuse``: return a complete folder of the same inputs and code as it is. ``replace``: replace a run
    folder of other inputs (else that is a :class:`ScenarioError`). A folder that cosim did not write is
    never replaced (:func:`cosim.outdir.check_run_dir`)."""
    interrupts.ensure_installed()
    out_dir = Path(out_dir)
    ctx = ControllerContext.from_scenario(sc)          # what the controllers get of the scenario
    spec = controller_spec(controller, ctx, glosa_range_m)
    ihash = input_hash(sc, controller, spec.options)
    # a folder made without SUMO's outputs (keep_sumo_outputs=False) is not reused when they are asked for
    if reuse and is_complete(out_dir, ihash) and (not keep_sumo_outputs or (out_dir / "fcd.xml").is_file()):
        return load_run(out_dir)
    check_run_dir(out_dir)
    if not replace:
        check_replace(out_dir, sc, controller, spec.options)
    t_start = time.perf_counter()
    make_dirs(out_dir.parent, out_dir)
    removed = tuple(clean_stale_tmp(out_dir))
    tmp = tmp_name(out_dir)
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        try:
            tmp.mkdir()
        except OSError as exc:
            raise unwritable(out_dir, exc) from None
        files, init = build_any(sc, (tmp / "sumo").absolute())  # corridor: InitialState; [network] sumocfg: RouteDemand
        ids = [v[0] for v in init.vehicles]              # every vehicle of the route files, depart order
        order = {vid: i for i, vid in enumerate(ids)}
        connected = set(init.connected)                   # cosim.sim.equipment: one rule for every network
        options = spec.sumo_options + (glosa_device_options(connected) if spec.name == "glosa" else ())
        if spec.name == "glosa" and not glosa_explicit_fits(ids, connected):
            raise _FreshProcess()
        fleet = make_fleet(controller, ctx) if spec.commands_speed else None
        t_loop = time.perf_counter()
        with SumoPlant(files, sc.sim.step_s, tmp, options, write_outputs=keep_sumo_outputs) as plant:
            res = run_loop(plant, sc, spec, fleet, order, connected, getattr(init, "end_s", None))
        loop_s = time.perf_counter() - t_loop
        df = pd.DataFrame(res.rows, columns=list(LOG_COLUMNS))
        add_power_demand(df, sc)
        df.to_parquet(tmp / "steps.parquet", index=False)
        crossings = pd.DataFrame(res.crossings, columns=list(CROSSING_COLUMNS))
        crossings.to_csv(tmp / "crossings.csv", index=False)
        write_spat(res, sc, tmp)      # issue 12: forecasts beside the real switches, learned model
        pd.DataFrame(res.signals, columns=list(SIGNAL_COLUMNS)).to_csv(tmp / "signals.csv", index=False)
        if sc.network.external:       # the whole trip is the measured segment (cosim.results.network_metrics)
            veh = network_vehicle_metrics(df, read_tripinfo(tmp / "tripinfo.xml"), crossings, res.collisions,
                                          controller)
        else:
            veh = vehicle_metrics(df, sc, res.corridor, controller, res.collisions,
                                  red_by_vehicle=red_crossings(crossings))
        veh = add_classes(veh, df, connected)
        veh.to_csv(tmp / "vehicles.csv", index=False)
        interrupts.check()
        wall = time.perf_counter() - t_start
        extra = {"controller_options": spec.options, "steps": res.steps, "teleports": len(res.teleports),
                 "stop_link_handovers": len(res.stop_link_handovers),
                 "lane_change_handovers": len(res.lane_change_handovers),
                 "yield_handovers": len(res.yield_handovers),
                 "cooperation_handovers": len(res.cooperation_handovers),
                 "stop_windows": (res.channel or {}).get("stop_windows", 0)}     # cosim.sim.stop_window
        if sc.network.external:
            summ = network_summary(veh, sc, controller, extra)
        else:
            summ = summary(veh, sc, controller, extra, res.corridor)
        last_tls = res.corridor.programs[-1].tls_id if res.corridor and res.corridor.programs else ""
        summ.update(class_summary(veh, crossings, "" if sc.network.external else last_tls))
        summ["warnings"] = list(getattr(init, "warnings", ()))      # capacity, nothing to plan for, ...
        summ = json_safe(summ)                              # NaN -> null: summary.json is strict JSON
        (tmp / "summary.json").write_text(json.dumps(summ, indent=2, allow_nan=False))
        timing = {"wall_s": wall, "loop_s": loop_s, "controller_s": res.controller_s,
                  "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "solver_per_vehicle": solver_timing(df)}
        per = list(timing["solver_per_vehicle"].values())
        if per:
            timing["solve_ms_p50"] = float(pd.Series([p["solve_ms_p50"] for p in per]).median())
            timing["solve_ms_p95"] = max(p["solve_ms_p95"] for p in per)
        timing.update(solve_percentiles(df))            # over all solves of the run (issue 29)
        timing["controller_share_of_wall"] = res.controller_s / wall if wall > 0 else 0.0
        (tmp / TIMING).write_text(json.dumps(timing, indent=2))
        manifest = {"tool": "cosim", "scenario": sc.to_dict(), "scenario_digest": sc.digest(),
                    "controller": controller, "controller_options": spec.options, "seed": sc.seed,
                    "versions": dict(versions()), "code_hash": code_hash(), "input_hash": ihash, "wall_s": wall,
                    "steps": res.steps, "connected": sorted(connected, key=order.__getitem__), "complete": True,
                    "created": timing["created"], "files": sorted(run_files(tmp) + [MANIFEST])}
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=2))
        check_run_dir(out_dir)            # again: someone may have put files there during the run
        replace_folder(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return RunResult(out_dir, veh, summ, wall, timing=timing, removed_tmp=removed)
