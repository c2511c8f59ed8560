"""What is emitted: one ``Kernel`` per generated function, built from the structured
forms stage (structured.py: ``StructuredForms``) and checked against the derivation (verify.py).

A kernel names its arguments (the C argument names, also the CasADi name_in),
its outputs (row-major, with symmetric entries emitted once) and the sympy
expression of every output entry.  Printing is backend independent up to
here: ``lowering.lower`` turns a kernel into bindings (which argument element each
ring symbol reads), CSE temporaries and output assignments, all as sympy
expressions that a backend printer renders.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import sympy as sp

from qrm_toolchain.formats.model_file import mass_names

from .dynamics_derivatives import QDD, accelerations
from .lowering import lower, lower_many
from .structured import StructuredForms, forms


@dataclass(frozen=True)
class Arg:
    name: str  # C argument name == CasADi name_in
    size: int
    doc: str
    reads: tuple = ()  # (symbol name, kind, index): kind in elem / sin / cos


@dataclass(frozen=True)
class Output:
    name: str
    rows: int
    cols: int  # 1 for a vector
    entries: tuple  # ((flat indices written), sympy expression) ...
    symmetric: bool = False


@dataclass(frozen=True)
class Kernel:
    name: str
    doc: str
    args: tuple
    outputs: tuple
    public: bool = True  # False: an internal helper (static in C)
    leaves: tuple = ()  # (symbol, expression) the outputs may refer to, in order
    cse_leaves: bool = False  # True: the needed leaves join the outputs' CSE (where the leaves'
    # velocity products share much; the Christoffel kernels gain little)


def q_arg(layout, name="q"):
    reads = [(n, "elem", i) for i, n in enumerate(layout.coordinate_names[:3])]
    for k, a in enumerate(layout.angles):
        reads += [(f"s_{a}", "sin", 3 + k), (f"c_{a}", "cos", 3 + k)]
    return Arg(name, layout.nq, "generalized coordinates [" + " ".join(layout.coordinate_names) + "]", tuple(reads))


def zeta_arg(layout, name="zeta"):
    reads = []
    for k, a in enumerate(layout.angles):
        reads += [(f"s_{a}", "sin", k), (f"c_{a}", "cos", k)]
    return Arg(name, len(layout.angles), "shape variables [" + " ".join(layout.angles) + "]", tuple(reads))


def qd_arg(layout):
    return Arg("qd", layout.nq, "generalized velocities", tuple((f"qd{i}", "elem", i) for i in range(layout.nq)))


def zeta_dot_arg(layout):
    ns = len(layout.angles)
    return Arg("zeta_dot", ns, "shape velocities", tuple((f"qd{3 + i}", "elem", i) for i in range(ns)))


def p_arg(layout):
    return Arg(
        "p",
        len(layout.params),
        "parameters, order " + " ".join(layout.params),
        tuple((n, "elem", i) for i, n in enumerate(layout.params)),
    )


def vec_arg(name, size, doc):
    return Arg(name, size, doc, tuple((f"{name}{i}", "elem", i) for i in range(size)))


def matrix_output(name, M, symmetric=False):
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
    v = list(v)
    return Output(name, len(v), 1, tuple(((i,), e) for i, e in enumerate(v)))


@dataclass(frozen=True)
class Layout:
    """The dimensions and names of one model, as the generated code sees them."""

    name: str
    nq: int
    coordinate_names: tuple
    joint_names: tuple
    angles: tuple  # zeta
    params: tuple
    masses: tuple

    @classmethod
    def of(cls, model):
        return cls(
            name=model.name,
            nq=model.nq,
            coordinate_names=model.coordinate_names,
            joint_names=model.joint_names,
            angles=model.coordinate_names[3:],
            params=model.param_names,
            masses=mass_names(len(model.links)),
        )

    def as_dict(self):
        return {
            "name": self.name,
            "nq": self.nq,
            "ns": len(self.angles),
            "coordinate_names": list(self.coordinate_names),
            "joint_names": list(self.joint_names),
            "param_names": list(self.params),
            "param_index": {n: i for i, n in enumerate(self.params)},
        }


def _lagrangian_kernels(f: StructuredForms, layout: Layout) -> list:
    """M, C, G and h of eq. (9); M in both forms (``_cheaper`` keeps one)."""
    q, p, qd, lv = q_arg(layout), p_arg(layout), qd_arg(layout), f.leaves
    return [
        tuple(
            Kernel(
                "mass_matrix",
                "M(q), eq. (9): the Hessian of the kinetic energy in q'.",
                (q, p),
                (matrix_output("M", M, symmetric=True),),
                cse_leaves=True,
                leaves=lv,
            )
            for M in (f.M, f.M_ref)
        ),
        Kernel(
            "coriolis_matrix",
            "C(q, q') of eq. (9), from the Christoffel symbols of M.",
            (q, qd, p),
            (matrix_output("C", f.C),),
        ),
        Kernel("gravity", "G(q) = dU/dq, eq. (9), z up.", (q, p), (vector_output("G", f.G),)),
        Kernel("bias", "h = C(q, q') q' + G(q), eq. (9).", (q, qd, p), (vector_output("h", f.h),), cse_leaves=True),
        tuple(
            Kernel(
                "mass_matrix_and_bias",
                "M(q) and h = C(q, q') q' + G(q) of eq. (9) together, one CSE over\n"
                " * both: the sines, cosines and link frames once (Pinocchio's crba + nonLinearEffects).",
                (q, qd, p),
                (matrix_output("M", M, symmetric=True), vector_output("h", f.h)),
                cse_leaves=True,
                leaves=lv,
            )
            for M in (f.M, f.M_ref)
        ),
    ]


def _decomposition_kernels(f: StructuredForms, layout: Layout) -> list:
    """The passive decomposition: N, B, M_S, C_S and N' zeta' (eqs. (17), (20), (22), (25))."""
    zeta, p, ns = zeta_arg(layout), p_arg(layout), len(layout.angles)
    return [
        Kernel("locked_map", "N(zeta) = -Mt12 / m, eq. (17).", (zeta, p), (matrix_output("N", f.N),)),
        Kernel("B", f"B(zeta) = [[I3, N], [0, I{ns}]], q' = B nu, eq. (20).", (zeta, p), (matrix_output("B", f.B),)),
        Kernel(
            "shape_mass_matrix",
            "M_S(zeta) = Mt22 + N^T Mt12, eq. (22).",
            (zeta, p),
            (matrix_output("M_S", f.M_S, symmetric=True),),
        ),
        Kernel(
            "shape_coriolis_matrix",
            "C_S(zeta, zeta'), the Christoffel matrix of M_S, eq. (25).",
            (zeta, zeta_dot_arg(layout), p),
            (matrix_output("C_S", f.C_S),),
        ),
        Kernel(
            "locked_map_rate",
            "N'(zeta, zeta') zeta' (the B' nu term of q'' = B nu' + B' nu).",
            (zeta, zeta_dot_arg(layout), p),
            (vector_output("Ndot_zd", f.Ndot_zd),),
            cse_leaves=True,
        ),
    ]


def _kinematics_kernels(f: StructuredForms, layout: Layout) -> list:
    """R0, T, the system CoM, the end effector, the chain's points, their Jacobians and
    Algorithm 1's reference."""
    q, zeta, p, nq = q_arg(layout), zeta_arg(layout), p_arg(layout), layout.nq
    ref = vector_output("eta_qm_d", f.ee_offset)
    ref = Output(ref.name, 3, 1, tuple((ix, e + sp.Symbol(f"eta_ee_d{i}")) for i, (ix, e) in enumerate(ref.entries)))
    return [
        Kernel(
            "attitude", "R0(Phi) = Rz(phi_y) Ry(phi_p) Rx(phi_r), Appendix A.", (zeta,), (matrix_output("R0", f.R0),)
        ),
        Kernel(
            "euler_rate_map",
            "T(Phi): body angular velocity omega_b = T(Phi) Phi', eq. (equ:angu_velocity).",
            (zeta,),
            (matrix_output("T", f.T),),
        ),
        Kernel(
            "system_com", "eta_qm(q), the system centre of mass, eq. (3).", (q, p), (vector_output("eta_qm", f.eta_qm),)
        ),
        Kernel(
            "end_effector",
            "eta_ee(q), the end effector (Algorithm 1, line 6).",
            (q, p),
            (vector_output("eta_ee", f.eta_ee),),
        ),
        Kernel(
            "chain_points",
            f"The arm's chain in the inertial frame: [eta0, joint origins 1..{nq - 6}, eta_ee]\n"
            " * as columns (drawing the arm; kinematics of Appendix A).",
            (q, p),
            (matrix_output("P", f.chain_points),),
        ),
        Kernel("end_effector_jacobian", "J_ee = d eta_ee / dq.", (q, p), (matrix_output("J_ee", f.J_ee),)),
        Kernel("system_com_jacobian", "J_qm = d eta_qm / dq.", (q, p), (matrix_output("J_qm", f.J_qm),)),
        Kernel(
            "com_reference",
            "Algorithm 1: eta_qm^d = eta_ee^d + (eta_qm - eta_ee)(zeta^d).",
            (vec_arg("eta_ee_d", 3, "desired end-effector position"), zeta_arg(layout, "zeta_d"), p),
            (ref,),
        ),
    ]


def _forward_dynamics_kernels(f: StructuredForms, layout: Layout) -> list:
    """q'' by every algorithm of the structured forms that applies (``_cheaper`` keeps one)."""
    args = (q_arg(layout), qd_arg(layout), vec_arg("tau", layout.nq, "generalized forces"), p_arg(layout))
    return [
        tuple(
            Kernel(
                "fd_terms",
                "q'' = M^-1 (tau - h): " + how,
                args,
                (vector_output("qdd", qdd),),
                public=False,
                cse_leaves=True,
                leaves=f.leaves,
            )
            for how, qdd in f.qdd_forms
        )
    ]


def _leaf_matrix(name: str, A: sp.Matrix) -> tuple[tuple, sp.Matrix]:
    """(definitions, A with each nonzero entry a leaf k_<name>_<i>_<j>)."""
    defs, out = [], sp.zeros(*A.shape)
    for i in range(A.shape[0]):
        for j in range(A.shape[1]):
            if A[i, j] != 0:
                out[i, j] = sp.Symbol(f"k_{name}_{i}_{j}")
                defs.append((out[i, j], A[i, j]))
    return tuple(defs), out


def _derivative_kernels(f: StructuredForms, layout: Layout, fd: Kernel) -> list:
    """The inverse dynamics and the derivatives of both dynamics (dynamics_derivatives.py);
    the forward dynamics' derivatives at q'' of ``fd`` (the kept q'' kernel's algorithm)."""
    d, nq = f.derivatives, layout.nq
    q, qd, p = q_arg(layout), qd_arg(layout), p_arg(layout)
    qdd = vec_arg(QDD, nq, "generalized accelerations")
    lv = f.leaves + d.leaves
    (qdd_out,) = fd.outputs
    # q'' of fd as the leaves qdd<i>: what the inverse dynamics' leaves read is then at fd's q''
    acc = accelerations(nq)
    fd_leaves = f.leaves + tuple((s, e) for s, (_, e) in zip(acc, qdd_out.entries)) + d.leaves
    # d tau as leaves: the products with M^-1 then read one symbol per entry
    dq_defs, dtq = _leaf_matrix("fdtq", d.dtau_dq)
    dv_defs, dtv = _leaf_matrix("fdtv", d.dtau_dqd)
    fd_leaves += dq_defs + dv_defs
    minus_minv = -d.Minv
    return [
        Kernel(
            "inverse_dynamics",
            "tau = M(q) q'' + C(q, q') q' + G(q), eq. (9), by Newton-Euler in body coordinates\n"
            " * (derive/codegen/dynamics_derivatives.py: inverse_dynamics).",
            (q, qd, qdd, p),
            (vector_output("tau", d.tau),),
            cse_leaves=True,
            leaves=lv,
        ),
        Kernel(
            "inverse_dynamics_derivatives",
            "d tau / dq and d tau / dq' of eq. (9) (d tau / dq'' = M), by forward-mode differentiation\n"
            " * through the structured forms' leaves (derive/codegen/dynamics_derivatives.py).",
            (q, qd, qdd, p),
            (matrix_output("dtau_dq", d.dtau_dq), matrix_output("dtau_dqd", d.dtau_dqd)),
            cse_leaves=True,
            leaves=lv,
        ),
        Kernel(
            "forward_dynamics_derivatives",
            "d q''/dq = -M^-1 d tau/dq, d q''/dq' = -M^-1 d tau/dq' at q'' = M^-1 (tau - h), and\n"
            " * d q''/d tau = M^-1 = B diag(I3/m, M_S^-1) B^T (eqs. (9), (20), (22)); q'' as fd_terms.",
            (q, qd, vec_arg("tau", nq, "generalized forces"), p),
            (
                matrix_output("dqdd_dq", minus_minv * dtq),
                matrix_output("dqdd_dqd", minus_minv * dtv),
                matrix_output("Minv", d.Minv, symmetric=True),
                vector_output("qdd", acc),
            ),
            cse_leaves=True,
            leaves=fd_leaves,
        ),
    ]


def build_kernels(model) -> list[Kernel]:
    """All emitted functions of a model, from the structured forms stage (structured.py), in
    the generated files' order; every kernel may refer to the model's leaves (lower() emits
    those it needs).  The q'' kernel is chosen first: the derivatives reuse its algorithm."""
    layout = Layout.of(model)
    f = forms(model)
    lv = f.leaves
    fd_group = _forward_dynamics_kernels(f, layout)
    lower_many([k for group in fd_group for k in group])
    fd = _cheaper(fd_group[0])
    kernels = [
        *_lagrangian_kernels(f, layout),
        *_decomposition_kernels(f, layout),
        *_kinematics_kernels(f, layout),
        fd,
        *_derivative_kernels(f, layout, fd),
    ]
    kernels = [k if isinstance(k, tuple) else (k,) for k in kernels]
    kernels = [
        tuple(k if k.leaves is lv or len(k.leaves) > len(lv) else dataclasses.replace(k, leaves=lv) for k in group)
        for group in kernels
    ]
    lower_many([k for group in kernels for k in group])
    return [_cheaper(group) for group in kernels]


def _cheaper(candidates):
    """Of kernels computing the same outputs by different structured forms (structured.py:
    ``fast_blocks`` or ``blocks``), the one with the fewest operations after CSE (the first on
    a tie): which form is cheaper depends on the chain (sparse axes or not).  The lowering is
    memoised, so the kept kernel is not lowered again."""
    candidates = tuple(candidates)
    if len(candidates) == 1:
        return candidates[0]
    best = None
    for k in candidates:
        ops = lower(k).ops
        if best is None or ops < best[0]:
            best = (ops, k)
    return best[1]
