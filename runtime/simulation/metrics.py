"""The metrics of a logged run (definitions: docs/reproduction.md, "Metrics")."""

from __future__ import annotations

from dataclasses import asdict
from typing import TYPE_CHECKING

import numpy as np

from qrm_toolchain.formats import model_file
from qrm_toolchain.runtime.control.stability import check_gain_conditions
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.model.shared import shared_model
from qrm_toolchain.runtime.simulation.mission import Mission

if TYPE_CHECKING:
    from qrm_toolchain.runtime.simulation.overrides import Prepared

AFTER_TRANSIENT_S = 5.0  # s: "max_com_error_after_5s"
SETTLE_BAND = 0.02  # rad: settled = tracking error stays inside +-0.02 rad
OBSERVER_BAND = 0.01  # relative: |tau_hat - tau_d| <= 1 % of |tau_d|


def last_time_outside(t, err, band) -> float:
    """The last time |err| exceeds band (0 if never): the settling time."""
    out = np.abs(err) > band
    if out.ndim > 1:
        out = out.any(axis=1)
    idx = np.flatnonzero(out)
    if idx.size == 0:
        return 0.0
    return float(t[min(idx[-1] + 1, len(t) - 1)])


def observer_convergence_rate(t, err_norm) -> float:
    """Least-squares slope of -ln|tau_hat - tau_d| over its first four decades, where it
    dominates the integration error of the state it is computed from (~1e-7 m x gamma m)."""
    ok = err_norm > max(1e-9, 1e-4 * err_norm.max())
    ok &= t < t[ok][-1] if ok.any() else ok
    if ok.sum() < 10:
        return float("nan")
    return float(-np.polyfit(t[ok], np.log(err_norm[ok]), 1)[0])


def compute_metrics(a: dict, mission: Mission, actuators, model: QRMModel | None = None) -> dict:
    """The tracking, observer and actuation metrics of a run's arrays a (docs/reproduction.md)."""
    model = shared_model() if model is None else model
    t = a["t"]
    e_zeta = a["q"][:, 3:] - a["zeta_ref"]
    err_obs = np.linalg.norm(a["tau_hat"] - a["tau_d"], axis=1)
    d_norm = np.linalg.norm(a["tau_d"], axis=1)
    names = ("roll", "pitch", "yaw", *model.joint_names)
    settle = {n: last_time_outside(t, e_zeta[:, i], SETTLE_BAND) for i, n in enumerate(names)}
    w2 = a["rotor_speed_sq"]
    return {
        "duration": float(t[-1]),
        "settling_time_attitude": max(settle[n] for n in names[:3]),
        "settling_time_joints": max(settle[n] for n in names[3:]),
        "settling_time_per_axis": settle,
        "settling_band_rad": SETTLE_BAND,
        "final_com_error": float(np.linalg.norm(a["eta_qm"][-1] - a["eta_qm_ref"][-1])),
        "final_ee_error": float(np.linalg.norm(a["eta_ee"][-1] - a["eta_ee_ref"][-1])),
        "max_com_error_after_5s": float(
            np.linalg.norm(a["eta_qm"] - a["eta_qm_ref"], axis=1)[t >= AFTER_TRANSIENT_S].max(initial=0)
        ),
        "observer_time_to_1pct": (
            last_time_outside(t, err_obs / np.maximum(d_norm, 1e-300), OBSERVER_BAND)
            if mission.controller.observer
            else None
        ),
        "observer_rate_fit": observer_convergence_rate(t, err_obs) if mission.controller.observer else None,
        "observer_gamma": mission.controller.gains.gamma_l,
        "peak_thrust": float(np.abs(a["thrust"]).max()),
        "peak_body_torque": float(np.abs(a["tau_b"]).max()),
        "peak_joint_torque": float(np.abs(a["tau"][:, 6:]).max()),
        "peak_rotor_speed": float(np.sqrt(np.maximum(w2, 0)).max()),
        "min_rotor_speed_sq": float(w2.min()),
        "max_rotor_speed_limit": actuators.max_rotor_speed,
        "max_joint_torque_limit": actuators.max_joint_torque,
    }


def joint_limit_metrics(a: dict, plant_model: model_file.Model) -> dict:
    """The joints' limits in force and whether the run kept them (the model's
    [arm.joints.limits]): each joint's torque limit; for each joint with a position range
    or a speed limit, how far beyond it the run went (0.0: never); and one line per joint
    and kind for the first time it did (``joint_limit_violations``, empty: none)."""
    t, q, qd = a["t"], a["q"][:, 6:], a["qd"][:, 6:]
    position, velocity, lines = {}, {}, []
    for i, name in enumerate(plant_model.joint_names):
        rng, vmax = plant_model.joint_position_limits[i], plant_model.joint_velocity_limits[i]
        if rng is not None:
            what = f"{name} left its position limits [{rng[0]!r}, {rng[1]!r}] rad"
            position[name] = _beyond(t, q[:, i], np.maximum(q[:, i] - rng[1], rng[0] - q[:, i]), what, "rad", lines)
        if vmax is not None:
            what = f"{name} exceeded its velocity limit {vmax!r} rad/s"
            velocity[name] = _beyond(t, qd[:, i], np.abs(qd[:, i]) - vmax, what, "rad/s", lines)
    return {
        "joint_torque_limits": dict(zip(plant_model.joint_names, plant_model.joint_torque_limits)),
        "joint_position_excess": position,
        "joint_velocity_excess": velocity,
        "joint_limit_violations": lines,
    }


def _beyond(t, value, excess, what: str, unit: str, lines: list) -> float:
    """The largest excess over the run (0.0: none); the first sample beyond it, if any,
    is described on a line appended to lines."""
    out = np.flatnonzero(excess > 0)
    if out.size == 0:
        return 0.0
    k, worst = out[0], float(excess.max())
    lines.append(f"{what}: {float(value[k]):.6g} {unit} at t = {t[k]:.4f} s (at most {worst:.3g} {unit} beyond)")
    return worst


RK4_LIMIT = 2.785  # classical RK4 is stable on the negative real axis for h |lambda| < 2.785


def stiff_eigenvalue(qs, pp, ctrl, model: QRMModel | None = None) -> float:
    """The fastest closed-loop shape rate, max eig(M_S^-1 K_s), at the given configurations:
    the term -K_s S_s against the link's small axial inertia sets RK4's step limit."""
    model = shared_model() if model is None else model
    K = np.diag(ctrl.gains.K_s)
    lam = 0.0
    for q in np.atleast_2d(qs):
        M = np.asarray(model.functions["shape_mass_matrix"](q[3:], pp))
        try:
            A = np.linalg.solve(M, K)
            if not np.all(np.isfinite(A)):
                return float("nan")  # M_S singular to double precision: reported as null
            lam = max(lam, float(np.max(np.real(np.linalg.eigvals(A)))))
        except np.linalg.LinAlgError:
            return float("nan")
    return lam


def judged_status(status: str, final_ee_error: float | None, prepared: Prepared) -> tuple[str, bool | None]:
    """(status, mission met): a completed, judged run (one as long as its mission) whose
    final EE error is outside the mission's success tolerance has "missed: ..." status."""
    mission = prepared.mission
    if status != "completed" or not prepared.judged or final_ee_error is None:
        return status, None
    if final_ee_error <= mission.ee_tolerance:
        return status, True
    return (
        f"missed: final EE error {final_ee_error:.4g} m > {mission.ee_tolerance:g} m "
        "(the mission's success.final_ee_error)"
    ), False


def run_metrics(a: dict, prepared: Prepared, stiff: tuple, status: str, wall: float) -> dict:
    """A run's metrics (its arrays a; none but the run's settings for a single row), its
    status ("missed: ..." when a judged run ends outside its success tolerance) and
    settings; ``stiff``: the shape axes etd4 integrated exactly."""
    mission, model = prepared.mission, prepared.model
    metrics = (
        (
            compute_metrics(a, mission, prepared.plant_model.actuators, model)
            | joint_limit_metrics(a, prepared.plant_model)
        )
        if len(a["t"]) > 1
        else {}
    )
    status, met = judged_status(status, metrics.get("final_ee_error"), prepared)
    metrics.update(mission_met=met, ee_tolerance=mission.ee_tolerance)
    ctrl = mission.controller
    metrics.update(
        status=status,
        wall_time_s=wall,
        steps=int(len(a["t"])),
        dt=mission.dt,
        substeps=mission.substeps,
        plant=mission.plant,
        integrator=mission.method,
        yaw=ctrl.yaw,
        attitude_derivatives=ctrl.attitude_derivatives,
        observer=ctrl.observer,
        gain_conditions=check_gain_conditions(ctrl.gains, prepared.controller_params, model),
        eps1=ctrl.gains.eps1,
        eps2=ctrl.gains.eps2,
        model=model.name,
        stiff_axes=[model.shape_names[i] for i in stiff],
    )
    if mission.plant_options.features.any:
        metrics["plant_options"] = asdict(mission.plant_options)
    return metrics


def stiffness_metrics(qs, prepared: Prepared) -> dict:
    """The fastest shape rate at configurations qs (stiff_eigenvalue, with the plant's
    parameters) and h lambda against RK4's real-axis limit."""
    mission = prepared.mission
    lam = stiff_eigenvalue(qs, prepared.plant_params, mission.controller, prepared.model)
    return {
        "stiff_eigenvalue": lam,
        "rk4_h_lambda": lam * mission.dt / mission.substeps,
        "rk4_real_axis_limit": RK4_LIMIT,
    }


def waypoint_metrics(a: dict, reference) -> dict:
    """The end-effector error at each waypoint's arrival time, and those times."""
    wp, wt = reference.end_effector.points, reference.end_effector.times
    idx = np.minimum(np.searchsorted(a["t"], wt), len(a["t"]) - 1)
    return {
        "ee_error_at_waypoints": np.linalg.norm(a["eta_ee"][idx] - wp, axis=1).tolist(),
        "waypoint_times": wt.tolist(),
    }
