"""Exact polynomial algebra for the derivation: the canonical trig form.

Every model quantity is a polynomial over QQ in
  * s_k, c_k   -- sin and cos of each angle of zeta (never sin/cos objects),
  * the physical parameters (masses, inertia entries, l, g) and w = 1/(m0+m1),
  * positions, velocities and auxiliary symbols.
On the real points of the ideal  I = < s_k^2 + c_k^2 - 1,  (m0+m1) w - 1 >  these
polynomials are the model.  The generators of I have pairwise coprime leading
monomials (s_k^2 and m0*w in the ring's lex order), so they form a Groebner
basis and ``canonical`` (division by them) is a normal form: p vanishes on the
model iff canonical(p) == 0.  That is the proof technique of derive.lemmas; it
avoids simplify/trigsimp, which are slow and incomplete.

Angle derivatives follow the chain rule d s/d phi = c, d c/d phi = -s.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from sympy import QQ, Rational, nsimplify
from sympy.polys.rings import ring

ANGLES = ("phi_r", "phi_p", "phi_y", "theta1", "theta2")      # zeta, paper order
INERTIA_KEYS = ("xx", "yy", "zz", "xy", "xz", "yz")
PARAMS = ("m0", "m1",
          *(f"I0{k}" for k in INERTIA_KEYS),
          *(f"I1{k}" for k in INERTIA_KEYS),
          "l", "g")                                            # C parameter vector order
POSITIONS = ("x", "y", "z")
NQ = 8

_names = ([n for a in ANGLES for n in (f"s_{a}", f"c_{a}")]
          + ["m0", "m1", "w"] + list(PARAMS[2:])
          + list(POSITIONS)
          + [f"qd{i}" for i in range(NQ)]
          + [f"nu{i}" for i in range(NQ)])
R, *_gens = ring(",".join(_names), QQ)
GEN = dict(zip(_names, _gens))

S = [GEN[f"s_{a}"] for a in ANGLES]
C = [GEN[f"c_{a}"] for a in ANGLES]
QD = [GEN[f"qd{i}"] for i in range(NQ)]
NU = [GEN[f"nu{i}"] for i in range(NQ)]
XYZ = [GEN[n] for n in POSITIONS]
W = GEN["w"]
ONE, ZERO = R.one, R.zero

_IDX = {g: i for i, g in enumerate(R.gens)}
_S_IDX = [_IDX[s] for s in S]
_C_IDX = [_IDX[c] for c in C]
_M0, _M1, _W = _IDX[GEN["m0"]], _IDX[GEN["m1"]], _IDX[GEN["w"]]


def const(x) -> "R.dtype":
    """An exact ring constant from a float/rational (floats via their shortest rational)."""
    return R(QQ.convert(Rational(nsimplify(x, rational=True))))


def _split(p, idx_a, idx_b=None):
    """Split p = rest + X*quot where X = x_a^2 (or x_a*x_b); returns (rest, quot)."""
    rest, quot = {}, {}
    for mon, cf in p.items():
        if idx_b is None and mon[idx_a] >= 2:
            m = list(mon); m[idx_a] -= 2; quot[tuple(m)] = cf
        elif idx_b is not None and mon[idx_a] >= 1 and mon[idx_b] >= 1:
            m = list(mon); m[idx_a] -= 1; m[idx_b] -= 1; quot[tuple(m)] = cf
        else:
            rest[mon] = cf
    return R.from_dict(rest) if rest else R.zero, R.from_dict(quot) if quot else None


def canonical(p):
    """Normal form of p modulo the ideal I (module docstring)."""
    for i, (si, ci) in enumerate(zip(S, C)):
        while True:
            rest, quot = _split(p, _S_IDX[i])
            if quot is None:
                break
            p = rest + quot * (ONE - ci * ci)            # s^2 -> 1 - c^2
    while True:
        rest, quot = _split(p, _M0, _W)
        if quot is None:
            break
        p = rest + quot * (ONE - GEN["m1"] * W)           # m0 w -> 1 - m1 w
    return p


def canon(A):
    """canonical() applied elementwise to an object array."""
    A = np.asarray(A, dtype=object)
    return np.vectorize(canonical, otypes=[object])(A) if A.ndim else canonical(A.item())


def d_angle(p, k: int):
    """d p / d zeta_k by the chain rule on (s_k, c_k)."""
    return C[k] * p.diff(S[k]) - S[k] * p.diff(C[k])


def d_q(p, i: int):
    """d p / d q_i, q = [x, y, z, zeta]."""
    return p.diff(XYZ[i]) if i < 3 else d_angle(p, i - 3)


def d_q_array(A, i: int):
    return np.vectorize(lambda p: d_q(p, i), otypes=[object])(np.asarray(A, dtype=object))


def time_derivative(A, velocity=QD):
    """d/dt of a configuration-dependent array along q_dot = velocity (length 8)."""
    A = np.asarray(A, dtype=object)
    out = np.full(A.shape, ZERO, dtype=object)
    for i in range(NQ):
        if velocity[i] != ZERO:
            out = out + d_q_array(A, i) * velocity[i]
    return out


def zeros(*shape):
    return np.full(shape, ZERO, dtype=object)


def eye(n):
    A = zeros(n, n)
    for i in range(n):
        A[i, i] = ONE
    return A


def is_zero(A) -> bool:
    return all(canonical(p) == ZERO for p in np.asarray(A, dtype=object).ravel())


@lru_cache(maxsize=None)
def sympy_symbols():
    """The sympy symbols used when leaving the ring: q, qd, params (PARAMS order)."""
    import sympy as sp
    q = sp.symbols(list(POSITIONS) + list(ANGLES), real=True)
    qd = sp.symbols([f"qd{i}" for i in range(NQ)], real=True)
    p = sp.symbols(list(PARAMS), real=True)
    return q, qd, p


@lru_cache(maxsize=None)
def _leave_ring_subs():
    import sympy as sp
    q, qd, p = sympy_symbols()
    qa = dict(zip(ANGLES, q[3:]))
    sub = {sp.Symbol(f"s_{a}"): sp.sin(qa[a]) for a in ANGLES}
    sub |= {sp.Symbol(f"c_{a}"): sp.cos(qa[a]) for a in ANGLES}
    sub |= {sp.Symbol(n): s for n, s in zip(POSITIONS, q[:3])}
    sub |= {sp.Symbol(f"qd{i}"): s for i, s in enumerate(qd)}
    sub |= {sp.Symbol(n): s for n, s in zip(PARAMS, p)}
    pd = dict(zip(PARAMS, p))
    sub[sp.Symbol("w")] = 1 / (pd["m0"] + pd["m1"])
    return sub


def to_sympy(A, trig: bool = True):
    """Ring array -> sympy Matrix in the symbols of ``sympy_symbols`` (s_k -> sin q_k if trig)."""
    import sympy as sp
    arr = np.asarray(A, dtype=object)
    sub = _leave_ring_subs()
    if not trig:
        sub = {k: v for k, v in sub.items() if not str(k).startswith(("s_", "c_"))}
    exprs = [p.as_expr().xreplace(sub) for p in arr.ravel()]
    if arr.ndim == 0:
        return exprs[0]
    return sp.Matrix(exprs).reshape(*arr.shape) if arr.ndim == 2 else sp.Matrix(exprs)
