"""runtime.plan and qrm plan (issue 24, part 1): a short mission's plan checked from the
returned trajectory alone -- the planned inputs re-integrated by a plain RK4 on the
generated forward dynamics (numpy, through runtime.control.trim's input map, not the OCP's
graph), the waypoints by the end-effector kernel, the rotor and torque limits --; an
unreachable waypoint and a bad weight each one line, nothing written."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from plan_fixtures import SHORT, TRACK

from qrm_toolchain import runtime
from qrm_toolchain.runtime.control import trim
from qrm_toolchain.runtime.model.params import load_model_file
from qrm_toolchain.runtime.planning.options import InfeasiblePlan, PlanError
from qrm_toolchain.runtime.planning.output import read_plan, write_plan

TOL = 1e-6


def _mission(tmp_path: Path, text: str = SHORT, name: str = "short.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def short(tmp_path_factory):
    path = _mission(tmp_path_factory.mktemp("plan"))
    return path, runtime.plan(path)


def _rk4(model, actuators, x, u, h):
    def f(x):
        q, qd = x[: model.nq], x[model.nq :]
        tau = trim.input_map(model, actuators, q, u)[0]
        return np.concatenate([qd, np.asarray(model.forward_dynamics(q, qd, tau), dtype=float).ravel()])

    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_plan_converges_and_its_inputs_reproduce_its_states(short):
    _, p = short
    assert p.report()["converged"] and p.max_violation <= TOL
    model = runtime.load_model("paper", backend="casadi")
    actuators = load_model_file(model.model_file).actuators
    h = p.t[1] - p.t[0]
    x = p.x[0].copy()
    worst = 0.0
    for k in range(p.u.shape[0]):  # multiple shooting: each interval from the planned knot
        worst = max(worst, float(np.abs(_rk4(model, actuators, p.x[k], p.u[k], h) - p.x[k + 1]).max()))
        x = _rk4(model, actuators, x, p.u[k], h)  # and the whole horizon from the start alone
    assert worst <= TOL
    assert np.abs(x - p.x[-1]).max() <= 1e-4  # open-loop drift over 60 steps of an unstable plant
    assert np.abs(p.x[-1][model.nq :]).max() <= TOL  # at rest at the end


def test_plan_hits_its_waypoints_and_respects_the_limits(short):
    _, p = short
    model = runtime.load_model("paper", backend="casadi")
    act = load_model_file(model.model_file).actuators
    for tk, target in zip(p.waypoint_times, p.waypoints, strict=True):
        k = int(np.argmin(np.abs(p.t - tk)))
        ee = np.asarray(model.end_effector(p.x[k][: model.nq]), dtype=float).ravel()
        assert np.abs(ee - target).max() <= TOL
    speed = np.sqrt(np.maximum(p.u[:, :4], 0.0) / act.thrust_coefficient)
    assert p.u[:, :4].min() >= -TOL and speed.max() <= act.max_rotor_speed * (1 + TOL)
    assert np.abs(p.u[:, 4:]).max() <= act.max_joint_torque + TOL
    # the start: the mission's initial CoM and attitude, at rest
    com = np.asarray(model.system_com(p.x[0][: model.nq]), dtype=float).ravel()
    assert np.abs(com - [0.0, 0.0, 1.0]).max() <= 1e-9 and p.x[0][5] == pytest.approx(0.2)


def test_plan_files_round_trip_and_name_the_model(short, tmp_path):
    _, p = short
    paths = write_plan(p, tmp_path / "out")
    assert {q.name for q in paths} == {"plan.npz", "plan.json", "plan-path.png", "plan-rotors.png", "plan-joints.png"}
    assert (tmp_path / "out" / "plan.manifest.json").is_file()
    arrays, report = read_plan(tmp_path / "out")
    assert np.array_equal(arrays["x"], p.x) and np.array_equal(arrays["u"], p.u)
    layout = json.loads((Path(runtime.load_model("paper").directory) / "layout.json").read_text())
    assert report["model_sha256"] == layout["model_sha256"] and report["weights"]["effort"] == 1.0


def _qrm(*args):
    return subprocess.run([sys.executable, "-m", "qrm_toolchain", *map(str, args)], capture_output=True, text=True)


def test_unreachable_waypoint_is_one_line_exit_1_nothing_written(tmp_path):
    far = SHORT.replace("[0.5, 0.5, 1.2]]", "[60.0, 0.5, 1.2]]").replace(
        "step = 0.05", "step = 0.1\nmax_iterations = 40"
    )
    path = _mission(tmp_path, far)
    with pytest.raises(InfeasiblePlan, match=r"infeasible plan: .* at t = [0-9.]+ s"):
        runtime.plan(path)
    r = _qrm("plan", path, "--out", tmp_path / "out")
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "infeasible plan" in lines[0] and " at t = " in lines[0]
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.mark.parametrize(
    ("table", "field"),
    [
        ("effort = -1.0", "plan.effort"),
        ("smoothness = 'x'", "plan.smoothness"),
        ("solver = 'snopt'", "plan.solver"),
        ("step = 0.07", "plan.step"),
        ("weight = 1.0", "plan.weight"),
    ],
)
def test_bad_plan_option_is_one_line_naming_the_field(tmp_path, table, field):
    path = _mission(tmp_path, SHORT.replace("step = 0.05", table))
    with pytest.raises(PlanError) as e:
        runtime.plan(path)
    assert field in str(e.value) and "\n" not in str(e.value)


def test_bad_weight_on_the_command_line_is_exit_2(tmp_path):
    r = _qrm("plan", _mission(tmp_path), "--out", tmp_path / "out", "--velocity", "-2")
    assert r.returncode == 2 and "plan.velocity = -2.0: must be >= 0" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


SLOW = (
    SHORT.replace("duration = 3.0", "duration = 8.0")
    .replace("times = [1.5, 3.0]", "times = [4.0, 8.0]")
    .replace("attitude = [0.0, 0.0, 0.2]", "attitude = [0.0, 0.0, 0.0]")
    .replace("step = 0.05", "step = 0.1")
)


def test_a_planned_mission_is_tracked_by_ndobc(tmp_path):
    write_plan(runtime.plan(_mission(tmp_path, SLOW, "slow.toml")), tmp_path / "planned", figures=False)
    path = _mission(tmp_path, TRACK.format(model="paper", joints="[0.0, 0.5]"), "track.toml")
    r = runtime.simulate(path)
    # measured 0.038 m at 10 s (2 s after the plan ends; 0.004 m at 16 s); the waypoints hit by the plan
    assert r.metrics["final_ee_error"] <= 0.06, r.metrics["final_ee_error"]
    ref = np.asarray(r.arrays["eta_ee_ref"])
    t = np.asarray(r.arrays["t"])
    assert np.abs(ref[np.searchsorted(t, 4.0)] - [0.5, 0.0, 1.0]).max() <= 5e-3  # the spline through the plan


def test_a_plan_for_another_model_is_refused(tmp_path, short):
    _, p = short
    write_plan(p, tmp_path / "planned", figures=False)
    text = TRACK.format(model="three_joint", joints="[0.0, 0.5, 0.0]")
    with pytest.raises(runtime.MissionError, match=r"reference\.plan = 'planned': planned for another model"):
        runtime.simulate(_mission(tmp_path, text, "track.toml"))


# --------------------------------------------------------------------------- compiled derivatives
def _transcription(path):
    from qrm_toolchain.runtime.planning import ocp
    from qrm_toolchain.runtime.planning.options import plan_options
    from qrm_toolchain.runtime.planning.plan import _Problem
    from qrm_toolchain.runtime.simulation.mission import load

    m = load(path)
    pr = _Problem.of(m, plan_options(m.data.get("plan"), src=m.source))
    o = pr.opts
    costs = ocp.Costs(o.effort, o.smoothness, o.velocity)
    return pr, ocp.transcribe(pr.model, pr.actuators, pr.p, pr.limits, pr.horizon, costs)


def test_assembled_jacobian_and_hessian_are_casadis(short):
    """The constraint Jacobian and the Lagrangian's Hessian IPOPT gets, assembled from the
    compiled interval kernels (second-order adjoints through RK4), against CasADi's own
    derivatives of the same transcription at a point off the solution (every entry)."""
    import casadi as ca

    from qrm_toolchain.runtime.planning import assembly, kernels

    path, _ = short
    pr, tr = _transcription(path)
    k = kernels.compiled(pr.model, pr.actuators, pr.p)
    assert k.library is not None and k.library.is_file()  # compiled, in the cache
    _, opts = assembly.ipopt_functions(tr, k, pr.model.nq)
    ref = ca.nlpsol("ref", "ipopt", tr.nlp, {"print_time": False, "ipopt.print_level": 0})
    rng = np.random.default_rng(7)
    w = (
        rng.normal(size=tr.lbw.size) * 0.3
        + np.tile(np.r_[np.zeros(tr.nx), pr.u_trim], tr.horizon.steps + 1)[: tr.lbw.size]
    )
    pv = np.concatenate([pr.x0, pr.targets.ravel(), pr.u_trim])
    lam_f, lam_g = 0.7, rng.normal(size=len(tr.rows))
    g0, J0 = ref.get_function("nlp_jac_g")(w, pv)
    g1, J1 = opts["jac_g"](w, pv)
    assert np.abs(np.asarray(g0) - np.asarray(g1)).max() <= 1e-12
    J0, J1 = np.asarray(ca.densify(J0)), np.asarray(ca.densify(J1))
    assert np.abs(J0 - J1).max() <= 1e-12 * max(1.0, np.abs(J0).max())
    H0 = np.asarray(ca.densify(ref.get_function("nlp_hess_l")(w, pv, lam_f, lam_g)))
    H1 = np.asarray(ca.densify(opts["hess_lag"](w, pv, lam_f, lam_g)))
    assert np.abs(H0).max() > 1.0 and np.abs(H0 - H1).max() <= 1e-11 * np.abs(H0).max()


def test_compiled_and_casadi_derivatives_give_the_same_plan(short):
    path, p = short
    q = runtime.plan(path, derivatives="casadi")
    assert q.status == p.status and abs(q.iterations - p.iterations) <= 1
    assert (p.report()["derivatives"], q.report()["derivatives"]) == ("compiled", "casadi")
    assert np.abs(q.x - p.x).max() <= 1e-8 and np.abs(q.u - p.u).max() <= 1e-8
    with pytest.raises(PlanError, match=r"derivatives = 'jit': must be one of compiled, casadi"):
        runtime.plan(path, derivatives="jit")


def test_a_warm_cache_needs_no_compiler(short):
    """The kernels of a plan already made load from the compile cache in a new process with
    no C compiler at all (CC names none): nothing is compiled twice."""
    path, _ = short
    code = (
        "import sys; from qrm_toolchain.runtime.planning import kernels\n"
        "from qrm_toolchain.runtime.planning.options import plan_options\n"
        "from qrm_toolchain.runtime.planning.plan import _Problem\n"
        "from qrm_toolchain.runtime.simulation.mission import load\n"
        f"m = load({str(path)!r}); pr = _Problem.of(m, plan_options(m.data.get('plan')))\n"
        "k = kernels.compiled(pr.model, pr.actuators, pr.p)\n"
        "print(k.library)\n"
    )
    env = {**__import__("os").environ, "CC": "/nonexistent/cc"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().endswith("lib.so") and "plan_kernels_" in r.stdout


def test_without_a_compiler_the_kernels_run_in_casadis_evaluator(short, tmp_path):
    """No C compiler and an empty cache: the same kernels, evaluated by CasADi, the same plan."""
    path, p = short
    cache = tmp_path / "cache"
    cache.mkdir(mode=0o700)
    code = (
        "import sys, numpy as np; from qrm_toolchain import runtime\n"
        f"p = runtime.plan({str(path)!r}); np.save(sys.argv[1], p.x); print(p.report()['derivatives'])\n"
    )
    env = {**__import__("os").environ, "CC": "/nonexistent/cc", "QRM_CACHE_DIR": str(cache)}
    r = subprocess.run([sys.executable, "-c", code, tmp_path / "x.npy"], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "evaluator"
    assert np.abs(np.load(tmp_path / "x.npy") - p.x).max() <= 1e-8
