"""The controller's pieces against independent facts (paper §III)."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from runtime import controller as C
from runtime.missions import MissionError, parse
from runtime.references import Waypoints, min_jerk_blend

P = np.asarray(C.model_module().DEFAULT_PARAMS, dtype=float)
RNG = np.random.default_rng(7)


def test_christoffel_product_equals_generated_shape_coriolis():
    """The AD form of C_S(zeta, a) b used in the loop equals the generated C_S @ b."""
    F = C.model_functions()
    z, a, b, p = (ca.SX.sym(n, k) for n, k in (("z", 5), ("a", 5), ("b", 5), ("p", 16)))
    f = ca.Function("f", [z, a, b, p], [C.christoffel_product(F, z, a, b, p)])
    for _ in range(5):
        zeta, av, bv = RNG.normal(size=(3, 5))
        ref = np.asarray(F["shape_coriolis_matrix"](zeta, av, P)) @ bv
        assert np.allclose(np.asarray(f(zeta, av, bv, P)).ravel(), ref, atol=1e-13)


def test_rotation_matches_generated_kinematics():
    """R0 here (ZYX) is the R0 of the model: the arm at Theta = 0 hangs along -R0 e3."""
    F = C.model_functions()
    phi = ca.SX.sym("phi", 3)
    R = ca.Function("R", [phi], [C.rotation_zyx(phi)])
    for _ in range(5):
        q = np.r_[RNG.normal(size=3), RNG.normal(size=3), 0.0, 0.0]
        ee = np.asarray(F["end_effector"](q, P)).ravel() - q[:3]
        assert np.allclose(ee, np.asarray(R(q[3:6])) @ [0, 0, -P[14]], atol=1e-13)
        r, pch, y = q[3:6]
        c, s = np.cos, np.sin
        Rx = [[1, 0, 0], [0, c(r), -s(r)], [0, s(r), c(r)]]
        Ry = [[c(pch), 0, s(pch)], [0, 1, 0], [-s(pch), 0, c(pch)]]
        Rz = [[c(y), -s(y), 0], [s(y), c(y), 0], [0, 0, 1]]
        assert np.allclose(np.asarray(R(q[3:6])), np.array(Rz) @ Ry @ Rx, atol=1e-14)


def test_euler_rate_map_is_body_angular_velocity():
    """T(Phi) Phi' equals vee(R^T R') computed by finite differences of R."""
    phi = ca.SX.sym("phi", 3)
    T = ca.Function("T", [phi], [C.euler_rate_map(phi)])
    R = ca.Function("R", [phi], [C.rotation_zyx(phi)])
    ph, rate, h = RNG.normal(size=3), RNG.normal(size=3), 1e-6
    Rd = (np.asarray(R(ph + h * rate)) - np.asarray(R(ph - h * rate))) / (2 * h)
    W = np.asarray(R(ph)).T @ Rd
    assert np.allclose(np.asarray(T(ph)) @ rate, [W[2, 1], W[0, 2], W[1, 0]], atol=1e-8)


def test_desired_roll_pitch_aligns_thrust_axis():
    """With the desired roll/pitch at the same yaw, R0 e3 is parallel to u_ct."""
    u, y = ca.SX.sym("u", 3), ca.SX.sym("y")
    h = ca.Function("h", [u, y], [C.desired_roll_pitch(u, y)])
    phi = ca.SX.sym("phi", 3)
    R = ca.Function("R", [phi], [C.rotation_zyx(phi)])
    for _ in range(5):
        uv = np.r_[RNG.normal(size=2) * 5, 50 + RNG.random()]
        yaw = RNG.uniform(-3, 3)
        rp = np.asarray(h(uv, yaw)).ravel()
        r3 = np.asarray(R([rp[0], rp[1], yaw]))[:, 2]
        assert np.allclose(r3, uv / np.linalg.norm(uv), atol=1e-13)


def test_mixer_inverts_remark2():
    A = C.mixer_matrix(1e-5, 1e-7, 0.25)
    w2 = RNG.uniform(1e5, 4e6, size=4)
    assert np.allclose(np.linalg.solve(A, A @ w2), w2)
    assert np.isclose((A @ w2)[0], 1e-5 * w2.sum())


def test_uct_derivatives_match_finite_differences_along_the_model():
    """u_ct' from forward AD equals the finite difference of u_ct along a trajectory
    of the controller's own locked model (x2' = (tau_L + tau_hat)/m - g e3, z' observer)."""
    opts = C.ControllerOptions()
    f = C._uct_derivatives(P, opts)
    x1, x2, z, phi, phid = RNG.normal(size=(5, 3)) * 0.3
    R = RNG.normal(size=15) * 0.2
    u0, u1, u2 = (np.asarray(v).ravel() for v in f(x1, x2, z, phi, phid, R, P))
    # Advance every argument along its model derivative by +-h.
    x1s, x2s, zs, ps, pds, Rs = (ca.SX.sym(n, k) for n, k in (("a", 3), ("b", 3), ("c", 3), ("d", 3), ("e", 3), ("r", 15)))
    L = C._locked_pieces(x1s, x2s, zs, ps, [Rs[3 * k:3 * k + 3] for k in range(5)], ca.DM(P), opts)
    field = ca.Function("fld", [x1s, x2s, zs, ps, Rs], [L["x2dot"], L["zdot"]])
    a, zd = (np.asarray(v).ravel() for v in field(x1, x2, z, phi, R))
    h = 1e-6
    Rd = np.r_[R[3:15], np.zeros(3)]
    def at(s):
        return np.asarray(f(x1 + s * x2, x2 + s * a, z + s * zd, phi + s * phid, phid, R + s * Rd, P)[0]).ravel()
    assert np.allclose((at(h) - at(-h)) / (2 * h), u1, rtol=1e-6, atol=1e-7)


def test_gain_conditions_of_table_I():
    g = C.Gains()
    c = C.check_gain_conditions(g, P)
    assert np.isclose(c["N_norm_sq_bound"], 5 * 1**2 * 0.5**2 / (4 * 36))
    assert all(v for k, v in c.items() if isinstance(v, bool))
    bad = C.check_gain_conditions(C.Gains(eps1=9.0), P)   # gamma_l = 4 < eps1/2
    assert not bad["gamma_l > eps1/2"]


def test_claim1_bound_holds_on_random_configurations():
    """|N|^2 <= 5 m1^2 l^2 / (4 m^2) (Claim 1) for the generated N."""
    F = C.model_functions()
    bound = C.check_gain_conditions(C.Gains(), P)["N_norm_sq_bound"]
    worst = max(np.linalg.norm(np.asarray(F["locked_map"](z, P)), 2) ** 2
                for z in RNG.uniform(-np.pi, np.pi, size=(200, 5)))
    assert worst <= bound * (1 + 1e-12)


def test_min_jerk_boundary_conditions_and_derivatives():
    s = min_jerk_blend(np.array([0.0, 1.0]))
    assert np.allclose(s[:, 0], [0, 0, 0, 60, -360]) and np.allclose(s[:3, 1], [1, 0, 0])
    w = Waypoints(points=np.array([[0, 0, 1.0], [5, 0, 3.0]]), times=np.array([1.0, 4.0]))
    t = np.linspace(1.0, 4.0, 3001)
    r = w.sample(t)
    for k in range(1, 5):   # each derivative is the numerical derivative of the previous
        assert np.allclose(np.gradient(r[:, k - 1], t, axis=0)[5:-5], r[5:-5, k], atol=5e-3 * 10**k)


def test_bad_controller_field_is_named():
    data = {"name": "x", "duration": 1.0, "initial": {"com": [0, 0, 1], "attitude": [0, 0, 0], "joints": [0, 0]},
            "disturbance": {"locked": [0, 0, 0]},
            "reference": {"kind": "setpoint", "end_effector": [0, 0, 1], "yaw": [0], "theta1": [0], "theta2": [0]},
            "controller": {"K_l_bar": [1, -2, 3]}}
    with pytest.raises(MissionError, match=r"controller\.K_l_bar = \[1, -2, 3\]: must be a list of 3 positive"):
        parse(data)
