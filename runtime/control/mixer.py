"""From the law's commands to what the vehicle applies: the thrust along R0 e3, the body
torque through T(Phi), Remark 2's mixer to rotor speeds, and the actuator limits.

  u_t = <u_ct, R0 e3>,  [u_Phi; u_Theta] = tau_S - N^T (u_t R0 e3)    (tau_bar, §II-D)
  tau_b = T(Phi)^-T u_Phi,  [u_t; tau_b] = A [w1^2 .. w4^2]           (Remark 2)

With ``saturation`` the rotor speeds are clipped to [0, max_rotor_speed] and each joint
torque to +- its limit (its [arm.joints.limits] effort, else max_joint_torque); thrust and
body torque are recomputed from the clipped rotors and the observer is fed the applied force.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from qrm_toolchain.formats.model_file import Actuators
from qrm_toolchain.runtime.control.frames import euler_rate_map
from qrm_toolchain.runtime.control.observer import observer_dynamics
from qrm_toolchain.runtime.control.options import ControllerConfigError, ControllerOptions
from qrm_toolchain.runtime.model.qrm_model import QRMModel


@dataclass(frozen=True)
class Actuation:
    """What the law knows of the actuators.

    actuators: the model file's [actuators] (None: no mixer and no limits);
    joint_torque: one torque limit per joint (formats Model.joint_torque_limits; None:
    actuators.max_joint_torque on every joint);
    rotor_command: the rotors are the plant's (runtime.plant.options): the rotor-speed
    command is clipped to [0, max_rotor_speed] whatever the options' saturation says (the
    joints only with it), and the observer is fed the commanded, clipped locked force."""

    actuators: Actuators | None = None
    joint_torque: tuple | None = None
    rotor_command: bool = False


NO_ACTUATORS = Actuation()  # no [actuators]: tau_bar applied as commanded, nothing clipped or counted


def mixer_matrix(a: float, b: float, arm: float) -> np.ndarray:
    """Remark 2: [u_t; tau_b] = A [w1^2 .. w4^2]."""
    return np.array([[a, a, a, a], [a * arm, 0.0, -a * arm, 0.0], [0.0, -a * arm, 0.0, a * arm], [b, -b, b, -b]])


def joint_torque_limits(actuators, joint_torque=None) -> tuple | None:
    """The per-joint torque limits a loop is built with, or None where every joint has the
    [actuators] max_joint_torque: such a loop keeps the scalar bound (the same graph, hence
    the same compiled library and cache key, as before joints had their own efforts)."""
    if joint_torque is None or actuators is None:
        return None
    tmax = tuple(float(t) for t in joint_torque)
    return None if all(t == actuators.max_joint_torque for t in tmax) else tmax


def vehicle_inputs(
    model: QRMModel, locked: dict, tau_S, N, phi, p, opts: ControllerOptions, actuation: Actuation
) -> dict:
    """Commanded thrust along R0 e3 and shape inputs -> what the vehicle applies (tau_bar,
    §II-D; Remark 2's mixer): tau, z', u_t, tau_b, the rotor speeds squared and the limit
    counters (computed whether or not anything is clipped).  locked: the locked law's
    pieces (runtime.control.laws.locked_law)."""
    u_t = locked["u_t"]
    u_shape = tau_S - N.T @ locked["tau_L"]  # [u_Phi; u_Theta] commanded
    T = euler_rate_map(model, phi)
    tau_b = ca.solve(T.T, u_shape[0:3])  # u_Phi = T(Phi)^T tau_b
    clipped = opts.saturation or actuation.rotor_command
    actuators = actuation.actuators
    if actuators is None:
        if clipped:
            what = "saturation = true" if opts.saturation else "rotor dynamics ([rotors])"
            raise ControllerConfigError(f"{what}: needs the model file's [actuators] limits")
        tau = ca.vertcat(locked["tau_L"], u_shape)
        return dict(tau=tau, zdot=locked["zdot"], u_t=u_t, tau_b=tau_b, rotors_saturated=0, joints_saturated=0)
    A = mixer_matrix(actuators.thrust_coefficient, actuators.drag_coefficient, actuators.rotor_arm)
    w2 = ca.DM(np.linalg.inv(A)) @ ca.vertcat(u_t, tau_b)
    w2max = actuators.max_rotor_speed**2
    per_joint = joint_torque_limits(actuators, actuation.joint_torque)
    tmax = actuators.max_joint_torque if per_joint is None else ca.DM(per_joint)
    u_theta = u_shape[3:]
    counters = dict(
        rotors_saturated=ca.sum1((w2 > w2max) + (w2 < 0)), joints_saturated=ca.sum1(ca.fabs(u_theta) > tmax)
    )
    if not clipped:
        return dict(
            tau=ca.vertcat(locked["tau_L"], u_shape),
            zdot=locked["zdot"],
            u_t=u_t,
            tau_b=tau_b,
            rotor_speed_sq=w2,
            **counters,
        )
    w2 = ca.fmin(ca.fmax(w2, 0), w2max)
    ub = ca.DM(A) @ w2
    u_t, tau_b = ub[0], ub[1:4]
    tau_L = u_t * locked["r3"]
    if opts.saturation:
        u_theta = ca.fmin(ca.fmax(u_theta, -tmax), tmax)
    tau = ca.vertcat(tau_L, T.T @ tau_b, u_theta)
    zdot = observer_dynamics(model, tau_L, locked["tau_hat"], locked["e2"], locked["x1dd"], p, opts)
    return dict(tau=tau, zdot=zdot, u_t=u_t, tau_b=tau_b, rotor_speed_sq=w2, **counters)
