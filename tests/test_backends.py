"""The generated C and CasADi code against the lambdified derivation, dynamics identities,
the runtime's parameter handling and its errors on bad input."""

from __future__ import annotations

import ctypes
import os
import platform
import re
import shutil
import subprocess
import sys
from pathlib import Path

import lambdified
import numpy as np
import pytest

from qrm_toolchain.runtime.model import cache as compile_cache
from qrm_toolchain.runtime.model.compiled import casadi_module
from qrm_toolchain.runtime.model.loading import load_model

ROOT = Path(__file__).resolve().parent.parent
RNG = np.random.default_rng(20240611)
# Off-diagonal inertia products exercise every term (the paper's inertias are diagonal).
OVERRIDES = {
    "I0xy": 0.011,
    "I0xz": -0.007,
    "I0yz": 0.004,
    "I1xy": 0.0003,
    "I1xz": -0.0002,
    "I1yz": 0.0001,
    "m1": 1.3,
    "l": 0.6,
}


@pytest.fixture(scope="module")
def models():
    return {b: load_model(OVERRIDES, backend=b) for b in ("c", "casadi")}


@pytest.fixture(scope="module")
def p(models):
    return np.array(models["c"].params)


def _states(n=6):
    q = RNG.uniform(-np.pi, np.pi, (n, 8))
    q[:, :3] = RNG.normal(size=(n, 3))
    return q, RNG.normal(size=(n, 8)), RNG.normal(size=(n, 8)) * 5


def _close(a, b, rtol=1e-12):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    scale = max(1.0, float(np.abs(b).max()))
    assert np.abs(a - b).max() <= rtol * scale, np.abs(a - b).max() / scale


# name -> (its arguments, the lambdified derivation's value), per state: one entry per
# generated function checked against the derivation here (the functions themselves are the
# generated set's signatures; test_every_generated_function_is_checked keeps this complete).
REFERENCES = {
    "mass_matrix": (lambda q, qd, tau: (q,), lambda q, qd, tau, p: lambdified.mass_matrix(q, p)),
    "coriolis_matrix": (lambda q, qd, tau: (q, qd), lambda q, qd, tau, p: lambdified.coriolis_matrix(q, qd, p)),
    "gravity": (lambda q, qd, tau: (q,), lambda q, qd, tau, p: lambdified.gravity(q, p)),
    "bias": (lambda q, qd, tau: (q, qd), lambda q, qd, tau, p: lambdified.bias(q, qd, p)),
    "forward_dynamics": (
        lambda q, qd, tau: (q, qd, tau),
        lambda q, qd, tau, p: lambdified.forward_dynamics(q, qd, tau, p),
    ),
    "locked_map": (lambda q, qd, tau: (q[3:],), lambda q, qd, tau, p: lambdified.quantity("N", q, p)),
    "B": (lambda q, qd, tau: (q[3:],), lambda q, qd, tau, p: lambdified.quantity("B", q, p)),
    "shape_mass_matrix": (lambda q, qd, tau: (q[3:],), lambda q, qd, tau, p: lambdified.quantity("M_S", q, p)),
    "shape_coriolis_matrix": (
        lambda q, qd, tau: (q[3:], qd[3:]),
        lambda q, qd, tau, p: lambdified.quantity("C_S", q, qd, p),
    ),
    "locked_map_rate": (
        lambda q, qd, tau: (q[3:], qd[3:]),
        lambda q, qd, tau, p: lambdified.quantity("Ndot_zd", q, qd, p).ravel(),
    ),
    "system_com": (lambda q, qd, tau: (q,), lambda q, qd, tau, p: lambdified.quantity("eta_qm", q, p).ravel()),
    "end_effector": (lambda q, qd, tau: (q,), lambda q, qd, tau, p: lambdified.quantity("eta_ee", q, p).ravel()),
    "com_reference": (
        lambda q, qd, tau: (tau[:3], q[3:]),
        lambda q, qd, tau, p: tau[:3] + lambdified.quantity("ee_offset", q, p).ravel(),
    ),
    "inverse_dynamics": (
        lambda q, qd, tau: (q, qd, tau),
        lambda q, qd, tau, p: lambdified.mass_matrix(q, p) @ tau + lambdified.bias(q, qd, p),
    ),
    "attitude": (lambda q, qd, tau: (q[3:],), lambda q, qd, tau, p: lambdified.quantity("R0", q, p)),
    "euler_rate_map": (lambda q, qd, tau: (q[3:],), lambda q, qd, tau, p: lambdified.quantity("T", q, p)),
}
# checked against another method instead: central differences, M and h, the chain's points
CHECKED_ELSEWHERE = {
    "end_effector_jacobian": "test_jacobians_match_central_differences",
    "system_com_jacobian": "test_jacobians_match_central_differences",
    "mass_matrix_and_bias": "test_mass_matrix_and_bias_is_mass_matrix_and_bias",
    "chain_points": "test_chain_points_end_at_the_end_effector",
    "forward_dynamics_derivatives": "test_dynamics_derivatives_are_the_derivatives_of_the_dynamics",
    "inverse_dynamics_derivatives": "test_dynamics_derivatives_are_the_derivatives_of_the_dynamics",
}


def _reference(name, q, qd, tau, p):
    args, ref = REFERENCES[name]
    return args(q, qd, tau), ref(q, qd, tau, p)


NAMES = tuple(REFERENCES)


def test_every_generated_function_is_checked(models):
    assert set(models["c"].methods) == set(REFERENCES) | set(CHECKED_ELSEWHERE)
    assert all(name in globals() for name in CHECKED_ELSEWHERE.values())


def test_chain_points_end_at_the_end_effector(models):
    """chain_points: [eta0, the joint origins, eta_ee] as columns: the first is the base's
    position q[:3], the last end_effector's, on both backends."""
    for q in _states(3)[0]:
        for m in models.values():
            pts = m.chain_points(q)
            _close(pts[:, 0], q[:3])
            _close(pts[:, -1], m.end_effector(q))


@pytest.mark.parametrize("name", NAMES)
def test_c_casadi_and_lambdify_agree(name, models, p):
    for q, qd, tau in zip(*_states(4)):
        args, ref = _reference(name, q, qd, tau, p)
        for _backend, m in models.items():
            _close(getattr(m, name)(*args), ref)


def test_dynamics_derivatives_are_the_derivatives_of_the_dynamics(models, p):
    """The derivative kernels on both backends against CasADi's own differentiation of the
    forward and inverse dynamics SX Functions (AD of other generated code, not of these
    kernels), and the identities between them: dqdd/dq = -M^-1 dtau/dq at q'' = fd,
    M^-1 M = I, dtau/dq'' = M."""
    import casadi as ca

    F = models["casadi"].functions
    n = len(p)
    syms = [ca.SX.sym(a, 8) for a in ("q", "qd", "x")]
    P = ca.SX.sym("p", n)
    fd, inv = F["forward_dynamics"](*syms, P), F["inverse_dynamics"](*syms, P)
    jac = [ca.jacobian(fd, syms[0]), ca.jacobian(fd, syms[1]), fd]
    jac += [ca.jacobian(inv, s) for s in syms]
    ad = ca.Function("ad", [*syms, P], jac)
    for q, qd, tau in zip(*_states(4)):
        dq, dqd, qdd, itq, itqd, M = (np.array(x) for x in ad(q, qd, tau, p))
        for m in models.values():
            g_dq, g_dqd, g_minv, g_qdd = m.forward_dynamics_derivatives(q, qd, tau)
            _close(g_dq, dq, rtol=1e-9)
            _close(g_dqd, dqd, rtol=1e-9)
            _close(g_qdd, qdd.ravel())
            _close(g_minv @ m.mass_matrix(q), np.eye(8), rtol=1e-9)
            t_dq, t_dqd = m.inverse_dynamics_derivatives(q, qd, tau)
            _close(t_dq, itq, rtol=1e-9)
            _close(t_dqd, itqd, rtol=1e-9)
            _close(M, m.mass_matrix(q))
            a_dq, a_dqd = m.inverse_dynamics_derivatives(q, qd, g_qdd)
            _close(g_dq, -g_minv @ a_dq, rtol=1e-9)
            _close(g_dqd, -g_minv @ a_dqd, rtol=1e-9)
            _close(m.inverse_dynamics(q, qd, g_qdd), tau, rtol=1e-9)


@pytest.mark.parametrize("name", ("end_effector", "system_com"))
def test_jacobians_match_central_differences(name, models):
    m, h = models["c"], 1e-6
    q = _states(1)[0][0]
    fd = np.column_stack([(getattr(m, name)(q + h * e) - getattr(m, name)(q - h * e)) / (2 * h) for e in np.eye(8)])
    jac = getattr(m, name + "_jacobian")(q)
    _close(jac, fd, rtol=1e-8)
    _close(getattr(models["casadi"], name + "_jacobian")(q), jac)


def test_batch_rows_equal_single_calls(models):
    q, qd, tau = _states(5)
    for m in models.values():
        batch = m.forward_dynamics(q, qd, tau)
        assert batch.shape == (5, 8)
        for i in range(5):
            _close(batch[i], m.forward_dynamics(q[i], qd[i], tau[i]))
        M = m.mass_matrix(q)
        assert M.shape == (5, 8, 8)
        _close(M[3], m.mass_matrix(q[3]))
        _close(m.bias(q, qd[0])[2], m.bias(q[2], qd[0]))  # a single vector broadcasts


@pytest.fixture(scope="module")
def three_joint():
    return {b: load_model(ROOT / "models/three_joint.toml", backend=b) for b in ("c", "casadi")}


def _close_each(a, b, rtol=1e-14):
    """Entrywise relative agreement (an absolute floor at 1e-300 for exact zeros)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    err = np.abs(a - b) / np.maximum(np.abs(b), np.abs(b).max() * 1e-3 + 1e-300)
    assert err.max() <= rtol, err.max()


@pytest.mark.parametrize("which", ["paper", "three_joint"])
def test_mass_matrix_and_bias_is_mass_matrix_and_bias(which, models, three_joint):
    """The combined kernel (one CSE over M and h) returns (M, h) equal to the separate kernels
    to ~1e-14 relative, on both backends, for one state and for batches (states as rows, a
    broadcast vector, and an empty batch)."""
    ms = models if which == "paper" else three_joint
    nq = ms["c"].nq
    rng = np.random.default_rng(7)
    q = rng.uniform(-np.pi, np.pi, (7, nq))
    q[:, :3] = rng.normal(size=(7, 3))
    qd = rng.normal(size=(7, nq)) * 3
    for backend, m in ms.items():
        for i in range(len(q)):
            M, h = m.mass_matrix_and_bias(q[i], qd[i])
            assert M.shape == (nq, nq) and h.shape == (nq,), backend
            _close_each(M, m.mass_matrix(q[i]))
            _close_each(h, m.bias(q[i], qd[i]))
        M, h = m.mass_matrix_and_bias(q, qd)
        assert M.shape == (7, nq, nq) and h.shape == (7, nq), backend
        assert M.flags.c_contiguous and h.flags.c_contiguous
        _close_each(M, m.mass_matrix(q))
        _close_each(h, m.bias(q, qd))
        M, h = m.mass_matrix_and_bias(q, qd[2])  # a single velocity broadcasts
        _close_each(h, m.bias(q, qd[2]))
        M, h = m.mass_matrix_and_bias(list(q[0]), list(qd[0]))  # lists take the general path
        _close_each(M, m.mass_matrix(q[0]))
        M, h = m.mass_matrix_and_bias(np.empty((0, nq)), np.empty((0, nq)))
        assert M.shape == (0, nq, nq) and h.shape == (0, nq)
    Mc, hc = ms["c"].mass_matrix_and_bias(q, qd)
    Mk, hk = ms["casadi"].mass_matrix_and_bias(q, qd)
    _close_each(Mc, Mk, rtol=1e-13)
    _close_each(hc, hk, rtol=1e-13)


def test_a_second_load_of_one_build_leaves_other_models_alone(three_joint):
    """generated/ and a derived paper.toml share one compiled build: loading it again after
    another model (each build is imported under its own name) keeps that model's functions
    (it used to hand later load_model() calls of three_joint the paper's 8-coordinate ones)."""
    load_model()
    load_model(ROOT / "models/paper.toml")
    m = load_model(ROOT / "models/three_joint.toml")
    assert m.signatures[0][1][0] == ("q", 9)
    assert m.mass_matrix(np.zeros((2, 9))).shape == (2, 9, 9)
    _close_each(m.mass_matrix(np.full(9, 0.3)), three_joint["c"].mass_matrix(np.full(9, 0.3)), rtol=0)


@pytest.mark.parametrize("backend", ("c", "casadi"))
def test_mass_matrix_and_bias_names_bad_input(models, backend):
    m = models[backend]
    q, qd, _ = (s[0] for s in _states(1))
    bad = qd.copy()
    bad[5] = np.nan
    with pytest.raises(ValueError, match=r"mass_matrix_and_bias: qd\[5\] = nan is not finite"):
        m.mass_matrix_and_bias(q, bad)
    with pytest.raises(TypeError, match=r"mass_matrix_and_bias\(\) takes 2 arguments"):
        m.mass_matrix_and_bias(q)


def test_mass_matrix_rebuilt_from_forward_dynamics_and_bias(models):
    """fd(q, qd, h + e_j) = M^-1 e_j: the structured solve inverts exactly M."""
    for m in models.values():
        q, qd, _ = (s[0] for s in _states(1))
        h = m.bias(q, qd)
        Minv = np.column_stack([m.forward_dynamics(q, qd, h + e) for e in np.eye(8)])
        _close(np.linalg.inv(Minv), m.mass_matrix(q), rtol=1e-10)


def test_coriolis_vanishes_at_rest_and_bias_is_quadratic(models):
    for m in models.values():
        q, qd, _ = (s[0] for s in _states(1))
        assert np.abs(m.coriolis_matrix(q, np.zeros(8))).max() == 0.0
        G = m.gravity(q)
        for a in (2.0, -3.0, 0.5):
            _close(m.bias(q, a * qd) - G, a * a * (m.bias(q, qd) - G))
        _close(m.coriolis_matrix(q, qd) @ qd + G, m.bias(q, qd))


def test_mass_matrix_rate_is_C_plus_C_transpose(models):
    """M' = C + C^T (the skew-symmetry of M' - 2C), by central differences along qd."""
    h = 1e-6
    for m in models.values():
        q, qd, _ = (s[0] for s in _states(1))
        dM = (m.mass_matrix(q + h * qd) - m.mass_matrix(q - h * qd)) / (2 * h)
        C = m.coriolis_matrix(q, qd)
        # Central difference error: truncation O(h^2 |d3M|) ~ 1e-12 plus rounding
        # ~ eps |M| / h ~ 2e-16 * 6 / 1e-6 ~ 1e-9; measured 7e-11..1e-10 (relative).
        assert np.abs(dM - (C + C.T)).max() <= 1e-7 * max(1.0, np.abs(dM).max())


def test_shape_system_from_locked_map(models):
    """The passive decomposition q' = B nu, nu = (eta_qm', zeta') (eqs. (20), (22)):
    in the new velocities the kinetic energy splits, B^T M B = blockdiag(m I3, M_S), and
    gravity acts on the CoM only, B^T G = [m g e3; 0] (both backends, random states)."""
    for m in models.values():
        mass, g = m.params[0] + m.params[1], m.params[15]
        for q in _states(3)[0]:
            z = q[3:]
            M, N, B = m.mass_matrix(q), m.locked_map(z), m.B(z)
            _close(N, -M[:3, 3:] / mass)
            blocks = np.zeros((8, 8))
            blocks[:3, :3] = mass * np.eye(3)
            blocks[3:, 3:] = m.shape_mass_matrix(z)
            _close(B.T @ M @ B, blocks)
            _close(B.T @ m.gravity(q), np.r_[0.0, 0.0, mass * g, np.zeros(5)])


def test_casadi_signatures_match_the_c_header(models):
    header = (ROOT / "generated/c/qrm_model.h").read_text()
    F = casadi_module().functions()
    for name, fn in F.items():
        proto = re.search(rf"void qrm_{name}\(([^)]*)\);", header)
        assert proto, name
        c_args = [a.split("*")[-1].strip() for a in proto.group(1).split(",")]
        assert c_args == list(fn.name_in()) + list(fn.name_out()), name


def test_ctypes_handle_calls_the_library(models):
    m = models["c"]
    lib = m.lib
    q = np.ascontiguousarray(_states(1)[0][0])
    M = np.empty((8, 8))
    dp = ctypes.POINTER(ctypes.c_double)
    lib.qrm_mass_matrix(q.ctypes.data_as(dp), m.params.ctypes.data_as(dp), M.ctypes.data_as(dp))
    _close(M, m.mass_matrix(q))
    assert lib.qrm_param_count() == len(m.param_names)
    assert Path(m.library_path).is_file()


# --- parameters and bad input -------------------------------------------------------------


def test_default_params_are_the_model_file(models):
    for backend in ("c", "casadi"):
        assert np.array_equal(load_model(backend=backend).params, lambdified.default_params())
        assert np.array_equal(
            load_model(ROOT / "models/paper.toml", backend=backend).params, lambdified.default_params()
        )


def test_model_file_with_other_masses(tmp_path):
    text = (ROOT / "models/paper.toml").read_text().replace("mass = 5.0", "mass = 4.0")
    path = tmp_path / "m.toml"
    path.write_text(text)
    assert load_model(str(path)).params[0] == 4.0


def test_model_file_with_other_geometry_is_refused_as_params(tmp_path):
    """params= keeps the generated geometry: a file with another one is refused;
    model= derives that file (the link CoM moves, so gravity changes)."""
    text = (ROOT / "models/paper.toml").read_text().replace("com = [0.0, 0.0, -0.25]", "com = [0.0, 0.0, -0.3]")
    path = tmp_path / "m.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=r"arm coms .*-0\.6.*load_model\(model=\.\.\.\)"):
        load_model(params=str(path))
    q = np.array([0, 0, 0, 0, 0, 0, 0, 0.5])
    g_new, g_old = load_model(model=str(path)).gravity(q), load_model().gravity(q)
    assert g_new[7] == pytest.approx(g_old[7] * 0.3 / 0.25, rel=1e-12)


@pytest.mark.parametrize(
    "params, match",
    [
        ({"mass": 1.0}, r"\['mass'\] = 1.0: unknown parameter \(allowed: m0, m1, "),
        ({"m1": float("nan")}, r"\['m1'\] = nan: must be a finite number"),
        ({"g": "9.8"}, r"\['g'\] = '9.8': must be a finite number"),
        ({"m0": -1.0}, r"\['m0'\] = -1.0: must be > 0"),
        (np.ones(15), r"must have 16 values in the order m0 m1 .* got 15"),
        (list(np.r_[np.ones(15), np.inf]), r"\[15\] \(g\) = inf: must be a finite number"),
    ],
)
@pytest.mark.parametrize("backend", ("c", "casadi"))
def test_bad_params_are_named(params, match, backend):
    with pytest.raises(ValueError, match=match):
        load_model(params, backend=backend)


def test_unknown_backend():
    with pytest.raises(ValueError, match=r"backend = 'fortran': must be one of c, casadi"):
        load_model(backend="fortran")


@pytest.mark.parametrize("backend", ("c", "casadi"))
def test_non_finite_and_wrong_length_states(models, backend):
    m = models[backend]
    q, qd, _ = (s[0] for s in _states(1))
    bad = q.copy()
    bad[4] = np.nan
    with pytest.raises(ValueError, match=r"mass_matrix: q\[4\] = nan is not finite"):
        m.mass_matrix(bad)
    qd_bad = qd.copy()
    qd_bad[7] = np.inf
    with pytest.raises(ValueError, match=r"bias: qd\[7\] = inf is not finite"):
        m.bias(q, qd_bad)
    with pytest.raises(ValueError, match=r"q has (7 values, expected 8|shape \(7,\))"):
        m.mass_matrix(q[:7])
    batch = np.tile(q, (3, 1))
    batch[2, 1] = np.inf
    with pytest.raises(ValueError, match=r"q\[2, 1\] = inf is not finite"):
        m.mass_matrix(batch)


def test_lists_and_ints_are_accepted(models):
    q = [0, 0, 1, 0.1, 0.2, 0.3, 0.4, 0.5]
    _close(models["c"].mass_matrix(q), models["casadi"].mass_matrix(np.array(q, float)))


# --- the compiled-code cache ----------------------------------------------------------------


def test_cache_key_follows_source_content(tmp_path):
    src = tmp_path / "c"
    src.mkdir()
    for name in compile_cache.SOURCES:
        (src / name).write_bytes((compile_cache.C_DIR / name).read_bytes())
    k1 = compile_cache._key("gcc", src)
    assert compile_cache._key("gcc", src) == k1
    (src / "qrm_model.c").write_text((src / "qrm_model.c").read_text() + "\n")
    assert compile_cache._key("gcc", src) != k1
    assert compile_cache._key("clang", src) != compile_cache._key("gcc", src)


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")
def test_spill_tuning_only_where_the_compiler_accepts_it(tmp_path):
    """A compiler that refuses -mtune-ctrl (clang, GCC off x86) gets CFLAGS alone; gcc on
    x86-64 gets SPILL_TUNING too; an unknown flag is refused by the probe."""
    fake = tmp_path / "cc-no-tune"
    fake.write_text('#!/bin/sh\nfor a in "$@"; do case "$a" in -mtune-ctrl=*) exit 1;; esac; done\nexec gcc "$@"\n')
    fake.chmod(0o755)
    assert compile_cache.model_cflags(str(fake)) == compile_cache.CFLAGS
    assert not compile_cache.accepts("gcc", ("-mtune-ctrl=^qrm_no_such_feature",))
    if platform.machine() in ("x86_64", "AMD64"):
        assert compile_cache.model_cflags("gcc") == compile_cache.CFLAGS + compile_cache.SPILL_TUNING


def test_missing_compiler_is_a_clear_error(monkeypatch, tmp_path):
    """A cold cache and no compiler (a warm one needs none: tests/test_cache.py)."""
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.setenv("QRM_CACHE_DIR", str(tmp_path / "cold"))
    with pytest.raises(compile_cache.CompilerNotFound, match="no C compiler found.*backend='casadi'"):
        compile_cache.build()


def test_runtime_never_imports_sympy():
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); import runtime, numpy as np; "
        "[runtime.load_model(backend=b).bias(np.zeros(8), np.ones(8)) for b in ('c', 'casadi')]; "
        "runtime.load_model(sys.argv[1] + '/models/paper.toml'); "
        "assert 'sympy' not in sys.modules, 'runtime imported sympy'"
    )
    subprocess.run([sys.executable, "-c", code, str(ROOT)], check=True, cwd="/", env=dict(os.environ, PYTHONPATH=""))


def test_runtime_matches_mujoco(models):
    """One cross-check of load_model() against MuJoCo's CRBA/RNEA (the full comparison,
    tests/test_mujoco.py, is against the lambdified derivation)."""
    from mujoco_plant import MujocoQRM

    mj = MujocoQRM(params=OVERRIDES)
    m = models["c"]
    for q, qd, tau in zip(*_states(2)):
        _close(m.mass_matrix(q), mj.mj_mass_matrix(q), rtol=1e-9)
        _close(m.bias(q, qd), mj.mj_bias(q, qd), rtol=1e-9)
        _close(m.forward_dynamics(q, qd, tau), mj.mj_forward_dynamics(q, qd, tau), rtol=1e-9)
