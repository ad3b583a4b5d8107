"""Issue 29 (S2): the per-step SPaT work shared by every vehicle is a pure speed-up.

The ``learned`` forecast's green windows (:func:`cosim.sim.spat_coming.green_windows`, with its
per-plan lists and green runs cached and the walk's end found by bisection) equal the plain Python
walk kept as :func:`~cosim.sim.spat_coming.green_windows_reference`, bit for bit (``GreenWindow``
equality is exact float equality): on random programs, durations with zeros and instants, and on
every link of the shipped arterial's five actuated lights with SUMO's own actuated logic running.
"""

from __future__ import annotations

import random
from pathlib import Path

from cosim.settings.config import load_scenario
from cosim.sim import spat_coming as coming
from cosim.sim.plant import SumoPlant
from cosim.sim.spat import SpatProvider
from cosim.sim.sumo_inputs import build_any
from cosim.sim.v2x import WINDOW_HORIZON_S

ROOT = Path(__file__).resolve().parents[1]
ARTERIAL = ROOT / "scenarios" / "arterial.toml"


def _random_case(rng: random.Random) -> tuple:
    n_phases, n_links = rng.randint(2, 8), rng.randint(1, 4)
    states = tuple("".join(rng.choice("GgyYrs") for _ in range(n_links)) for _ in range(n_phases))
    chain = tuple(rng.randrange(n_phases) for _ in range(rng.randint(1, 60)))
    later = tuple(tuple(rng.choice((0.0, 3.0, rng.uniform(0.0, 60.0))) for _ in range(5)) for _ in chain)
    phase = rng.randrange(n_phases)
    t_s = rng.uniform(0.0, 500.0)
    min_end = t_s + rng.choice((0.0, rng.uniform(-5.0, 40.0)))
    likely = min_end + rng.choice((0.0, rng.uniform(0.0, 20.0)))
    return (states, rng.randrange(n_links), phase, t_s - rng.uniform(0.0, 60.0), min_end, likely, chain, later,
            t_s, rng.choice((0.0, 50.0, rng.uniform(0.0, 400.0))), rng.uniform(0.0, 60.0))


def test_fast_windows_equal_the_reference_walk_on_random_programs():
    rng = random.Random(29)
    cases = [_random_case(rng) for _ in range(3000)]
    windows = 0
    for args in cases:
        fast = coming.green_windows(*args)
        assert fast == coming.green_windows_reference(*args), args
        # again, now from the cache of the same plan objects, at later instants of the same plan
        for dt_s in (0.0, 0.5, 7.25):
            later_args = args[:8] + (args[8] + dt_s,) + args[9:]
            assert coming.green_windows(*later_args) == coming.green_windows_reference(*later_args)
        windows += len(fast)
    assert windows > 3000          # the cases do have windows to compare, not only empty tuples


def test_fast_windows_fall_back_to_the_reference_on_a_negative_or_infinite_duration():
    states = ("Gr", "yr", "rG", "ry")
    chain = (1, 2, 3, 0, 1, 2, 3, 0)
    for bad in (-1.0, float("inf"), float("nan")):
        later = tuple((d,) * 5 for d in (3.0, 10.0, bad, 20.0, 3.0, 10.0, 3.0, 20.0))
        for link in (0, 1):
            args = (states, link, 0, 90.0, 100.0, 105.0, chain, later, 100.0, 200.0, 10.0)
            assert repr(coming.green_windows(*args)) == repr(coming.green_windows_reference(*args))


def test_fast_windows_equal_the_reference_on_the_arterial_actuated_lights(tmp_path):
    sc = load_scenario(ARTERIAL, {"sim.end_s": 240.0})
    files, _demand = build_any(sc, tmp_path / "net")
    calls = same = nonempty = 0
    (tmp_path / "run").mkdir()
    with SumoPlant(files, sc.sim.step_s, tmp_path / "run", write_outputs=False) as plant:
        plant.step()
        prov = SpatProvider(plant, "learned", 0.1, sc.spat.radar_range_m, sc.sim.step_s, WINDOW_HORIZON_S,
                            log=False)
        links = {tid: sorted({k for k, _lane in plant.tls_lane_links(tid)}) for tid in plant.tls_ids}
        while plant.time_s < 240.0:
            t = plant.time_s
            for tid, f in prov.snapshot(t).items():
                if not f.chain:
                    continue
                horizon = WINDOW_HORIZON_S + 2.0 * sum(p[1] for p in f.logic)
                own = coming.coming_duration_s(None, *f.logic[f.phase][1:])
                for link in links[tid]:
                    args = (f.states, link, f.phase, f.phase_start_s, f.min_end_s, f.likely_end_s, f.chain,
                            f.later, t, horizon, own)
                    fast = coming.green_windows(*args)
                    calls += 1
                    same += fast == coming.green_windows_reference(*args)
                    nonempty += bool(fast)
            plant.step()
    assert len(links) == 5 and calls > 5 * 400, (len(links), calls)
    assert same == calls and nonempty > 0.9 * calls, (same, nonempty, calls)
