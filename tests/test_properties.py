"""Property-based tests (hypothesis) of the generated model at random states AND random
physical parameters: any masses > 0, any length, any inertia tensors that a real body
can have (symmetric positive-definite, principal moments obeying the triangle
inequality, arbitrarily rotated).

  * M(q) is symmetric positive-definite, and it IS the kinetic energy of the two rigid
    bodies as recomputed from the kinematic conventions alone (tests/integrate.py).
  * M_S(zeta) is symmetric positive-definite, and the kinetic energy splits (Koenig) into
    the CoM part and the shape part: qd^T M qd = m |eta_qm'|^2 + zeta'^T M_S zeta', with
    eta_qm' = eta0' - N(zeta) zeta' (N: the generated locked map).
  * Mdot - 2C and M_S' - 2C_S are skew (passivity of the full and the shape system).
  * Agreement with MuJoCo (runtime/export/mjcf.py via tests/mujoco_plant.py, an independent engine) on M, the bias
    and the forward dynamics at random parameters, half the states with the pitch near
    +-90 deg (the Euler chart's singularity, where M is ill-conditioned).

Examples are derandomized (reproducible); numbers measured are in MEASURED (pytest -s).
"""

from __future__ import annotations

import integrate as H
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

BACKENDS, _model = H.BACKENDS, H.backend_model
MEASURED = H.Measured()
SETTINGS = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


@pytest.fixture(scope="module", autouse=True)
def report():
    """Print the measured numbers after the module's tests (visible with pytest -s)."""
    yield
    MEASURED.show()


record = MEASURED.record


@pytest.fixture(params=BACKENDS)
def backend(request):
    return request.param


# --- strategies ------------------------------------------------------------------------
def log_uniform(lo, hi):
    return st.floats(np.log10(lo), np.log10(hi)).map(lambda e: float(10.0**e))


@st.composite
def inertia_tensor(draw, scale):
    """R diag(y+z, x+z, x+y) R^T with x, y, z > 0 the body's second moments of mass: every
    such tensor is SPD with strict triangle inequality, and every physical one is of this
    form.  R from a random unit quaternion."""
    x, y, z = (draw(log_uniform(1e-3, 1.0)) * scale for _ in range(3))
    quat = np.array([draw(st.floats(-1, 1)) for _ in range(4)])
    n = np.linalg.norm(quat)
    w, a, b, c = quat / n if n > 1e-3 else (1.0, 0.0, 0.0, 0.0)
    R = np.array(
        [
            [1 - 2 * (b * b + c * c), 2 * (a * b - c * w), 2 * (a * c + b * w)],
            [2 * (a * b + c * w), 1 - 2 * (a * a + c * c), 2 * (b * c - a * w)],
            [2 * (a * c - b * w), 2 * (b * c + a * w), 1 - 2 * (a * a + b * b)],
        ]
    )
    J = R @ np.diag([y + z, x + z, x + y]) @ R.T
    return 0.5 * (J + J.T)


@st.composite
def physical_params(draw):
    """A full parameter dict (PARAM_NAMES keys)."""
    d = {
        "m0": draw(log_uniform(0.1, 20.0)),
        "m1": draw(log_uniform(0.01, 5.0)),
        "l": draw(log_uniform(0.05, 2.0)),
        "g": draw(st.floats(0.5, 20.0)),
    }
    for prefix, scale in (("I0", 0.5), ("I1", 0.02)):
        J = draw(inertia_tensor(scale))
        for k, (i, j) in zip(("xx", "yy", "zz", "xy", "xz", "yz"), ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))):
            d[f"{prefix}{k}"] = float(J[i, j])
    return d


angle = st.floats(-np.pi, np.pi)


@st.composite
def state(draw, pitch=st.floats(-1.4, 1.4)):  # noqa: B008 -- an immutable strategy (hypothesis idiom)
    q = np.array(
        [draw(st.floats(-5, 5)) for _ in range(3)] + [draw(angle), draw(pitch), draw(angle), draw(angle), draw(angle)]
    )
    qd = np.array([draw(st.floats(-3, 3)) for _ in range(8)])
    return q, qd


@st.composite
def near_singular_pitch(draw):
    """pitch = +-(pi/2 - delta), delta log-uniform in [1e-4, 0.3]."""
    delta = draw(log_uniform(1e-4, 0.3))
    return float(draw(st.sampled_from([-1.0, 1.0])) * (np.pi / 2 - delta))


def rel(a, b) -> float:
    return float(np.abs(np.asarray(a) - b).max() / max(np.abs(b).max(), 1e-300))


def directional_derivative(f, x, v, h=1e-3):
    """d/ds f(x + s v) at s = 0 (Richardson-extrapolated central differences, O(h^6))."""

    def d(hh):
        return (np.asarray(f(x + hh * v)) - np.asarray(f(x - hh * v))) / (2 * hh)

    d1, d2, d4 = d(h), d(2 * h), d(4 * h)
    r1, r2 = (4 * d1 - d2) / 3, (4 * d2 - d4) / 3
    return (16 * r1 - r2) / 15


# --- M ----------------------------------------------------------------------------------------
@SETTINGS
@given(p=physical_params(), x=state())
def test_mass_matrix_spd_and_equal_to_the_rigid_body_kinetic_energy(backend, p, x):
    q, _ = x
    M = _model(backend, p).mass_matrix(q)
    assert np.abs(M - M.T).max() <= 1e-15 * np.abs(M).max()
    ev = np.linalg.eigvalsh(M)
    np.linalg.cholesky(M)  # raises unless positive-definite
    assert ev.min() > 1e-13 * ev.max()
    Mi = H.independent_mass_matrix(q, p)
    record(f"M vs rigid-body kinetic energy (rel) [{backend}]", rel(M, Mi))
    assert rel(M, Mi) <= 1e-12


# --- M_S, N -------------------------------------------------------------------------------------
@SETTINGS
@given(p=physical_params(), x=state())
def test_shape_mass_matrix_spd_and_koenig_split(backend, p, x):
    q, qd = x
    model = _model(backend, p)
    zeta, zd = q[3:8], qd[3:8]
    MS = model.shape_mass_matrix(zeta)
    assert MS.shape == (5, 5)
    assert np.abs(MS - MS.T).max() <= 1e-14 * np.abs(MS).max()
    np.linalg.cholesky(MS)
    ev = np.linalg.eigvalsh(MS)
    assert ev.min() > 1e-13 * ev.max()
    b = H.bodies(q, qd, H.param_dict(p))
    vqm = b.com_velocity
    N = model.locked_map(zeta)
    e_n = rel(qd[0:3] - N @ zd, vqm)
    T2 = qd @ model.mass_matrix(q) @ qd
    e_k = abs(T2 - b.mass * vqm @ vqm - zd @ MS @ zd) / max(T2, 1e-300)
    record(f"eta_qm' = eta0' - N zeta' (rel) [{backend}]", e_n)
    record(f"Koenig split qd'M qd = m|v_qm|^2 + zd'M_S zd (rel) [{backend}]", e_k)
    assert e_n <= 1e-12 and e_k <= 1e-12


# --- passivity ------------------------------------------------------------------------------------
@SETTINGS
@given(p=physical_params(), x=state())
def test_mdot_minus_2c_is_skew_for_the_full_and_the_shape_system(backend, p, x):
    q, qd = x
    model = _model(backend, p)
    Mdot = directional_derivative(model.mass_matrix, q, qd)
    C = model.coriolis_matrix(q, qd)
    zeta, zd = q[3:8], qd[3:8]
    MSdot = directional_derivative(model.shape_mass_matrix, zeta, zd)
    CS = model.shape_coriolis_matrix(zeta, zd)
    e_full = np.abs(Mdot - C - C.T).max() / max(np.abs(Mdot).max(), np.abs(C).max(), 1e-300)
    e_shape = np.abs(MSdot - CS - CS.T).max() / max(np.abs(MSdot).max(), np.abs(CS).max(), 1e-300)
    record(f"|Mdot - C - C^T| (rel) [{backend}]", e_full)
    record(f"|M_S' - C_S - C_S^T| (rel) [{backend}]", e_shape)
    assert e_full <= 1e-8 and e_shape <= 1e-8


# --- MuJoCo near the chart singularity -------------------------------------------------------------
@SETTINGS
@given(
    p=physical_params(),
    x=state(pitch=st.one_of(near_singular_pitch(), st.floats(-1.4, 1.4))),
    tau=st.lists(st.floats(-20, 20), min_size=8, max_size=8),
)
def test_agrees_with_mujoco_including_pitch_near_90_deg(backend, p, x, tau):
    """Random parameters and states, half of them with pitch within 1e-4..0.3 rad of +-90 deg:
    M and the bias entrywise (<= 1e-12, 1e-10 relative); the forward dynamics by its
    residual in MuJoCo's equation (<= 1e-13 relative) and its distance to MuJoCo's
    accelerations in units of cond(M) eps (<= 10)."""
    from mujoco_plant import MujocoQRM

    q, qd = x
    tau = np.array(tau)
    model, mj = _model(backend, p), MujocoQRM(params=p)
    # MuJoCo's compiler treats an inertial frame whose principal axes are within ~1e-7 rad of
    # the body axes as the body frame (body_sameframe BODY / BODYROT) and drops the rotation:
    # an O(|I| angle) approximation in MuJoCo, not in our model (hypothesis found one with
    # I1xz = 2e-9: M off by 1e-9).  Such draws are discarded.
    snapped = [
        k
        for k in (1, 2)
        if mj.model.body_sameframe[k] in (1, 3) and np.abs(mj.model.body_iquat[k] - [1, 0, 0, 0]).max() > 0
    ]
    assume(not snapped)
    M, Mm = model.mass_matrix(q), mj.mj_mass_matrix(q)
    h, hm = model.bias(q, qd), mj.mj_bias(q, qd)
    record(f"MuJoCo: M (rel) [{backend}]", rel(M, Mm))
    record(f"MuJoCo: bias (rel) [{backend}]", rel(h, hm))
    assert rel(M, Mm) <= 1e-12
    assert rel(h, hm) <= 1e-10
    # forward dynamics: M is ill-conditioned here (cond ~ 1/delta^2), so compare residuals
    # of MuJoCo's equation (backward error) and the accelerations up to cond(M) eps
    a, am = model.forward_dynamics(q, qd, tau), mj.mj_forward_dynamics(q, qd, tau)
    resid = np.abs(Mm @ a + hm - tau).max() / (
        np.abs(tau).max() + np.abs(hm).max() + np.abs(Mm).max() * np.abs(a).max()
    )
    cond = np.linalg.cond(Mm)
    fwd = rel(a, am) / (cond * np.finfo(float).eps)
    record(f"MuJoCo: FD residual (rel) [{backend}]", resid)
    record(f"MuJoCo: FD error / (cond eps) [{backend}]", fwd)
    record("MuJoCo: max cond(M)", cond)
    assert resid <= 1e-13
    assert fwd <= 10.0
