"""The NMPC law (issue 24, part 2): its SQP converges to the optimum another solver (IPOPT, on the
planner's transcription of the same problem) finds, it is offset-free through the observer's
tau_hat, it keeps the rotor limits, a failing QP never stops a run, sweeps run it, and bad
nmpc_* values are one line."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
from plan_fixtures import SHORT, TRACK
from sweep_smoke import rows_of

from qrm_toolchain import runtime
from qrm_toolchain.runtime.control import nmpc
from qrm_toolchain.runtime.control.nmpc_options import NMPCOptions
from qrm_toolchain.runtime.control.options import ControllerConfigError, check_options, parse_controller
from qrm_toolchain.runtime.model.loading import load_model
from qrm_toolchain.runtime.model.params import parameters
from qrm_toolchain.runtime.planning.ocp import rk4_step
from qrm_toolchain.runtime.simulation.mission import load as load_mission

N, H = 20, 0.05  # the missions' horizon: one compiled library for the tests and the runs


@pytest.fixture(scope="module")
def problem():
    model = load_model("paper", backend="casadi")
    described = parameters(None, model).model
    p = np.asarray(model.params, dtype=float)
    act = described.actuators
    hv = runtime.hover(model, position=[0.5, 0.5, 1.5], joints=[np.pi / 4, 0.0])
    f_max = act.thrust_coefficient * act.max_rotor_speed**2
    bounds = nmpc.Bounds(np.r_[np.zeros(4), -10.0, -10.0], np.r_[np.full(4, f_max), 10.0, 10.0], ())
    w_state = np.r_[[4.0] * 3, [11.1] * 5, [1.0] * 6, [0.25] * 2]
    weights = nmpc.Weights(np.full(3, 400.0), w_state, np.r_[[1 / (0.5 * hv.u[0]) ** 2] * 4, [0.04] * 2], 10.0)
    solver = nmpc.Solver(model, act, p, NMPCOptions(steps=N, step=H), bounds, weights)
    ee = np.asarray(model.end_effector(hv.x[: model.nq], params=p), dtype=float).ravel()
    targets = nmpc.Targets(np.tile(ee, (N + 1, 1)), np.tile(hv.x, (N + 1, 1)), np.tile(hv.u, (N, 1)))
    return model, act, p, solver, targets, hv


def _ipopt(model, act, p, solver, targets, x0, start):
    """The same OCP (nmpc's module docstring) on the planner's RK4 step, solved by IPOPT from
    start (X, U)."""
    w = solver.weights
    F = rk4_step(model, act, p, H)
    X, U = ca.MX.sym("X", 2 * model.nq, N + 1), ca.MX.sym("U", 4 + model.n_joints, N)
    ee = model.functions["end_effector"]
    J = 0
    for k in range(1, N + 1):
        s = H if k < N else w.terminal
        e = ee(X[: model.nq, k], ca.DM(p)) - targets.P[k]
        J += 0.5 * s * (ca.sumsqr(np.sqrt(w.ee) * e) + ca.sumsqr(np.sqrt(w.state) * (X[:, k] - targets.XR[k])))
    J += 0.5 * H * ca.sumsqr(np.sqrt(w.input)[:, None] * (U - targets.UR.T))
    g = ca.veccat(X[:, 0] - x0, *[F(X[:, k], U[:, k]) - X[:, k + 1] for k in range(N)])
    nx = 2 * model.nq
    lbw = np.r_[np.full(nx * (N + 1), -np.inf), np.tile(solver.bounds.u_lower, N)]
    ubw = np.r_[np.full(nx * (N + 1), np.inf), np.tile(solver.bounds.u_upper, N)]
    nlp = ca.nlpsol(
        "ipopt",
        "ipopt",
        {"x": ca.veccat(X, U), "f": J, "g": g},
        {"ipopt.print_level": 0, "print_time": 0, "ipopt.tol": 1e-12},
    )
    r = nlp(x0=np.r_[start[0].ravel(), start[1].ravel()], lbx=lbw, ubx=ubw, lbg=0, ubg=0)
    return float(r["f"]), np.asarray(r["x"][nx * (N + 1) :]).reshape(N, -1)


@pytest.mark.parametrize("offset", [(0.1, -0.1, 0.05, 0.05, -0.05), (0.2, 0.15, -0.1, 0.15, 0.1)])
def test_the_sqp_converges_to_ipopts_optimum(problem, offset):
    model, act, p, solver, targets, hv = problem
    x0 = hv.x.copy()
    x0[0:5] += offset
    guess = solver.hover_guess(x0, hv.u)
    # Gauss-Newton with the l1 line search: both starts have closed their gaps to 1e-15 by the
    # 15th iteration (measured; with N = 8 the second stalled on short steps until the 110th)
    for _ in range(40):
        assert solver.iterate(guess, x0, np.zeros(3), targets, line_search=True)
    F = solver.stage(guess.X[:-1], guess.U, np.zeros((N, 3)))[0]
    assert np.abs(F - guess.X[1:]).max() < 1e-10  # the shooting gaps are closed
    assert np.abs(guess.X[0] - x0).max() < 1e-12
    # a local optimum: IPOPT started at it stays (this problem has others: from the hover
    # guess IPOPT finds 7.98 for the second start, where the SQP finds 7.78)
    J, U = _ipopt(model, act, p, solver, targets, x0, (guess.X, guess.U))
    assert solver._merit(guess.X, guess.U, (x0, np.zeros((N, 3))), targets)[0] == pytest.approx(J, rel=1e-9)
    assert np.abs(guess.U - U).max() < 1e-4 * np.abs(U).max()  # IPOPT's interior tolerance on the bounds


def test_the_compiled_step_and_its_jacobians_agree_with_central_differences(problem):
    model, _, _, solver, _, hv = problem
    rng = np.random.default_rng(3)
    X = hv.x + 0.1 * rng.standard_normal((N, hv.x.size))
    U = hv.u + rng.standard_normal((N, hv.u.size))
    w = rng.standard_normal((N, 3))
    _, A, B = (a.copy() for a in solver.stage(X, U, w))
    A = A.reshape(N, hv.x.size, hv.x.size).transpose(0, 2, 1)
    eps = 1e-6
    for j in (0, 4, 7, 12):
        Xp, Xm = X.copy(), X.copy()
        Xp[:, j] += eps
        Xm[:, j] -= eps
        fd = (solver.stage(Xp, U, w)[0].copy() - solver.stage(Xm, U, w)[0].copy()) / (2 * eps)
        assert np.abs(fd - A[:, :, j]).max() < 1e-6 * (1 + np.abs(A).max())
    # the held disturbance enters as a force on x, y, z: dx_N/dw is B's thrust direction at level
    F0 = solver.stage(X, U, w)[0].copy()
    F1 = solver.stage(X, U, w + np.r_[1.0, 0, 0])[0]
    assert np.all(np.abs(F1 - F0)[:, model.nq] > 0)


def _nmpc(mission, **kw):
    return replace(mission.controller, law="nmpc", **kw)


def test_the_observer_makes_the_nmpc_offset_free():
    """Mission 1's constant tau_dL = [1, 1, 0.8] N, started near the target: the estimate held
    over the horizon removes the offset a model without it leaves (measured 3.0 mm against
    48 mm at 6 s)."""
    m = load_mission("point-stabilization")
    near = replace(m, com0=np.array([4.8, 5.9, 1.3]))
    errs = {}
    for observer in (True, False):
        r = runtime.simulate(near, controller=_nmpc(m, observer=observer), duration=6.0)
        a = r.arrays
        errs[observer] = float(np.linalg.norm(a["eta_ee"][-1] - a["eta_ee_ref"][-1]))
        assert r.metrics["status"] == "completed" and r.metrics["nmpc_failures"] == 0
        assert r.metrics["nmpc_periods"] == 121
        if observer:
            np.testing.assert_allclose(a["tau_hat"][-1], [1.0, 1.0, 0.8], atol=1e-3)
    assert errs[True] < 0.01 < 0.03 < errs[False]


def test_mission1_under_the_nmpc_keeps_the_rotor_limits_and_reaches_the_target():
    m = load_mission("point-stabilization")
    r = runtime.simulate(m, controller=_nmpc(m), duration=8.0)
    a = r.arrays
    act = parameters(None, load_model("paper", backend="casadi")).model.actuators
    assert a["rotor_speed"].max() <= act.max_rotor_speed * (1 + 1e-9)
    assert a["rotor_speed_sq"].min() >= 0.0
    assert not a["limits"][:, 0].any()  # no rotor outside [0, w_max] at any step
    assert a["rotor_speed"].max() > 0.99 * act.max_rotor_speed  # the 7.8 m start uses the limit
    assert np.linalg.norm(a["eta_ee"][-1] - a["eta_ee_ref"][-1]) < 0.02


def test_a_failing_qp_never_stops_the_run(monkeypatch):
    m = load_mission("point-stabilization")
    calls = {"n": 0}
    solve = nmpc.Solver._solve_qp

    def every_third_fails(self, *args):
        calls["n"] += 1
        return None if calls["n"] % 3 == 0 else solve(self, *args)

    monkeypatch.setattr(nmpc.Solver, "_solve_qp", every_third_fails)
    r = runtime.simulate(m, controller=_nmpc(m, nmpc=NMPCOptions(start_iterations=0)), duration=2.0)
    assert r.metrics["status"] == "completed"
    assert r.metrics["nmpc_failures"] == calls["n"] // 3 > 10
    assert np.isfinite(r.arrays["q"]).all()


def test_a_sweep_runs_the_nmpc():
    rows = rows_of(["ndobc", "nmpc"], "nmpc-smoke")
    assert [r["controller"] for r in rows] == ["ndobc", "nmpc"]
    assert rows[1]["status"] == "completed" and rows[1]["final_ee_error"] != rows[0]["final_ee_error"]


@pytest.mark.parametrize(
    ("key", "value", "rule"),
    [
        ("nmpc_steps", 0, "an integer in [1, 200]"),
        ("nmpc_steps", 2.5, "an integer in [1, 200]"),
        ("nmpc_iterations", True, "an integer in [1, 100]"),
        ("nmpc_step", 0.0, "a positive number <= 1"),
        ("nmpc_step", float("nan"), "a positive number <= 1"),
        ("nmpc_solver", "ipopt", "one of daqp, qpoases, proxqp, osqp"),
        ("nmpc_terminal", -1, "a number in [0, 1e6]"),
        ("nmpc_end_effector", "small", "a positive number"),
        ("nmpc_position", -0.1, "a positive number"),
    ],
)
def test_a_bad_nmpc_value_is_one_line(key, value, rule):
    with pytest.raises(ControllerConfigError) as e:
        parse_controller({"law": "nmpc", key: value})
    msg = str(e.value)
    assert msg.startswith(f"controller.{key} = ") and rule in msg and "\n" not in msg


def test_options_built_in_code_are_checked_the_same_way():
    bad = replace(parse_controller({"law": "nmpc"}), nmpc=NMPCOptions(steps=-3))
    with pytest.raises(ControllerConfigError, match=r"^controller\.nmpc_steps = -3: must be an integer"):
        check_options(bad, 5)


def test_a_step_that_is_not_a_whole_number_of_dt_is_one_line():
    m = load_mission("point-stabilization")
    with pytest.raises(ControllerConfigError, match=r"^controller\.nmpc_step = 0.005: must be a whole multiple of"):
        runtime.simulate(m, controller=_nmpc(m, nmpc=NMPCOptions(step=0.005)), dt=0.002, duration=0.1)


def test_a_mission_file_chooses_the_nmpc_and_export_controller_refuses_it_in_one_line(tmp_path, capsys):
    from qrm_toolchain.cli import main
    from qrm_toolchain.formats.resources import data_path

    text = data_path("missions/point-stabilization.toml").read_text(encoding="utf-8")
    mission = tmp_path / "ps-nmpc.toml"
    mission.write_text(text.replace("observer = true", 'observer = true\nlaw = "nmpc"\nnmpc_position = 0.4'))
    opts = load_mission(mission).controller
    assert (opts.law, opts.nmpc.tolerances.position, opts.nmpc.steps) == ("nmpc", 0.4, 20)
    out = tmp_path / "exported"
    assert main(["export-controller", "--mission", str(mission), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("qrm: error: law = 'nmpc': solves a QP each control period") and "\n" not in err
    assert not out.exists()


def test_the_decoupled_plant_is_refused_in_one_line():
    m = load_mission("point-stabilization")
    with pytest.raises(ControllerConfigError, match=r"^law = 'nmpc': needs plant = 'coupled' \(got 'decoupled'\)$"):
        runtime.simulate(m, controller=_nmpc(m), plant="decoupled", duration=0.1)


def test_a_published_robot_flies_under_the_nmpc():
    """Borinot (its published URDF, models/borinot.toml: the arm's axes about -y, an offset
    mount): point stabilization under the NMPC, every rotor inside its limits, on target."""
    m = load_mission("borinot-point-stabilization")
    r = runtime.simulate(m, controller=_nmpc(m), duration=6.0)
    a = r.arrays
    assert r.metrics["status"] == "completed" and r.metrics["nmpc_failures"] == 0
    assert not a["limits"][:, 0].any()
    e = np.linalg.norm(a["eta_ee"] - a["eta_ee_ref"], axis=1)
    assert e[-1] < 0.02 and e[-1] < 0.05 * e[0]


def test_the_controllers_parameters_are_an_input_of_the_compiled_step():
    """A run whose NMPC has other parameters (a sweep's controller-side draws) builds no code:
    the compiled step takes them as an input, and the prediction uses them."""
    m = load_mission("point-stabilization")
    runtime.simulate(m, controller=_nmpc(m), duration=0.2)
    built = dict(nmpc._FUNCTIONS)
    r = [runtime.simulate(m, controller=_nmpc(m), controller_params={"m0": m0}, duration=1.0) for m0 in (4.5, 5.5)]
    assert nmpc._FUNCTIONS.keys() == built.keys()
    assert all(x.metrics["nmpc_failures"] == 0 for x in r)
    assert not np.allclose(r[0].arrays["tau"], r[1].arrays["tau"])  # the model the NMPC predicts with


def test_a_planned_missions_nmpc_takes_the_plans_states_and_inputs(tmp_path):
    """[reference] kind = "planned": the NMPC's references at its nodes are the plan's knots and
    inputs (the feed-forward), and it tracks the plan."""
    from qrm_toolchain.runtime.planning.output import write_plan
    from qrm_toolchain.runtime.simulation import nmpc_run

    (tmp_path / "short.toml").write_text(SHORT, encoding="utf-8")
    plan = runtime.plan(str(tmp_path / "short.toml"))
    write_plan(plan, tmp_path / "planned", figures=False)
    track = tmp_path / "track.toml"
    track.write_text(TRACK.format(model="paper", joints="[0.0, 0.5]").replace("duration = 10.0", "duration = 3.0"))
    m = load_mission(track)
    XR, UR = nmpc_run.planned_targets(m, np.arange(len(plan.u)) * 0.05)  # the plan's own knots
    np.testing.assert_allclose(XR, plan.x[:-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(UR, plan.u, rtol=0, atol=1e-12)
    r = runtime.simulate(m, controller=_nmpc(m))
    assert r.metrics["status"] == "completed" and r.metrics["nmpc_failures"] == 0
    assert r.metrics["final_ee_error"] < 0.02
