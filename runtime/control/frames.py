"""The attitude kinematics the controller and the plant share, read from the generated model.

q = [x, y, z, phi_r, phi_p, phi_y, joints]; R0(Phi) and T(Phi) are the generated
``attitude`` and ``euler_rate_map`` (paper, Appendix A), evaluated at the attitude with the
joints at zero (neither depends on them).
"""

from __future__ import annotations

import casadi as ca

from qrm_toolchain.runtime.model.qrm_model import QRMModel

YAW = 5  # q[YAW] = phi_y
E3 = ca.DM([0.0, 0.0, 1.0])


def _attitude_argument(model: QRMModel, phi):
    return ca.vertcat(phi, ca.SX.zeros(model.n_joints))


def rotation_zyx(model: QRMModel, phi):
    """R0(Phi) = Rz(phi_y) Ry(phi_p) Rx(phi_r): the generated ``attitude`` (Appendix A)."""
    return model.functions["attitude"](_attitude_argument(model, phi))


def euler_rate_map(model: QRMModel, phi):
    """T(Phi), body angular velocity = T(Phi) Phi': the generated ``euler_rate_map``
    (the Jacobian in Phi' of vee(R0^T R0'), derived in derive/kinematics.py)."""
    return model.functions["euler_rate_map"](_attitude_argument(model, phi))
