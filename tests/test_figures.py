"""Figures that read at a glance: the sweep's error CDFs (runtime/sweep/output.py) and the
paper's 3-D path (runtime/export/figures.py), measured after drawing.

* The CDF's x tick labels never overlap one another, over a range under a decade (the
  smoke sweep's) and over several decades, and its legend lies outside both panels (it
  covers no curve); each curve starts at 0 and reaches 1.
* The 3-D path's legend names every kind of thing drawn, the pick/drop boxes included.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from qrm_toolchain.runtime import simulate  # noqa: E402
from qrm_toolchain.runtime.export import figures  # noqa: E402
from qrm_toolchain.runtime.sweep.output import scenario_figure  # noqa: E402

SUMMARY = {"success_definition": "final EE error <= 0.05 m", "spec": "test", "runs_per_scenario": 50}


def groups(scale: float, spread: float) -> dict:
    rng = np.random.default_rng(0)
    return {
        ("s", c): {k: scale * f * np.exp(rng.normal(0, spread, 50)) for k in ("final_ee_error", "rms_ee_error")}
        for c, f in (("ndobc", 1.0), ("pd", 1.04), ("no-observer", 1.08))
    }


def overlaps(boxes) -> bool:
    return any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1 :])


@pytest.mark.parametrize(
    "scale, spread",
    [(7.5, 0.01), (0.01, 1.5), (1e-4, 3.0), (0.05, 0.002)],
    ids=["under-a-decade", "decades", "many-decades", "narrow"],
)
def test_the_cdf_ticks_do_not_collide_and_the_legend_covers_no_curve(scale, spread):
    fig = scenario_figure("s", groups(scale, spread), SUMMARY)
    try:
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        for ax in fig.axes:
            ticks = ax.get_xticklabels() + ax.get_xticklabels(minor=True)  # matplotlib labels minor ticks too
            labels = [t for t in ticks if t.get_visible() and t.get_text()]
            lo, hi = ax.get_xlim()
            labels = [t for t in labels if lo <= t.get_position()[0] <= hi]
            assert 2 <= len(labels) <= 8, [t.get_text() for t in labels]
            assert not overlaps([t.get_window_extent(renderer) for t in labels]), [t.get_text() for t in labels]
            for line in ax.get_lines():
                y = line.get_ydata()
                if len(y) > 2:  # the CDF curves (not the threshold line)
                    assert y[0] == 0 and y[-1] == 1
        (legend,) = fig.legends
        box = legend.get_window_extent(renderer)
        assert not any(box.overlaps(ax.get_window_extent(renderer)) for ax in fig.axes)
        assert {t.get_text() for t in legend.get_texts()} >= {"ndobc", "pd", "no-observer", "success <= 0.05 m"}
    finally:
        plt.close(fig)


def test_the_3d_path_legend_names_the_pick_and_drop_boxes(tmp_path, monkeypatch):
    kept = []
    monkeypatch.setattr(figures, "_save", lambda fig, path: kept.append(fig) or path)
    run = simulate("pick-and-place", duration=0.2)
    from qrm_toolchain.runtime.export.run_file import run_arrays

    a, name = run_arrays(run)
    figures.path3d(a, name, tmp_path)
    (fig,) = kept
    try:
        texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
        assert "pick / drop boxes" in texts and "waypoints" in texts
    finally:
        plt.close(fig)
