"""The LQR baseline (issue 23, part 4): u = u*(ref) - K (x - x_ref), K from the continuous
Riccati equation at the hover trim, as SX expressions beside the paper's law (laws.py).

  design    K = R^-1 B^T P,  A^T P + P A - P B R^-1 B^T P + Q = 0   (scipy solve_continuous_are)
            at the hover trim (trim.hover_trim) of the coupled plant linearized by
            linearization.linearize_plant; Q, R by Bryson's rule (lqr_options).  Computed
            once per run in Python; the closed loop's graph takes K as a constant.
  x_ref     q_ref = [eta_qm^d - com_offset(zeta_ref), zeta_ref], zeta_ref = [roll*, pitch*,
            yaw^d, joints^d]: the CoM reference of Algorithm 1 (as the other laws use it)
            moved to the base; qd_ref from its derivative and the shape references'.
  u*(ref)   the trim at q_ref: tau(q_ref, u*) = G(q_ref), solved in closed form because the
            trim's base is level (trim.py's docstring: thrust = G_z, tau_b = T^-T G_Phi).
  limit     the base's position error is scaled to norm <= lqr_position_limit before K.
  applied   thrust and body torque through Remark 2's mixer, saturated like the other laws'
            outputs (mixer.vehicle_inputs); no observer (z' = 0, tau_hat = 0).
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import scipy.linalg

from qrm_toolchain.formats.model_file import Actuators
from qrm_toolchain.runtime.control.frames import euler_rate_map, rotation_zyx
from qrm_toolchain.runtime.control.gains import gain_matrix
from qrm_toolchain.runtime.control.linearization import linearize_plant
from qrm_toolchain.runtime.control.lqr_options import LQRGain, LQRWeights
from qrm_toolchain.runtime.control.mixer import Actuation, vehicle_inputs
from qrm_toolchain.runtime.control.options import ControllerConfigError, ControllerOptions
from qrm_toolchain.runtime.control.references import COM_COLUMNS
from qrm_toolchain.runtime.control.trim import ROTORS, TrimPoint, hover_trim, thrust_map
from qrm_toolchain.runtime.model.qrm_model import QRMModel


def bryson(model: QRMModel, w: LQRWeights, u_star: np.ndarray, Minv: np.ndarray) -> tuple:
    """Q (2 nq) and R (4 + n) of Bryson's rule (lqr_options' docstring); Minv: M(q*)^-1."""
    n = model.n_joints
    x_tol = np.r_[[w.position] * 3, [w.attitude] * 3, [w.joint] * n, [w.velocity] * 3, [w.rate] * 3, [w.joint_rate] * n]
    u_tol = np.r_[w.thrust * u_star[:ROTORS], w.joint_acceleration / np.diag(Minv)[6:]]
    return np.diag(1.0 / x_tol**2), np.diag(1.0 / u_tol**2)


def design(model: QRMModel, actuators: Actuators, p, weights: LQRWeights, at: TrimPoint) -> tuple:
    """(LQRGain, A, B): the LQR gain at the hover trim at ``at`` (parameters p); refused in
    one line when the closed loop A - B K is not Hurwitz."""
    trim = hover_trim(model, actuators, p, at)
    A, B = linearize_plant(model, actuators, trim.x, trim.u, p, at_trim=True)
    Minv = np.linalg.inv(np.asarray(model.mass_matrix(trim.q, params=p), dtype=np.float64))
    Q, R = bryson(model, weights, trim.u, Minv)
    try:
        P = scipy.linalg.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise ControllerConfigError(f"law = 'lqr': the Riccati equation has no stabilizing solution ({e})") from None
    K = np.linalg.solve(R, B.T @ P)
    worst = float(np.linalg.eigvals(A - B @ K).real.max())
    if not worst < 0:
        raise ControllerConfigError(f"law = 'lqr': A - B K is not Hurwitz (largest real part {worst:.3g})")
    gain = LQRGain(K=tuple(map(tuple, K.tolist())), q=tuple(trim.q.tolist()), u=tuple(trim.u.tolist()))
    return gain, A, B


def resolve_lqr(opts: ControllerOptions, model: QRMModel, p, actuators: Actuators | None, at: TrimPoint):
    """opts with its LQR gain computed (law = "lqr"); other laws unchanged."""
    if opts.law != "lqr" or opts.lqr_gain is not None:
        return opts
    if actuators is None:
        raise ControllerConfigError("law = 'lqr': needs the model file's [actuators] (its inputs are rotor thrusts)")
    return replace(opts, lqr_gain=design(model, actuators, p, opts.lqr, at)[0])


def _reference_state(model: QRMModel, ref, p, gain: LQRGain):
    """q_ref, qd_ref (module docstring) and the shape reference's three orders."""
    F, nr = model.functions, 1 + model.n_joints
    rows = [ref[COM_COLUMNS + nr * k : COM_COLUMNS + nr * (k + 1)] for k in range(3)]
    zeta = ca.vertcat(gain.q[3], gain.q[4], rows[0])
    zeta_dot = ca.vertcat(0, 0, rows[1])
    q_ref = ca.vertcat(ref[0:3] - F["system_com"](ca.vertcat(ca.SX.zeros(3), zeta), p), zeta)
    J = F["system_com_jacobian"](q_ref, p)
    qd_ref = ca.vertcat(ref[3:6] - J[:, 3:] @ zeta_dot, zeta_dot)
    return q_ref, qd_ref, (zeta, zeta_dot, ca.vertcat(0, 0, rows[2]))


def _trim_input(model: QRMModel, q_ref, p, W: np.ndarray):
    """u* at q_ref with the base level: thrust G_z, tau_b = T^-T G_Phi, joints G_Theta."""
    G = model.functions["gravity"](q_ref, p)
    v = ca.vertcat(G[2], ca.solve(euler_rate_map(model, q_ref[3:6]).T, G[3:6]))
    return ca.vertcat(ca.DM(np.linalg.inv(W)) @ v, G[6:])


def lqr_law(model: QRMModel, q, qd, ref, p, opts: ControllerOptions, actuation: Actuation) -> dict:
    """control_law's outputs for law = "lqr" (laws.control_law's arguments, z unused)."""
    gain, actuators = opts.lqr_gain, actuation.actuators
    if gain is None:
        raise ControllerConfigError(
            "law = 'lqr': no gain K (a run computes it at its mission's trim, runtime.control.lqr.resolve_lqr; "
            "qrm export-controller exports the ndobc and pd laws only)"
        )
    if actuators is None:
        raise ControllerConfigError("law = 'lqr': needs the model file's [actuators] (its inputs are rotor thrusts)")
    F, W = model.functions, thrust_map(actuators)
    q_ref, qd_ref, (zeta_ref, zeta_ref_dot, zeta_ref_ddot) = _reference_state(model, ref, p, gain)
    e = ca.vertcat(q - q_ref, qd - qd_ref)
    limit = opts.lqr.position_limit  # the error the linear design is asked to act on
    e[0:3] = e[0:3] * (limit / ca.fmax(ca.norm_2(e[0:3]), limit))
    u = _trim_input(model, q_ref, p, W) - ca.DM(gain.K) @ e
    v = ca.DM(W) @ u[:ROTORS]
    phi = q[3:6]
    r3 = rotation_zyx(model, phi)[:, 2]
    tau_L = v[0] * r3
    N = F["locked_map"](q[3:], p)
    tau_S = ca.vertcat(euler_rate_map(model, phi).T @ v[1:4], u[ROTORS:]) + N.T @ tau_L
    x1 = F["system_com"](q, p)
    x2 = F["system_com_jacobian"](q, p) @ qd
    e1, e2 = x1 - ref[0:3], x2 - ref[3:6]
    zeros3 = ca.SX.zeros(3)
    locked = dict(u_t=v[0], tau_L=tau_L, r3=r3, tau_hat=zeros3, e2=e2, x1dd=ref[6:9], zdot=zeros3)
    applied = vehicle_inputs(model, locked, tau_S, N, phi, p, opts, actuation)
    limits = ca.vertcat(applied.pop("rotors_saturated"), applied.pop("joints_saturated"), 0)
    S_s = qd[3:] - zeta_ref_dot + gain_matrix(opts.gains.lambda_s) @ (q[3:] - zeta_ref)
    return dict(
        applied,
        u_ct=tau_L,
        tau_hat=zeros3,
        tau_S=tau_S,
        zeta_ref=zeta_ref,
        zeta_ref_dot=zeta_ref_dot,
        zeta_ref_ddot=zeta_ref_ddot,
        NT_tau_hat=ca.SX.zeros(model.ns),
        eta_qm=x1,
        eta_qm_dot=x2,
        S_l=e2 + gain_matrix(opts.gains.lambda_l) @ e1,
        S_s=S_s,
        limits=limits,
    )
