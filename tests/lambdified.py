"""The derivation as plain numpy callables via sympy.lambdify: the 'sympy' backend
that the generated C and CasADi code are checked against (tests only)."""

from __future__ import annotations

from functools import cache

import numpy as np
import sympy as sp

from qrm_toolchain.derive.pipeline import derive_file


@cache
def _fn(name: str, with_qd: bool):
    d = derive_file()
    arr = {
        "M": d.lag.M,
        "C": d.lag.C,
        "G": d.lag.G,
        "N": d.dec.N,
        "M_S": d.dec.M_S,
        "C_S": d.dec.C_S,
        "eta_qm": d.kin.eta_qm,
        "eta_ee": d.kin.eta_ee,
        "B": d.dec.B,
        "Ndot_zd": d.dec.Ndot_zd,
        "ee_offset": d.dec.ee_offset,
        "R0": d.kin.R0,
        "T": d.kin.T,
    }[name]
    q, qd, p = d.alg.sympy_symbols()
    args = (q, qd, p) if with_qd else (q, p)
    return sp.lambdify(args, d.alg.to_sympy(arr), modules="numpy", cse=True)


def default_params(model=None) -> np.ndarray:
    """The parameter vector (formats.model_file.PARAM_NAMES order, the derivation's
    algebra params) of a one-link model description, built entry by entry."""
    if model is None:
        model = derive_file().model
    link = model.links[0]

    def six(I):
        return [I[0][0], I[1][1], I[2][2], I[0][1], I[0][2], I[1][2]]

    return np.array(
        [model.mass, link.mass, *six(model.inertia), *six(link.inertia), model.length, model.gravity], dtype=float
    )


def mass_matrix(q, p):
    return np.asarray(_fn("M", False)(q, p), dtype=float)


def coriolis_matrix(q, qd, p):
    return np.asarray(_fn("C", True)(q, qd, p), dtype=float)


def gravity(q, p):
    return np.asarray(_fn("G", False)(q, p), dtype=float).ravel()


def bias(q, qd, p):
    return coriolis_matrix(q, qd, p) @ np.asarray(qd) + gravity(q, p)


def forward_dynamics(q, qd, tau, p):
    return np.linalg.solve(mass_matrix(q, p), np.asarray(tau) - bias(q, qd, p))


def quantity(name, *args):
    """Any other derived quantity by name: N, M_S, C_S, eta_qm, eta_ee, B, Ndot_zd, ee_offset."""
    with_qd = name in ("C", "C_S", "Ndot_zd")
    return np.asarray(_fn(name, with_qd)(*args), dtype=float)
