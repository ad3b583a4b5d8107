"""Issue 29 item 3 (V1): a light's SPaT reused across steps and links is a pure speed-up.

On the shipped arterial (five actuated lights, SUMO's own actuated logic, the ``learned`` forecast),
at every step and for every link of every light: the ``link_ends`` a forecast returns from the cache
it shares with the light's previous forecast (:meth:`cosim.sim.spat.SpatProvider._ends_of`) equal
the ones computed afresh (:meth:`cosim.sim.spat.TlsForecast._link_ends`), and the ideal channel's
per-link content (:meth:`cosim.sim.v2x_info.InfoLayer._link`, windows called straight with the
horizon and running duration kept per program) equals the reference path through
:meth:`~cosim.sim.spat.TlsForecast.windows` (``fast_links = False``), windows compared as exact floats.
The caches must also be used: ends shared on most steps, and the two layers' windows not all empty.
"""

from __future__ import annotations

from cosim.settings.config import load_scenario
from cosim.sim.plant import SumoPlant
from cosim.sim.sumo_inputs import build_any
from cosim.sim.v2x_info import InfoLayer, _forecast_windows
from tests.conftest import ROOT

ARTERIAL = ROOT / "scenarios" / "arterial.toml"
END_S = 150.0


def _board(_tls, _link):
    raise AssertionError("the learned forecast of an actuated light never asks the loop's board")


def test_shared_ends_and_straight_windows_equal_the_reference_on_the_arterial(tmp_path):
    sc = load_scenario(ARTERIAL, {"sim.end_s": END_S, "traffic.connected_share": 0.5})
    assert sc.spat.forecast == "learned" and sc.v2x.ideal
    files, _demand = build_any(sc, tmp_path / "net")
    (tmp_path / "run").mkdir()
    calls = shared = nonempty = 0
    with SumoPlant(files, sc.sim.step_s, tmp_path / "run", write_outputs=False) as plant:
        plant.step()
        fast, ref = InfoLayer(plant, sc), InfoLayer(plant, sc)
        ref.fast_links = False
        links = {tid: sorted({k for k, _lane in plant.tls_lane_links(tid)}) for tid in plant.tls_ids}
        prev_ends: dict[str, dict] = {}
        while plant.time_s < END_S:
            t = plant.time_s
            fast.new_step(t)
            ref.new_step(t)
            for tid, f in fast.now.items():
                shared += f._ends is prev_ends.get(tid)
                prev_ends[tid] = f._ends
                for link in links[tid]:
                    got = fast._link(tid, link, _board)
                    want = ref._link(tid, link, _board)
                    assert got == want, (t, tid, link)
                    assert f.link_ends(link) == f._link_ends(link), (t, tid, link)
                    assert got[0] == _forecast_windows(f, link, t), (t, tid, link)
                    calls += 1
                    nonempty += bool(got[0])
            plant.step()
    steps = int(END_S / sc.sim.step_s)
    assert len(links) == 5 and calls > 5 * steps, calls
    assert shared > 0.5 * 5 * steps, shared            # the cache is kept on most steps
    assert nonempty > 0.9 * calls, (nonempty, calls)
