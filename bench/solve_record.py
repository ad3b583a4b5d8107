"""Record every batched solve of a real run, then time and compare C solver builds on the recording
(issue 29 item 2: the solve's cost per iteration and its iterations).

``python -m bench.solve_record record SCENARIO OUT.npz [key=value ...]`` runs ``mpc`` on the scenario
(the overrides as in ``cosim run --set``) with the C solve on one thread and writes every call's
parameters, warm starts, limits and results to ``OUT.npz`` (the concatenated rows and each call's size).

``python -m bench.solve_record compare OUT.npz [--source FILE.c] [--repeat N] [--early-exit]`` solves the
recorded problems again with this tree's ``mpc_batch.c`` (and with ``FILE.c`` if given), checks the
results against the recording bit for bit (decision vectors, flags, iterations), and prints the CPU per
solve (p50 / p95 / p99 over the recorded calls, in the recorded batches) and the total, best of
``--repeat``. ``--settle MPS`` also solves them with the early stop at ``MPS`` (off by default,
:func:`cosim.planner.mpc_batch_c.early_stop_mps`) and reports the largest first-stage speed (command)
difference from the recording and the iterations saved. (A ``FILE.c`` from before the early stop, e.g.
4bcb652's, takes one argument fewer; the extra double is ignored under the x86-64 calling convention.)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from cosim.planner import mpc_batch_c
from cosim.planner.mpc_batch_c import CBatch


def record(scenario: Path, out: Path, overrides: dict) -> int:
    """Run ``mpc`` on ``scenario`` recording each batched solve; the number of solves recorded."""
    from cosim.runner import run_once
    from cosim.settings.config import load_scenario
    import tempfile

    sc = load_scenario(scenario, overrides)
    rows: dict[str, list] = {k: [] for k in ("P", "W0", "lim", "W", "ok", "it")}
    sizes: list[int] = []
    solve = CBatch.solve
    layout_n: list[int] = []

    def recording(self, P, W0, limits=None, threads=None):
        res = solve(self, P, W0, limits, 1)
        for k, v in zip(rows, (P, W0, limits, *res[:3])):
            rows[k].append(np.array(v))
        sizes.append(len(P))
        layout_n.append(self.lay.n)
        return res

    mpc_batch_c.THREADS = 1
    CBatch.solve = recording
    try:
        with tempfile.TemporaryDirectory() as tmp:
            run_once(sc, "mpc", Path(tmp) / "run", reuse=False, keep_sumo_outputs=False)
    finally:
        CBatch.solve = solve
    arrays = {k: np.concatenate(v) for k, v in rows.items()}
    tmp_out = out.with_suffix(".part.npz")
    np.savez(tmp_out, sizes=np.array(sizes), horizon=np.array(layout_n), **arrays)
    tmp_out.replace(out)
    return int(sum(sizes))


def _solver(rec, source: Path | None, settle_mps: float = 0.0) -> CBatch:
    """A CBatch of the recording's layout compiled from ``source`` (None: this tree's mpc_batch.c)."""
    from cosim.planner.mpc_problem import Layout

    n = int(rec["horizon"][0])
    assert (rec["horizon"] == n).all(), "one horizon per recording"
    keep = mpc_batch_c._C_SOURCE
    if source is not None:
        mpc_batch_c._C_SOURCE = Path(source)
    try:
        return CBatch(Layout(n), settle_mps=settle_mps)
    finally:
        mpc_batch_c._C_SOURCE = keep


def timed(solver: CBatch, rec, repeat: int):
    """Re-solve every recorded call on one thread: (results concatenated, CPU seconds per call, best of
    ``repeat`` per call)."""
    sizes = rec["sizes"]
    cuts = np.concatenate([[0], np.cumsum(sizes)])
    best = np.full(len(sizes), np.inf)
    outs = None
    for _ in range(repeat):
        outs = []
        for j in range(len(sizes)):
            a, b = cuts[j], cuts[j + 1]
            t0 = time.thread_time()
            res = solver.solve(rec["P"][a:b], rec["W0"][a:b], rec["lim"][a:b], threads=1)
            best[j] = min(best[j], time.thread_time() - t0)
            outs.append(res[:3])
    W = np.concatenate([o[0] for o in outs])
    ok = np.concatenate([o[1] for o in outs])
    it = np.concatenate([o[2] for o in outs])
    return (W, ok, it), best


def report(name: str, rec, res, secs) -> str:
    sizes = rec["sizes"]
    w = (rec["it"] + 1).astype(float)              # a call's time shared by iterations + 1, as mpc_fleet does
    call = np.repeat(np.arange(len(sizes)), sizes)
    per = secs[call] * w / np.bincount(call, weights=w)[call] * 1e3
    same = (res[0].tobytes() == rec["W"].tobytes() and np.array_equal(res[1], rec["ok"])
            and np.array_equal(res[2], rec["it"]))
    it = rec["it"]
    return (f"{name}: {len(per)} solves, per solve p50/p95/p99 {np.percentile(per, 50):.4f} / "
            f"{np.percentile(per, 95):.4f} / {np.percentile(per, 99):.4f} ms, total {secs.sum():.3f} s CPU, "
            f"{secs.sum() / max(1, (it + 1).sum()) * 1e6:.2f} us per iteration+1; bit-identical: {same}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.solve_record")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("scenario", type=Path)
    r.add_argument("out", type=Path)
    r.add_argument("overrides", nargs="*")
    c = sub.add_parser("compare")
    c.add_argument("recording", type=Path)
    c.add_argument("--source", type=Path, default=None)
    c.add_argument("--repeat", type=int, default=3)
    c.add_argument("--settle", type=float, default=0.0)
    a = ap.parse_args(argv)
    if a.cmd == "record":
        ov = {}
        for kv in a.overrides:
            k, v = kv.split("=", 1)
            try:
                ov[k] = float(v)
            except ValueError:
                ov[k] = v
        n = record(a.scenario, a.out, ov)
        print(f"{a.out}: {n} solves")
        return 0
    rec = dict(np.load(a.recording))
    it = rec["it"]
    print(f"iterations: mean {it.mean():.2f}, p50/p95/p99/max {np.percentile(it, 50):.0f} / "
          f"{np.percentile(it, 95):.0f} / {np.percentile(it, 99):.0f} / {it.max()}, failed {int((~rec['ok'].astype(bool)).sum())}")
    names = [("this tree", None)] + ([(str(a.source), a.source)] if a.source else [])
    solvers = [(nm, _solver(rec, src)) for nm, src in names]
    for nm, sv in solvers:                           # one after the other in one process
        res, secs = timed(sv, rec, a.repeat)
        print(report(nm, rec, res, secs))
    if a.settle > 0.0:
        res, secs = timed(_solver(rec, None, a.settle), rec, a.repeat)
        okr = rec["ok"].astype(bool)
        d0 = np.abs(res[0][okr, 5] - rec["W"][okr, 5])
        print(f"early stop at {a.settle:g} m/s: largest first-stage speed difference {d0.max(initial=0.0):.3g} m/s, "
              f"flags changed {int((res[1] != okr).sum())}, iterations {int(it.sum())} -> {int(res[2].sum())} "
              f"({1 - res[2].sum() / max(1, it.sum()):.1%} fewer), {secs.sum():.3f} s CPU")
    return 0


if __name__ == "__main__":
    sys.exit(main())
