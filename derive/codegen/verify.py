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

The derivatives of the dynamics (dynamics_derivatives.py) are checked against the
derivatives of kernels checked here first: M, h and q'' (``fd_terms``) evaluated over dual
numbers of GF(p) (one first-order part per coordinate and velocity: exact derivatives of the
rational functions that the derivation's equal, by an arithmetic that shares nothing with
the symbolic forward mode that built them); M^-1 against the derivation's M inverted in GF(p).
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
    qdd_in = np.array([A.const(0) + extra[f"qdd{i}"] for i in range(nq)], dtype=object)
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
        "inverse_dynamics": {"tau": v(lag.M @ qdd_in + lag.C @ qd + lag.G)},
    }


DERIVATIVE_KERNELS = ("inverse_dynamics_derivatives", "forward_dynamics_derivatives")


def _dual_evaluator(values):
    """expr -> (value, {direction: first-order part}) mod p, given {symbol name: such a pair}."""
    memo = {}
    P = AL.PRIME

    def mul(x, y):
        (a, da), (b, db) = x, y
        d = {k: v * b % P for k, v in da.items()}
        for k, v in db.items():
            d[k] = (d.get(k, 0) + a * v) % P
        return a * b % P, d

    def ev(e):
        r = memo.get(e)
        if r is not None:
            return r
        if e.is_Symbol:
            r = values[e.name]
        elif e.is_Rational:
            r = (int(e.p) * AL._inv(int(e.q)) % P, {})
        elif e.is_Add:
            v, d = 0, {}
            for a in e.args:
                av, ad = ev(a)
                v += av
                for k, x in ad.items():
                    d[k] = (d.get(k, 0) + x) % P
            r = (v % P, d)
        elif e.is_Mul:
            r = (1, {})
            for a in e.args:
                r = mul(r, ev(a))
        elif e.is_Pow and e.exp.is_Integer:
            (b, db), k = ev(e.base), int(e.exp)
            base = b if k >= 0 else AL._inv(b)
            v = pow(base, abs(k), P)
            f = k * pow(b, k - 1, P) if k >= 1 else k * pow(AL._inv(b), 1 - k, P)
            r = (v, {i: f * x % P for i, x in db.items()})
        else:
            raise TypeError(f"cannot evaluate {type(e).__name__} in GF(p): {e}")
        memo[e] = r
        return r

    return ev


def _dual_outputs(kl, values):
    """{output name: {flat index: (value, first-order parts)}} of a lowered kernel."""
    vals = dict(values)
    ev = _dual_evaluator(vals)
    for s, e in kl.temps:
        vals[s.name] = ev(e)
    out = {}
    for name, idx, e in kl.assigns:
        x = ev(e)
        for i in idx:
            out.setdefault(name, {})[i] = x
    return out


def _dual_point(A, extra):
    """The point's values with first-order parts: direction j < nq is q_j (angle a: d s_a = c_a,
    d c_a = -s_a), nq + j is q'_j."""
    base = _point_values(A, extra)
    vals = {n: (v, {}) for n, v in base.items()}
    for k, a in enumerate(A.angles):
        s, c = base[f"s_{a}"], base[f"c_{a}"]
        vals[f"s_{a}"] = (s, {3 + k: c})
        vals[f"c_{a}"] = (c, {3 + k: -s % AL.PRIME})
    for i in range(A.nq):
        vals[f"qd{i}"] = (base[f"qd{i}"], {A.nq + i: 1})
    return vals


def derivative_expected(A, extra, by_name, want):
    """The derivatives' reference values (module docstring), flat row-major, from the lowered
    mass_matrix, bias and fd_terms kernels (already checked against the derivation)."""
    nq, P = A.nq, AL.PRIME
    vals = _dual_point(A, extra)
    M = _dual_outputs(by_name["mass_matrix"], vals)["M"]
    h = _dual_outputs(by_name["bias"], vals)["h"]
    qdd = _dual_outputs(by_name["fd_terms"], vals)["qdd"]
    acc = [extra[f"qdd{i}"] for i in range(nq)]

    def dtau(i, k):
        return (h[i][1].get(k, 0) + sum(M[i * nq + j][1].get(k, 0) * acc[j] for j in range(nq))) % P

    def dqdd(i, k):
        return qdd[i][1].get(k, 0)

    minv = [_solve_mod(want["mass_matrix"]["M"], [int(r == c) for r in range(nq)]) for c in range(nq)]
    return {
        "inverse_dynamics_derivatives": {
            "dtau_dq": [dtau(i, k) for i in range(nq) for k in range(nq)],
            "dtau_dqd": [dtau(i, nq + k) for i in range(nq) for k in range(nq)],
        },
        "forward_dynamics_derivatives": {
            "dqdd_dq": [dqdd(i, k) for i in range(nq) for k in range(nq)],
            "dqdd_dqd": [dqdd(i, nq + k) for i in range(nq) for k in range(nq)],
            "Minv": [minv[c][r] for r in range(nq) for c in range(nq)],
            "qdd": want["fd_terms"]["qdd"],
        },
    }


def check(model, lowered) -> None:
    """Raise Mismatch unless every lowered kernel equals the derivation at POINTS points (the
    derivatives against the checked kernels' derivatives: ``derivative_expected``)."""
    lowered = sorted(lowered, key=lambda kl: kl.kernel.name in DERIVATIVE_KERNELS)
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 20000))
    for seed in range(POINTS):
        d = derive(model, "randomised", seed=1000 + seed)
        A = d.alg
        rng = np.random.default_rng(seed)
        extra = {f"tau{i}": int(rng.integers(0, 2**62)) % AL.PRIME for i in range(A.nq)}
        extra |= {f"eta_ee_d{i}": int(rng.integers(0, 2**62)) % AL.PRIME for i in range(3)}
        extra |= {f"qdd{i}": int(rng.integers(0, 2**62)) % AL.PRIME for i in range(A.nq)}
        want = expected(d, extra)
        by_name = {kl.kernel.name: kl for kl in lowered}
        for kl in lowered:
            if kl.kernel.name in DERIVATIVE_KERNELS and kl.kernel.name not in want:
                want |= derivative_expected(A, extra, by_name, want)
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
