"""The seeded V2X channel (cosim.sim.channel): loss rates, Gilbert-Elliott bursts, latency, range, order
independence, and one-line bad input. Pure Python, no SUMO."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.sim.channel import Channel, History
from cosim.settings.config import Scenario, ScenarioError, from_dict
from cosim.settings.v2x import V2XConfig


def _run(ch: Channel, sender: str, receiver: str, steps: int, dt: float, dist: float = 0.0):
    """Newest send time held at each step."""
    return [ch.receive(sender, receiver, k * dt, dist) for k in range(steps)]


def _delivered_flags(cfg: V2XConfig, n: int, seed: int = 7) -> np.ndarray:
    """1 per message that arrived (beacon = step, no latency): newest send time == now."""
    ch = Channel(cfg, seed, 0.1)
    got = _run(ch, "a", "b", n, 0.1)
    return np.array([g is not None and abs(g - k * 0.1) < 1e-9 for k, g in enumerate(got)])


def test_defaults_are_ideal_and_deliver_every_message_at_once():
    cfg = V2XConfig()
    assert cfg.ideal
    ch = Channel(cfg, 1, 0.5)
    assert _run(ch, "J1", "v0", 5, 0.5) == [0.0, 0.5, 1.0, 1.5, 2.0]


def test_independent_loss_rate():
    ok = _delivered_flags(V2XConfig(loss=0.3), 20000)
    assert abs((1.0 - ok.mean()) - 0.3) < 0.015


def test_gilbert_elliott_mean_loss_and_burst_length():
    # mean loss 0.5, bursts of 1 s at 10 Hz: mean run of consecutive losses = 10 messages
    ok = _delivered_flags(V2XConfig(loss=0.5, burst_loss=True, burst_length_s=1.0), 40000)
    lost = ~ok
    assert abs(lost.mean() - 0.5) < 0.05
    assert abs(_mean_loss_run(lost) - 10.0) < 1.5
    # independent drops at the same mean loss have runs of 1 / (1 - p) = 2 messages
    ok_i = _delivered_flags(V2XConfig(loss=0.5), 40000)
    assert abs(_mean_loss_run(~ok_i) - 2.0) < 0.2


def _mean_loss_run(lost) -> float:
    """Mean length of the completed runs of consecutive lost messages."""
    runs, cur = [], 0
    for x in lost:
        if x:
            cur += 1
        elif cur:
            runs.append(cur)
            cur = 0
    return float(np.mean(runs))


def test_constant_latency_delays_every_message():
    ch = Channel(V2XConfig(latency_s=0.3, beacon_s=0.1), 1, 0.5)
    got = _run(ch, "a", "b", 10, 0.5)
    for k, g in enumerate(got):
        # the newest message that arrived by t was sent at the last beacon <= t - 0.3
        assert g == pytest.approx(math.floor((k * 0.5 - 0.3) / 0.1 + 1e-9) * 0.1)


@pytest.mark.parametrize("model", ["uniform", "gamma"])
def test_random_latency_has_the_mean(model):
    ch = Channel(V2XConfig(latency_s=0.2, latency_model=model), 3, 0.1)
    link = ch._link("a", "b", 0.0)
    draws = [ch._latency(link) for _ in range(20000)]
    assert abs(np.mean(draws) - 0.2) < 0.01
    assert min(draws) >= 0.0


def test_delivery_falls_with_distance():
    ch = Channel(V2XConfig(range_m=300.0), 1, 0.1)
    assert ch.delivery_ratio(100.0) == 1.0 and ch.delivery_ratio(150.0) == 1.0
    assert ch.delivery_ratio(225.0) == pytest.approx(0.5)
    assert ch.delivery_ratio(300.0) == 0.0
    far = _run(ch, "a", "far", 50, 0.1, dist=400.0)
    assert all(g is None for g in far)
    half = sum(g is not None and abs(g - k * 0.1) < 1e-9 for k, g in enumerate(_run(ch, "a", "mid", 4000, 0.1, 225.0)))
    assert abs(half / 4000 - 0.5) < 0.03


def test_draws_do_not_depend_on_the_order_of_receivers():
    cfg = V2XConfig(loss=0.4, burst_loss=True, burst_length_s=0.5, latency_s=0.1, latency_model="gamma", beacon_s=0.1)
    a, b = Channel(cfg, 11, 0.5), Channel(cfg, 11, 0.5)
    names = ["v1", "v2", "v3", "v4"]
    got_a = {n: [] for n in names}
    got_b = {n: [] for n in names}
    for k in range(200):
        t = k * 0.5
        for n in names:
            got_a[n].append(a.receive("J1", n, t, 50.0))
        for n in reversed(names):
            got_b[n].append(b.receive("J1", n, t, 50.0))
    assert got_a == got_b
    assert got_a["v1"] != got_a["v2"]          # separate streams per link
    c = Channel(cfg, 12, 0.5)                  # another seed, other drops
    assert [c.receive("J1", "v1", k * 0.5, 50.0) for k in range(200)] != got_a["v1"]


def test_history_gives_the_content_of_a_message_by_its_send_time():
    h = History(10.0)
    h.put("v1", 1.0, "plan@1")
    h.put("v1", 1.5, "plan@1.5")
    assert h.at("v1", 1.5) == "plan@1.5"
    assert h.at("v1", 1.5, strict=True) == "plan@1"      # a plan is produced after its step's message
    assert h.at("v1", 0.5) is None
    assert h.at("v1", 0.5, before_first=True) == "plan@1"   # a roadside unit on before the run began


@pytest.mark.parametrize("key,value", [("loss", 1.2), ("loss", -0.1), ("latency_s", -0.05), ("range_m", -1.0),
                                       ("beacon_s", -0.1)])
def test_bad_channel_input_is_one_line(key, value):
    data = Scenario().to_dict()
    data["v2x"][key] = value
    with pytest.raises(ScenarioError) as err:
        from_dict(data, "x.toml")
    msg = str(err.value)
    assert "\n" not in msg and f"v2x.{key}" in msg and "allowed" in msg
