"""Laws of physics on the generated model (M q'' + C q' + G = tau, paper eq. (9)).

Every check here is a law that holds for the true rigid-body system whatever the
code looks like: energy conservation, the power balance dE/dt = qd^T tau, momentum
conservation in zero gravity, conservation of angular momentum about the CoM under
internal (joint) torques, and the exact free fall of the system CoM when no thrust
acts.  Momenta and CoM velocities are recomputed from the kinematic conventions
alone (tests/integrate.py, numpy), not from derive/ or the generated code.

Integrator: scipy's DOP853 (explicit Runge-Kutta of order 8 with error control),
rtol = atol = 1e-13 (integrate.RTOL/ATOL).  Measured numbers are collected in
MEASURED and printed with ``pytest -s`` (the module fixture ``report``).

Backends: QRM_TEST_BACKENDS (comma list; default "c,casadi") picks the generated
model(s) via runtime.load_model; "sympy" runs the same tests on the lambdified
derivation (tests/lambdified.py).  The long (100 s) integrations run on the first
backend only; the rest run on all.
"""

from __future__ import annotations

import integrate as H
import numpy as np
import pytest

BACKENDS, _model = H.BACKENDS, H.backend_model
MEASURED = H.Measured()
G0 = H.param_dict()["g"]
MASS = H.param_dict()["m0"] + H.param_dict()["m1"]


@pytest.fixture(params=BACKENDS)
def backend(request):
    return request.param


@pytest.fixture(params=BACKENDS[:1])
def first_backend(request):
    return request.param


@pytest.fixture(scope="module", autouse=True)
def report():
    """Print the measured numbers after the module's tests (visible with pytest -s)."""
    yield
    MEASURED.show()


record = MEASURED.record


def initial_state(seed: int, spin: float = 1.5):
    """A generic state: random attitude (|pitch| <= 0.3), joint angles and rates, and an
    attitude rate dominated by yaw so that the free tumble keeps away from the ZYX chart's
    singularity at pitch = +-90 deg (every integrating test asserts it did)."""
    rng = np.random.default_rng(seed)
    q = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-0.3, 0.3, 3), rng.uniform(-np.pi, np.pi, 2)])
    qd = np.concatenate([rng.normal(0, 0.5, 3), rng.normal(0, 0.2, 2), [spin], rng.normal(0, 1.0, 2)])
    return q, qd


def assert_regular(q, bound=np.pi / 2 - 0.01):
    """The trajectory stayed inside the Euler chart (else the test proves little)."""
    assert np.abs(q[:, 4]).max() < bound, "pitch approached +-90 deg; pick another initial state"


# ----------------------------------------------------------------------------------------
# Energy
# ----------------------------------------------------------------------------------------
def energy_series(model, q, qd, g=G0, force=None):
    """E(t) = 1/2 qd^T M qd + g m z_qm (- F.eta0 for a constant force F on eta0), and the
    size S(t) = T + |U| of the terms it is the difference of (U including -F.eta0)."""
    T = np.array([0.5 * b @ model.mass_matrix(a) @ b for a, b in zip(q, qd)])
    U = np.array([g * MASS * model.system_com(a)[2] for a in q])
    if force is not None:
        U = U - q[:, 0:3] @ force
    return T + U, T + np.abs(U), T


def test_energy_conserved_in_free_motion(first_backend):
    """Zero input, gravity on, 100 s.  In free fall T and U each grow like m g^2 t^2 / 2
    (~2.9e6 J at 100 s) while E = T(0) = 0.4 J, so E(t) is a difference of two large numbers
    and its floating-point evaluation alone carries ~ eps S(t).  The drift is therefore
    measured pointwise against S(t) = T(t) + |U(t)| (S(0) = T(0): z_qm(0) = 0):
        max_t |E(t) - E(0)| / S(t) <= 1e-11.
    Early on S is below a joule and the bound is tight in absolute terms (a Coriolis error
    of 1e-6 breaks it 150-fold within 10 s: test_energy_test_detects_a_wrong_coriolis_term).
    Also asserted: the shape energy alone, free of that cancellation, to 1e-9 relative."""
    model = _model(first_backend)
    q0, qd0 = initial_state(1)
    q0[0:3] -= model.system_com(q0)  # z_qm(0) = 0: U(0) = 0
    t, q, qd, _, sol = H.simulate(model, q0, qd0, 100.0, n_eval=401)
    assert_regular(q)
    E, S, _ = energy_series(model, q, qd)
    rel = np.abs(E - E[0]) / S
    record(f"free motion 100 s: max |dE|/S [{first_backend}]", rel.max())
    record(f"free motion 100 s: max |dE| J [{first_backend}]", np.abs(E - E[0]).max())
    record(f"free motion 100 s: rhs evaluations [{first_backend}]", sol.nfev)
    # the cancellation-free part: E = (1/2 m |eta_qm'|^2 + g m z_qm) + 1/2 zeta'^T M_S zeta'
    # (Koenig; test_properties checks the split), and in free fall the shape energy alone is
    # conserved (gravity drops out of the shape system).  Here a plain relative bound holds.
    Es = np.array([0.5 * b[3:] @ model.shape_mass_matrix(a[3:]) @ b[3:] for a, b in zip(q, qd)])
    rel_s = np.abs(Es - Es[0]).max() / Es[0]
    record(f"free motion 100 s: shape energy drift (rel) [{first_backend}]", rel_s)
    assert rel.max() <= 1e-11
    assert rel_s <= 1e-9


def hover_setup(seed=3):
    """A constant force F = m g e3 on eta0 (a conservative generalized force, potential
    -F.eta0): the CoM no longer falls, the arm swings under gravity relative to the
    vehicle, and E' = E - F.eta0 is conserved.  Bounded motion, so a plain relative
    drift is meaningful.  The arm starts 0.5..0.9 rad off hanging.  (The vehicle's
    attitude is neutral under a force through its CoM, so the swinging arm makes it
    tumble; the pitch passes within ~0.1 rad of 90 deg, which the chart survives.)"""
    rng = np.random.default_rng(seed)
    q0 = np.concatenate(
        [rng.uniform(-1, 1, 3), rng.uniform(-0.2, 0.2, 3), [rng.uniform(-np.pi, np.pi), rng.uniform(0.5, 0.9)]]
    )
    qd0 = np.concatenate([rng.normal(0, 0.5, 3), rng.normal(0, 0.1, 3), rng.normal(0, 0.5, 2)])
    F = np.array([0.0, 0.0, MASS * G0])
    tau = np.concatenate([F, np.zeros(5)])
    return q0, qd0, F, (lambda t, q, qd: tau)


def test_energy_conserved_with_gravity_acting_on_the_arm(first_backend):
    """100 s under the hover force: max_t |E'(t) - E'(0)| / max_t T(t) <= 1e-10 (the
    brief asked 1e-9; measured ~1e-13)."""
    model = _model(first_backend)
    q0, qd0, F, tau = hover_setup()
    t, q, qd, _, sol = H.simulate(model, q0, qd0, 100.0, tau=tau, n_eval=401)
    assert_regular(q)
    E, S, T = energy_series(model, q, qd, force=F)
    rel = np.abs(E - E[0]).max() / T.max()
    record(f"hover force 100 s: max |dE'|/max T [{first_backend}]", rel)
    # the arm really moves under gravity: the potential g m1 (z1 - z0) varies by a lot
    record(f"hover force 100 s: range of E' terms J [{first_backend}]", np.ptp(E - T))
    assert np.ptp(E - T) > 0.1
    assert rel <= 1e-10


def test_energy_test_detects_a_wrong_coriolis_term(first_backend):
    """The energy criteria can fail: with the Coriolis forces off by a factor 1 + 1e-6
    (bias = (1 + eps) C qd + G), 10 s of the hover run and of the free-fall run drift far
    past the bounds of the two tests above, while the true model stays within them."""
    model = _model(first_backend)
    q0h, qd0h, F, tau = hover_setup()
    q0f, qd0f = initial_state(1)
    q0f[0:3] -= model.system_com(q0f)
    out = {}
    for name, m in (("true", model), ("wrong", H.PerturbedCoriolis(model, 1e-6))):
        t, q, qd, _, _ = H.simulate(m, q0h, qd0h, 10.0, tau=tau, n_eval=101)
        E, _, T = energy_series(model, q, qd, force=F)  # E measured with the true M and U
        out["hover", name] = np.abs(E - E[0]).max() / T.max()
        t, q, qd, _, _ = H.simulate(m, q0f, qd0f, 10.0, n_eval=101)
        E, S, _ = energy_series(model, q, qd)
        out["free", name] = (np.abs(E - E[0]) / S).max()
    for (case, name), v in out.items():
        record(f"{name} model 10 s, {case} criterion [{first_backend}]", v)
    assert out["hover", "true"] <= 1e-10 and out["free", "true"] <= 1e-11
    assert out["hover", "wrong"] > 30 * 1e-10 and out["free", "wrong"] > 30 * 1e-11


# ----------------------------------------------------------------------------------------
# Power balance dE/dt = qd^T tau
# ----------------------------------------------------------------------------------------
def smooth_input(seed):
    """Random smooth inputs on every coordinate around hover: forces ~3 N, Euler-coordinate
    torques ~0.05 N m, joint torques ~0.02 / 0.05 N m, frequencies 0.3..3 rad/s (sized so
    that the rates stay moderate: stronger torques on the light link spin it up chaotically)."""
    rng = np.random.default_rng(seed)
    u = H.SmoothInput(rng, amplitude=[3, 3, 3, 0.05, 0.05, 0.05, 0.02, 0.05], offset=[0, 0, MASS * G0, 0, 0, 0, 0, 0])
    return lambda t, q, qd: u(t)


def test_power_balance_along_a_trajectory(backend):
    """E(t) - E(0) = int_0^t qd^T tau dt (the work, integrated as an extra state) over 10 s
    of random smooth forcing: max_t |E(t) - E(0) - W(t)| / int |qd^T tau| <= 1e-10."""
    model = _model(backend)
    q0, qd0 = initial_state(3)
    tau = smooth_input(4)
    t, q, qd, W, _ = H.simulate(model, q0, qd0, 10.0, tau=tau, n_eval=201, work=True)
    assert_regular(q)
    E, S, _ = energy_series(model, q, qd)
    P = np.array([b @ tau(s, a, b) for s, a, b in zip(t, q, qd)])
    scale = np.trapezoid(np.abs(P), t)
    err = np.abs(E - E[0] - W).max() / scale
    record(f"power balance 10 s: max|dE - W| / int|P| [{backend}]", err)
    record(f"power balance 10 s: int|P| J [{backend}]", scale)
    assert scale > 10.0  # the input does real work
    assert err <= 1e-10


def directional_derivative(f, x, v, h=1e-3):
    """d/ds f(x + s v) at s = 0, 4th-order central differences with Richardson (error
    ~ h^6 f^(7), roundoff ~ eps |f| / h: ~1e-13 relative here)."""

    def d(hh):
        return (np.asarray(f(x + hh * v)) - np.asarray(f(x - hh * v))) / (2 * hh)

    d1, d2, d4 = d(h), d(2 * h), d(4 * h)
    r1 = (4 * d1 - d2) / 3
    r2 = (4 * d2 - d4) / 3
    return (16 * r1 - r2) / 15


def random_states(seed, n, pitch=1.3):
    rng = np.random.default_rng(seed)
    q = np.column_stack(
        [
            rng.uniform(-3, 3, (n, 3)),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-pitch, pitch, n),
            rng.uniform(-np.pi, np.pi, (n, 3)),
        ]
    )
    return q, rng.normal(0, 1.5, (n, 8)), rng.normal(0, 10, (n, 8))


def test_power_balance_pointwise(backend):
    """At 200 random states, from the generated M, C, G, forward dynamics and system CoM:
      * Mdot = C + C^T, i.e. Mdot - 2C is skew (so qd^T (Mdot - 2C) qd = 0);
      * qd^T G = d/dt (g m z_qm): G is the gradient of the potential the CoM defines;
      * dE/dt = qd^T M qdd + 1/2 qd^T Mdot qd + qd^T G = qd^T tau with qdd = FD(q, qd, tau).
    Mdot = d/ds M(q + s qd) by Richardson-extrapolated central differences."""
    model = _model(backend)
    Q, QD, TAU = random_states(5, 200)
    worst = dict(skew=0.0, grad=0.0, power=0.0)
    for q, qd, tau in zip(Q, QD, TAU):
        Mdot = directional_derivative(model.mass_matrix, q, qd)
        C = model.coriolis_matrix(q, qd)
        worst["skew"] = max(worst["skew"], np.abs(Mdot - C - C.T).max() / np.abs(Mdot).max())
        dU = G0 * MASS * directional_derivative(lambda x: model.system_com(x)[2], q, qd)
        G = model.gravity(q)
        worst["grad"] = max(worst["grad"], abs(qd @ G - dU) / (np.abs(qd) @ np.abs(G)))
        qdd = model.forward_dynamics(q, qd, tau)
        M = model.mass_matrix(q)
        dE = qd @ M @ qdd + 0.5 * qd @ Mdot @ qd + qd @ G
        scale = np.abs(qd) @ np.abs(tau) + abs(qd @ Mdot @ qd) + np.abs(qd) @ np.abs(G)
        worst["power"] = max(worst["power"], abs(dE - qd @ tau) / scale)
    for k, v in worst.items():
        record(f"pointwise {k} (relative) [{backend}]", v)
    assert worst["skew"] <= 1e-9
    assert worst["grad"] <= 1e-9
    assert worst["power"] <= 1e-9


# ----------------------------------------------------------------------------------------
# Momenta
# ----------------------------------------------------------------------------------------
def momenta(model, q, qd, params=None):
    """Linear momentum and angular momentum about the system CoM of both bodies, from the
    independent kinematics; also the model's generalized momentum of eta0, (M qd)[0:3]."""
    P, L, Pgen = [], [], []
    for a, b in zip(q, qd):
        bod = H.bodies(a, b, H.param_dict(params))
        P.append(bod.linear_momentum())
        L.append(bod.angular_momentum())
        Pgen.append((model.mass_matrix(a) @ b)[0:3])
    return np.array(P), np.array(L), np.array(Pgen)


def test_momentum_conserved_in_zero_gravity(first_backend):
    """g = 0, zero input, 100 s of free tumbling: the linear momentum m eta_qm' and the
    angular momentum about the system CoM stay constant,
        max_t |p(t) - p(0)| / |p(0)| <= 1e-10,  max_t |L(t) - L(0)| / |L(0)| <= 1e-10,
    and the model's generalized momentum of eta0 is the linear momentum (<= 1e-12)."""
    params = {"g": 0.0}
    model = _model(first_backend, params)
    q0, qd0 = initial_state(6)
    t, q, qd, _, _ = H.simulate(model, q0, qd0, 100.0, n_eval=201)
    assert_regular(q)
    P, L, Pgen = momenta(model, q, qd, params)
    dP = np.linalg.norm(P - P[0], axis=1).max() / np.linalg.norm(P[0])
    dL = np.linalg.norm(L - L[0], axis=1).max() / np.linalg.norm(L[0])
    gen = np.abs(Pgen - P).max() / np.linalg.norm(P[0])
    record(f"zero g 100 s: linear momentum drift (rel) [{first_backend}]", dP)
    record(f"zero g 100 s: angular momentum drift (rel) [{first_backend}]", dL)
    record(f"zero g: (M qd)[0:3] vs m0 v0 + m1 v1 (rel) [{first_backend}]", gen)
    assert np.linalg.norm(L[0]) > 0.1 and np.linalg.norm(P[0]) > 0.1
    assert dP <= 1e-10 and dL <= 1e-10 and gen <= 1e-12


def joint_torque_run(model):
    """20 s, gravity on, tau[0:6] = 0, smooth random joint torques: (drift of L about the
    CoM, change of the link's share of L, both relative to |L(0)|, max |work|)."""
    q0, qd0 = initial_state(7)
    rng = np.random.default_rng(8)
    u = H.SmoothInput(rng, amplitude=[0] * 6 + [0.02, 0.05])
    t, q, qd, W, _ = H.simulate(model, q0, qd0, 20.0, tau=lambda t, q, qd: u(t), n_eval=201, work=True)
    assert_regular(q)
    L, L1 = [], []
    for a, b in zip(q, qd):
        bod = H.bodies(a, b)
        L.append(bod.angular_momentum())
        r, v, R, w, J, m1 = bod.r[1], bod.v[1], bod.R[1], bod.w[1], bod.J[1], bod.m[1]
        L1.append(m1 * np.cross(r - bod.com, v) + R @ J @ R.T @ w)
    L, L1 = np.array(L), np.array(L1)
    n0 = np.linalg.norm(L[0])
    return (np.linalg.norm(L - L[0], axis=1).max() / n0, np.linalg.norm(L1 - L1[0], axis=1).max() / n0, np.abs(W).max())


def test_angular_momentum_about_com_conserved_under_joint_torques(first_backend):
    """Gravity on, tau[0:6] = 0, random smooth joint torques tau[6:8] (internal: action and
    reaction between vehicle and link) for 20 s: uniform gravity exerts no torque about the
    CoM and internal torques none at all, so L about the system CoM is constant (<= 1e-10
    relative), while the torques move angular momentum between the bodies (the link's share
    changes by more than 0.1 |L|)."""
    dL, exchange, W = joint_torque_run(_model(first_backend))
    record(f"joint torques 20 s: angular momentum about CoM drift (rel) [{first_backend}]", dL)
    record(f"joint torques 20 s: link's share of L changes by (rel) [{first_backend}]", exchange)
    record(f"joint torques 20 s: max |work| of joint torques J [{first_backend}]", W)
    assert exchange > 0.1
    assert dL <= 1e-10


# ----------------------------------------------------------------------------------------
# The locked system: free fall of the system CoM
# ----------------------------------------------------------------------------------------
def free_fall_run(model):
    """10 s, tau[0:3] = 0, smooth random attitude and joint forces: (max CoM error against
    the parabola / max(1, fall), the swing of the vehicle about the CoM, max |work|)."""
    q0, qd0 = initial_state(9)
    rng = np.random.default_rng(10)
    u = H.SmoothInput(rng, amplitude=[0, 0, 0, 0.05, 0.05, 0.05, 0.02, 0.05])
    t, q, qd, W, _ = H.simulate(model, q0, qd0, 10.0, tau=lambda t, q, qd: u(t), n_eval=201, work=True)
    assert_regular(q)
    com = np.array([model.system_com(a) for a in q])
    v = H.bodies(q0, qd0).com_velocity
    exact = com[0] + np.outer(t, v) - 0.5 * G0 * np.outer(t**2, H.E3)
    scale = max(1.0, np.linalg.norm(com - com[0], axis=1).max())
    err = np.linalg.norm(com - exact, axis=1).max() / scale
    return err, np.ptp(q[:, 0:3] - com, axis=0).max(), np.abs(W).max(), scale


def test_system_com_falls_freely_without_thrust(backend):
    """tau[0:3] = 0 and arbitrary smooth attitude (tau[3:6]) and joint (tau[6:8]) forces for
    10 s: the system CoM follows eta_qm(0) + v t - g t^2/2 e3 exactly (the net external
    force on the system is tau[0:3] - m g e3).  v = eta_qm'(0) from the independent
    kinematics.  Error: max_t |eta_qm(t) - parabola| / max(1, max_t |eta_qm(t) - eta_qm(0)|)
    <= 1e-10 (the CoM falls ~490 m), while the forces swing the vehicle about the CoM."""
    err, swing, W, scale = free_fall_run(_model(backend))
    record(f"free fall 10 s: CoM error / fall [{backend}]", err)
    record(f"free fall 10 s: max |CoM error| m [{backend}]", err * scale)
    assert swing > 1e-2 and W > 0.1
    assert err <= 1e-10


@pytest.mark.parametrize("wrong", ["gravity", "coriolis"])
def test_momentum_and_free_fall_tests_detect_wrong_models(first_backend, wrong):
    """The criteria above can fail: G off by 1e-6 (bias = C qd + (1 + 1e-6) G) breaks the
    free fall; C off by 1e-6 breaks the angular momentum about the CoM.  (A wrong
    inertia on a joint coordinate alone -- an 'armature' -- keeps both laws and the energy:
    such errors are what test_properties' comparison of M with the rigid-body kinetic
    energy and with MuJoCo is for.)"""
    model = _model(first_backend)
    if wrong == "gravity":
        err = free_fall_run(H.PerturbedGravity(model, 1e-6))[0]
        record(f"wrong G (eps=1e-6): free-fall error [{first_backend}]", err)
        assert err > 30 * 1e-10
    else:
        dL = joint_torque_run(H.PerturbedCoriolis(model, 1e-6))[0]
        record(f"wrong C (eps=1e-6): angular momentum drift [{first_backend}]", dL)
        assert dL > 30 * 1e-10
