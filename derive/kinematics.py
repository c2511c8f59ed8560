"""Rigid-body kinematics of the quadrotor and its serial arm (any algebra of derive.algebra).

Conventions (docs/model-file.md, docs/conventions.md): inertial z up;
q = [x, y, z, phi_r, phi_p, phi_y, theta_1 .. theta_n];  R0 = Rz(phi_y) Ry(phi_p) Rx(phi_r)
(paper Appendix A).  Joint k's frame is joint (k-1)'s frame translated by origin_k
(the first: the mount) and rotated by theta_k about axis_k (the paper's chain
R1b = Rz(theta1) Ry(theta2), eq. (2), is the case of two joints at the mount).
The geometry enters in units of the symbolic length l.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, TypeAlias

import numpy as np

from qrm_toolchain.formats.exact import ratio, unit_axis
from qrm_toolchain.formats.model_file import Model

if TYPE_CHECKING:
    import sympy as sp

    from .algebra import AnyAlgebra, DerivationAlgebra

    # An array of the algebra's values: an object ndarray, or a sympy Matrix (ExpressionAlgebra).
    Array: TypeAlias = np.ndarray | sp.Matrix


def hat(v: Sequence, A: AnyAlgebra) -> Array:
    """Skew matrix: hat(a) b = a x b."""
    x, y, z = v
    return A.matrix([[A.ZERO, -z, y], [z, A.ZERO, -x], [-y, x, A.ZERO]])


def vee(K: np.ndarray) -> np.ndarray:
    return np.array([K[2, 1], K[0, 2], K[1, 0]], dtype=object)


def cross(a: Sequence, b: Sequence, A: AnyAlgebra) -> Array:
    """a x b, componentwise (hat(a) b without the zero products)."""
    return A.vector([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def dot(a: Sequence, b: Sequence, A: AnyAlgebra) -> object:
    return sum((a[i] * b[i] for i in range(3)), A.ZERO)


def axis_vector(axis: Sequence[float], A: AnyAlgebra) -> Array:
    """A joint's axis exactly unit (formats.exact.unit_axis): the derivation's and the
    structured forms' one rule."""
    return A.vector([A.const(a) for a in unit_axis(axis)])


def axis_rotation(axis: Sequence[float], k: int, A: AnyAlgebra) -> Array:
    """Rotation by zeta_k about an axis (Rodrigues), exact in (s_k, c_k), about the
    exactly unit ``axis_vector``."""
    K = hat(axis_vector(axis, A), A)
    return A.eye(3) + K * A.S[k] + (K @ K) * (A.ONE - A.C[k])


E1, E2, E3 = ((1, 0, 0), (0, 1, 0), (0, 0, 1))


# R0's factors, left to right: (axis, index of the angle in Phi = [phi_r, phi_p, phi_y])
EULER_ZYX = ((E3, 2), (E2, 1), (E1, 0))


def euler_zyx(A: AnyAlgebra) -> Array:
    """R0(Phi) = Rz(phi_y) Ry(phi_p) Rx(phi_r) (paper Appendix A)."""
    (a, i), (b, j), (c, k) = EULER_ZYX
    return axis_rotation(a, i, A) @ axis_rotation(b, j, A) @ axis_rotation(c, k, A)


def body_angular_velocity(Rm: np.ndarray, A: DerivationAlgebra, velocity: Sequence | None = None) -> np.ndarray:
    """omega with hat(omega) = R^T dR/dt: the angular velocity in the body frame."""
    return A.canon(vee(Rm.T @ A.time_derivative(Rm, velocity)))


def angular_jacobian(Rm: np.ndarray, A: DerivationAlgebra) -> np.ndarray:
    """d omega / d q_dot (3 x nq) of the body angular velocity of Rm, column by column."""
    cols = [body_angular_velocity(Rm, A, A.unit_velocity(i)) for i in range(A.nq)]
    return np.array(cols, dtype=object).T


def point_jacobian(p: np.ndarray, A: DerivationAlgebra) -> np.ndarray:
    """d p / d q (3 x nq)."""
    return np.array([[A.canonical(A.d_q(x, i)) for i in range(A.nq)] for x in p], dtype=object)


def scaled(vec: Sequence[float], length: float, A: AnyAlgebra) -> Array:
    """A model-file vector in metres as an exact multiple of the symbolic l: each number's
    rational over the length's (formats.exact.ratio; not the double of the quotient)."""
    return A.vector([A.const(ratio(v, length)) * A.GEN["l"] for v in vec])


@dataclass(frozen=True)
class Kinematics:
    R0: np.ndarray  # quadrotor attitude
    Q: tuple  # joint frames in the quadrotor body frame, one per joint
    origins: tuple  # joint origins, quadrotor body frame (relative to eta0)
    R_links: tuple  # link frames in the quadrotor body frame, one per link
    c_links: tuple  # link CoMs relative to eta0, quadrotor body frame (eta1b, eq. (2))
    eta0: np.ndarray  # quadrotor CoM (inertial)
    eta_links: tuple  # link CoMs (inertial), eq. (1)
    eta_qm: np.ndarray  # system CoM, eq. (3)
    eta_eeb: np.ndarray  # end effector relative to eta0, quadrotor body frame
    eta_ee: np.ndarray  # end effector (Algorithm 1, line 6)
    T: np.ndarray  # body angular velocity of the quadrotor = T(Phi) Phi_dot
    omega0: np.ndarray  # quadrotor angular velocity, body frame
    omega_links: tuple  # link angular velocities, link frames

    @property
    def R1b(self) -> np.ndarray:
        """The paper's R1b: the frame of the last joint in the quadrotor body frame."""
        return self.Q[-1]

    @property
    def eta1b(self) -> np.ndarray:
        return self.c_links[0]


def derive_kinematics(model: Model, A: DerivationAlgebra) -> Kinematics:
    length = model.length
    R0 = A.canon(euler_zyx(A))
    Q, origins, R_links, c_links = [], [], [], []
    Qk, ok = A.eye(3), A.zeros(3)
    for j, joint in enumerate(model.joints):
        ok = A.canon(ok + Qk @ scaled(joint.origin, length, A))
        Qk = A.canon(Qk @ axis_rotation(joint.axis, 3 + j, A))
        Q.append(Qk)
        origins.append(ok)
        if joint.link is not None:
            R_links.append(Qk)
            c_links.append(A.canon(ok + Qk @ scaled(joint.link.com, length, A)))
    eta_eeb = A.canon(ok + Qk @ scaled(model.end_effector, length, A))
    eta0 = np.array(A.XYZ, dtype=object)
    eta_links = tuple(A.canon(eta0 + R0 @ c) for c in c_links)
    weighted = sum((c * A.GEN[f"m{k + 1}"] for k, c in enumerate(c_links)), A.zeros(3))
    eta_qm = A.canon(eta0 + R0 @ weighted * A.W)
    eta_ee = A.canon(eta0 + R0 @ eta_eeb)
    omega0 = body_angular_velocity(R0, A)
    omega_links = tuple(body_angular_velocity(A.canon(R0 @ Rk), A) for Rk in R_links)
    T = angular_jacobian(R0, A)[:, 3:6]
    return Kinematics(
        R0=R0,
        Q=tuple(Q),
        origins=tuple(origins),
        R_links=tuple(R_links),
        c_links=tuple(c_links),
        eta0=eta0,
        eta_links=eta_links,
        eta_qm=eta_qm,
        eta_eeb=eta_eeb,
        eta_ee=eta_ee,
        T=T,
        omega0=omega0,
        omega_links=omega_links,
    )
