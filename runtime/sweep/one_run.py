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
    if name == "pd":
        return replace(opts, law="pd", observer=False)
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


def run_one(spec: Spec, si: int, run: int, controller: str) -> dict:
    """Simulate one (scenario, run, controller) and return its metrics row."""
    from qrm_toolchain.runtime.simulation.run import simulate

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
    result = simulate(
        as_run,
        duration=spec.duration,
        dt=spec.dt,
        params=plant_params(drawn.plant_factors, _nominal(mission.model)),
        controller_params={},
        disturbance=drawn.disturbance,
        noise=drawn.noise,
        method=spec.method,
        plant_options=drawn.plant_options,
    )
    row = dict(scenario=sc.name, run=run, controller=controller)
    row.update(row_metrics(result, spec.success))
    return row


def row_metrics(result: Result, success: Success) -> dict:
    """A sweep row's metrics of one run's Result: final CoM/EE errors, RMS EE error over
    the last quarter of the run, max tilt and |pitch|, time with an actuator at (or past)
    a limit, crashed flag with reason, success (docs/robustness.md, "Metrics")."""
    arrays, metrics = result.arrays, result.metrics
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
        status=metrics.get("status", "completed"),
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
        peak_rotor_speed=float(arrays["rotor_speed"].max()),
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
