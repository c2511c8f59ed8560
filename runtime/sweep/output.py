"""What a sweep leaves in DIR: runs.csv, summary.json, summary.md and the error CDFs in
figures/, written as one unit; and the check that DIR is writable before anything runs."""

from __future__ import annotations

from collections.abc import Callable
from os import PathLike
from pathlib import Path
from typing import BinaryIO

import numpy as np

from qrm_toolchain.formats import outputs as _fs
from qrm_toolchain.runtime.sweep.summary import CDF_FLOOR, Cdf, markdown_table


def check_output_dir(out: str | PathLike[str]) -> Path:
    """Create DIR and prove it writable before anything is simulated (formats.outputs'
    check, the one wording of every command's --out)."""
    return _fs.check_output_dir(out)


def write_outputs(
    out: Path, summary: dict, groups: dict, write_csv: Callable[[BinaryIO], None], wall: float | None = None
) -> list[Path]:
    """DIR/runs.csv (write_csv(f) writes it onto a binary file: the journal, streamed),
    DIR/summary.json, DIR/summary.md, DIR/figures/<scenario>-errors.png, written as one
    unit (formats.outputs.Unit: staged, moved into place under DIR's lock,
    DIR/sweep.manifest.json last).  Strict JSON: a non-finite statistic is null.
    groups: summary.collect's, per (scenario, controller)."""
    with _fs.Unit(out, "sweep") as unit:
        with _fs.atomic_file(unit.stage("runs.csv")) as f:
            write_csv(f)
        _fs.write_json(unit.stage("summary.json"), dict(summary, wall_time_s=wall))
        _fs.write_text(unit.stage("summary.md"), markdown_table(summary))
        for figure in plot_sweep(groups, summary, unit.stage_dir("figures")):
            unit.add(f"figures/{figure.name}")
    return unit.paths


def plot_sweep(groups: dict, summary: dict, fig_dir: Path) -> list[Path]:
    """Per scenario: the empirical CDF of the final EE error and of the RMS EE error, one
    curve per controller (log x), with the success threshold; PNGs via temp + rename.
    groups: summary.collect's: per (scenario, controller) each metric's values or binned Cdf."""
    import matplotlib

    matplotlib.use("Agg")
    fig_dir = Path(fig_dir)
    fig_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for scenario in dict.fromkeys(s for s, _ in groups):
        path = _fs.output_path(fig_dir, scenario, "-errors.png", "scenario")
        _plot_scenario(scenario, groups, summary, path)
        paths.append(path)
    return paths


CDF_TICKS = 6  # at most this many labelled x ticks a panel: plain numbers that never collide


def _log_ticks(ax) -> None:
    """Labelled ticks of a log x axis as plain numbers (0.05, 0.1, 0.2, ...), at most
    CDF_TICKS of them: matplotlib's default labels every minor tick of a range under a
    decade as 7.5e0-style mathtext, which collide."""
    from matplotlib import ticker

    lo, hi = (float(v) for v in ax.get_xlim())
    decades = np.log10(hi / lo)
    if decades >= 1:
        subs = (1.0,) if decades > CDF_TICKS / 2 else (1.0, 2.0, 5.0)
        ax.xaxis.set_major_locator(ticker.LogLocator(base=10, subs=subs, numticks=CDF_TICKS + 2))
    else:  # under a decade: evenly spaced round numbers
        ax.xaxis.set_major_locator(ticker.MaxNLocator(nbins=CDF_TICKS - 2, min_n_ticks=2))
    ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:.3g}"))
    ax.xaxis.set_minor_formatter(ticker.NullFormatter())
    ax.set_xlim(lo, hi)


def _plot_scenario(scenario: str, groups: dict, summary: dict, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig = scenario_figure(scenario, groups, summary)
    try:
        with _fs.atomic_file(path) as f:
            fig.savefig(f, dpi=100, format="png")
    finally:
        plt.close(fig)


def cdf_points(values) -> tuple[np.ndarray, np.ndarray]:
    """(x, F) of an empirical CDF drawn as a step after each x, from 0 at x[0] to 1: a
    group's values (a vertical rise at each run's value), or a large group's binned
    summary.Cdf as it is; values below summary.CDF_FLOOR at the floor (a log axis)."""
    if isinstance(values, Cdf):
        return values.x, values.F
    values = np.asarray(values, dtype=float)
    values = np.sort(np.maximum(values[np.isfinite(values)], CDF_FLOOR))
    if not values.size:
        return values, values
    return np.r_[values[0], values], np.arange(values.size + 1) / values.size


def scenario_figure(scenario: str, groups: dict, summary: dict):
    """The figure plot_sweep writes for one scenario (a pyplot figure: the caller closes it)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4), layout="constrained")
    try:
        threshold = summary["success_definition"].split("<= ")[1].split(" m")[0]
        for ax, key, label in (
            (axes[0], "final_ee_error", "final EE error [m]"),
            (axes[1], "rms_ee_error", "RMS EE error, last quarter [m]"),
        ):
            shown = [float(threshold)] if ax is axes[0] else []
            for (name, controller), group in groups.items():
                if name != scenario:
                    continue
                x, F = cdf_points(group[key])
                if x.size:
                    ax.step(x, F, where="post", label=controller)
                    shown.extend((x[0], x[-1]))
            ax.set_xscale("log")
            if shown:
                lo, hi = min(shown), max(shown)
                pad = max(hi / lo, 1.2) ** 0.08  # a margin of 8 % of the (log) span, at least
                ax.set_xlim(lo / pad, hi * pad)
                _log_ticks(ax)
            ax.set_ylim(0, 1.04)
            ax.set_xlabel(label)
            ax.set_ylabel("fraction of runs")
            ax.grid(True, which="both", alpha=0.3)
        axes[0].axvline(float(threshold), color="k", ls="--", lw=1, label=f"success <= {threshold} m")
        # one legend for both panels, below them: it covers no curve
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 5), fontsize=9)
        fig.suptitle(f"{summary['spec']}: scenario {scenario} ({summary['runs_per_scenario']} runs)")
    except BaseException:
        plt.close(fig)
        raise
    return fig
