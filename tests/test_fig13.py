"""Fig. 13 (fuel and travel time against the bound): no label sits under the markers (issue 30, defect 6)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from cosim.figures import summary

# corridor8 seed 1 as measured (mean travel [s], HBEFA4 fuel [g] per vehicle); the front bound is 435 s
RUNS = (("sumo", 436.52, 407.71), ("glosa@100m", 436.52, 408.00), ("glosa@300m", 435.52, 347.98),
        ("glosa@500m", 435.35, 313.24), ("ccc", 444.68, 283.32), ("mpc", 434.81, 265.90))


def _figure(tmp_path, monkeypatch):
    caught = {}
    save = summary.style.save

    def keep(fig, out_dir, stem):
        fig.canvas.draw()
        caught["fig"] = fig
        caught["renderer"] = fig.canvas.get_renderer()
        caught["texts"] = [(t, t.get_window_extent(caught["renderer"])) for ax in fig.axes for t in ax.texts]
        caught["points"] = np.vstack([c.get_offset_transform().transform(c.get_offsets())
                                      for ax in fig.axes for c in ax.collections if len(c.get_offsets())])
        caught["legend"] = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
        return save(fig, out_dir, stem)

    monkeypatch.setattr(summary.style, "save", keep)
    per_run = pd.DataFrame([{"controller": c, "seed": 1, "travel_time_s": t, "travel_lb_s": 435.0, "fuel_sumo_g": f}
                            for c, t, f in RUNS])
    paths = summary.fuel_travel_vs_bound(per_run, tmp_path, "glosa@500m")
    assert all(p.is_file() for p in paths)
    return caught


def test_no_text_on_the_plot_covers_a_marker(tmp_path, monkeypatch):
    got = _figure(tmp_path, monkeypatch)
    pad = 6.0                                            # about a marker's radius [px]
    for text, box in got["texts"]:
        inside = ((got["points"][:, 0] > box.x0 - pad) & (got["points"][:, 0] < box.x1 + pad)
                  & (got["points"][:, 1] > box.y0 - pad) & (got["points"][:, 1] < box.y1 + pad))
        assert not inside.any(), f"{text.get_text()!r} covers a marker"
    assert "front vehicle's bound" in got["legend"]      # the dashed line is still named
