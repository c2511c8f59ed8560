"""The structured forms' derivatives: d/dtheta_i through the chain's leaves by the rules of
rigid motion, partial derivatives without sympy's Derivative machinery, and the Christoffel
matrices C and C_S = 1/2 (M' + dq(M q') - dq(M q')^T) of the structured M and M_S (the
angles by d s_k = c_k, d c_k = -s_k: T's derivatives come from the attitude's ring).
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Sequence
from typing import TYPE_CHECKING

import sympy as sp

from ..algebra import ExpressionAlgebra
from ..kinematics import cross, hat

if TYPE_CHECKING:
    from .chain import Blocks, Chain


def christoffel_matrix(Mat: sp.Matrix, dMats: Sequence[sp.Matrix], velocity: Sequence[sp.Expr]) -> sp.Matrix:
    """C = 1/2 (M' + J - J^T), J_kj = d (M v)_k / d coord_j = (dM_j v)_k,
    M' = sum_j dM_j v_j, from the partial derivatives dM_j of M."""
    n = Mat.shape[0]
    v = sp.Matrix(velocity)
    Mdot = sum((dMats[j] * velocity[j] for j in range(n)), sp.zeros(n, n))
    J = sp.Matrix.hstack(*[dMats[j] * v for j in range(n)])
    return (Mdot + J - J.T) / 2


def d_congruence(ch: Chain, blocks: Blocks, dblocks: Sequence[sp.Matrix], dT: sp.Matrix) -> sp.Matrix:
    """d [[T^T A T, T^T B], [B^T T, D]] by the product rule."""
    A, B, D = blocks
    dA, dB, dD = dblocks
    T = ch.T
    tl = dT.T * A * T + T.T * dA * T + T.T * A * dT
    tr = dT.T * B + T.T * dB
    return tl.row_join(tr).col_join(tr.T.row_join(dD))


def geometric_rules(Q: list, o: list, z: list, links: list, A: ExpressionAlgebra) -> dict:
    """d/dtheta_i of the Theta-dependent leaves, rigid motion about axis z_i through o_i:
    Q_j -> hat(z_i) Q_j, z_j -> z_i x z_j, o_j -> z_i x (o_j - o_i), c_k -> z_i x (c_k - o_i),
    Ib_k -> hat(z_i) Ib_k - Ib_k hat(z_i) (for the frames beyond joint i).  Checked, with
    everything built on them, against the derivation by verify.py."""
    rules = {}

    def put(d, M, dM):
        for x, dx in zip(M, dM):
            if x.is_Symbol:
                d[x] = dx

    for i in range(len(z)):
        d, Z = {}, hat(z[i], A)
        for j in range(i, len(z)):
            put(d, Q[j], Z * Q[j])
            if j > i:
                put(d, z[j], cross(z[i], z[j], A))
                put(d, o[j], cross(z[i], o[j] - o[i], A))
        for jk, _, Ib, ck in links:
            if jk >= i:
                put(d, ck, cross(z[i], ck - o[i], A))
                put(d, Ib, Z * Ib - Ib * Z)
        rules[i] = d
    return rules


def partial(expr: sp.Expr, x: sp.Symbol, memo: dict) -> sp.Expr:
    """d expr / d x for a polynomial expression (Add, Mul, integer Pow of symbols and
    numbers: what the structured forms are), by the rules sympy's diff applies, without
    its Derivative machinery (assumption queries per node: most of the time of a long
    chain's generation).  The result is the expression sp.diff gives (the same canonical
    Add and Mul of the same terms; tests/test_codegen.py compares them)."""
    key = (expr, x)
    hit = memo.get(key)
    if hit is not None:
        return hit
    if x not in expr.free_symbols:
        out = sp.S.Zero
    elif expr.is_Symbol:
        out = sp.S.One
    elif expr.is_Add:
        out = sp.Add(*[partial(a, x, memo) for a in expr.args])
    elif expr.is_Mul:
        # binary products left to right, as Mul._eval_derivative (a number times a sum
        # distributes there, so the same association gives the same expression)
        args = list(expr.args)
        terms = []
        for i, a in enumerate(args):
            d = partial(a, x, memo)
            if d != 0:
                terms.append(functools.reduce(operator.mul, args[:i] + [d] + args[i + 1 :], sp.S.One))
        out = sp.Add.fromiter(terms)
    elif expr.is_Pow and expr.exp.is_Integer:
        out = expr * (partial(expr.base, x, memo) * expr.exp / expr.base)  # as Pow._eval_derivative
    else:
        out = sp.diff(expr, x)
    memo[key] = out
    return out


def needed_leaves(leaves: Sequence[tuple], exprs: Sequence[sp.Expr]) -> list[tuple]:
    """The leaf definitions the expressions need, transitively, in definition order."""
    need = set().union(*(e.free_symbols for e in exprs)) if exprs else set()
    keep = []
    for sym, e in reversed(leaves):
        if sym in need:
            keep.append((sym, e))
            need |= e.free_symbols
    return keep[::-1]


def d_theta(expr: sp.Expr, rule: dict, partials: dict | None = None) -> sp.Expr:
    """d expr / d theta_i by the chain rule through the leaves (rule: leaf -> derivative).
    ``partials``: a memo of partial derivatives, shared by the rules of every joint (a leaf
    of frame j is in the rules of joints 1..j, and its partial is the same in each)."""
    memo = {} if partials is None else partials
    fs = expr.free_symbols
    return sum((partial(expr, leaf, memo) * d_leaf for leaf, d_leaf in rule.items() if leaf in fs), sp.S.Zero)


def shape_derivatives(ch: Chain, blocks: Sequence[sp.Matrix], extra: Sequence[sp.Matrix] = ()) -> list[tuple]:
    """Per zeta coordinate: (dT, d blocks, d extra) -- T depends on Phi only, the
    blocks and ``extra`` (matrices of Theta) on Theta only."""
    out, partials = [], {}
    for i in range(len(ch.angles)):
        if i < 3:
            dT = ch.dT[i]
            zero = [sp.zeros(*b.shape) for b in blocks]
            out.append((dT, zero, [sp.zeros(*x.shape) for x in extra]))
        else:
            dT = sp.zeros(3, 3)
            rule = ch.rules[i - 3]

            def d(e, rule=rule):
                return d_theta(e, rule, partials)

            out.append((dT, [b.applyfunc(d) for b in blocks], [x.applyfunc(d) for x in extra]))
    return out
