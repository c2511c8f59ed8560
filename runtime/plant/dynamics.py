"""The two plants, as SX expressions of the generated model functions (any arm:
every size from the QRMModel).

coupled   : M(q) q'' + C(q, q') q' + G(q) = tau + [tau_dL; 0]                 (paper eq. (9))
            state [q, q'] (2 nq).
decoupled : m eta_qm'' = tau_L + tau_dL - m g e3                          (eq. locked)
            M_S zeta'' + C_S zeta' = tau_S + N^T tau_dL                    (eq. shape)
            with tau_L = tau[0:3], tau_S = N^T tau[0:3] + tau[3:] (tau_bar = B^T tau),
            state [eta_qm, zeta, eta_qm', zeta'] (2 nq).
The decomposition is exact, so both give the same q(t) (tests/test_simulation.py).
Conversions between the two states use system_com and its Jacobian only.
"""

from __future__ import annotations

import casadi as ca

from qrm_toolchain.runtime.control.frames import E3
from qrm_toolchain.runtime.model.qrm_model import QRMModel

PLANTS = ("coupled", "decoupled")


def coupled_rhs(model: QRMModel, x, tau, tau_d, p):
    """x = [q, q']; tau: applied generalized force (nq); tau_d: locked disturbance (3)."""
    n = model.nq
    q, qd = x[0:n], x[n : 2 * n]
    qdd = model.functions["forward_dynamics"](q, qd, tau + ca.vertcat(tau_d, ca.SX.zeros(n - 3)), p)
    return ca.vertcat(qd, qdd)


def decoupled_rhs(model: QRMModel, x, tau, tau_d, p):
    """x = [eta_qm, zeta, eta_qm', zeta']."""
    F, n = model.functions, model.nq
    zeta, zeta_dot = x[3:n], x[n + 3 : 2 * n]
    mass = model.mass(p)
    N = F["locked_map"](zeta, p)
    M_S = F["shape_mass_matrix"](zeta, p)
    C_S = F["shape_coriolis_matrix"](zeta, zeta_dot, p)
    tau_L, tau_S = tau[0:3], N.T @ tau[0:3] + tau[3:n]
    acc_L = (tau_L + tau_d) / mass - model.gravity_acceleration(p) * E3
    acc_S = ca.solve(M_S, tau_S + N.T @ tau_d - C_S @ zeta_dot)
    return ca.vertcat(x[n : 2 * n], acc_L, acc_S)


def to_generalized(model: QRMModel, x, p, plant: str):
    """(q, q') of a plant state."""
    n = model.nq
    if plant == "coupled":
        return x[0:n], x[n : 2 * n]
    F = model.functions
    zeta, zeta_dot = x[3:n], x[n + 3 : 2 * n]
    q_shape = ca.vertcat(ca.SX.zeros(3), zeta)
    eta0 = x[0:3] - F["system_com"](q_shape, p)  # system_com(q) = eta0 + offset(zeta)
    q = ca.vertcat(eta0, zeta)
    J = F["system_com_jacobian"](q, p)  # eta_qm' = eta0' + J[:, 3:] zeta'
    eta0_dot = x[n : n + 3] - J[:, 3:n] @ zeta_dot
    return q, ca.vertcat(eta0_dot, zeta_dot)


def from_generalized(model: QRMModel, q, qd, p, plant: str):
    """A plant state from (q, q') (numbers or SX)."""
    if plant == "coupled":
        return ca.vertcat(q, qd)
    F = model.functions
    return ca.vertcat(F["system_com"](q, p), q[3 : model.nq], F["system_com_jacobian"](q, p) @ qd, qd[3 : model.nq])


def rhs(plant: str):
    if plant not in PLANTS:
        raise ValueError(f"plant = {plant!r}: must be one of {', '.join(PLANTS)}")
    return coupled_rhs if plant == "coupled" else decoupled_rhs
