"""The two plants, as SX expressions of the generated model functions.

coupled   : M(q) q'' + C(q, q') q' + G(q) = tau + [tau_dL; 0_5]           (paper eq. (9))
            state [q, q'] (16).
decoupled : m eta_qm'' = tau_L + tau_dL - m g e3                          (eq. locked)
            M_S zeta'' + C_S zeta' = tau_S + N^T tau_dL                    (eq. shape)
            with tau_L = tau[0:3], tau_S = N^T tau[0:3] + tau[3:8] (tau_bar = B^T tau),
            state [eta_qm, zeta, eta_qm', zeta'] (16).
The decomposition is exact, so both give the same q(t) (tests/test_simulation.py).
Conversions between the two states use system_com and its Jacobian only.
"""
from __future__ import annotations

import casadi as ca

from .controller import E3, P_G, P_M0, P_M1, model_functions

PLANTS = ("coupled", "decoupled")


def coupled_rhs(x, tau, tau_d, p):
    """x = [q, q']; tau: applied generalized force (8); tau_d: locked disturbance (3)."""
    F = model_functions()
    q, qd = x[0:8], x[8:16]
    qdd = F["forward_dynamics"](q, qd, tau + ca.vertcat(tau_d, ca.SX.zeros(5)), p)
    return ca.vertcat(qd, qdd)


def decoupled_rhs(x, tau, tau_d, p):
    """x = [eta_qm, zeta, eta_qm', zeta']."""
    F = model_functions()
    zeta, zeta_dot = x[3:8], x[11:16]
    m = p[P_M0] + p[P_M1]
    N = F["locked_map"](zeta, p)
    M_S = F["shape_mass_matrix"](zeta, p)
    C_S = F["shape_coriolis_matrix"](zeta, zeta_dot, p)
    tau_L, tau_S = tau[0:3], N.T @ tau[0:3] + tau[3:8]
    acc_L = (tau_L + tau_d) / m - p[P_G] * E3
    acc_S = ca.solve(M_S, tau_S + N.T @ tau_d - C_S @ zeta_dot)
    return ca.vertcat(x[8:16], acc_L, acc_S)


def to_generalized(x, p, plant: str):
    """(q, q') of a plant state."""
    if plant == "coupled":
        return x[0:8], x[8:16]
    F = model_functions()
    zeta, zeta_dot = x[3:8], x[11:16]
    q_shape = ca.vertcat(ca.SX.zeros(3), zeta)
    eta0 = x[0:3] - F["system_com"](q_shape, p)          # system_com(q) = eta0 + offset(zeta)
    q = ca.vertcat(eta0, zeta)
    J = F["system_com_jacobian"](q, p)                    # eta_qm' = eta0' + J[:, 3:] zeta'
    eta0_dot = x[8:11] - J[:, 3:8] @ zeta_dot
    return q, ca.vertcat(eta0_dot, zeta_dot)


def from_generalized(q, qd, p, plant: str):
    """A plant state from (q, q') (numbers or SX)."""
    if plant == "coupled":
        return ca.vertcat(q, qd)
    F = model_functions()
    return ca.vertcat(F["system_com"](q, p), q[3:8],
                      F["system_com_jacobian"](q, p) @ qd, qd[3:8])


def rhs(plant: str):
    if plant not in PLANTS:
        raise ValueError(f"plant = {plant!r}: must be one of {', '.join(PLANTS)}")
    return coupled_rhs if plant == "coupled" else decoupled_rhs
