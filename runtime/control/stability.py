"""Theorem 1's gain conditions evaluated for a gain set, and the model bounds they need:
|N|^2 from the chain's geometry (Claim 1) and M_S sampled over the shapes (paper §III-C).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from qrm_toolchain.runtime.control.gains import Gains
from qrm_toolchain.runtime.model.qrm_model import QRMModel

SAMPLED_CACHE = 16  # parameter vectors whose sampled M_S bound is kept
SHAPE_SAMPLES = 512


def check_gain_conditions(gains: Gains, p, model: QRMModel) -> dict:
    """The theorem's gain conditions, evaluated (§III-C, Claim 1).

    Locked part: V_l' <= -(lambda_min(K_l) - 1/(2 eps1)) |S_l|^2 - (gamma_l - eps1/2) |tau~|^2.
    Shape part adds +|N|^2 |tau~|^2 / (2 eps2); the composite V' is negative definite
    iff gamma_bar = gamma_l - eps1/2 > |N|^2/(2 eps2).  The paper writes
    (gamma_bar - |N|^2)/(2 eps2); we check the inequality the algebra gives, with a
    constant bound on |N|^2 from the chain's geometry (``locked_map_bound``: Claim 1's
    5 m1^2 l^2 / (4 m^2) for the paper's arm).
    """
    p = np.asarray(p, dtype=float)
    m = float(model.mass(p))
    n2 = locked_map_bound(model, p)
    gbar = gains.gamma_l - gains.eps1 / 2.0
    gamma = gbar - n2 / (2 * gains.eps2)
    # V = 1/2 m |S_l|^2 + 1/2 |tau~|^2 + 1/2 S_s^T M_S S_s: the decay rate carries the
    # weights m and lambda_max(M_S) (docs/paper-errata.md item 10), sampled over zeta.
    ms_max = _max_shape_inertia(model, tuple(p))
    rate = 2.0 * min(min(gains.K_l_bar) / m, min(gains.K_s_bar) / ms_max, gamma)
    return {
        "N_norm_sq_bound": n2,
        "gamma_bar": gbar,
        "gamma_l > eps1/2": bool(gains.gamma_l > gains.eps1 / 2.0),
        "gamma_bar > |N|^2/(2 eps2)": bool(gbar > n2 / (2.0 * gains.eps2)),
        "K_l - I/(2 eps1) > 0": bool(min(gains.K_l) - 1 / (2 * gains.eps1) > 0),
        "K_s - eps2/2 I > 0": bool(min(gains.K_s) - gains.eps2 / 2 > 0),
        "Gamma, paper's formula 2 min(Kbar_l, Kbar_s, gamma) (1/s)": 2.0
        * min(min(gains.K_l_bar), min(gains.K_s_bar), gamma),
        "lambda_max(M_S), max over 512 sampled zeta": ms_max,
        "Gamma with the weights of V, 2 min(Kbar_l/m, Kbar_s/lambda_max(M_S), gamma) (1/s)": rate,
    }


def locked_map_bound(model: QRMModel, p) -> float:
    """A bound on |N|_F^2 >= |N|_2^2 for every shape, from the chain's lengths and masses.

    N's columns are the derivatives of the CoM offset (1/m) sum_i m_i r_i(zeta) from the
    quadrotor's CoM.  An attitude column is a unit axis crossed with that offset, so
    it is at most rho = (1/m) sum_i m_i D_i, D_i bounding |r_i| by the triangle inequality
    along the chain (mount, joint origins, link CoM); joint j's column is
    (1/m) sum_{i after j} m_i a_j x (r_i - o_j), at most (1/m) sum_i m_i d_ij with d_ij the
    chain length from joint j to link i's CoM.  |N|_F^2 <= 3 rho^2 + sum_j (...)^2.
    For the paper's arm (mount 0, CoM at l/2 on the axis of theta1) this is Claim 1's
    5 m1^2 l^2 / (4 m^2), attained at the gimbal lock."""
    geo = model.layout["geometry"]
    length = float(p[model.layout["param_index"]["l"]])
    m = float(model.mass(p))
    hop = [np.linalg.norm(geo["mount"])] + [np.linalg.norm(o) for o in geo["origins"]]
    links = [
        (j, np.linalg.norm(c), float(p[model.mass_index[k + 1]]) / m)
        for k, (j, c) in enumerate(zip(geo["links_on"], geo["coms"]))
    ]
    rho = sum(w * (sum(hop[: j + 1]) + c) for j, c, w in links) * length
    cols = [
        sum(w * (sum(hop[jj + 1 : j + 1]) + c) for j, c, w in links if j >= jj) * length for jj in range(model.n_joints)
    ]
    return float(3.0 * rho**2 + sum(c**2 for c in cols))


@lru_cache(maxsize=SAMPLED_CACHE)
def _max_shape_inertia(model: QRMModel, p: tuple) -> float:
    """Largest eigenvalue of M_S over the sampled shapes (a sampled bound)."""
    return float(np.linalg.eigvalsh(sampled_shape_mass(model, p)).max())


@lru_cache(maxsize=SAMPLED_CACHE)
def sampled_shape_mass(model: QRMModel, p: tuple) -> np.ndarray:
    """M_S at SHAPE_SAMPLES seeded random shapes (pitch kept off the Euler singularity),
    (samples, ns, ns), read-only: the sampled bounds of the gain conditions and of
    etd4's stiff axes."""
    zeta = np.random.default_rng(0).uniform(-np.pi, np.pi, size=(SHAPE_SAMPLES, model.ns))
    zeta[:, 1] = np.clip(zeta[:, 1], -1.5, 1.5)
    F = model.functions["shape_mass_matrix"].map(SHAPE_SAMPLES)
    Ms = np.asarray(F(zeta.T, np.asarray(p, dtype=float))).reshape(model.ns, SHAPE_SAMPLES, model.ns).transpose(1, 0, 2)
    Ms.flags.writeable = False
    return Ms
