"""What the laws that command the inputs u = [rotor thrusts, joint torques] directly (the LQR,
the NMPC) share: their state reference, the trim input at it, and the map from u to the
closed loop's signals (as SX expressions beside the paper's law, laws.py).

  x_ref   q_ref = [eta_qm^d - com_offset(zeta_ref), zeta_ref], zeta_ref = [roll*, pitch*, yaw^d,
          joints^d]: the CoM reference of Algorithm 1 (as the paper's law uses it) moved to
          the base; qd_ref from its derivative and the shape references'.
  u*      the trim at q_ref: tau(q_ref, u*) = G(q_ref), in closed form because the trim's base
          is level (trim.py's docstring: thrust = G_z, tau_b = T^-T G_Phi, joints G_Theta).
  applied thrust and body torque through Remark 2's mixer, saturated like the paper's law's
          outputs (mixer.vehicle_inputs); the disturbance observer (observer.py, eqs. error
          estimation and OB dynamics) runs when the law has one (options.has_observer: the
          NMPC), fed with the applied locked force.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from qrm_toolchain.runtime.control.frames import euler_rate_map, rotation_zyx
from qrm_toolchain.runtime.control.gains import gain_matrix
from qrm_toolchain.runtime.control.mixer import Actuation, vehicle_inputs
from qrm_toolchain.runtime.control.observer import disturbance_estimate, observer_dynamics
from qrm_toolchain.runtime.control.options import ControllerOptions
from qrm_toolchain.runtime.control.references import COM_COLUMNS
from qrm_toolchain.runtime.control.trim import ROTORS, thrust_map
from qrm_toolchain.runtime.model.qrm_model import QRMModel


@dataclass(frozen=True)
class LawState:
    """The measured q, qd, the observer state z (3), the law's reference row and the
    reference's roll and pitch (tilt)."""

    q: Any
    qd: Any
    z: Any
    ref: Any
    tilt: tuple


def reference_state(model: QRMModel, ref, p, tilt):
    """q_ref, qd_ref (module docstring) and the shape reference's three orders."""
    F, nr = model.functions, 1 + model.n_joints
    rows = [ref[COM_COLUMNS + nr * k : COM_COLUMNS + nr * (k + 1)] for k in range(3)]
    zeta = ca.vertcat(tilt[0], tilt[1], rows[0])
    zeta_dot = ca.vertcat(0, 0, rows[1])
    q_ref = ca.vertcat(ref[0:3] - F["system_com"](ca.vertcat(ca.SX.zeros(3), zeta), p), zeta)
    J = F["system_com_jacobian"](q_ref, p)
    qd_ref = ca.vertcat(ref[3:6] - J[:, 3:] @ zeta_dot, zeta_dot)
    return q_ref, qd_ref, (zeta, zeta_dot, ca.vertcat(0, 0, rows[2]))


def trim_input(model: QRMModel, q_ref, p, W: np.ndarray):
    """u* at q_ref with the base level: thrust G_z, tau_b = T^-T G_Phi, joints G_Theta."""
    G = model.functions["gravity"](q_ref, p)
    v = ca.vertcat(G[2], ca.solve(euler_rate_map(model, q_ref[3:6]).T, G[3:6]))
    return ca.vertcat(ca.DM(np.linalg.inv(W)) @ v, G[6:])


def input_law(model: QRMModel, s: LawState, u, p, opts: ControllerOptions, actuation: Actuation) -> dict:
    """control_law's outputs (laws.control_law) for the inputs u at the measured state s."""
    F, W = model.functions, thrust_map(actuation.actuators)
    q, qd, ref = s.q, s.qd, s.ref
    _, _, (zeta_ref, zeta_ref_dot, zeta_ref_ddot) = reference_state(model, ref, p, s.tilt)
    v = ca.DM(W) @ u[:ROTORS]
    phi = q[3:6]
    r3 = rotation_zyx(model, phi)[:, 2]
    tau_L = v[0] * r3
    N = F["locked_map"](q[3:], p)
    tau_S = ca.vertcat(euler_rate_map(model, phi).T @ v[1:4], u[ROTORS:]) + N.T @ tau_L
    x1 = F["system_com"](q, p)
    x2 = F["system_com_jacobian"](q, p) @ qd
    e1, e2 = x1 - ref[0:3], x2 - ref[3:6]
    S_l = e2 + gain_matrix(opts.gains.lambda_l) @ e1
    tau_hat = disturbance_estimate(s.z, S_l, model.mass(p), opts)
    zdot = observer_dynamics(model, tau_L, tau_hat, e2, ref[6:9], p, opts)
    locked = dict(u_t=v[0], tau_L=tau_L, r3=r3, tau_hat=tau_hat, e2=e2, x1dd=ref[6:9], zdot=zdot)
    applied = vehicle_inputs(model, locked, tau_S, N, phi, p, opts, actuation)  # z' after any clipping
    limits = ca.vertcat(applied.pop("rotors_saturated"), applied.pop("joints_saturated"), 0)
    S_s = qd[3:] - zeta_ref_dot + gain_matrix(opts.gains.lambda_s) @ (q[3:] - zeta_ref)
    return dict(
        applied,
        u_ct=tau_L,
        tau_hat=tau_hat,
        tau_S=tau_S,
        zeta_ref=zeta_ref,
        zeta_ref_dot=zeta_ref_dot,
        zeta_ref_ddot=zeta_ref_ddot,
        NT_tau_hat=N.T @ tau_hat,
        eta_qm=x1,
        eta_qm_dot=x2,
        S_l=S_l,
        S_s=S_s,
        limits=limits,
    )
