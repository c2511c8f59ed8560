"""The controller's pieces against independent facts (paper §III)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from qrm_toolchain.runtime.control import coriolis, frames, gains, laws, mixer, options, stability
from qrm_toolchain.runtime.control.references import Waypoints, min_jerk_blend
from qrm_toolchain.runtime.model.shared import shared_model
from qrm_toolchain.runtime.simulation.mission import MissionError, parse

MODEL = shared_model()
P = MODEL.default_params
RNG = np.random.default_rng(7)


def test_shape_coriolis_is_the_christoffel_matrix_of_M_S():
    """The generated C_S(zeta, a) (structured codegen), used by the shape law, equals the
    Christoffel form of the generated M_S computed here by AD (paper eq. bar_C):
    (C(a) b)_i = 1/2 [(M_S'[a] b)_i + (M_S'[b] a)_i - a^T (dM_S/dzeta_i) b]."""
    F = MODEL.functions
    n = MODEL.ns
    z, a, b, p = (ca.SX.sym(k, m) for k, m in (("z", n), ("a", n), ("b", n), ("p", MODEL.n_params)))
    M = F["shape_mass_matrix"](z, p)
    Ma = ca.reshape(ca.jtimes(ca.vec(M), z, a), n, n)
    Mb = ca.reshape(ca.jtimes(ca.vec(M), z, b), n, n)
    f = ca.Function("f", [z, a, b, p], [0.5 * (Ma @ b + Mb @ a - ca.gradient(ca.dot(a, M @ b), z))])
    for _ in range(5):
        zeta, av, bv = RNG.normal(size=(3, n))
        got = np.asarray(F["shape_coriolis_matrix"](zeta, av, P)) @ bv
        assert np.abs(got).max() > 1e-3
        assert np.allclose(np.asarray(f(zeta, av, bv, P)).ravel(), got, atol=1e-13)


def test_rotation_matches_generated_kinematics():
    """R0 (the generated ``attitude``) is Rz(yaw) Ry(pitch) Rx(roll), written out here
    independently, and a proper rotation (R^T R = I, det R = 1)."""
    phi = ca.SX.sym("phi", 3)
    R = ca.Function("R", [phi], [frames.rotation_zyx(MODEL, phi)])
    for _ in range(5):
        r, pch, y = RNG.normal(size=3) * 2
        c, s = np.cos, np.sin
        Rx = [[1, 0, 0], [0, c(r), -s(r)], [0, s(r), c(r)]]
        Ry = [[c(pch), 0, s(pch)], [0, 1, 0], [-s(pch), 0, c(pch)]]
        Rz = [[c(y), -s(y), 0], [s(y), c(y), 0], [0, 0, 1]]
        R0 = np.asarray(R([r, pch, y]))
        assert np.allclose(R0, np.array(Rz) @ Ry @ Rx, atol=1e-14)
        assert np.allclose(R0.T @ R0, np.eye(3), atol=1e-14)
        assert np.linalg.det(R0) == pytest.approx(1.0, abs=1e-14)


def test_euler_rate_map_is_body_angular_velocity():
    """T(Phi) Phi' equals vee(R^T R') computed by finite differences of R."""
    phi = ca.SX.sym("phi", 3)
    T = ca.Function("T", [phi], [frames.euler_rate_map(MODEL, phi)])
    R = ca.Function("R", [phi], [frames.rotation_zyx(MODEL, phi)])
    ph, rate, h = RNG.normal(size=3), RNG.normal(size=3), 1e-6
    Rd = (np.asarray(R(ph + h * rate)) - np.asarray(R(ph - h * rate))) / (2 * h)
    W = np.asarray(R(ph)).T @ Rd
    assert np.allclose(np.asarray(T(ph)) @ rate, [W[2, 1], W[0, 2], W[1, 0]], atol=1e-8)


def test_desired_roll_pitch_aligns_thrust_axis():
    """With the desired roll/pitch at the same yaw, R0 e3 is parallel to u_ct."""
    u, y = ca.SX.sym("u", 3), ca.SX.sym("y")
    h = ca.Function("h", [u, y], [laws.desired_roll_pitch(u, y)])
    phi = ca.SX.sym("phi", 3)
    R = ca.Function("R", [phi], [frames.rotation_zyx(MODEL, phi)])
    for _ in range(5):
        uv = np.r_[RNG.normal(size=2) * 5, 50 + RNG.random()]
        yaw = RNG.uniform(-3, 3)
        rp = np.asarray(h(uv, yaw)).ravel()
        r3 = np.asarray(R([rp[0], rp[1], yaw]))[:, 2]
        assert np.allclose(r3, uv / np.linalg.norm(uv), atol=1e-13)


def test_mixer_inverts_remark2():
    """Remark 2's mixer [u_t; tau_b] = A w^2 against the body wrench computed from the
    rotors: rotor i at r_i in the body plane pushes a w_i^2 along body z, so
    tau_b = sum r_i x (0, 0, a w_i^2) + (0, 0, s_i b w_i^2).  The rows of A
    ([a l, 0, -a l, 0], [0, -a l, 0, a l], [b, -b, b, -b]) correspond to rotors 1..4 at
    +y, +x, -y, -x (distance l) with drag-torque signs s = +, -, +, -; that layout is
    what is checked (the model file gives only l, not the layout)."""
    a, b, arm = 1e-5, 1e-7, 0.25
    A = mixer.mixer_matrix(a, b, arm)
    r = arm * np.array([[0.0, 1, 0], [1, 0, 0], [0, -1, 0], [-1, 0, 0]])
    spin = np.array([1.0, -1.0, 1.0, -1.0])
    for _ in range(5):
        w2 = RNG.uniform(1e5, 4e6, size=4)
        f = np.outer(a * w2, [0.0, 0.0, 1.0])  # rotor thrusts, body frame
        torque = np.cross(r, f).sum(axis=0) + [0.0, 0.0, b * (spin * w2).sum()]
        ub = A @ w2
        assert ub[0] == pytest.approx(f[:, 2].sum(), rel=1e-14)
        assert np.allclose(ub[1:], torque, rtol=1e-14, atol=1e-14 * np.abs(torque).max())
    assert np.linalg.cond(A) < 1e6  # the loop uses inv(A) (rotor speeds)


def test_uct_derivatives_match_finite_differences_along_the_model():
    """u_ct' from forward AD equals the finite difference of u_ct along a trajectory
    of the controller's own locked model (x2' = (tau_L + tau_hat)/m - g e3, z' observer)."""
    opts = options.ControllerOptions()
    f = laws._uct_derivatives(MODEL, opts)
    x1, x2, z, phi, phid = RNG.normal(size=(5, 3)) * 0.3
    R = RNG.normal(size=15) * 0.2
    _, u1, u2 = (np.asarray(v).ravel() for v in f(x1, x2, z, phi, phid, R, P))
    # Advance every argument along its model derivative by +-h.
    x1s, x2s, zs, ps, _, Rs = (
        ca.SX.sym(n, k) for n, k in (("a", 3), ("b", 3), ("c", 3), ("d", 3), ("e", 3), ("r", 15))
    )
    locked = laws.locked_law(MODEL, x1s, x2s, zs, ps, [Rs[3 * k : 3 * k + 3] for k in range(5)], ca.DM(P), opts)
    field = ca.Function("fld", [x1s, x2s, zs, ps, Rs], [locked["x2dot"], locked["zdot"]])
    a, zd = (np.asarray(v).ravel() for v in field(x1, x2, z, phi, R))
    h = 1e-6
    Rd = np.r_[R[3:15], np.zeros(3)]

    def at(s):
        return np.asarray(f(x1 + s * x2, x2 + s * a, z + s * zd, phi + s * phid, phid, R + s * Rd, P)[0]).ravel()

    assert np.allclose((at(h) - at(-h)) / (2 * h), u1, rtol=1e-6, atol=1e-7)

    # u_ct'' = d/dt u_ct' along the same field (measured agreement ~1e-8, |u2| ~ 11).
    def at1(s):
        return np.asarray(f(x1 + s * x2, x2 + s * a, z + s * zd, phi + s * phid, phid, R + s * Rd, P)[1]).ravel()

    assert np.abs(u2).max() > 1.0  # not a trivially zero comparison
    assert np.allclose((at1(h) - at1(-h)) / (2 * h), u2, rtol=1e-6, atol=1e-7)


# Gimbal lock of the arm (zeta = roll, pitch, yaw, theta1, theta2): Claim 1's bound is attained there.
ZETA_LOCK = np.array([np.pi / 2, np.pi / 2, 0.0, np.pi / 2, np.pi / 2])


def _frobenius_sq(zeta):
    N = np.asarray(MODEL.functions["locked_map"](zeta, P))
    return float(np.trace(N.T @ N))


def test_gain_conditions_of_table_I():
    g = gains.Gains()
    c = stability.check_gain_conditions(g, P, MODEL)
    # The bound the conditions use is |N|_F^2 of the generated N where it is attained.
    assert c["N_norm_sq_bound"] == pytest.approx(_frobenius_sq(ZETA_LOCK), rel=1e-12)
    assert all(v for k, v in c.items() if isinstance(v, bool))
    bad = stability.check_gain_conditions(gains.Gains(eps1=9.0), P, MODEL)  # gamma_l = 4 < eps1/2
    assert not bad["gamma_l > eps1/2"]


def test_claim1_bound_holds_on_random_configurations():
    """trace(N^T N) <= 5 m1^2 l^2 / (4 m^2) (Claim 1, Frobenius norm) for the generated N,
    with equality at the gimbal lock ZETA_LOCK (measured: random max 0.99 x bound)."""
    bound = stability.check_gain_conditions(gains.Gains(), P, MODEL)["N_norm_sq_bound"]
    worst = max(_frobenius_sq(z) for z in RNG.uniform(-np.pi, np.pi, size=(200, 5)))
    assert worst <= bound * (1 + 1e-12)
    assert _frobenius_sq(ZETA_LOCK) == pytest.approx(bound, rel=1e-12)


def test_min_jerk_boundary_conditions_and_derivatives():
    s = min_jerk_blend(np.array([0.0, 1.0]))
    assert np.allclose(s[:, 0], [0, 0, 0, 60, -360]) and np.allclose(s[:3, 1], [1, 0, 0])
    w = Waypoints(points=np.array([[0, 0, 1.0], [5, 0, 3.0]]), times=np.array([1.0, 4.0]))
    t = np.linspace(1.0, 4.0, 3001)
    r = w.sample(t)
    for k in range(1, 5):  # each derivative is the numerical derivative of the previous
        # measured max error / max|r_k|: 6e-7, 1.2e-6, 2e-7, 2e-13 for k = 1..4
        assert np.allclose(
            np.gradient(r[:, k - 1], t, axis=0)[5:-5], r[5:-5, k], rtol=0, atol=1e-4 * np.abs(r[:, k]).max()
        )


def test_bad_controller_field_is_named():
    data = {
        "name": "x",
        "duration": 1.0,
        "initial": {"com": [0, 0, 1], "attitude": [0, 0, 0], "joints": [0, 0]},
        "disturbance": {"locked": [0, 0, 0]},
        "reference": {"kind": "setpoint", "end_effector": [0, 0, 1], "yaw": [0], "theta1": [0], "theta2": [0]},
        "controller": {"K_l_bar": [1, -2, 3]},
    }
    with pytest.raises(MissionError, match=r"controller\.K_l_bar = \[1, -2, 3\]: must be a list of 3 positive"):
        parse(data)


@pytest.mark.parametrize("model", [None, "models/six_joint.toml"])
def test_both_coriolis_product_forms_equal_the_christoffel_matrix(model):
    """The shape law's C_S(zeta, a) v, by the generated matrix and by polarization of the
    generated bias (C_S(a) v = [Q(a + v) - Q(a - v)] / 4, Q(v) = [B^T h(q, [N v; v])]_shape),
    equals shape_coriolis_matrix(zeta, a) @ v, and Q(a) = C_S(a) a."""
    other = shared_model(model)
    F, n = other.functions, other.ns
    z, a, v, p = (ca.SX.sym(k, m) for k, m in (("z", n), ("a", n), ("v", n), ("p", other.n_params)))
    N = F["locked_map"](z, p)
    for form in ("matrix", "polarization"):
        prod = coriolis._products(other, form, z, a, p, N)
        f = ca.Function("f", [z, a, v, p], [prod(v), prod(a)])
        for _ in range(3):
            zeta, av, vv = RNG.normal(size=(3, n))
            Cm = np.asarray(F["shape_coriolis_matrix"](zeta, av, other.default_params))
            got_v, got_a = (np.asarray(x).ravel() for x in f(zeta, av, vv, other.default_params))
            assert np.allclose(got_v, Cm @ vv, rtol=1e-12, atol=1e-12 * np.abs(Cm).max())
            assert np.allclose(got_a, Cm @ av, rtol=1e-12, atol=1e-12 * np.abs(Cm).max())
