"""What a sweep leaves in DIR: runs.csv, summary.json, summary.md and the error CDFs in
figures/, written as one unit; and the check that DIR is writable before anything runs."""

from __future__ import annotations

import os
from collections.abc import Callable
from os import PathLike
from pathlib import Path
from typing import BinaryIO

import numpy as np

from qrm_toolchain.formats import outputs as _fs
from qrm_toolchain.runtime.sweep.spec import SweepError
from qrm_toolchain.runtime.sweep.summary import markdown_table


def check_output_dir(out: str | PathLike[str]) -> Path:
    """Create DIR and prove it writable before anything is simulated."""
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
        _fs.write_bytes(out / f".write-probe-{os.getpid()}", b"").unlink()
    except OSError as e:
        raise SweepError(f"--out = {str(out)!r}: output directory is not writable ({e.strerror})") from None
    return out


def write_outputs(
    out: Path, summary: dict, groups: dict, write_csv: Callable[[BinaryIO], None], wall: float | None = None
) -> list[Path]:
    """DIR/runs.csv (write_csv(f) writes it onto a binary file: the journal, streamed),
    DIR/summary.json, DIR/summary.md, DIR/figures/<scenario>-errors.png, written as one
    unit (formats.outputs.Unit: staged, moved into place under DIR's lock,
    DIR/sweep.manifest.json last).  Strict JSON: a non-finite statistic is null.
    groups: the per-(scenario, controller) arrays of summary.collect."""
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
    groups: the per-(scenario, controller) arrays of summary.collect."""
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


def _plot_scenario(scenario: str, groups: dict, summary: dict, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    try:
        for ax, key, label in (
            (axes[0], "final_ee_error", "final EE error [m]"),
            (axes[1], "rms_ee_error", "RMS EE error, last quarter [m]"),
        ):
            for (name, controller), group in groups.items():
                if name != scenario:
                    continue
                values = group[key][np.isfinite(group[key])]
                values = np.sort(np.maximum(values, 1e-6))
                if values.size:
                    ax.step(values, np.arange(1, values.size + 1) / values.size, where="post", label=controller)
            ax.set_xscale("log")
            ax.set_xlabel(label)
            ax.set_ylabel("fraction of runs")
            ax.grid(True, which="both", alpha=0.3)
        threshold = summary["success_definition"].split("<= ")[1].split(" m")[0]
        axes[0].axvline(float(threshold), color="k", ls="--", lw=1, label=f"success <= {threshold} m")
        axes[0].legend(loc="lower right")
        fig.suptitle(f"{summary['spec']}: scenario {scenario} ({summary['runs_per_scenario']} runs)")
        fig.tight_layout()
        with _fs.atomic_file(path) as f:
            fig.savefig(f, dpi=100, format="png")
    finally:
        plt.close(fig)
