"""The emitted code equals the derivation: checked before anything is written.

Every lowered kernel (its CSE temporaries and output assignments, i.e. exactly
what the printers render) is evaluated in GF(p) at the random points of
derive.algebra.FieldAlgebra and compared with the Lagrangian derivation
(derive/pipeline.py: M from the kinetic energy, C from the Christoffel symbols,
the passive decomposition) at the same points.  A mismatch raises, naming the
kernel and the entry.  Structured forms and derivation are rational functions
of bounded degree in the point's coordinates, so agreement at ``POINTS``
independent points is a randomised identity test (Schwartz-Zippel; the degrees
are those recorded by ``python -m derive check``).  ``fd_terms`` (q'') is checked
against M^-1 (tau - C q' - G), solved in GF(p): clearing its denominators (det M,
the block determinants) multiplies the degree by at most ~2 nq, and 2 points keep
(D/p)^2 <= 2^-64 for any D < 2^29.
"""

from __future__ import annotations

import sys

import numpy as np

from .. import algebra as AL
from ..pipeline import derive

POINTS = 2


class Mismatch(AssertionError):
    pass


def _evaluator(values):
    """expr -> its value mod p, given {symbol name: int}; memoised over shared subtrees."""
    memo = {}
    P = AL.PRIME

    def ev(e):
        r = memo.get(e)
        if r is not None:
            return r
        if e.is_Symbol:
            r = values[e.name]
        elif e.is_Integer:
            r = int(e) % P
        elif e.is_Rational:
            r = int(e.p) * AL._inv(int(e.q)) % P
        elif e.is_Add:
            r = sum(ev(a) for a in e.args) % P
        elif e.is_Mul:
            r = 1
            for a in e.args:
                r = r * ev(a) % P
        elif e.is_Pow and e.exp.is_Integer:
            b, k = ev(e.base), int(e.exp)
            r = pow(b, k, P) if k >= 0 else pow(AL._inv(b), -k, P)
        else:
            raise TypeError(f"cannot evaluate {type(e).__name__} in GF(p): {e}")
        memo[e] = r
        return r

    return ev


def _point_values(A, extra):
    """Symbol name -> value at the algebra's point (jets' order-0 parts)."""
    vals = {f"s_{a}": A.S[k].v for k, a in enumerate(A.angles)}
    vals |= {f"c_{a}": A.C[k].v for k, a in enumerate(A.angles)}
    vals |= {f"qd{i}": A.QD[i].v for i in range(A.nq)}
    vals |= {n: A.GEN[n].v for n in A.params}
    vals |= {"w": A.W.v, "x": A.XYZ[0].v, "y": A.XYZ[1].v, "z": A.XYZ[2].v}
    return vals | extra


def expected(d, extra):
    """The derivation's value of every kernel output at d's point, flat row-major."""
    A, kin, lag, dec = d.alg, d.kin, d.lag, d.dec
    nq = A.nq

    def v(arr):
        return [x.v if isinstance(x, AL.Jet) else x for x in np.asarray(arr, dtype=object).ravel()]

    qd = np.array(A.QD, dtype=object)
    tau = np.array([A.const(0) + extra[f"tau{i}"] for i in range(nq)], dtype=object)
    eta_ee_d = np.array([A.const(0) + extra[f"eta_ee_d{i}"] for i in range(3)], dtype=object)
    from ..kinematics import point_jacobian

    qdd = _solve_mod(v(lag.M), [x % AL.PRIME for x in v(tau - lag.C @ qd - lag.G)])
    return {
        "mass_matrix": {"M": v(lag.M)},
        "coriolis_matrix": {"C": v(lag.C)},
        "gravity": {"G": v(lag.G)},
        "bias": {"h": v(lag.C @ qd + lag.G)},
        "mass_matrix_and_bias": {"M": v(lag.M), "h": v(lag.C @ qd + lag.G)},
        "locked_map": {"N": v(dec.N)},
        "B": {"B": v(dec.B)},
        "shape_mass_matrix": {"M_S": v(dec.M_S)},
        "shape_coriolis_matrix": {"C_S": v(dec.C_S)},
        "locked_map_rate": {"Ndot_zd": v(dec.Ndot_zd)},
        "attitude": {"R0": v(kin.R0)},
        "euler_rate_map": {"T": v(kin.T)},
        "system_com": {"eta_qm": v(kin.eta_qm)},
        "end_effector": {"eta_ee": v(kin.eta_ee)},
        "chain_points": {
            "P": v(np.column_stack([kin.eta0, *(A.canon(kin.eta0 + kin.R0 @ o) for o in kin.origins), kin.eta_ee]))
        },
        "end_effector_jacobian": {"J_ee": v(point_jacobian(kin.eta_ee, A))},
        "system_com_jacobian": {"J_qm": v(point_jacobian(kin.eta_qm, A))},
        "com_reference": {"eta_qm_d": v(eta_ee_d + dec.ee_offset)},
        "fd_terms": {"qdd": qdd},
    }


def check(model, lowered) -> None:
    """Raise Mismatch unless every lowered kernel equals the derivation at POINTS points."""
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 20000))
    for seed in range(POINTS):
        d = derive(model, "randomised", seed=1000 + seed)
        A = d.alg
        rng = np.random.default_rng(seed)
        extra = {f"tau{i}": int(rng.integers(0, 2**62)) % AL.PRIME for i in range(A.nq)}
        extra |= {f"eta_ee_d{i}": int(rng.integers(0, 2**62)) % AL.PRIME for i in range(3)}
        want = expected(d, extra)
        for kl in lowered:
            values = _point_values(A, extra)
            ev = _evaluator(values)
            for s, e in kl.temps:
                values[s.name] = ev(e)
            got = {}
            for name, idx, e in kl.assigns:
                x = ev(e)
                for i in idx:
                    got.setdefault(name, {})[i] = x
            for name, entries in got.items():
                ref = want[kl.kernel.name][name]
                for i, x in entries.items():
                    if x != ref[i] % AL.PRIME:
                        raise Mismatch(
                            f"{kl.kernel.name}: {name}[{i}] differs from the derivation "
                            f"at random point {seed} (structured.py or kernels.py is wrong)"
                        )


def _solve_mod(flat, b):
    """x = M^-1 b mod p for the n x n M given row-major (Gauss-Jordan, any nonzero pivot)."""
    P = AL.PRIME
    n = len(b)
    M = [[flat[i * n + j] % P for j in range(n)] + [b[i] % P] for i in range(n)]
    for c in range(n):
        piv = next(r for r in range(c, n) if M[r][c])
        M[c], M[piv] = M[piv], M[c]
        inv = AL._inv(M[c][c])
        M[c] = [x * inv % P for x in M[c]]
        for r in range(n):
            if r != c and M[r][c]:
                f = M[r][c]
                M[r] = [(x - f * y) % P for x, y in zip(M[r], M[c])]
    return [M[i][n] for i in range(n)]
