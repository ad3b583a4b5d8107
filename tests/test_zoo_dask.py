"""`cosim zoo bench --scheduler`: the IntersectionZoo bench on a Dask cluster (issue 29 item 5) gives the
rows the in-process bench gives, on the synthetic city of tests/fixtures/zoo (nets by real netconvert),
and a scheduler it cannot reach is one line, exit 2."""

from __future__ import annotations

import pandas as pd

from cosim.cli import main
from cosim.zoo.bench import BenchPlan, run_bench
from tests.zoo_nets import build_city

VOLATILE = ("wall_s", "score_s")          # wall-clock seconds of each run and of its scoring


def test_dask_bench_rows_equal_the_in_process_bench(tmp_path):
    city = build_city(tmp_path / "zoo")
    events = []
    for name, over in (("here", {}), ("dask", {"scheduler": "local", "workers": 2})):
        plan = BenchPlan(city_dir=city, out_dir=tmp_path / name, intersections=("2",), controllers=("sumo",),
                         penetrations=(1 / 3,), seeds=(1,), **over)
        run_bench(plan, lambda kind, info: events.append((name, kind, info)))
    cluster = [info for name, kind, info in events if kind == "cluster"]
    assert len(cluster) == 1 and cluster[0]["workers"] == 2 and cluster[0]["address"].startswith("tcp://127.0.0.1:")
    assert sum(kind == "unit" for name, kind, _ in events if name == "dask") == 2      # both approaches came back
    key = ["intersection", "approach", "controller"]
    a = pd.read_parquet(tmp_path / "here" / "results.parquet").sort_values(key, ignore_index=True)
    b = pd.read_parquet(tmp_path / "dask" / "results.parquet").sort_values(key, ignore_index=True)
    assert len(a) == 2 and (a["status"] == "done").all()              # 2 approaches x sumo
    assert a["throughput_veh"].gt(0).all() and a["co2_per_vehicle_g"].gt(0).all()
    keep = [c for c in a.columns if c not in VOLATILE]
    pd.testing.assert_frame_equal(a[keep], b[keep])


def test_a_dashboard_url_for_a_scheduler_is_one_line(tmp_path, capsys):
    city = build_city(tmp_path / "zoo")
    code = main(["zoo", "bench", str(city), "--out", str(tmp_path / "b"), "--intersections", "2",
                 "--controllers", "sumo", "--penetrations", "1/3", "--seeds", "1",
                 "--scheduler", "http://127.0.0.1:8787"])
    err = capsys.readouterr().err
    assert code == 2 and "cannot reach the Dask scheduler http://127.0.0.1:8787" in err
    assert len(err.strip().splitlines()) == 1
