"""The disturbance observer (paper §III-B): the estimate tau_hat of the locked disturbance
and the dynamics of the observer's state z.

  tau_hat = z + gamma_l m S_l                                               (eq. error estimation)
  z'      = -gamma_l (tau_L - m g e3 - m x1d'' + tau_hat + m lambda_l e_x1')  (eq. OB dynamics)

fed with the locked force actually applied, tau_L = u_t R0 e3 (after saturation, if any).
Without the observer (``observer = false``, or the PD baseline) tau_hat = 0 and z' = 0.
"""

from __future__ import annotations

import casadi as ca

from qrm_toolchain.runtime.control.frames import E3
from qrm_toolchain.runtime.control.gains import gain_matrix
from qrm_toolchain.runtime.control.options import ControllerOptions, has_observer
from qrm_toolchain.runtime.model.qrm_model import QRMModel


def disturbance_estimate(z, S_l, m, opts: ControllerOptions):
    """tau_hat = z + gamma_l m S_l (eq. error estimation); zero without the observer."""
    return z + opts.gains.gamma_l * m * S_l if has_observer(opts) else ca.SX.zeros(3)


def observer_dynamics(model: QRMModel, tau_L, tau_hat, e2, x1dd, p, opts: ControllerOptions):
    """z' = -gamma (tau_L - m g e3 - m x1d'' + tau_hat + m lambda_l e_x1') (eq. OB dynamics),
    fed with the locked force tau_L actually applied (after saturation, if any)."""
    if not has_observer(opts):
        return ca.SX.zeros(3)
    g = opts.gains
    m = model.mass(p)
    lam = gain_matrix(g.lambda_l)
    return -g.gamma_l * (tau_L - m * model.gravity_acceleration(p) * E3 - m * x1dd + tau_hat + m * (lam @ e2))
