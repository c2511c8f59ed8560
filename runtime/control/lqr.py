"""The LQR baseline (issue 23, part 4): u = u*(ref) - K (x - x_ref), K from the continuous
Riccati equation at the hover trim, as SX expressions beside the paper's law (laws.py).

  design    K = R^-1 B^T P,  A^T P + P A - P B R^-1 B^T P + Q = 0   (scipy solve_continuous_are)
            at the hover trim (trim.hover_trim) of the coupled plant linearized by
            linearization.linearize_plant; Q, R by Bryson's rule (lqr_options).  Computed
            once per run in Python; the closed loop's graph takes K as a constant.
  x_ref     the state reference of runtime.control.input_law (Algorithm 1's CoM reference
            moved to the base, roll*, pitch* of the trim); u*(ref): the trim at it.
  limit     the base's position error is scaled to norm <= lqr_position_limit before K.
  applied   thrust and body torque through Remark 2's mixer, saturated like the other laws'
            outputs (input_law: mixer.vehicle_inputs); no observer (z' = 0, tau_hat = 0).
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import scipy.linalg

from qrm_toolchain.formats.model_file import Actuators
from qrm_toolchain.runtime.control.input_law import LawState, input_law, reference_state, trim_input
from qrm_toolchain.runtime.control.linearization import linearize_plant
from qrm_toolchain.runtime.control.lqr_options import LQRGain, LQRWeights
from qrm_toolchain.runtime.control.mixer import Actuation
from qrm_toolchain.runtime.control.options import ControllerConfigError, ControllerOptions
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
    tilt = (gain.q[3], gain.q[4])
    q_ref, qd_ref, _ = reference_state(model, ref, p, tilt)
    e = ca.vertcat(q - q_ref, qd - qd_ref)
    limit = opts.lqr.position_limit  # the error the linear design is asked to act on
    e[0:3] = e[0:3] * (limit / ca.fmax(ca.norm_2(e[0:3]), limit))
    u = trim_input(model, q_ref, p, thrust_map(actuators)) - ca.DM(gain.K) @ e
    return input_law(model, LawState(q, qd, ca.SX.zeros(3), ref, tilt), u, p, opts, actuation)
