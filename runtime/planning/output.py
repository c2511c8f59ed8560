"""A plan's files, written as one unit (formats.outputs.Unit: staged, moved into place with a
manifest; nothing half-written): DIR/plan.npz (t, x, u and the waypoints), DIR/plan.json
(the solver's report, the weights, the model's sha256) and DIR/figures/plan-*.png.
``read_plan(DIR)`` reads them back (a planned reference's source)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from qrm_toolchain.formats import outputs as out_fs
from qrm_toolchain.formats.files import open_regular
from qrm_toolchain.runtime.planning.options import PlanError

NAME = "plan"


def write_plan(plan, out, figures: bool = True) -> list[Path]:
    """DIR/plan.npz, plan.json (and figures) for a runtime.planning.plan.Plan; the paths."""
    out = out_fs.check_output_dir(out)
    buf = io.BytesIO()
    np.savez(
        buf,
        t=plan.t,
        x=plan.x,
        u=plan.u,
        waypoints=plan.waypoints,
        waypoint_times=plan.waypoint_times,
        trim_input=plan.trim_input,
        ee=plan.ee,
    )
    with out_fs.Unit(out, NAME) as unit:
        unit.stage("plan.npz").write_bytes(buf.getvalue())
        unit.stage("plan.json").write_text(out_fs.dumps_json(plan.report()) + "\n", encoding="utf-8")
        if figures:
            from qrm_toolchain.runtime.planning.figures import plot_plan

            for rel in plot_plan(plan, unit.stage_dir("figures")):
                unit.add(f"figures/{rel}")
    return unit.paths


def read_plan(directory, field: str = "plan", error=PlanError) -> tuple[dict, dict]:
    """(arrays t, x, u, ..., report) of a plan directory; one line (error) naming field when
    it is not one (missing, unreadable, incomplete, or not a converged plan)."""
    d = Path(directory)
    try:
        with open_regular(d / "plan.json", what="plan.json") as f:
            report = json.loads(f.read().decode("utf-8"))
        with open_regular(d / "plan.npz", what="plan.npz") as f:
            with np.load(io.BytesIO(f.read()), allow_pickle=False) as z:
                arrays = {k: np.asarray(z[k]) for k in z.files}
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise error(f"{field} = {str(directory)!r}: not a plan directory (plan.json, plan.npz: {e})") from None
    if not isinstance(report, dict) or not report.get("converged"):
        raise error(f"{field} = {str(directory)!r}: not a converged plan (plan.json's converged is not true)")
    for k in ("t", "x", "u"):
        if k not in arrays:
            raise error(f"{field} = {str(directory)!r}: plan.npz has no {k!r}")
    return arrays, report
