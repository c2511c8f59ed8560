"""runtime.hover and runtime.linearize (issue 23, part 3): the trim solved (qdd = 0 checked
by the plain forward dynamics, not by the Newton that found it), a force tilting the base
by the angle statics predicts, (A, B) against central differences of the plant, the PBH
test both ways, and the bad-input lines."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qrm_toolchain import runtime
from qrm_toolchain.runtime.control import linearization, trim
from qrm_toolchain.runtime.control.mixer import mixer_matrix
from qrm_toolchain.runtime.model.params import load_model_file

MODELS = ("paper", "three_joint", "six_joint")


@pytest.fixture(scope="module", params=MODELS)
def model(request):
    return runtime.load_model(request.param, backend="casadi")


def _actuators(model):
    return load_model_file(model.model_file).actuators


def _plant(model, x, u):
    """x' = [qd; qdd(q, qd, tau(q, u))] by the plain forward dynamics kernel."""
    q, qd = x[: model.nq], x[model.nq :]
    tau = trim.input_map(model, _actuators(model), q, u)[0]
    return np.concatenate([qd, np.asarray(model.forward_dynamics(q, qd, tau), dtype=float).ravel()])


def test_hover_is_a_trim_with_positive_rotor_shares(model):
    rng = np.random.default_rng(3)
    joints = rng.uniform(-0.6, 0.6, model.n_joints)
    h = runtime.hover(model, position=(1.0, -2.0, 3.0), yaw=0.4, joints=joints)
    assert np.abs(_plant(model, h.x, h.u)).max() <= 1e-10
    assert (h.rotor_share > 0).all() and math.isclose(h.rotor_share.sum(), 1.0, rel_tol=1e-12)
    assert np.allclose(h.q[[0, 1, 2, 5]], [1.0, -2.0, 3.0, 0.4]) and np.allclose(h.q[6:], joints)
    # gravity's force on x, y, z is m g e3 for any arm: without a force the thrust is vertical
    # and the arm's off-axis moment is held by unequal rotors, not by a tilt
    assert abs(h.q[3]) < 1e-12 and abs(h.q[4]) < 1e-12
    assert h.rotor_share.max() - h.rotor_share.min() > 1e-4


def test_a_constant_force_tilts_the_base_by_the_statics_angle(model):
    F = np.array([2.0, -1.0, 0.5])
    h = runtime.hover(model, force=F)
    mg = model.mass(model.params) * model.gravity_acceleration(model.params)
    thrust_axis = np.array([0.0, 0.0, mg]) - F  # the thrust balances gravity and F
    R = np.asarray(model.attitude(np.r_[h.q[3:6], np.zeros(model.n_joints)]), dtype=float)
    assert np.allclose(R[:, 2], thrust_axis / np.linalg.norm(thrust_axis), atol=1e-10)
    assert math.isclose(np.degrees(math.acos(R[2, 2])), np.degrees(math.atan(math.hypot(2, 1) / (mg - 0.5))))
    tau = trim.input_map(model, _actuators(model), h.q, h.u)[0]
    qdd = model.forward_dynamics(h.q, np.zeros(model.nq), tau + np.r_[F, np.zeros(model.nq - 3)])
    assert np.abs(qdd).max() <= 1e-10


def test_no_trim_names_the_rotor():
    m = runtime.load_model("paper", backend="casadi")
    with pytest.raises(trim.TrimError, match=r"rotor 1 would need thrust -[\d.]+ N \(not positive"):
        runtime.hover(m, force=(0.0, 0.0, 100.0))  # a lift above the weight: the rotors would pull down
    with pytest.raises(trim.TrimError, match=r"rotor 1 would need [\d.]+ rad/s \(over max_rotor_speed = 2000\)"):
        runtime.hover(m, force=(0.0, 0.0, -200.0))


def test_the_input_map_is_the_mixer():
    """tau(q, u): the thrust sum along R0 e3 and u_Phi = T^T tau_b with Remark 2's A."""
    m = runtime.load_model("paper", backend="casadi")
    act = _actuators(m)
    q = np.r_[0.1, 0.2, 0.3, 0.2, -0.3, 0.7, 0.4, -0.2]
    f = np.array([10.0, 12.0, 13.0, 9.0])
    tau = trim.input_map(m, act, q, np.r_[f, 0.5, -0.25])[0]
    ub = mixer_matrix(act.thrust_coefficient, act.drag_coefficient, act.rotor_arm) @ (f / act.thrust_coefficient)
    R = np.asarray(m.attitude(np.r_[q[3:6], 0, 0]), dtype=float)
    T = np.asarray(m.euler_rate_map(np.r_[q[3:6], 0, 0]), dtype=float)
    assert np.allclose(tau, np.r_[ub[0] * R[:, 2], T.T @ ub[1:], 0.5, -0.25], rtol=1e-14, atol=1e-14)


def test_linearization_agrees_with_central_differences(model):
    rng = np.random.default_rng(11)
    nq, nu = model.nq, 4 + model.n_joints
    x = np.r_[rng.uniform(-1, 1, 3), rng.uniform(-0.5, 0.5, nq - 3), rng.uniform(-1, 1, nq)]
    u = np.r_[rng.uniform(5, 20, 4), rng.uniform(-0.2, 0.2, model.n_joints)]
    A, B = runtime.linearize(model, x, u)
    h = 1e-6
    A_fd = np.column_stack(
        [(_plant(model, x + h * e, u) - _plant(model, x - h * e, u)) / (2 * h) for e in np.eye(2 * nq)]
    )
    B_fd = np.column_stack([(_plant(model, x, u + h * e) - _plant(model, x, u - h * e)) / (2 * h) for e in np.eye(nu)])
    assert np.abs(A - A_fd).max() <= 1e-6 * max(1.0, np.abs(A).max())
    assert np.abs(B - B_fd).max() <= 1e-6 * max(1.0, np.abs(B).max())


def test_the_hover_linearization_is_controllable_and_the_com_moves_sideways_through_the_attitude(model):
    h = runtime.hover(model)
    A, B = runtime.linearize(model, h.x, h.u, at_trim=True)
    J = np.asarray(model.system_com_jacobian(h.q), dtype=float)
    C = np.vstack([np.eye(model.nq, 2 * model.nq), np.hstack([J, np.zeros_like(J)])])
    c = linearization.controllability(A, B, C)
    assert c.controllable and c.rank == 2 * model.nq
    assert c.reach_order[-3:] == (4, 4, 2)  # system CoM x, y through the tilt; z through the thrust
    # the PBH test can fail: the joint torques alone cannot move the CoM
    alone = linearization.controllability(A, B[:, 4:])
    assert not alone.controllable and alone.rank < 2 * model.nq


def test_a_mission_linearizes_at_its_end_point():
    A, B = runtime.linearize("point-stabilization", at_trim=True)
    h = runtime.hover("point-stabilization")
    m = runtime.load_model("paper", backend="casadi")
    ee = np.asarray(m.end_effector(h.q), dtype=float).ravel()
    assert np.allclose(ee, [5.0, 6.0, 1.0], atol=1e-9)  # the mission's end-effector target
    assert A.shape == (16, 16) and B.shape == (16, 6)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        (dict(x=np.zeros(5), u=np.zeros(6)), r"^x: shape \(5,\), must be \(16,\)$"),
        (dict(x=np.zeros(16), u=np.r_[np.nan, np.zeros(5)]), r"^u = \[nan, .*\]: must be finite \(entry 0\)$"),
        (dict(x=np.r_[0, 0, 0, 0, math.pi / 2, 0, 0, 0, np.zeros(8)], u=np.zeros(6)), r"pitch = 1.57.*singularity"),
        (dict(x=np.zeros(16), u=np.zeros(6), at_trim=True), r"not a trim: \|x'\| = 9.81 > 1e-08, largest on z''"),
        (dict(x=np.zeros(16)), r"give both x and u, or neither"),
    ],
    ids=["shape", "non-finite", "euler-chart", "not-a-trim", "x-without-u"],
)
def test_bad_input_is_one_line(kw, message):
    with pytest.raises(trim.TrimError, match=message) as e:
        runtime.linearize("paper", **kw)
    assert "\n" not in str(e.value)


def test_qrm_model_reports_the_hover_trim_and_its_controllability(capsys):
    from qrm_toolchain.cli import main

    assert main(["model", "three_joint"]) == 0
    out = capsys.readouterr().out
    assert "hover trim (runtime.hover: at the origin, joints at 0, solved): rotor thrusts [8.9516, 8.9762" in out
    assert "controllable (PBH rank 18 at every eigenvalue of A" in out
    assert "the inputs reach CoM x, CoM y through the attitude (their 4th derivative)" in out
