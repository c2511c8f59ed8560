"""One (scenario, run, controller) task: its simulation with the run's draws, and its
metrics row -- the errors, tilt, time at a limit, whether and why it crashed, success
(docs/robustness.md, "Metrics")."""

from __future__ import annotations

import math
from dataclasses import replace
from functools import cache
from typing import TYPE_CHECKING

import numpy as np

from qrm_toolchain.runtime.simulation.mission import MissionError
from qrm_toolchain.runtime.simulation.mission import load as load_mission
from qrm_toolchain.runtime.sweep.draws import draw, plant_params
from qrm_toolchain.runtime.sweep.spec import Spec, Success

if TYPE_CHECKING:
    from qrm_toolchain.runtime.control.options import ControllerOptions
    from qrm_toolchain.runtime.simulation.mission import Mission
    from qrm_toolchain.runtime.simulation.overrides import RunOptions
    from qrm_toolchain.runtime.simulation.result import Result

# A run has crashed when the attitude leaves the region where the ZYX Euler
# coordinates are usable (T(Phi) is singular at |pitch| = 90 deg) or the vehicle flips.
CRASH_PITCH_DEG = 85.0
CRASH_TILT_DEG = 85.0
CRASH_COM_ERROR = 20.0  # m: the CoM is lost


def controller_options(name: str, base: ControllerOptions, saturation: bool) -> ControllerOptions:
    """ControllerOptions of a named controller on top of the mission's."""
    opts = replace(base, saturation=saturation)
    if name == "no-observer":
        return replace(opts, observer=False)
    if name in ("pd", "lqr"):
        return replace(opts, law=name, observer=False)
    if name == "nmpc":
        return replace(opts, law="nmpc", observer=True)
    return replace(opts, observer=True, law="ndobc")


@cache
def _nominal(model_name: str | None) -> dict:
    """The nominal parameters of a mission's model (by param name)."""
    from qrm_toolchain.runtime.model.params import resolve_params
    from qrm_toolchain.runtime.model.shared import shared_model

    return resolve_params(None, shared_model(model_name), error=MissionError)[1]


@cache
def _mission(name: str) -> Mission:
    # Parsed once per process, not once per run, and never re-read (not mission.read): the
    # rows' identity (rows.spec_identity) holds the file as it was when the sweep began.
    return load_mission(name)


def _task_run(spec: Spec, si: int, run: int, controller: str) -> tuple[Mission, RunOptions]:
    """The mission and the overrides of one (scenario, run, controller): its draws."""
    from qrm_toolchain.runtime.simulation.overrides import RunOptions

    mission = _mission(spec.mission)
    sc = spec.scenarios[si]
    drawn = draw(spec, si, run, mission)
    as_run = replace(
        mission,
        com0=np.array(drawn.com),
        attitude0=np.array(drawn.attitude),
        joints0=np.array(drawn.joints),
        controller=controller_options(controller, mission.controller, sc.saturation),
    )
    options = RunOptions(
        duration=spec.duration,
        dt=spec.dt,
        params=plant_params(drawn.plant_factors, _nominal(mission.model)),
        controller_params={},
        disturbance=drawn.disturbance,
        noise=drawn.noise,
        method=spec.method,
        plant_options=drawn.plant_options,
    )
    return as_run, options


def run_one(spec: Spec, si: int, run: int, controller: str) -> dict:
    """Simulate one (scenario, run, controller) through simulate and return its metrics row."""
    from dataclasses import fields

    from qrm_toolchain.runtime.simulation.run import simulate

    as_run, options = _task_run(spec, si, run, controller)
    result = simulate(as_run, **{f.name: getattr(options, f.name) for f in fields(options)})
    row = dict(scenario=spec.scenarios[si].name, run=run, controller=controller)
    row.update(row_metrics(result, spec.success))
    return row


# The NMPC computes each period's inputs between calls of the compiled loop (nmpc_run): its
# runs go through run_one (executors.run_chunk sorts a chunk's tasks by controller).
SERIAL_CONTROLLERS = ("nmpc",)
# the logged signals a row's metrics read (metrics_row)
ROW_FIELDS = ("q", "eta_ee", "eta_ee_ref", "eta_qm", "eta_qm_ref", "limits", "rotor_speed_sq")


def run_batch(spec: Spec, tasks: list) -> list[dict]:
    """The rows of (scenario, run, controller) tasks, their runs advanced in lock step by
    the batched closed loop (runtime.simulation.batch): the same rows as run_one's (to
    the batch's rounding bound, docs/sweeps.md).  $QRM_SWEEP_SERIAL=1: run_one per task."""
    from qrm_toolchain.runtime.simulation import batch_run
    from qrm_toolchain.runtime.simulation.batch import serial_forced
    from qrm_toolchain.runtime.simulation.metrics import judged_status

    if serial_forced() or any(c in SERIAL_CONTROLLERS for _, _, c in tasks):
        return [run_one(spec, si, r, c) for si, r, c in tasks]
    setups = [batch_run.setup(*_task_run(spec, si, r, c)) for si, r, c in tasks]
    rows = []
    for (si, r, c), s, out in zip(tasks, setups, batch_run.simulate_many(setups, ROW_FIELDS)):
        a = out.arrays
        err = float(np.linalg.norm(a["eta_ee"][-1] - a["eta_ee_ref"][-1])) if len(a["t"]) > 1 else None
        status, _ = judged_status(out.status, err, s.prepared)
        row = dict(scenario=spec.scenarios[si].name, run=r, controller=c)
        row.update(metrics_row(a, status, spec.success))
        rows.append(row)
    return rows


def row_metrics(result: Result, success: Success) -> dict:
    """A sweep row's metrics of one run's Result (metrics_row)."""
    return metrics_row(result.arrays, result.metrics.get("status", "completed"), success)


def metrics_row(arrays: dict, status: str, success: Success) -> dict:
    """A sweep row's metrics of one run's logged signals (ROW_FIELDS and "t") and status:
    final CoM/EE errors, RMS EE error over the last quarter of the run, max tilt and
    |pitch|, time with an actuator at (or past) a limit, crashed flag with reason,
    success (docs/robustness.md, "Metrics")."""
    t = arrays["t"]
    ee_err = np.linalg.norm(arrays["eta_ee"] - arrays["eta_ee_ref"], axis=1)
    com_err = np.linalg.norm(arrays["eta_qm"] - arrays["eta_qm_ref"], axis=1)
    roll = arrays["q"][:, 3]
    pitch = np.remainder(arrays["q"][:, 4] + np.pi, 2 * np.pi) - np.pi  # angles compare modulo 2 pi
    tilt = np.degrees(np.arccos(np.clip(np.cos(roll) * np.cos(pitch), -1, 1)))
    lim = arrays["limits"]
    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    # The last quarter: mission 1's own approach (7.8 m at lambda_l = 0.5) is still
    # ~0.3 m at mid-run, so a half-run window would measure the nominal transient.
    tail = t >= 0.75 * t[-1]
    row = dict(
        status=status,
        t_end=float(t[-1]),
        final_com_error=float(com_err[-1]),
        final_ee_error=float(ee_err[-1]),
        rms_ee_error=float(np.sqrt(np.mean(ee_err[tail] ** 2))),
        max_tilt_deg=float(tilt.max()),
        max_pitch_deg=float(np.degrees(np.abs(pitch).max())),
        saturation_time=float(np.count_nonzero(lim[:, 0] + lim[:, 1]) * dt),
        rotor_limit_time=float(np.count_nonzero(lim[:, 0]) * dt),
        joint_limit_time=float(np.count_nonzero(lim[:, 1]) * dt),
        vertical_floor_time=float(np.count_nonzero(lim[:, 2]) * dt),
        # = max(run._arrays' rotor_speed): sqrt is correctly rounded, hence monotone
        peak_rotor_speed=float(np.sqrt(np.maximum(arrays["rotor_speed_sq"].max(), 0.0))),
    )
    row["crash_reason"] = crash_reason(row, t, pitch, tilt, com_err)
    row["crashed"] = bool(row["crash_reason"])
    row["success"] = bool(
        not row["crashed"]
        and row["final_ee_error"] <= success.final_ee_error
        and row["max_tilt_deg"] <= success.max_tilt_deg
    )
    return row


def crash_reason(row: dict, t: np.ndarray, pitch: np.ndarray, tilt: np.ndarray, com_err: np.ndarray) -> str:
    """'' for a run that stayed valid; otherwise why it did not (first cause in time).
    A run that ran its course but missed its target ("missed: ...") is unsuccessful, not
    crashed: its success column says so."""
    if row["status"] != "completed" and not row["status"].startswith("missed"):
        return f"{row['status']}; {_last_state(t, pitch)}"
    causes = []  # (time, priority, text): at equal times the Euler check comes first
    checks = (
        ("|pitch|", np.degrees(np.abs(pitch)), CRASH_PITCH_DEG, "deg (Euler singularity at 90)"),
        ("tilt", tilt, CRASH_TILT_DEG, "deg (flipped)"),
        ("CoM error", com_err, CRASH_COM_ERROR, "m (lost)"),
    )
    for priority, (name, series, limit, unit) in enumerate(checks):
        idx = np.flatnonzero(series > limit)
        if idx.size:
            causes.append((t[idx[0]], priority, f"{name} > {limit} {unit} at t = {t[idx[0]]:.3f} s"))
    return min(causes)[2] if causes else ""


def _last_state(t: np.ndarray, pitch: np.ndarray) -> str:
    """Where a diverged run was when its state stopped being finite: the Euler
    singularity (cos(pitch) -> 0 makes T(Phi) singular) is named when it is the cause."""
    c = abs(math.cos(pitch[-1]))
    cause = "Euler singularity, T(Phi) singular" if c < 0.05 else "not at the Euler singularity"
    return f"last finite state at t = {t[-1]:.4f} s: pitch = {math.degrees(pitch[-1]):.2f} deg ({cause})"
