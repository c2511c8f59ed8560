"""The shape law's Coriolis products C_S(zeta, zeta') v, in the cheaper of two exact forms
for the model at hand (paper eq. bar_C; docs/controller.md).
"""

from __future__ import annotations

from functools import cache

import casadi as ca

from qrm_toolchain.runtime.model.qrm_model import QRMModel


def coriolis_products(model: QRMModel, zeta, a, p, N):
    """v -> C_S(zeta, a) v for the shape law's two products (a = zeta'), in the cheaper of
    two exact forms for this model (``_coriolis_form``):

      * "matrix": the generated Christoffel matrix C_S(zeta, a) (eq. bar_C) times v;
      * "polarization": C_S(zeta, a) v is symmetric bilinear in (a, v) (Christoffel
        symbols), so C_S(a) v = [Q(a + v) - Q(a - v)] / 4 with Q(v) = C_S(v) v, and
        Q(v) = [B^T h(q, B nu)]_shape for nu = (0, v) (lemma B^T(M B' + C B) =
        blockdiag(0, C_S); the M B' term's shape rows cancel since M12 = -m N, and B^T G
        has no shape rows): the generated bias at q' = [N v; v].  Three bias evaluations
        instead of the 9 x 9 Christoffel matrix: 3.9k against 13.1k SX instructions on
        the 6-joint arm (equal to 5e-15 relative, tests/test_controller.py).
    The product with a itself (the yaw-acceleration prediction's C_S zeta') is Q(a)."""
    return _products(model, _coriolis_form(model), zeta, a, p, N)


def _products(model: QRMModel, form: str, zeta, a, p, N):
    F = model.functions
    if form == "matrix":
        C = F["shape_coriolis_matrix"](zeta, a, p)
        return lambda v: C @ v
    q = ca.vertcat(ca.SX.zeros(3), zeta)

    def Q(v):
        h = F["bias"](q, ca.vertcat(N @ v, v), p)
        return N.T @ h[0:3] + h[3:]

    Qa = Q(a)
    return lambda v: Qa if v is a else 0.25 * (Q(a + v) - Q(a - v))


@cache
def _coriolis_form(model: QRMModel) -> str:
    """ "matrix" or "polarization", whichever takes fewer SX instructions for the shape
    law's two products on this model (paper's arm: 1109 against 1154; 3-joint arm 2544
    against 2046; 6-joint 13054 against 3879)."""
    n = model.ns
    zeta, a, b = ca.SX.sym("zeta", n), ca.SX.sym("a", n), ca.SX.sym("b", n)
    p = ca.SX.sym("p", model.n_params)
    N = model.functions["locked_map"](zeta, p)
    cost = {}
    for form in ("matrix", "polarization"):
        prod = _products(model, form, zeta, a, p, N)
        outs = ca.vertcat(prod(b), prod(a), ca.vec(N))
        cost[form] = ca.Function("c", [zeta, a, b, p], [ca.cse(outs)]).n_instructions()
    return min(cost, key=cost.get)
