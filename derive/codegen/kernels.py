"""What is emitted: one ``Kernel`` per generated function, built from the derivation.

A kernel names its arguments (the C argument names, also the CasADi name_in),
its outputs (row-major, with symmetric entries emitted once) and the ring
polynomials of every output entry.  Printing is backend independent up to
here: ``lower`` turns a kernel into bindings (which argument element each
ring symbol reads), CSE temporaries and output assignments, all as sympy
expressions that a backend printer renders.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from .. import algebra as A
from .structured import forms

# Ring symbols that vary with the state; everything else is a parameter (or w).
_STATE_PREFIXES = ("s_", "c_", "qd", "nu")
_NAMES = [str(g) for g in A.R.gens]
_SYMS = [sp.Symbol(n) for n in _NAMES]
_STATE_IDX = [i for i, n in enumerate(_NAMES) if n.startswith(_STATE_PREFIXES) or n in A.POSITIONS]
_PARAM_IDX = [i for i in range(len(_NAMES)) if i not in _STATE_IDX]


@dataclass(frozen=True)
class Arg:
    name: str          # C argument name == CasADi name_in
    size: int
    doc: str
    reads: tuple = ()  # (symbol name, kind, index): kind in elem / sin / cos


@dataclass(frozen=True)
class Output:
    name: str
    rows: int
    cols: int          # 1 for a vector
    entries: tuple     # ((flat indices written), ring polynomial) ...
    symmetric: bool = False


@dataclass(frozen=True)
class Kernel:
    name: str
    doc: str
    args: tuple
    outputs: tuple
    public: bool = True   # False: an internal helper (static in C)


def q_arg(name="q"):
    reads = [(n, "elem", i) for i, n in enumerate(A.POSITIONS)]
    for k, a in enumerate(A.ANGLES):
        reads += [(f"s_{a}", "sin", 3 + k), (f"c_{a}", "cos", 3 + k)]
    return Arg(name, A.NQ, "generalized coordinates [x y z phi_r phi_p phi_y theta1 theta2]", tuple(reads))


def zeta_arg(name="zeta"):
    reads = []
    for k, a in enumerate(A.ANGLES):
        reads += [(f"s_{a}", "sin", k), (f"c_{a}", "cos", k)]
    return Arg(name, 5, "shape variables [phi_r phi_p phi_y theta1 theta2]", tuple(reads))


def qd_arg():
    return Arg("qd", A.NQ, "generalized velocities", tuple((f"qd{i}", "elem", i) for i in range(A.NQ)))


def zeta_dot_arg():
    return Arg("zeta_dot", 5, "shape velocities", tuple((f"qd{3 + i}", "elem", i) for i in range(5)))


def p_arg():
    return Arg("p", len(A.PARAMS), "parameters, order " + " ".join(A.PARAMS),
               tuple((n, "elem", i) for i, n in enumerate(A.PARAMS)))


def vec_arg(name, size, doc):
    return Arg(name, size, doc, tuple((f"{name}{i}", "elem", i) for i in range(size)))


def matrix_output(name, M, symmetric=False):
    M = np.array(M.tolist(), dtype=object) if isinstance(M, sp.MatrixBase) else np.asarray(M, dtype=object)
    rows, cols = M.shape
    entries = []
    for i in range(rows):
        for j in range(cols):
            if symmetric and j < i:
                continue
            idx = (i * cols + j,) if not symmetric or i == j else (i * cols + j, j * cols + i)
            entries.append((idx, M[i, j]))
    return Output(name, rows, cols, tuple(entries), symmetric)


def vector_output(name, v):
    v = np.array(list(v), dtype=object) if isinstance(v, sp.MatrixBase) else np.asarray(v, dtype=object).ravel()
    return Output(name, len(v), 1, tuple(((i,), p) for i, p in enumerate(v)))


def _assert_free_of(arr, names, what):
    idx = [_NAMES.index(n) for n in names]
    for p in np.asarray(arr, dtype=object).ravel():
        for mon in p.monoms():
            assert all(mon[i] == 0 for i in idx), f"{what} depends on {names}"


def jacobian_q(v):
    """d v / d q (3x8) in the canonical trig form."""
    return np.array([[A.canonical(A.d_q(p, i)) for i in range(A.NQ)] for p in v], dtype=object)


def build_kernels(d) -> list[Kernel]:
    """All emitted functions of a Derivation ``d`` (derive.pipeline)."""
    lag, dec, kin = d.lag, d.dec, d.kin
    # Gbar = B^T G = [m g e3; 0] (the shape system carries no gravity): checked, not assumed.
    gbar = A.canon(dec.B.T @ lag.G)
    m, g = A.GEN["m0"] + A.GEN["m1"], A.GEN["g"]
    assert all(A.canonical(gbar[i] - (m * g if i == 2 else A.ZERO)) == A.ZERO for i in range(8)), "Gbar"
    _assert_free_of(dec.ee_offset, A.POSITIONS, "eta_qm - eta_ee")
    ref = vector_output("eta_qm_d", dec.ee_offset)
    ref = Output(ref.name, 3, 1, tuple((ix, pol, sp.Symbol(f"eta_ee_d{i}"))
                                       for i, (ix, pol) in enumerate(ref.entries)))
    q, zeta, p = q_arg(), zeta_arg(), p_arg()
    f = forms(d, collected)
    tau = sp.Matrix([sp.Symbol(f"tau{i}") for i in range(A.NQ)])
    rhs = tau[3:8, 0] - f["cs_zd"] - (sp.Symbol("m1") * sp.Symbol("w")) * f["JuT"](f["R0"].T * tau[0:3, 0])
    K = [
        Kernel("mass_matrix", "M(q), eq. (9): the Hessian of the kinetic energy in q'.",
               (q, p), (matrix_output("M", f["M"], symmetric=True),)),
        Kernel("coriolis_matrix", "C(q, q') of eq. (9), from the Christoffel symbols of M.",
               (q, qd_arg(), p), (matrix_output("C", lag.C),)),
        Kernel("gravity", "G(q) = dU/dq, eq. (9), z up.", (q, p), (vector_output("G", lag.G),)),
        Kernel("bias", "h = C(q, q') q' + G(q), eq. (9).", (q, qd_arg(), p), (vector_output("h", f["h"]),)),
        Kernel("locked_map", "N(zeta) = -Mt12 / m, eq. (17).", (zeta, p), (matrix_output("N", f["N"]),)),
        Kernel("B", "B(zeta) = [[I3, N], [0, I5]], q' = B nu, eq. (20).", (zeta, p),
               (matrix_output("B", dec.B),)),
        Kernel("shape_mass_matrix", "M_S(zeta) = Mt22 + N^T Mt12, eq. (22).", (zeta, p),
               (matrix_output("M_S", f["M_S"], symmetric=True),)),
        Kernel("shape_coriolis_matrix", "C_S(zeta, zeta'), the Christoffel matrix of M_S, eq. (25).",
               (zeta, zeta_dot_arg(), p), (matrix_output("C_S", dec.C_S),)),
        Kernel("locked_map_rate", "N'(zeta, zeta') zeta' (the B' nu term of q'' = B nu' + B' nu).",
               (zeta, zeta_dot_arg(), p), (vector_output("Ndot_zd", f["Ndot_zd"]),)),
        Kernel("attitude", "R0(Phi) = Rz(phi_y) Ry(phi_p) Rx(phi_r), Appendix A.", (zeta,),
               (matrix_output("R0", kin.R0),)),
        Kernel("euler_rate_map", "T(Phi): body angular velocity omega_b = T(Phi) Phi', eq. (equ:angu_velocity).",
               (zeta,), (matrix_output("T", kin.T),)),
        Kernel("system_com", "eta_qm(q), the system centre of mass, eq. (3).", (q, p),
               (vector_output("eta_qm", kin.eta_qm),)),
        Kernel("end_effector", "eta_ee(q), the end effector (Algorithm 1, line 6).", (q, p),
               (vector_output("eta_ee", kin.eta_ee),)),
        Kernel("end_effector_jacobian", "J_ee = d eta_ee / dq.", (q, p),
               (matrix_output("J_ee", jacobian_q(kin.eta_ee)),)),
        Kernel("system_com_jacobian", "J_qm = d eta_qm / dq.", (q, p),
               (matrix_output("J_qm", jacobian_q(kin.eta_qm)),)),
        Kernel("com_reference", "Algorithm 1: eta_qm^d = eta_ee^d + (eta_qm - eta_ee)(zeta^d).",
               (vec_arg("eta_ee_d", 3, "desired end-effector position"), zeta_arg("zeta_d"), p),
               (ref,)),
        Kernel("fd_terms", "M_S, the shape right-hand side N^T tau_L + tau_S - C_S zeta', R0, J_u, a_u\n"
               " * for the structured forward dynamics (derive/codegen/structured.py).",
               (q, qd_arg(), vec_arg("tau", A.NQ, "generalized forces"), p),
               (matrix_output("M_S", f["M_S"], symmetric=True), vector_output("rhs", rhs),
                matrix_output("R0", f["R0"]), matrix_output("Ju", f["Ju"]), vector_output("au", f["au"])),
               public=False),
    ]
    return K


def _monomial(mon):
    return sp.Mul(*[_SYMS[i] ** e for i, e in zip(_STATE_IDX, mon) if e])


def _horner(terms):
    """Greedy multivariate Horner in the state variables: factor out the variable
    that occurs in most terms (ties: lowest generator index, for determinism)."""
    if len(terms) <= 1:
        return sp.Add(*[c * _monomial(m) for m, c in terms.items()])
    n = len(next(iter(terms)))
    counts = [sum(1 for m in terms if m[i]) for i in range(n)]
    v = max(range(n), key=lambda i: (counts[i], -i))
    if counts[v] <= 1:
        return sp.Add(*[c * _monomial(m) for m, c in sorted(terms.items())])
    with_v, rest = {}, {}
    for m, c in terms.items():
        if m[v]:
            m = list(m)
            m[v] -= 1
            with_v[tuple(m)] = c
        else:
            rest[m] = c
    return _SYMS[_STATE_IDX[v]] * _horner(with_v) + _horner(rest)


def collected(p):
    """A ring polynomial as a sympy expression: parameter polynomials as coefficients of
    the state monomials (they recur across entries, so CSE shares them), the state part
    in Horner form.  Together ~2x fewer operations than the expanded polynomial."""
    groups = {}
    for mon, cf in p.items():
        groups.setdefault(tuple(mon[i] for i in _STATE_IDX), []).append((mon, cf))
    terms = {smon: sp.Add(*[sp.Rational(int(cf.numerator), int(cf.denominator))
                            * sp.Mul(*[_SYMS[i] ** mon[i] for i in _PARAM_IDX if mon[i]])
                            for mon, cf in lst])
             for smon, lst in groups.items()}
    return _horner(terms)


@dataclass(frozen=True)
class Lowered:
    """A kernel ready to print: bindings, CSE temporaries, output assignments."""
    kernel: Kernel
    bindings: tuple     # (symbol, kind, arg name, index); kind elem/sin/cos/inv_mass
    unused_args: tuple  # argument names no expression reads
    temps: tuple        # (symbol, sympy expr)
    assigns: tuple      # (output name, flat indices, sympy expr)
    ops: int


def lower(k: Kernel) -> Lowered:
    """One joint CSE over every output entry of the kernel (deterministic t0, t1, ...)."""
    flat, where = [], []
    for out in k.outputs:
        for entry in out.entries:
            expr = collected(entry[1]) if hasattr(entry[1], "ring") else sp.sympify(entry[1])
            if len(entry) > 2:
                expr = expr + entry[2]
            flat.append(expr)
            where.append((out.name, entry[0]))
    temps, results = sp.cse(flat, symbols=sp.numbered_symbols("t"), optimizations=None)
    used = set()
    for e in [e for _, e in temps] + list(results):
        used |= {s.name for s in e.free_symbols}
    if "w" in used:
        used |= {"m0", "m1"}
    bindings, args_used = [], set()
    for arg in k.args:
        for sym, kind, i in arg.reads:
            if sym in used:
                bindings.append((sym, kind, arg.name, i))
                args_used.add(arg.name)
    if "w" in used:
        bindings.append(("w", "inv_mass", "p", -1))
    ops = int(sp.count_ops([e for _, e in temps]) + sp.count_ops(results))
    return Lowered(kernel=k, bindings=tuple(bindings),
                   unused_args=tuple(a.name for a in k.args if a.name not in args_used),
                   temps=tuple(temps), assigns=tuple((n, ix, e) for (n, ix), e in zip(where, results)),
                   ops=ops)
