"""`make bench`: import every bench/bench_*.py, call its run(), write bench/results/<topic>.json.

Each figure is reported with a reference measured in the same run (these 2-core machines are noisy),
so the JSON carries ratios, not just seconds. ``python -m bench.run loop mpc`` runs a subset;
``--quick`` is passed to the benchmarks whose ``run`` takes ``quick`` (a shorter large case).
"""

from __future__ import annotations

import importlib
import inspect
import json
import platform
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv: list[str]) -> int:
    out_dir = HERE / "results"
    out_dir.mkdir(exist_ok=True)
    quick = "--quick" in argv
    argv = [a for a in argv if a != "--quick"]
    topics = sorted(p.stem.removeprefix("bench_") for p in HERE.glob("bench_*.py"))
    if argv:
        topics = [t for t in topics if t in argv]
    failed = 0
    for topic in topics:
        t0 = time.perf_counter()
        try:
            fn = importlib.import_module(f"bench.bench_{topic}").run
            figures = fn(quick=True) if quick and "quick" in inspect.signature(fn).parameters else fn()
            status = "ok"
        except Exception as exc:  # a broken benchmark is reported, and the others still run
            figures, status = {"error": f"{type(exc).__name__}: {exc}"}, "error"
            failed += 1
        doc = {"topic": topic, "status": status, "bench_wall_s": time.perf_counter() - t0,
               "machine": {"python": platform.python_version(), "cpus": __import__("os").cpu_count(),
                           "platform": platform.platform()},
               "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "figures": figures}
        tmp = out_dir / f".{topic}.json.tmp"
        tmp.write_text(json.dumps(doc, indent=2))
        tmp.replace(out_dir / f"{topic}.json")
        print(f"bench {topic}: {status} ({doc['bench_wall_s']:.1f} s) -> {out_dir / (topic + '.json')}")
        print(json.dumps(figures, indent=2))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
