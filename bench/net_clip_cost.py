"""CPU of mpc_traffic.net_clip over one whole run, the Python reference against the shipped path (issue 29).

``python -m bench.net_clip_cost SCENARIO.toml OUT_DIR [KEY=VALUE ...]`` runs ``mpc`` on the scenario
(dotted overrides, e.g. ``traffic.connected_share=0.5``) recording the inputs of every net_clip call,
then replays them through net_clip as issue 28 left it (the Python stage loop,
:func:`cosim.planner.mpc_traffic.clip_stages`, on every call: :func:`cosim.planner.mpc_traffic.net_clip_reference`) and through the
shipped net_clip (the early exit and mpc_clip.c), interleaved, best of 5 passes in CPU
(``time.process_time``), and counts the calls whose results are not bit-identical. Prints one line
per figure; ``--json`` prints them as JSON.
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np


def measure(scenario: str, out_dir: str, overrides: dict, passes: int = 5) -> dict:
    import cosim.planner.mpc as mpc
    from cosim.planner.mpc_traffic import net_clip, net_clip_reference
    from cosim.runner import run_once
    from cosim.settings.config import load_scenario

    calls = []
    shipped = mpc.net_clip

    def recording(ctl, obs, s, v):
        calls.append((SimpleNamespace(mode=ctl.mode, lib=ctl.lib, p=ctl.p.copy(), ix=ctl.ix, veh=ctl.veh), obs,
                      s.copy(), v.copy()))
        return shipped(ctl, obs, s, v)

    mpc.net_clip = recording
    try:
        run_once(load_scenario(Path(scenario), overrides), "mpc", Path(out_dir), reuse=False, keep_sumo_outputs=False)
    finally:
        mpc.net_clip = shipped

    def equal(a, b):
        return a[2] == b[2] and np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])

    differ = sum(not equal(net_clip(*c), net_clip_reference(*c)) for c in calls)
    best = {"reference": math.inf, "shipped": math.inf}
    for _ in range(passes):
        for name, f in (("reference", net_clip_reference), ("shipped", net_clip)):
            t = time.process_time()
            for c in calls:
                f(*c)
            best[name] = min(best[name], time.process_time() - t)
    n = max(len(calls), 1)
    return {"calls": len(calls), "not_bit_identical": differ, "reference_cpu_s": best["reference"],
            "shipped_cpu_s": best["shipped"], "reference_us_per_call": best["reference"] / n * 1e6,
            "shipped_us_per_call": best["shipped"] / n * 1e6}


def main(argv: list[str]) -> int:
    as_json = "--json" in argv
    args = [a for a in argv if a != "--json"]
    if len(args) < 2:
        print(__doc__.strip().splitlines()[2])
        return 2
    over = {}
    for a in args[2:]:
        key, _, val = a.partition("=")
        try:
            over[key] = float(val)
        except ValueError:
            over[key] = val
    fig = measure(args[0], args[1], over)
    if as_json:
        print(json.dumps(fig, indent=2))
    else:
        for k, v in fig.items():
            print(f"{k}: {v:.3f}" if isinstance(v, float) else f"{k}: {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
