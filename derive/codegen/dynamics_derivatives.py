"""The derivatives of the dynamics (eq. (9)), derived from the structured forms: forward-mode
differentiation through the model's leaves (the chain rule leaf by leaf, ``partial`` for each
leaf's own expression), no finite differences and no run-time AD.

inverse dynamics   tau = M(q) q'' + C(q, q') q' + G(q) (eq. (9)), by Newton-Euler (``inverse_dynamics``:
                   the velocity products of chain.py with the accelerations added, O(n), not M q'')
its derivatives    d tau / dq, d tau / dq' through its leaves; d tau / dq'' = M
forward dynamics   q'' = M^-1 (tau - h):  d q''/dq = -M^-1 d tau/dq,  d q''/dq' = -M^-1 d tau/dq'
                   (at q'' = the forward dynamics; Carpentier & Mansard's identity), d q''/d tau = M^-1
M^-1 by the passive decomposition: B^T M B = diag(m I3, M_S) (eqs. (20), (22)), so
M^-1 = B diag(I3 / m, M_S^-1) B^T, and M_S^-1 = D Mb^-1 D^T in body coordinates (D = diag(T^-1, I):
M_S = D^-T Mb D^-1), Mb^-1 by ``block_solve``.  Checked against the derivation with every kernel
(verify.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp

from ..kinematics import cross
from .chain import Chain, Leaves, generalized_force
from .derivatives import needed_leaves, partial

QDD = "qdd"  # the inverse dynamics' acceleration argument (symbols qdd0, qdd1, ...)


@dataclass(frozen=True)
class DynamicsDerivatives:
    """The inverse dynamics and its derivatives over the leaves and ``leaves`` (the derivative
    leaves, in dependency order after the model's); the accelerations are the symbols qdd<i>."""

    leaves: tuple
    tau: sp.ImmutableMatrix  # nq
    dtau_dq: sp.ImmutableMatrix  # nq x nq
    dtau_dqd: sp.ImmutableMatrix  # nq x nq
    Minv: sp.ImmutableMatrix  # nq x nq, symmetric (its entries are leaves of the model's)


def accelerations(nq: int) -> list[sp.Symbol]:
    return [sp.Symbol(f"{QDD}{i}") for i in range(nq)]


def coordinate_seeds(angles: Sequence[str], nq: int) -> list[dict]:
    """d/dq_j of the arguments the leaves read: nothing reads the position (eq. (9) does not
    depend on it), angle a enters through s_a, c_a: d s_a = c_a, d c_a = -s_a."""
    seeds: list[dict] = [{} for _ in range(nq - len(angles))]
    for a in angles:
        s, c = sp.Symbol(f"s_{a}"), sp.Symbol(f"c_{a}")
        seeds.append({s: c, c: -s})
    return seeds


def velocity_seeds(nq: int) -> list[dict]:
    return [{sp.Symbol(f"qd{i}"): sp.S.One} for i in range(nq)]


def forward_mode(defs: Sequence[tuple], roots: Sequence[sp.Expr], seeds: Sequence[dict], tag: str):
    """(new leaves, [[d root / d direction j for root] for j]): each needed leaf's derivative in
    direction j is the sum over the symbols of its expression of partial * their derivative (the
    seed's, or an earlier leaf's); a nonzero one that is not a symbol or a number becomes the leaf
    <leaf>_<tag><j>.  The partials are shared by all directions (one memo)."""
    needed = needed_leaves(defs, list(roots))
    memo: dict = {}
    order = {sym: [x for x in sorted(e.free_symbols, key=str)] for sym, e in needed}
    new, out = [], []
    for j, seed in enumerate(seeds):
        d = dict(seed)
        for sym, e in needed:
            terms = [partial(e, x, memo) * d[x] for x in order[sym] if x in d]
            de = sp.Add(*terms)
            if de == 0:
                continue
            if de.is_Symbol or de.is_number:
                d[sym] = de
                continue
            leaf = sp.Symbol(f"{sym.name}_{tag}{j}")
            new.append((leaf, de))
            d[sym] = leaf
        out.append(
            [sp.Add(*[partial(r, x, memo) * d[x] for x in sorted(r.free_symbols, key=str) if x in d]) for r in roots]
        )
    return new, out


def inverse_dynamics(ch: Chain, lv: Leaves, qdd: Sequence[sp.Expr]) -> sp.Matrix:
    """tau of eq. (9) at q'' by Newton-Euler in body coordinates: chain.py's velocity products
    (a_k, f_k, f_0 at zeta'' = 0) plus the accelerations' parts, eps0 = T Phi'' (the quadrotor),
    link k on joint j: angular eps0 + sum_{i<=j} z_i theta_i'', CoM eps0 x c_k +
    sum_{i<=j} theta_i'' z_i x (c_k - o_i) (the Jacobians of chain.py's docstring); the base's
    acceleration and gravity together, b = R0^T (eta0'' + g e3), act on every body.  Then
    tau_xyz = m (eta0'' + g e3) + R0 sum_k m_k a_k and tau_zeta = sum_b J_b^T f_b (``generalized_force``).
    Leaves k_id..."""
    alg = ch.alg
    n = len(ch.z)
    qdd = sp.Matrix(qdd)
    lin, phi, theta = qdd[0:3, :], qdd[3:6, :], qdd[6 : 6 + n, :]
    g = alg.GEN["g"]
    m = sum((alg.GEN[f"m{k}"] for k in range(len(ch.links) + 1)), sp.S.Zero)
    base = lv.matrix("idlin", lin + g * sp.Matrix([0, 0, 1]))
    b = lv.matrix("idb", ch.R0.T * base)
    eps0 = lv.matrix("ideps", ch.T * phi)
    f0 = ch.f0 + alg.inertia(0) * eps0
    acc, f_rot, F = [], [], []
    for k, ((jk, mk, Ib, ck), ak, fk) in enumerate(zip(ch.links, ch.a, ch.f_rot), start=1):
        W = eps0 + sum((ch.z[i] * theta[i] for i in range(jk + 1)), sp.zeros(3, 1))
        joints = (cross(ch.z[i], ck - ch.o[i], alg) * theta[i] for i in range(jk + 1))
        dv = cross(eps0, ck, alg) + sum(joints, sp.zeros(3, 1))
        a = lv.matrix(f"ida{k}", ak + dv)
        acc.append(mk * a)
        f_rot.append(lv.matrix(f"idf{k}", fk + Ib * W))
        F.append(lv.matrix(f"idF{k}", mk * (a + b)))
    tau_xyz = m * base + ch.R0 * sum(acc, sp.zeros(3, 1))
    return tau_xyz.col_join(generalized_force(ch, lv.matrix("idf0", f0), f_rot, F))


def dynamics_derivatives(ch: Chain, defs: Sequence[tuple], Minv: sp.Matrix) -> DynamicsDerivatives:
    """tau (``inverse_dynamics``) and its derivatives in q and q' (module docstring)."""
    nq = 6 + len(ch.z)
    lv = Leaves()
    tau = inverse_dynamics(ch, lv, accelerations(nq))
    every = list(defs) + lv.defs
    d_q, by_q = forward_mode(every, list(tau), coordinate_seeds(ch.angles, nq), "dq")
    d_qd, by_qd = forward_mode(every, list(tau), velocity_seeds(nq), "dv")
    return DynamicsDerivatives(
        leaves=tuple(lv.defs) + tuple(d_q + d_qd),
        tau=sp.ImmutableMatrix(tau),
        dtau_dq=sp.ImmutableMatrix(nq, nq, lambda i, j: by_q[j][i]),
        dtau_dqd=sp.ImmutableMatrix(nq, nq, lambda i, j: by_qd[j][i]),
        Minv=sp.ImmutableMatrix(Minv),
    )
