"""Vehicle classes of mixed traffic and per-class aggregates, on hand-made step logs."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from cosim.results.classes import add_classes, class_summary, hard_brakings, mean_ci95, throughput_vph, vehicle_classes


def _steps(rows):
    cols = ["time_s", "vehicle_id", "x_m", "leader_id", "accel_mps2", "in_segment", "route_m"]
    return pd.DataFrame(rows, columns=cols)


def test_class_follows_the_leader_at_entry_not_later():
    # h1 enters (x >= 0) behind connected c0, later its leader becomes h9: still human_behind_connected.
    # h2 enters behind h1 although it followed c0 upstream: human.
    rows = [(0.0, "c0", 10.0, "", 0.0, True, 10.0), (1.0, "c0", 20.0, "", 0.0, True, 20.0),
            (0.0, "h1", -5.0, "c0", 0.0, False, 0.0), (1.0, "h1", 1.0, "c0", -5.0, True, 6.0),
            (2.0, "h1", 2.0, "h9", -5.2, True, 7.0), (3.0, "h1", 3.0, "h9", -1.0, True, 8.0),
            (0.0, "h2", -30.0, "c0", 0.0, False, 0.0), (1.0, "h2", 0.5, "h1", 0.0, True, 30.5)]
    cls = vehicle_classes(_steps(rows), {"c0"}).set_index("vehicle_id")
    assert cls.loc["c0", "class"] == "connected" and bool(cls.loc["c0", "connected"])
    assert cls.loc["h1", "class"] == "human_behind_connected" and not bool(cls.loc["h1", "connected"])
    assert cls.loc["h2", "class"] == "human"
    assert cls.loc["h1", "hard_brakings"] == 1            # -5.0, -5.2: one episode
    assert cls.loc["h1", "segment_distance_m"] == pytest.approx(2.0)


def test_hard_brakings_counts_episodes():
    assert hard_brakings(np.array([-5.0, -5.0, 0.0, -4.6, -1.0, -6.0])) == 3
    assert hard_brakings(np.array([-4.5, 0.0])) == 0      # the threshold itself is not hard
    assert hard_brakings(np.array([])) == 0


def test_class_summary_fuel_per_km_and_delay():
    veh = pd.DataFrame({"vehicle_id": ["a", "b", "c"], "travel_time_s": [100.0, 110.0, math.nan],
                        "travel_time_lb_s": [90.0, 100.0, 95.0], "stops": [0, 2, 1],
                        "fuel_sumo_g": [50.0, 70.0, 10.0], "red_light_violations": [0, 0, 0],
                        "collisions": [0, 0, 0]})
    steps = _steps([(0.0, "a", 0.0, "", 0.0, True, 0.0), (1.0, "a", 1000.0, "", 0.0, True, 1000.0),
                    (0.0, "b", 0.0, "a", 0.0, True, 0.0), (1.0, "b", 1000.0, "a", -6.0, True, 1000.0),
                    (0.0, "c", 0.0, "b", 0.0, True, 0.0)])
    veh = add_classes(veh, steps, {"a"})
    assert list(veh.columns[:3]) == ["vehicle_id", "connected", "class"]
    summ = class_summary(veh)
    hbc = summ["classes"]["human_behind_connected"]
    assert hbc["vehicles"] == 1 and hbc["mean_delay_s"] == pytest.approx(10.0)
    assert hbc["fuel_per_km_g"] == pytest.approx(70.0 / 1.0)
    assert hbc["hard_brakings_per_vehicle"] == 1.0
    net = summ["network"]
    assert net["vehicles"] == 3 and net["completed_vehicles"] == 2       # c never finished
    assert net["fuel_per_km_g"] == pytest.approx(120.0 / 2.0)      # finished vehicles' fuel / km
    assert net["stops_per_vehicle"] == pytest.approx(1.0)


def test_throughput_counts_crossings_per_hour():
    cr = pd.DataFrame({"time_s": [0.0, 6.0, 12.0, 18.0, 5.0], "tls_id": ["J3"] * 4 + ["J1"]})
    assert throughput_vph(cr, "J3") == pytest.approx(3 / 18.0 * 3600.0)
    assert throughput_vph(cr, "J1") is None


def test_mean_ci95_matches_the_t_table():
    m, h = mean_ci95([1.0, 2.0, 3.0])
    assert m == pytest.approx(2.0)
    assert h == pytest.approx(4.302653 * 1.0 / math.sqrt(3.0), rel=1e-5)   # t(0.975, 2) = 4.3027
    assert math.isnan(mean_ci95([5.0])[1]) and mean_ci95([5.0])[0] == 5.0
    assert math.isnan(mean_ci95([])[0])


def test_class_table_aggregates_over_seeds_with_t_intervals():
    from cosim.results.class_table import aggregate, cell, class_rows

    def summ(seed, travel):
        fig = {"vehicles": 10, "mean_travel_time_s": travel, "mean_delay_s": None, "stops_per_vehicle": 1.0,
               "hard_brakings_per_vehicle": 0.0, "fuel_per_vehicle_g": 100.0, "fuel_per_km_g": 20.0,
               "red_light_violations": 0, "collisions": 1}
        return {"controller": "glosa", "controller_options": {"range_m": 300.0}, "seed": seed,
                "classes": {"connected": fig}, "network": dict(fig, vehicles=30)}

    agg = aggregate(class_rows([summ(1, 100.0), summ(2, 110.0), summ(3, 120.0)]))
    assert list(agg["class"]) == ["connected", "network"] and set(agg["controller"]) == {"glosa@300m"}
    con = agg.iloc[0]
    assert con["runs"] == 3 and con["mean_travel_time_s"] == pytest.approx(110.0)
    assert con["mean_travel_time_s_ci95"] == pytest.approx(4.302653 * 10.0 / math.sqrt(3.0), rel=1e-5)
    assert con["collisions"] == 3.0 and math.isnan(con["mean_delay_s"])
    assert cell(110.0, 24.84, "{:.1f}") == "110.0 ± 24.8" and cell(float("nan"), 1.0, "{:.1f}") == "-"
