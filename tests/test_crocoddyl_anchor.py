"""The NMPC's Crocoddyl anchor (bench/crocoddyl_spec.py, bench/crocoddyl_ocp.py) is the same system
as the generated model, checked from outside the anchor.

* In this venv (Pinocchio, no Crocoddyl): the anchor's FreeFlyer model, its thruster geometry
  and its coordinate maps give, through Pinocchio's ``aba``, our generated x' = [qd;
  forward_dynamics(q, qd, tau(q, u))] and end-effector position on random states of several
  example models (a mount offset, axes about -y, six joints), relative 1e-10.
* The maps are inverse to each other and the quaternion is Pinocchio's.
* A bad spec field is one line naming it.
* With the anchor's own venv (bench/crocoddyl_env.sh; skipped without it): crocoddyl_ocp.py
  --check-only on a spec written here from the generated model passes its CHECK_TOL.
"""

from __future__ import annotations

import importlib.util
import json
import math
import subprocess
import tomllib
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from qrm_toolchain.formats.model_file import load
from qrm_toolchain.runtime import load_model
from qrm_toolchain.runtime.control.trim import thrust_map
from qrm_toolchain.runtime.planning.ocp import ee_function, input_force, rk4_step

ROOT = Path(__file__).resolve().parent.parent
ANCHOR_PYTHON = ROOT / "build" / "crocoddyl-venv" / "bin" / "python"
MODELS = ("paper", "borinot", "six_joint")
TOL = 1e-10
STATES = 5


def _spec_module():
    spec = importlib.util.spec_from_file_location("crocoddyl_spec", ROOT / "bench" / "crocoddyl_spec.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


cs = _spec_module()


def _ours(name):
    """(our generated model, its parameters, actuators, x'(x, u) and ee(q) as CasADi functions)."""
    model = load_model(name, backend="casadi")
    act = load(ROOT / "models" / f"{name}.toml").actuators
    p = ca.DM(np.asarray(model.params, float))
    x, u = ca.SX.sym("x", 2 * model.nq), ca.SX.sym("u", 4 + model.n_joints)
    q, qd = x[: model.nq], x[model.nq :]
    fd = model.functions["forward_dynamics"]
    xdot = ca.Function("xdot", [x, u], [ca.vertcat(qd, fd(q, qd, input_force(model, act, q, u), p))])
    return model, act, xdot, ee_function(model, np.asarray(model.params, float))


def _states(n_joints, seed):
    rng = np.random.default_rng(seed)
    for _ in range(STATES):
        q = np.r_[rng.normal(0, 1, 3), rng.uniform(-3, 3), rng.uniform(-1.3, 1.3), rng.uniform(-3, 3)]
        q = np.r_[q, rng.uniform(-2, 2, n_joints)]
        yield np.r_[q, rng.normal(0, 1.5, q.size)], np.r_[rng.uniform(5, 20, 4), rng.normal(0, 1, n_joints)]


@pytest.mark.parametrize("name", MODELS)
def test_anchor_model_is_the_generated_model(name):
    model, act, xdot, ee = _ours(name)
    mf = tomllib.loads((ROOT / "models" / f"{name}.toml").read_text())
    pm, fid = cs.pinocchio_model(pin, mf)
    data = pm.createData()
    geometry = cs.thruster_geometry(thrust_map(act))
    for k, (x, u) in enumerate(_states(model.n_joints, seed=len(name))):
        xp = cs.to_pin(x)
        tau = np.r_[cs.body_wrench(geometry, u[:4]), u[4:]]
        a = pin.aba(pm, data, xp[: pm.nq], xp[pm.nq :], tau)
        theirs = np.r_[x[model.nq :], cs.accel_ours(x, a)]
        ours = np.asarray(xdot(x, u)).ravel()
        assert np.abs(theirs - ours).max() <= TOL * np.abs(ours).max(), (name, k, theirs - ours)
        pin.framesForwardKinematics(pm, data, xp[: pm.nq])
        assert np.abs(data.oMf[fid].translation - np.asarray(ee(x[: model.nq])).ravel()).max() <= TOL, (name, k)


def test_coordinate_maps_are_inverse_and_the_quaternion_is_pinocchios():
    for x, _ in _states(2, seed=7):
        xp = cs.to_pin(x)
        assert np.abs(cs.from_pin(xp, x[3:6]) - x).max() <= 1e-12
        R = cs.rotation_zyx(x[3:6])
        assert np.abs(pin.Quaternion(R).toRotationMatrix() - cs.quaternion_matrix(xp[3:7])).max() <= 1e-14
        assert np.abs(pin.rpy.rpyToMatrix(x[3:6]) - R).max() <= 1e-14  # Pinocchio's rpy is our ZYX
        # T(Phi) maps Euler rates to the body angular velocity: R^T dR/dt = [omega]x
        phid = x[11:14]
        Rdot = np.imag(cs.rotation_zyx(x[3:6] + 1j * 1e-30 * phid)) / 1e-30
        W = R.T @ Rdot
        assert np.abs(np.array([W[2, 1], W[0, 2], W[1, 0]]) - cs.omega_map(x[3:6]) @ phid).max() <= 1e-13


def col(v) -> list:
    return np.asarray(v).ravel().tolist()


def _spec(name="paper", steps=3, h=0.05):
    """A small bench OCP spec of the generated model (the schema of docs/nmpc-anchor.md)."""
    model, act, xdot, ee = _ours(name)
    F = rk4_step(model, act, np.asarray(model.params, float), h)
    nq, nu = model.nq, 4 + model.n_joints
    x0 = np.r_[0, 0, 1, math.pi / 10, math.pi / 11, 0, [0.3] * model.n_joints, np.zeros(nq)]
    xbar, ubar = np.r_[0.5, 0.5, 1.5, np.zeros(2 * nq - 3)], np.r_[[14.715] * 4, np.zeros(model.n_joints)]
    xc = np.r_[0.1, -0.2, 1.1, 0.2, -0.1, 0.3, [0.5] * model.n_joints, np.linspace(-0.5, 1.0, nq)]
    uc = np.r_[14.0, 15.0, 13.5, 16.0, [0.5] * model.n_joints]
    return {
        "model": name,
        "horizon": {"steps": steps, "step": h, "integrator": "rk4"},
        "x0": x0.tolist(),
        "state_reference": xbar.tolist(),
        "input_reference": ubar.tolist(),
        "ee_reference": col(ee(xbar[:nq])),
        "weights": {
            "ee": [400.0] * 3,
            "state": [1.0] * 2 * nq,
            "input": [0.02] * nu,
            "terminal_ee": [4000.0] * 3,
            "terminal_state": [10.0] * 2 * nq,
        },  # fmt: skip
        "bounds": {"u_lower": [0.0] * 4 + [-10.0] * model.n_joints, "u_upper": [40.0] * 4 + [10.0] * model.n_joints},
        "thrust_map": thrust_map(act).tolist(),
        "initial_guess": {"X": [x0.tolist() for _ in range(steps + 1)], "U": [ubar.tolist() for _ in range(steps)]},
        "check": {
            "x": xc.tolist(),
            "u": uc.tolist(),
            "xdot": col(xdot(xc, uc)),
            "rk4": col(F(xc, uc)),
            "ee": col(ee(xc[:nq])),
        },  # fmt: skip
    }


def test_a_bad_spec_field_is_one_line_naming_it():
    spec = _spec()
    mf = tomllib.loads((ROOT / "models" / "paper.toml").read_text())
    cs.validate_spec(spec, mf)
    spec["weights"]["input"] = spec["weights"]["input"][:-1]
    with pytest.raises(SystemExit, match=r"spec field 'weights.input': .*must be 6 finite numbers"):
        cs.validate_spec(spec, mf)
    spec = _spec()
    spec["initial_guess"]["X"][2][5] = float("nan")
    with pytest.raises(SystemExit, match=r"spec field 'initial_guess.X\[2\]'"):
        cs.validate_spec(spec, mf)


@pytest.mark.skipif(not ANCHOR_PYTHON.exists(), reason="no Crocoddyl venv (bash bench/crocoddyl_env.sh)")
@pytest.mark.parametrize("name", ("paper", "borinot"))
def test_crocoddyl_reproduces_the_spec_check(tmp_path, name):
    path = tmp_path / "spec.json"
    path.write_text(json.dumps(_spec(name)))
    r = subprocess.run(
        [str(ANCHOR_PYTHON), str(ROOT / "bench" / "crocoddyl_ocp.py"), str(path), "--check-only"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    eq = json.loads(r.stdout)
    assert eq["xdot_max_rel_error"] <= TOL and eq["rk4_our_coordinates_max_abs_error"] <= TOL
    # the Lie-group RK4 differs by the coordinates' integration only: O(h^5), far above rounding
    assert 1e-12 < eq["rk4_crocoddyl_lie_group_max_abs_difference"] < 1e-3
