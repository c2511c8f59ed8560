"""The derivatives of one shooting interval, compiled once per model (issue 24).

IPOPT's time on the transcription of runtime.planning.ocp is the Lagrangian's Hessian and
the constraint Jacobian; evaluated by CasADi's virtual machine they were ~87 % of a
pick-and-place solve.  Here they are C, compiled into the project's compile cache
(runtime/model/cache.py ``build_library``: content-addressed, verified, built once under
a lock), so that a plan in a new process pays no compile.

The kernels, with z = [x, u] (nz = nx + nu) and v(z) = x' the vector field (ocp.vector_field):

  qrm_plan_step(x, u, h) -> x+              ocp.rk4 (the step h an input: one library for every step)
  qrm_plan_step_jac(x, u, h) -> d x+/dz     (nx, nz)
  qrm_plan_step_hess(x, u, lam, h) -> triu d2 (lam' x+)/dz2
  qrm_plan_ee(q), qrm_plan_ee_jac(q) -> d ee/dq, qrm_plan_ee_hess(q, mu) -> triu d2 (mu' ee)/dq2

The step's derivatives are composed from the vector field's (``v``, ``dv/dz`` and
d2 (mu' v)/dz2: ~9 k operations, not the ~110 k of the RK4 step differentiated as one
expression, which gcc needs over a minute to compile).  With z_1 = z, k_i = v(z_i),
z_{i+1} = z + c_{i+1} [k_i; 0], x+ = x + sum b_i k_i (c = 0, h/2, h/2, h; b = h/6 [1 2 2 1]):

  S_1 = I, D_i = A_i S_i (A_i = dv/dz at z_i), S_{i+1} = I + c_{i+1} [D_i; 0]
  d x+/dz = [I 0] + sum_i b_i D_i
  mu_4 = b_4 lam, mu_i = b_i lam + c_{i+1} A_{i+1,x}' mu_{i+1}      (the adjoint of k_i)
  d2 (lam' x+)/dz2 = sum_i S_i' [d2 (mu_i' v)/dz2 at z_i] S_i

(second-order adjoints: the sums and scalings between the calls of v are linear, so only
the calls contribute curvature).  tests/test_plan.py checks the assembled Jacobian and
Hessian against CasADi's automatic ones of the same transcription.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from qrm_toolchain.runtime.control.trim import ROTORS
from qrm_toolchain.runtime.model import cache as _cache
from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.planning import ocp

# -O1: gcc's register allocation on these long straight-line functions grows faster than
# their length (measured, all kernels of a set: the paper's arm 40 k operations 7.8 s, the
# three-joint arm's 96 k 60 s; -O0 compiles 110 k in 6.4 s but runs them 3x slower).  Beyond
# O1_LIMIT operations (the six-joint arm's 350 k: minutes at -O1) the set is compiled at -O0.
# No -ffast-math: the compiled path must agree with CasADi's evaluator to rounding.
CFLAGS = ("-O1", "-march=native", "-fPIC")
CFLAGS_LARGE = ("-O0", "-march=native", "-fPIC")
O1_LIMIT = 150_000
LDFLAGS = ("-shared",)
NAMES = ("step", "step_jac", "step_hess", "ee", "ee_jac", "ee_hess")
PREFIX = "qrm_plan_"
MEMO = 8  # kernel sets kept per process (model and parameters)


@dataclass(frozen=True)
class Kernels:
    """The interval's functions (compiled, or CasADi's when ``library`` is None)."""

    step: ca.Function
    step_jac: ca.Function
    step_hess: ca.Function
    ee: ca.Function
    ee_jac: ca.Function
    ee_hess: ca.Function
    library: Path | None


def symbolic(model: QRMModel, actuators, p) -> Kernels:
    """The kernels as CasADi functions (evaluated by its virtual machine)."""
    nq, nu = model.nq, ROTORS + model.n_joints
    nx = 2 * nq
    v = ocp.vector_field(model, actuators, p)
    z, mu = ca.SX.sym("z", nx + nu), ca.SX.sym("mu", nx)
    vz = v(z[:nx], z[nx:])
    field_jac = ca.Function(f"{PREFIX}field_jac", [z], [vz, ca.jacobian(vz, z)])
    field_hess = ca.Function(f"{PREFIX}field_hess", [z, mu], [ca.hessian(ca.dot(mu, vz), z)[0]])
    step_jac, step_hess = _composed(field_jac, field_hess, nx, nu)
    x, u, h = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("h")
    q, m3 = ca.SX.sym("q", nq), ca.SX.sym("mu", 3)
    e = ocp.ee_function(model, p)(q)
    return Kernels(
        step=ca.Function(f"{PREFIX}step", [x, u, h], [ocp.rk4(v, x, u, h)]),
        step_jac=step_jac,
        step_hess=step_hess,
        ee=ca.Function(f"{PREFIX}ee", [q], [e]),
        ee_jac=ca.Function(f"{PREFIX}ee_jac", [q], [ca.jacobian(e, q)]),
        ee_hess=ca.Function(f"{PREFIX}ee_hess", [q, m3], [ca.triu(ca.hessian(ca.dot(m3, e), q)[0])]),
        library=None,
    )


def _composed(field_jac: ca.Function, field_hess: ca.Function, nx: int, nu: int):
    """(d x+/dz, triu d2 (lam' x+)/dz2) of RK4 from the vector field's derivatives (module
    docstring): the calls of v in MX, the products of their sparse derivatives in SX (straight
    line, only the structural nonzeros: 3.7x faster than sparse MX products, measured)."""
    x, u, lam, h = ca.MX.sym("x", nx), ca.MX.sym("u", nu), ca.MX.sym("lam", nx), ca.MX.sym("h")
    zs, A = [ca.vertcat(x, u)], []
    for i in range(4):
        k, a = field_jac(zs[i])
        A.append(a)
        if i < 3:
            zs.append(ca.vertcat(x + RK4_C[i + 1] * h * k, u))
    jac, adjoints, curvature = _products(field_jac.sparsity_out(1), field_hess.sparsity_out(0), nx, nu)
    mu = adjoints(*A[1:], lam, h)
    hv = [field_hess(zs[i], mu[i]) for i in range(4)]
    return (
        ca.Function(f"{PREFIX}step_jac", [x, u, h], [jac(*A, h)]),
        ca.Function(f"{PREFIX}step_hess", [x, u, lam, h], [curvature(*A[:3], *hv, h)]),
    )


RK4_C = (0.0, 0.5, 0.5, 1.0)  # the stages' offsets, times h
RK4_B = (1 / 6, 1 / 3, 1 / 3, 1 / 6)  # the stages' weights, times h


def _products(sp_a: ca.Sparsity, sp_h: ca.Sparsity, nx: int, nu: int):
    """SX functions of the A_i = dv/dz (pattern sp_a) and the curvatures d2 (mu_i' v)/dz2
    (sp_h): d x+/dz, the adjoints mu_1..mu_4 of lam, triu sum S_i' H_i S_i."""
    nz = nx + nu
    A = [ca.SX.sym(f"A{i}", sp_a) for i in range(4)]
    Hv = [ca.SX.sym(f"H{i}", sp_h) for i in range(4)]
    lam, h = ca.SX.sym("lam", nx), ca.SX.sym("h")
    S, J = [ca.SX.eye(nz)], ca.horzcat(ca.SX.eye(nx), ca.SX(nx, nu))
    for i in range(4):
        D = A[i] @ S[i]
        J = J + RK4_B[i] * h * D
        if i < 3:
            S.append(ca.SX.eye(nz) + RK4_C[i + 1] * h * ca.vertcat(D, ca.SX(nu, nz)))
    mu = [None, None, None, RK4_B[3] * h * lam]
    for i in (2, 1, 0):
        mu[i] = RK4_B[i] * h * lam + RK4_C[i + 1] * h * (A[i + 1][:, :nx].T @ mu[i + 1])
    H = ca.triu(sum(S[i].T @ Hv[i] @ S[i] for i in range(4)))
    return (
        ca.Function(f"{PREFIX}rk4_jac", [*A, h], [J]),
        ca.Function(f"{PREFIX}rk4_adjoints", [*A[1:], lam, h], mu),
        ca.Function(f"{PREFIX}rk4_curvature", [*A[:3], *Hv, h], [H]),
    )


def c_source(k: Kernels) -> str:
    """The C of the six kernels (CasADi's code generator, one file)."""
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("qrm_plan_kernels.c", {"with_header": False})
        for name in NAMES:
            cg.add(getattr(k, name))
        cg.generate(tmp + os.sep)
        return Path(tmp, "qrm_plan_kernels.c").read_text()


def operations(k: Kernels) -> int:
    """The straight-line operations of the kernel set: its SX functions' instructions, each once."""
    seen, todo = {}, [getattr(k, name) for name in NAMES]
    while todo:
        f = todo.pop()
        if f.name() in seen:
            continue
        seen[f.name()] = f.n_instructions() if f.is_a("SXFunction") else 0
        if not f.is_a("SXFunction"):
            todo += f.find_functions()
    return sum(seen.values())


def compiled(model: QRMModel, actuators, p) -> Kernels:
    """The kernels loaded from their library in the compile cache (built on first use);
    CasADi's own (``symbolic``) when there is no C compiler and no compiled copy."""
    key = (str(model.directory), np.asarray(p, float).tobytes(), repr(actuators))
    if key not in _LOADED:
        k = symbolic(model, actuators, p)
        try:
            flags = CFLAGS if operations(k) <= O1_LIMIT else CFLAGS_LARGE
            lib = _cache.build_library("plan_kernels", c_source(k), flags, LDFLAGS)
        except _cache.CompilerNotFound:
            return k
        if len(_LOADED) >= MEMO:
            _LOADED.pop(next(iter(_LOADED)))
        _LOADED[key] = Kernels(**{n: ca.external(getattr(k, n).name(), str(lib)) for n in NAMES}, library=lib)
    return _LOADED[key]


_LOADED: dict = {}  # this process's loaded kernel sets, oldest first
