"""The transcription's constraint Jacobian and Lagrangian Hessian, assembled from the
interval kernels (runtime.planning.kernels) for IPOPT (issue 24).

CasADi differentiates the transcription's graph (runtime.planning.ocp.transcribe) through
its ``map`` and evaluates the result in its virtual machine; here the same two matrices
are put together from one compiled kernel call per interval: their pattern is fixed
once, from the rows the transcription names (``Transcription.rows``), and each evaluation
only gathers the kernels' nonzeros into it.

  d g / d w:   start rows I on x_0; a defect row block [d x+/dz_k, -I] on [z_k, x_{k+1}]
               (z_k = [x_k, u_k]); a waypoint's d ee/dq on q_k; the rest rows I on qd_N
  Hessian of  lam_f f + lam_g' g (upper triangle): the interval curvature on z_k (its
               defect rows' multipliers), the end effector's on q_k (the sum of the
               waypoint rows' multipliers at k), lam_f times the cost's (constant: the
               cost is quadratic)

``ipopt_functions(tr, kernels, nq)``: the NLP (g through the compiled step) and the
nlpsol options jac_g and hess_lag (CasADi's signatures: (w, p) -> (g, jac) and
(w, p, lam_f, lam_g) -> triu hess).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from qrm_toolchain.runtime.planning import ocp
from qrm_toolchain.runtime.planning.kernels import Kernels

THREADS = 2  # map's threads over the intervals (this machine's cores)


class _Pattern:
    """Triplets (row, col) of a sparse matrix in the order its nonzeros are produced."""

    def __init__(self):
        self.rows, self.cols, self.values = [], [], []

    def add(self, sp: ca.Sparsity, row: int, col: int, values) -> None:
        r, c = sp.get_triplet()
        self.rows += [row + i for i in r]
        self.cols += [col + j for j in c]
        self.values.append(values)

    def matrix(self, nrow: int, ncol: int):
        """The MX matrix whose nonzeros are the values added (each pattern entry once)."""
        sp = ca.Sparsity.triplet(nrow, ncol, self.rows, self.cols)
        if sp.nnz() != len(self.rows):
            raise ValueError("assembly: two kernel entries at one place of a pattern")
        return ca.MX(sp, ca.vertcat(*self.values)[_ccs_order(self).tolist()])


def _groups(rows: tuple):
    """(what, knot, first row, count) of each run of equal rows of g."""
    out, start = [], 0
    for i in range(1, len(rows) + 1):
        if i == len(rows) or rows[i] != rows[start]:
            out.append((rows[start][0], rows[start][1], start, i - start))
            start = i
    return out


def ipopt_functions(tr: ocp.Transcription, k: Kernels, nq: int) -> tuple[dict, dict]:
    """(nlp, nlpsol options): g with the compiled step, and jac_g / hess_lag assembled from
    the kernels (module docstring)."""
    W, P, f = tr.nlp["x"], tr.nlp["p"], tr.nlp["f"]
    nx, nu, N = tr.nx, tr.nu, tr.horizon.steps
    nz, nw, ng = nx + nu, W.numel(), len(tr.rows)
    X, U = ocp.stages(W, nx, nu, N)
    x_init, targets = P[:nx], P[nx:]
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", ng)
    h = tr.horizon.step
    steps = k.step.map(N, "thread", THREADS)(X[:, :-1], U, h)
    jacs = k.step_jac.map(N, "thread", THREADS)(X[:, :-1], U, h)
    g, jac, const = [], _Pattern(), _Pattern()
    dyn_rows, ee_mu = [], {}
    sp_j, nj = k.step_jac.sparsity_out(0), k.step_jac.sparsity_out(0).nnz()
    for what, knot, r, n in _groups(tr.rows):
        if what == "start":
            g.append(X[:, 0] - x_init)
            const.add(ca.Sparsity.diag(nx), r, 0, ca.DM.ones(nx))
        elif what == "dynamics":
            g.append(steps[:, knot - 1] - X[:, knot])
            jac.add(sp_j, r, (knot - 1) * nz, jacs.nz[(knot - 1) * nj : knot * nj])
            const.add(ca.Sparsity.diag(nx), r, knot * nz, -ca.DM.ones(nx))
            dyn_rows += range(r, r + n)
        elif what.startswith("waypoint"):
            i = int(what.split()[1]) - 1
            q = X[:nq, knot]
            g.append(k.ee(q) - targets[3 * i : 3 * i + 3])
            jac.add(k.ee_jac.sparsity_out(0), r, knot * nz, k.ee_jac(q).nz[:])
            ee_mu[knot] = ee_mu.get(knot, 0) + lam_g[r : r + n]
        elif what == "rest":
            g.append(X[nq:, knot])
            const.add(ca.Sparsity.diag(nq), r, knot * nz + nq, ca.DM.ones(nq))
        else:  # a row kind this assembly does not know: CasADi's own derivatives must be used
            raise ValueError(f"assembly: no kernel for the constraint rows {what!r}")
    G = ca.vertcat(*g)
    J = jac.matrix(ng, nw) + _constant(const, ng, nw)
    H = _hessian(tr, k, X, U, lam_g[dyn_rows], ee_mu, nq) + lam_f * _cost_hessian(f, W, P)
    opts = {
        "jac_g": ca.Function("nlp_jac_g", [W, P], [G, J]),
        "hess_lag": ca.Function("nlp_hess_l", [W, P, lam_f, lam_g], [H]),
        "calc_lam_p": False,  # lam_p would differentiate the graph of g again (not needed)
        "no_nlp_grad": True,
    }
    return {"x": W, "p": P, "f": f, "g": G}, opts


def _constant(p: _Pattern, nrow: int, ncol: int) -> ca.DM:
    values = np.concatenate([np.asarray(v).ravel() for v in p.values])
    return ca.DM(ca.Sparsity.triplet(nrow, ncol, p.rows, p.cols), values[_ccs_order(p)])


def _ccs_order(p: _Pattern) -> np.ndarray:
    """The triplets' indices in compressed-column order (column, then row): the order of
    the nonzeros of the matrix they make."""
    return np.lexsort((np.asarray(p.rows), np.asarray(p.cols)))


def _hessian(tr, k: Kernels, X, U, lam_dyn, ee_mu: dict, nq: int):
    nx, nu, N = tr.nx, tr.nu, tr.horizon.steps
    nz, nw = nx + nu, X.numel() + U.numel()
    curv = k.step_hess.map(N, "thread", THREADS)(X[:, :-1], U, ca.reshape(lam_dyn, nx, N), tr.horizon.step)
    sp_h = k.step_hess.sparsity_out(0)
    stage = _Pattern()
    stage.rows, stage.cols = _shifted(sp_h, N, nz)
    stage.values = [curv.nz[:]]
    H = stage.matrix(nw, nw)
    ee = _Pattern()
    for knot, mu in sorted(ee_mu.items()):
        ee.add(k.ee_hess.sparsity_out(0), knot * nz, knot * nz, k.ee_hess(X[:nq, knot], mu).nz[:])
    return H + ee.matrix(nw, nw) if ee.rows else H


def _shifted(sp: ca.Sparsity, n: int, step: int) -> tuple[list, list]:
    """The triplets of n copies of sp down the diagonal, step apart (a mapped output's order)."""
    r, c = (np.asarray(a) for a in sp.get_triplet())
    shift = (np.arange(n) * step)[:, None]
    return (r + shift).ravel().tolist(), (c + shift).ravel().tolist()


def _cost_hessian(f, W, P):
    """triu d2 f / dw2: a constant (the cost is quadratic) evaluated once; the expression
    itself if it were not."""
    H = ca.triu(ca.hessian(f, W)[0])
    if ca.depends_on(H, ca.vertcat(W, P)):
        return H
    return ca.evalf(H)
