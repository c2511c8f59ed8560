"""A sweep's summary: per (scenario, controller) the success rate, the crashes and their
reasons, and percentiles of the metrics, collected in one pass over streamed rows."""

from __future__ import annotations

from array import array
from collections.abc import Iterable

import numpy as np

from qrm_toolchain.runtime.sweep.one_run import CRASH_COM_ERROR, CRASH_PITCH_DEG, CRASH_TILT_DEG
from qrm_toolchain.runtime.sweep.spec import Spec

PERCENTILES = (50, 90, 95, 99)
SUMMARY_METRICS = ("final_ee_error", "final_com_error", "rms_ee_error", "max_tilt_deg", "saturation_time")


def collect(spec: Spec, rows: Iterable[dict]) -> dict:
    """Per (scenario, controller): counts, crash reasons and the metrics as float arrays
    (one pass over any iterable of rows: the journal of a large sweep is streamed)."""
    groups = {
        (sc.name, c): {
            "runs": 0,
            "success": 0,
            "crashes": 0,
            "reasons": set(),
            **{k: array("d") for k in SUMMARY_METRICS},
        }  # 8 bytes a value
        for sc in spec.scenarios
        for c in spec.controllers
    }
    for row in rows:
        group = groups[(row["scenario"], row["controller"])]
        group["runs"] += 1
        group["success"] += bool(row["success"])
        if row["crashed"]:
            group["crashes"] += 1
            group["reasons"].add(row["crash_reason"].split(" at t")[0])
        for k in SUMMARY_METRICS:
            group[k].append(float(row[k]))
    for group in groups.values():
        for k in SUMMARY_METRICS:
            group[k] = np.frombuffer(group[k], dtype=float).copy()
    return groups


def _stats(v: np.ndarray) -> dict:
    """Percentiles and max of the finite values (null when there are none)."""
    v = v[np.isfinite(v)]
    if not v.size:
        return {f"p{p}": None for p in PERCENTILES} | {"max": None}
    return {f"p{p}": float(np.percentile(v, p)) for p in PERCENTILES} | {"max": float(v.max())}


def summarize(spec: Spec, groups: dict) -> dict:
    """Per (scenario, controller) of ``groups`` (collect): success rate, crash count and
    reasons, percentiles.  A group without runs (an interrupted sweep) has success_rate null."""
    out = {
        "spec": spec.name,
        "mission": spec.mission,
        "runs_per_scenario": spec.runs,
        "seed": spec.seed,
        "success_definition": (
            f"not crashed, final EE error <= {spec.success.final_ee_error} m, "
            f"max tilt <= {spec.success.max_tilt_deg} deg"
        ),
        "crash_definition": (
            f"non-finite state, |pitch| > {CRASH_PITCH_DEG} deg, tilt > {CRASH_TILT_DEG} deg "
            f"or CoM error > {CRASH_COM_ERROR} m"
        ),
        "groups": [],
    }
    for sc in spec.scenarios:
        for c in spec.controllers:
            g = groups[(sc.name, c)]
            entry = dict(
                scenario=sc.name,
                controller=c,
                runs=g["runs"],
                success_rate=g["success"] / g["runs"] if g["runs"] else None,
                crashes=g["crashes"],
                crash_reasons=sorted(g["reasons"]),
            )
            for k in SUMMARY_METRICS:
                entry[k] = _stats(g[k])
            out["groups"].append(entry)
    return out


def markdown_table(summary: dict) -> str:
    def f3(v: float | None) -> str:
        return "n/a" if v is None else f"{v:.3f}"

    def f1(v: float | None, fmt: str = ".1f") -> str:
        return "n/a" if v is None else format(v, fmt)

    lines = [
        "| scenario | controller | success | crashes | final EE p50 / p95 [m] | RMS EE p50 / p95 [m] "
        "| max tilt p95 [deg] | saturated p95 [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for g in summary["groups"]:
        final, rms = g["final_ee_error"], g["rms_ee_error"]
        rate = "n/a" if g["success_rate"] is None else f"{100 * g['success_rate']:.1f} %"
        lines.append(
            f"| {g['scenario']} | {g['controller']} | {rate} | {g['crashes']} "
            f"| {f3(final['p50'])} / {f3(final['p95'])} | {f3(rms['p50'])} / {f3(rms['p95'])} "
            f"| {f1(g['max_tilt_deg']['p95'])} | {f1(g['saturation_time']['p95'], '.2f')} |"
        )
    return "\n".join(lines) + "\n"
