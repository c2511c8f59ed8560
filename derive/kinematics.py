"""Rigid-body kinematics of the quadrotor and its arm, in the canonical trig form.

Conventions (docs/model-file.md, READING-THE-PAPER.md): inertial z up;
q = [x, y, z, phi_r, phi_p, phi_y, theta1, theta2];  R0 = Rz(phi_y) Ry(phi_p) Rx(phi_r)
(paper Appendix A); the arm joints rotate about the axes of the model file, in
order (the paper's R1b = Rz(theta1) Ry(theta2), eq. (2)); the arm geometry is
given in units of the symbolic length l.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import algebra as A
from .model_file import Model


def hat(v):
    """Skew matrix: hat(a) b = a x b."""
    x, y, z = v
    return np.array([[A.ZERO, -z, y], [z, A.ZERO, -x], [-y, x, A.ZERO]], dtype=object)


def vee(K):
    return np.array([K[2, 1], K[0, 2], K[1, 0]], dtype=object)


def axis_rotation(axis, k: int):
    """Rotation by zeta_k about a unit axis (Rodrigues), exact in (s_k, c_k)."""
    K = hat([A.const(a) for a in axis])
    return A.eye(3) + K * A.S[k] + (K @ K) * (A.ONE - A.C[k])


E1, E2, E3 = (np.array([1, 0, 0]), np.array([0, 1, 0]), np.array([0, 0, 1]))


def euler_zyx():
    """R0(Phi) = Rz(phi_y) Ry(phi_p) Rx(phi_r) (paper Appendix A)."""
    return axis_rotation(E3, 2) @ axis_rotation(E2, 1) @ axis_rotation(E1, 0)


def body_angular_velocity(Rm, velocity=A.QD):
    """omega with hat(omega) = R^T dR/dt: the angular velocity in the body frame."""
    return A.canon(vee(Rm.T @ A.time_derivative(Rm, velocity)))


def rate_matrix(omega):
    """The 3x8 Jacobian d omega / d q_dot of an angular velocity linear in q_dot."""
    return np.array([[w.diff(A.QD[i]) for i in range(A.NQ)] for w in omega], dtype=object)


def symmetric_inertia(prefix: str):
    g = A.GEN
    xx, yy, zz, xy, xz, yz = (g[f"{prefix}{k}"] for k in A.INERTIA_KEYS)
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]], dtype=object)


def _scaled(vec, length):
    """A model-file vector in metres as an exact multiple of the symbolic l."""
    return np.array([A.const(v / length) * A.GEN["l"] for v in vec], dtype=object)


@dataclass(frozen=True)
class Kinematics:
    R0: np.ndarray          # quadrotor attitude
    R1b: np.ndarray         # arm rotation in the quadrotor body frame
    eta0: np.ndarray        # quadrotor CoM (inertial)
    eta1: np.ndarray        # link CoM (inertial), eq. (1)
    eta1b: np.ndarray       # link CoM relative to eta0, quadrotor body frame, eq. (2)
    eta_qm: np.ndarray      # system CoM, eq. (3)
    eta_ee: np.ndarray      # end effector (Algorithm 1, line 6)
    T: np.ndarray           # body angular velocity of the quadrotor = T(Phi) Phi_dot
    omega0: np.ndarray      # quadrotor angular velocity, body frame
    omega1: np.ndarray      # link angular velocity, link frame


def derive_kinematics(model: Model) -> Kinematics:
    R0 = euler_zyx()
    R1b = A.eye(3)
    for j, joint in enumerate(model.joints):
        R1b = R1b @ axis_rotation(joint.axis, 3 + j)
    R1b = A.canon(R1b)
    link = model.links[0]
    L = model.length
    eta0 = np.array(A.XYZ, dtype=object)
    mount = _scaled(model.mount, L)
    eta1b = A.canon(mount + R1b @ _scaled(link.com, L))
    eta_eeb = A.canon(mount + R1b @ _scaled(model.end_effector, L))
    eta1 = A.canon(eta0 + R0 @ eta1b)
    m1, w = A.GEN["m1"], A.W
    eta_qm = A.canon(eta0 + R0 @ eta1b * (m1 * w))
    eta_ee = A.canon(eta0 + R0 @ eta_eeb)
    omega0 = body_angular_velocity(R0)
    omega1 = body_angular_velocity(A.canon(R0 @ R1b))
    T = rate_matrix(omega0)[:, 3:6]
    return Kinematics(R0=A.canon(R0), R1b=R1b, eta0=eta0, eta1=eta1, eta1b=eta1b,
                      eta_qm=eta_qm, eta_ee=eta_ee, T=T, omega0=omega0, omega1=omega1)
