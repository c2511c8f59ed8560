"""Closed-loop simulation: plants agree, observer rate, convergence, accuracy, CLI."""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest

from qrm_toolchain.formats import model_file
from qrm_toolchain.runtime.__main__ import main
from qrm_toolchain.runtime.model.params import resolve_params
from qrm_toolchain.runtime.model.shared import shared_model
from qrm_toolchain.runtime.simulation import driver
from qrm_toolchain.runtime.simulation import loop as cl
from qrm_toolchain.runtime.simulation import mission as missions
from qrm_toolchain.runtime.simulation.run import simulate
from qrm_toolchain.runtime.simulation.state import initial_state

MODEL = shared_model()

PS = missions.load("point-stabilization")


@pytest.fixture(scope="module")
def mission1():
    return simulate("point-stabilization")


def test_coupled_and_decoupled_plants_give_the_same_trajectory():
    """The passive decomposition is exact (READING item 8): the full coupled plant and
    the locked + shape plant driven by the same controller give the same q(t)."""
    kw = dict(duration=1.5, dt=5e-5)
    a = simulate(PS, plant="coupled", **kw)
    b = simulate(PS, plant="decoupled", **kw)
    assert a.metrics["status"] == b.metrics["status"] == "completed"
    assert np.abs(a["q"] - b["q"]).max() <= 1e-8
    assert np.abs(a["tau"] - b["tau"]).max() <= 1e-6


def test_observer_error_decays_at_rate_gamma(mission1):
    """tau_hat - tau_d = e^{-gamma t} (tau_hat(0) - tau_d) when the observer is fed
    the locked force actually applied, u_t R0 e3 (fit of the logarithm)."""
    t = mission1["t"]
    err = np.linalg.norm(mission1["tau_hat"] - mission1["tau_d"], axis=1)
    # Fit while |tau_tilde| (>= 5e-4 N here) dominates the integration error of the
    # state it is computed from (~1e-7 m, x gamma m in S_l): past ~3 s that floor shows.
    sel = (t > 0.2) & (t < 2.0)
    rate = -np.polyfit(t[sel], np.log(err[sel]), 1)[0]
    assert rate == pytest.approx(PS.controller.gains.gamma_l, rel=1e-4)
    assert mission1.metrics["observer_time_to_1pct"] == pytest.approx(np.log(100) / 4.0, abs=2e-3)


def test_mission1_converges(mission1):
    m = mission1.metrics
    assert m["status"] == "completed"
    assert m["final_com_error"] <= 0.05 and m["final_ee_error"] <= 0.05
    assert np.linalg.norm(mission1["eta_ee"][-1] - [5, 6, 1]) <= 0.05


def test_time_varying_disturbance_and_no_observer_hooks():
    """A disturbance callable reaches the plant; observer=False leaves tau_hat = 0."""
    r = simulate(PS, duration=0.2, disturbance=lambda t: np.c_[np.sin(t), 0 * t, 0 * t], observer=False)
    assert np.allclose(r["tau_d"][:, 0], np.sin(r["t"]))
    assert np.all(r["tau_hat"] == 0)


def test_mission_integrator_matches_tight_reference():
    """The mission's integrator and step (etd4, 2 ms) against DOP853 at rtol = atol =
    1e-12 on the same compiled vector field (positions within 1e-6 m, angles within
    1e-6 rad; measured 3.8e-8 rad)."""
    from scipy.integrate import solve_ivp

    T = 0.3
    pp, _, plant_model = resolve_params(None)
    loop = driver.build(MODEL, PS.plant, PS.controller, actuators=plant_model.actuators)
    ref = PS.reference()
    x0 = initial_state(PS, ref.sample([0.0])[0], pp, pp)
    d = np.asarray(PS.disturbance, float)
    sol = solve_ivp(
        lambda t, x: loop.rhs(x, ref.sample([t])[0], d, pp, pp),
        (0, T),
        x0,
        method="DOP853",
        rtol=1e-12,
        atol=1e-12,
        dense_output=True,
    )
    r = simulate(PS, duration=T)
    X = sol.sol(r["t"]).T
    assert np.abs(r["q"][:, :3] - X[:, :3]).max() <= 1e-6
    assert np.abs(r["q"][:, 3:] - X[:, 3:8]).max() <= 1e-6


def _inputs(loop, ref, dist, pp):
    """The compiled loop's inputs for reference rows ref and disturbance rows dist."""
    return driver.LoopInputs(loop.alg1_rows(ref, pp), dist, pp, pp)


def test_compiled_loop_equals_casadi_evaluation():
    pp, _, plant_model = resolve_params(None)
    loop = driver.build(MODEL, PS.plant, PS.controller, actuators=plant_model.actuators)
    n, h = 20, 5e-4  # an RK4 step inside its stability edge
    ref = PS.reference().sample(np.arange(2 * n + 1) * h / 2)
    dist = PS.disturbance_at(np.arange(2 * n + 1) * h / 2)
    x0 = initial_state(PS, ref[0], pp, pp)
    log, xc, done = loop.run(x0, _inputs(loop, ref, dist, pp), h, n)
    dref, dist = loop.alg1_rows(ref, pp), cl.full_dist_rows(MODEL, dist)
    x = ca.DM(x0)
    for k in range(n):
        x, lg = loop.step_function(x, dref[2 * k : 2 * k + 3].ravel(), dist[2 * k : 2 * k + 3].ravel(), h, pp, pp)
        assert np.allclose(np.asarray(lg).ravel(), log[k], rtol=1e-9, atol=1e-9)
    assert np.allclose(np.asarray(x).ravel(), xc, rtol=1e-10, atol=1e-10)


def test_noise_none_equals_zero_noise_exactly():
    a = simulate(PS, duration=0.2)
    b = simulate(PS, duration=0.2, noise=np.zeros(16))
    assert all(np.array_equal(a[k], b[k]) for k in a.arrays)


def test_disturbance_row_forms_and_log_layouts_agree_exactly():
    """The C loop's inputs and outputs in every accepted form give the same bits: a
    constant 1-D disturbance row, (rows, 3) rows (zero noise filled in C), full
    (rows, NDIST) rows; a row-major log or a column-major one (simulate's)."""
    pp, _, plant_model = resolve_params(None)
    loop = driver.build(MODEL, PS.plant, PS.controller, actuators=plant_model.actuators)
    n, h = 300, 5e-4  # > one 128-row block of the strided log
    t = np.arange(2 * n + 1) * h / 2
    ref = PS.reference().sample(t)
    x0 = initial_state(PS, ref[0], pp, pp)
    d = np.asarray(PS.disturbance, float)
    rows3 = np.tile(d, (t.size, 1))
    runs = [
        loop.run(x0, _inputs(loop, ref, dist, pp), h, n)
        for dist in (d, rows3, cl.full_dist_rows(MODEL, rows3), np.r_[d, np.zeros(16)])
    ]
    col = np.empty((loop.nlog, n)).T
    runs.append(loop.run(x0, _inputs(loop, ref, d, pp), h, n, out=col))
    assert runs[-1][0].base is col.base
    for log, x, done in runs[1:]:
        assert done == n and np.array_equal(log, runs[0][0]) and np.array_equal(x, runs[0][1])
    with pytest.raises(ValueError, match=rf"ref/dist must have {2 * n + 1} rows .*got \(\d+, \d+\), \({2 * n}, 3\)"):
        loop.run(x0, _inputs(loop, ref, rows3[:-1], pp), h, n)


def test_cached_rows_follow_the_controller_parameters_and_the_mission_file(tmp_path):
    """The memoized reference / Algorithm-1 rows and mission files never serve stale
    data: other controller parameters, or a rewritten mission file, change the result;
    a repeated run gives the same bits, and the earlier result's arrays are untouched."""
    from qrm_toolchain.runtime.simulation import signals

    a = simulate(PS, duration=0.3)
    keep = {k: np.array(v, copy=True) for k, v in a.arrays.items()}
    b = simulate(PS, duration=0.3, controller_params={"m1": 0.9 * resolve_params(None)[1]["m1"]})
    assert np.abs(a["eta_qm_ref"] - b["eta_qm_ref"]).max() > 1e-4  # Algorithm 1 uses pc
    c = simulate(PS, duration=0.3)
    assert all(np.array_equal(a[k], c[k]) and np.array_equal(a[k], keep[k]) for k in a.arrays)
    signals._ALG1_ROWS.clear()
    signals._REF_ROWS.clear()
    assert all(np.array_equal(a[k], simulate(PS, duration=0.3)[k]) for k in a.arrays)
    src = (missions.MISSION_DIR / "point-stabilization.toml").read_text()
    path = tmp_path / "m.toml"
    path.write_text(src)
    r1 = simulate(str(path), duration=0.1)
    path.write_text(src.replace("end_effector = [5.0, 6.0, 1.0]", "end_effector = [5.0, 6.0, 2.0]"))
    r2 = simulate(str(path), duration=0.1)
    assert np.allclose(r1["eta_ee_ref"][-1], [5, 6, 1]) and np.allclose(r2["eta_ee_ref"][-1], [5, 6, 2])


def test_noise_reaches_the_controller_not_the_plant_law():
    """With noise, the controller's output equals its noise-free output at the shifted
    (measured) state, while the plant integrates the true state: q' = true qd and
    qd' = forward dynamics of the true state under that controller output."""
    pp, _, plant_model = resolve_params(None)
    loop = driver.build(MODEL, PS.plant, PS.controller, actuators=plant_model.actuators)
    ref = PS.reference().sample([0.0, 0.0, 0.0])
    x = initial_state(PS, ref[0], pp, pp) + np.r_[np.zeros(8), 0.1 * np.ones(8), np.zeros(3)]
    noise = np.random.default_rng(1).normal(0, 0.05, 16)
    d = np.r_[PS.disturbance, noise]
    dref = loop.alg1_rows(ref, pp).ravel()
    _, log_noisy = loop.step_function(x, dref, np.tile(d, 3), PS.dt, pp, pp)
    shifted = x + np.r_[noise, np.zeros(3)]
    _, log_shift = loop.step_function(shifted, dref, np.tile(cl.full_dist_rows(MODEL, d[:3])[0], 3), PS.dt, pp, pp)
    tau = cl.split_log(np.asarray(log_noisy).T, MODEL)["tau"][0]
    assert np.allclose(tau, cl.split_log(np.asarray(log_shift).T, MODEL)["tau"][0], rtol=1e-12, atol=1e-9)
    xdot = loop.rhs(x, ref[0], d, pp, pp)
    assert np.array_equal(xdot[0:8], x[8:16])
    tau_total = tau + np.r_[PS.disturbance, np.zeros(5)]
    qdd = np.asarray(MODEL.functions["forward_dynamics"](x[0:8], x[8:16], tau_total, pp)).ravel()
    assert np.allclose(xdot[8:16], qdd, rtol=1e-9, atol=1e-9)
    assert np.abs(xdot - loop.rhs(x, ref[0], d[:3], pp, pp)).max() > 1e-3  # noise matters


def test_fast_path_agrees_with_the_reference_loop():
    """etd4 at dt = 2 ms (mission 1's speed configuration) against RK4 at 0.25 ms over 1 s:
    CoM and end effector within 1e-6 m (with the fine start-up; without it 5e-5 rad)."""
    fast = simulate(PS, duration=1.0, dt=2e-3, method="etd4")
    ref = simulate(PS, duration=1.0, dt=2.5e-4, method="rk4")
    for k in ("eta_qm", "eta_ee"):
        assert np.abs(fast[k] - ref[k][::8]).max() <= 1e-6
    assert np.abs(fast["q"][:, 3:] - ref["q"][::8, 3:]).max() <= 1e-6


REQUIRED = (
    "t",
    "q",
    "qd",
    "eta_qm",
    "eta_qm_ref",
    "eta_ee",
    "eta_ee_ref",
    "zeta_ref",
    "tau",
    "thrust",
    "tau_hat",
    "tau_d",
    "params",
)


def test_cli_writes_files_with_keys(tmp_path, capsys):
    assert main(["simulate", "pick-and-place", "--out", str(tmp_path), "--duration", "0.4"]) == 0
    with np.load(tmp_path / "pick-and-place.npz") as f:
        assert set(REQUIRED) <= set(f.files)
        assert f["tau"].shape[1] == 8 and f["tau_d"].shape[1] == 3
        assert np.allclose(np.diff(f["t"]), PS.dt)  # every integration step is logged
        assert json.loads(str(f["params"]))["m0"] == 5.0
    m = json.loads((tmp_path / "pick-and-place.json").read_text())
    for k in (
        "settling_time_attitude",
        "settling_time_joints",
        "final_com_error",
        "final_ee_error",
        "observer_time_to_1pct",
        "peak_thrust",
        "peak_body_torque",
        "wall_time_s",
    ):
        assert k in m
    pngs = sorted(p.name for p in (tmp_path / "figures").glob("*.png"))
    assert len(pngs) >= 8 and all((tmp_path / "figures" / p).stat().st_size > 10_000 for p in pngs)
    (tmp_path / "figures" / pngs[0]).unlink()
    assert main(["figures", str(tmp_path)]) == 0
    assert (tmp_path / "figures" / pngs[0]).exists()


def test_cli_reports_a_joint_over_its_velocity_limit(tmp_path, capsys):
    """--params with [arm.joints.limits]: theta1 (0.72 rad/s in the first 0.3 s) over 0.5 rad/s
    is a line of the summary and a metric; the run still completes (the limit is observed)."""
    model = tmp_path / "limited.toml"
    model.write_text(
        model_file.DEFAULT_MODEL.read_text().replace(
            "axis = [0.0, 0.0, 1.0]", "axis = [0.0, 0.0, 1.0]\n[arm.joints.limits]\nvelocity = 0.5", 1
        )
    )
    out = tmp_path / "out"
    assert (
        main(
            [
                "simulate",
                "point-stabilization",
                "--out",
                str(out),
                "--duration",
                "0.3",
                "--no-figures",
                "--params",
                str(model),
            ]
        )
        == 0
    )
    printed = [ln for ln in capsys.readouterr().out.splitlines() if "joint limits:" in ln]
    assert len(printed) == 1 and "theta1 exceeded its velocity limit 0.5 rad/s" in printed[0]
    m = json.loads((out / "point-stabilization.json").read_text())
    assert m["joint_limit_violations"] == [printed[0].split("joint limits: ", 1)[1]]
    assert m["joint_velocity_excess"]["theta1"] > 0.1 and m["joint_torque_limits"] == {"theta1": 10.0, "theta2": 10.0}


@pytest.mark.parametrize(
    "argv, needles",
    [
        (["simulate", "no-such-mission", "--out", "OUT"], ["'no-such-mission'", "unknown mission"]),
        (["simulate", "point-stabilization", "--out", "OUT", "--dt", "-1"], ["--dt", "'-1'", "positive"]),
        (["simulate", "point-stabilization", "--out", "OUT", "--dt", "0.003"], ["--dt", "0.003", "0.002"]),
        (["simulate", "point-stabilization", "--out", "OUT", "--method", "rk4"], ["--dt", "0.002", "0.0008", "rk4"]),
        (
            ["simulate", "point-stabilization", "--out", "OUT", "--params", "/nonexistent.toml"],
            ["--params", "'/nonexistent.toml'", "no such model file"],
        ),
        (["simulate", "point-stabilization"], ["--out", "required"]),
        (["figures", "/nonexistent-dir"], ["dir", "'/nonexistent-dir'"]),
    ],
)
def test_bad_cli_input_exits_2_with_one_line(argv, needles, capsys, tmp_path):
    out = tmp_path / "out"
    try:
        code = main([str(out) if a == "OUT" else a for a in argv])
    except SystemExit as e:
        code = e.code
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for n in needles:
        assert n in err, (n, err)
    assert list(tmp_path.iterdir()) == []  # nothing written, not even --out


def test_loading_the_compiled_loop_keeps_subnormals(mission1):
    """The loop is compiled with -ffast-math; linking with it would flush subnormals to
    zero in the whole process (crtfastmath.o) and silently change numpy's arithmetic."""
    assert mission1 is not None  # the fixture has loaded the library
    tiny = np.array([np.finfo(float).tiny])
    assert (tiny / 4.0)[0] != 0.0


def test_logged_attitude_reference_derivatives_match_numerical_derivatives():
    """zeta_ref' and zeta_ref'' (logged) against np.gradient of zeta_ref and zeta_ref'.
    Roll/pitch references come from u_ct, differentiated along the controller's model
    with tau_d replaced by tau_hat, so they differ from the true time derivatives by a
    term proportional to the observer error: measured |gradient - logged| <= 0.059 and
    0.053 x |tau_hat - tau_d| (1/N) over t in [0.25, 3] s (np.gradient's own error
    ~ dt^2 |zeta_ref'''| / 6 < 2e-7).  Start-up (t < 0.25 s) excluded: there zeta_ref''
    jumps (|zeta_ref''| up to 4.6 rad/s^2)."""
    r = simulate(PS, duration=3.0)
    t = r["t"]
    zr, zr1, zr2 = r["zeta_ref"], r["zeta_ref_dot"], r["zeta_ref_ddot"]
    obs = np.linalg.norm(r["tau_hat"] - r["tau_d"], axis=1)
    sel = (t >= 0.25) & (t < t[-1] - 1e-3)  # last point: one-sided difference
    e1 = np.abs(np.gradient(zr, t, axis=0) - zr1).max(axis=1)[sel]
    e2 = np.abs(np.gradient(zr1, t, axis=0) - zr2).max(axis=1)[sel]
    assert np.abs(zr1[sel, :2]).max() > 0.05 and np.abs(zr2[sel, :2]).max() > 0.05  # not trivial
    assert np.all(e1 <= 0.1 * obs[sel] + 1e-6), (e1 / obs[sel]).max()
    assert np.all(e2 <= 0.1 * obs[sel] + 1e-6), (e2 / obs[sel]).max()
    late = t[sel] >= 2.5  # observer converged: |tau_tilde| < 8e-5 N
    assert e1[late].max() <= 1e-5 and e2[late].max() <= 1e-5


def test_settling_time_and_observer_convergence_rate_on_synthetic_series():
    from qrm_toolchain.runtime.simulation.metrics import last_time_outside, observer_convergence_rate

    t = np.arange(1001) * 0.01  # 0..10 s
    # An exact exponential: the fitted rate is its rate.
    assert observer_convergence_rate(t, 3.0 * np.exp(-4.0 * t)) == pytest.approx(4.0, rel=1e-9)
    assert observer_convergence_rate(t, 0.7 * np.exp(-1.5 * t)) == pytest.approx(1.5, rel=1e-9)
    assert np.isnan(observer_convergence_rate(t[:5], np.exp(-t[:5])))  # too few points
    # Outside the band on samples 400..649 only: settled at the first sample back inside.
    err = np.zeros_like(t)
    err[400:650] = 0.2
    assert last_time_outside(t, err, 0.1) == t[650]
    assert last_time_outside(t, -err, 0.1) == t[650]  # |err|
    assert last_time_outside(t, np.c_[0 * t, err], 0.1) == t[650]  # any column
    assert last_time_outside(t, err, 0.3) == 0.0  # never outside
    # exp(-t) leaves the band 0.05 for good at ln 20: within one sample after it.
    ts = last_time_outside(t, np.exp(-t), 0.05)
    assert np.log(20.0) <= ts < np.log(20.0) + 0.01
    err[-1] = 1.0  # outside at the end
    assert last_time_outside(t, err, 0.1) == t[-1]
