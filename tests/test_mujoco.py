"""The derivation (paper eq. (9): M q'' + C q' + G = tau) against MuJoCo, an
independent rigid-body engine (the MJCF of runtime/export/mjcf.py, tests/mujoco_plant.py), at random states.

Agreement measure, per state and per quantity:
    rel(a, b) = max|a - b| / max|b|      (b: the derivation; max over all entries)
and the test asserts the worst rel over all states is <= 1e-9.  Pitch is sampled in
(-1.4, 1.4) (the ZYX Euler chart is singular at +-pi/2; M is ill-conditioned near
it, which qdd feels), with a few states pinned at the edges pitch = +-1.4.
"""

from __future__ import annotations

import copy
import os
import tomllib
from functools import cache

import lambdified as L
import numpy as np
import pytest
import sympy as sp
from mujoco_plant import MujocoQRM

from qrm_toolchain.derive.pipeline import derive
from qrm_toolchain.formats.model_file import DEFAULT_MODEL, PARAM_NAMES, load, parse, with_parameters

TOL = 1e-9
N_STATES = 1000
MEASURED: dict[str, dict[str, float]] = {}  # printed by -s / in the report


def sample_states(rng: np.random.Generator, n: int):
    """q, qd, tau in our order; pitch in (-1.4, 1.4), the first and last two at +-1.4."""
    q = np.empty((n, 8))
    q[:, 0:3] = rng.uniform(-5.0, 5.0, (n, 3))
    q[:, 3] = rng.uniform(-np.pi, np.pi, n)  # roll
    q[:, 4] = rng.uniform(-1.4, 1.4, n)  # pitch
    q[:, 5] = rng.uniform(-np.pi, np.pi, n)  # yaw
    q[:, 6:8] = rng.uniform(-np.pi, np.pi, (n, 2))
    q[:2, 4], q[-2:, 4] = 1.4, -1.4
    qd = rng.normal(0.0, 2.0, (n, 8))
    tau = rng.normal(0.0, 20.0, (n, 8))
    return q, qd, tau


def rel(a, b) -> float:
    return float(np.abs(np.asarray(a) - b).max() / np.abs(b).max())


class Numeric:
    """The derivation of a Model as numpy callables (as tests/lambdified.py does for
    the default file, which bakes its geometry at derive time)."""

    def __init__(self, model):
        d = derive(model)
        q, qd, p = d.alg.sympy_symbols()

        def fn(arr, *args):
            return sp.lambdify(args, d.alg.to_sympy(arr), modules="numpy", cse=True)

        self._M, self._G = fn(d.lag.M, q, p), fn(d.lag.G, q, p)
        self._C = fn(d.lag.C, q, qd, p)
        self._ee, self._qm = fn(d.kin.eta_ee, q, p), fn(d.kin.eta_qm, q, p)

    def mass_matrix(self, q, p):
        return np.asarray(self._M(q, p), dtype=float)

    def bias(self, q, qd, p):
        return np.asarray(self._C(q, qd, p), dtype=float) @ qd + np.asarray(self._G(q, p), dtype=float).ravel()

    def forward_dynamics(self, q, qd, tau, p):
        return np.linalg.solve(self.mass_matrix(q, p), tau - self.bias(q, qd, p))

    def eta_ee(self, q, p):
        return np.asarray(self._ee(q, p), dtype=float).ravel()

    def eta_qm(self, q, p):
        return np.asarray(self._qm(q, p), dtype=float).ravel()


class DefaultNumeric(Numeric):
    """The default file through tests/lambdified.py itself."""

    def __init__(self):
        pass

    def mass_matrix(self, q, p):
        return L.mass_matrix(q, p)

    def bias(self, q, qd, p):
        return L.bias(q, qd, p)

    def forward_dynamics(self, q, qd, tau, p):
        return L.forward_dynamics(q, qd, tau, p)

    def eta_ee(self, q, p):
        return L.quantity("eta_ee", q, p).ravel()

    def eta_qm(self, q, p):
        return L.quantity("eta_qm", q, p).ravel()


# A non-isotropic, non-diagonal quadrotor and arm (principal moments satisfy the
# triangle inequality), other masses, length and gravity.
OVERRIDE = {
    "m0": 3.7,
    "m1": 1.3,
    "I0xx": 0.11,
    "I0yy": 0.23,
    "I0zz": 0.29,
    "I0xy": 0.013,
    "I0xz": -0.021,
    "I0yz": 0.017,
    "I1xx": 0.0041,
    "I1yy": 0.0057,
    "I1zz": 0.0031,
    "I1xy": 0.0007,
    "I1xz": -0.0004,
    "I1yz": 0.0009,
    "l": 0.7,
    "g": 9.80665,
}


def geometry_variant_text(tilted: bool = False) -> dict:
    """paper.toml with a mount offset and an off-axis link CoM and end effector;
    ``tilted``: also tilted (exactly rational, unit) joint axes, a general chain."""
    data = tomllib.loads(DEFAULT_MODEL.read_text())
    arm = data["arm"]
    arm["mount"] = [0.03, -0.02, -0.05]
    arm["end_effector"] = [0.05, 0.02, -0.5]
    arm["joints"][1]["link"]["com"] = [0.02, -0.01, -0.25]
    if tilted:
        arm["joints"][0]["axis"] = [0.6, 0.0, 0.8]
        arm["joints"][1]["axis"] = [0.0, 0.8, -0.6]
    return data


@cache
def case(name: str):
    """(numeric derivation, parameter vector, MuJoCo plant) of a named variant."""
    if name == "table1":
        model = load()
        return DefaultNumeric(), np.array(model.parameter_vector), MujocoQRM(model)
    if name == "override":
        model = load()
        p = np.array(with_parameters(model, OVERRIDE).parameter_vector)
        return DefaultNumeric(), p, MujocoQRM(model, OVERRIDE)
    if name == "geometry":
        model = parse(geometry_variant_text(), src="geometry-variant")
        p = np.array(with_parameters(model, OVERRIDE).parameter_vector)
        return Numeric(model), p, MujocoQRM(model, OVERRIDE)
    raise KeyError(name)


CASES = ("table1", "override", "geometry")


@pytest.mark.parametrize("name", CASES)
def test_dynamics_agree_with_mujoco(name):
    num, p, plant = case(name)
    rng = np.random.default_rng(20240611 + CASES.index(name))
    worst = {"M": 0.0, "C qd + G": 0.0, "qdd": 0.0}
    for q, qd, tau in zip(*sample_states(rng, N_STATES)):
        worst["M"] = max(worst["M"], rel(plant.mj_mass_matrix(q), num.mass_matrix(q, p)))
        worst["C qd + G"] = max(worst["C qd + G"], rel(plant.mj_bias(q, qd), num.bias(q, qd, p)))
        worst["qdd"] = max(
            worst["qdd"], rel(plant.mj_forward_dynamics(q, qd, tau), num.forward_dynamics(q, qd, tau, p))
        )
    MEASURED[name] = worst
    print(f"\n{name}: max relative error over {N_STATES} states: {worst}")
    assert max(worst.values()) <= TOL, worst


@pytest.mark.parametrize("name", CASES)
def test_kinematics_agree_with_mujoco(name):
    """End effector (Algorithm 1, line 6) and system CoM (eq. (3))."""
    num, p, plant = case(name)
    q, _, _ = sample_states(np.random.default_rng(7), 200)
    for qi in q:
        assert rel(plant.end_effector(qi), num.eta_ee(qi, p)) <= TOL
        assert rel(plant.system_com(qi), num.eta_qm(qi, p)) <= TOL


@pytest.mark.parametrize("param", PARAM_NAMES)
def test_comparison_detects_every_parameter(param):
    """The check has teeth: a 1% error in any one parameter of the MuJoCo side
    (e.g. a mis-ordered fullinertia entry) is far (> 100x) above the tolerance."""
    num, p, _ = case("geometry")
    wrong = dict(zip(PARAM_NAMES, p))
    wrong[param] *= 1.01
    plant = MujocoQRM(parse(geometry_variant_text(), src="geometry-variant"), wrong)
    q, qd, tau = sample_states(np.random.default_rng(3), 5)
    err = max(
        max(rel(plant.mj_mass_matrix(a), num.mass_matrix(a, p)), rel(plant.mj_bias(a, b), num.bias(a, b, p)))
        for a, b in zip(q, qd)
    )
    print(f" {param}: {err:.1e}", end="")
    assert err > 1e2 * TOL, (param, err)


def test_length_scales_the_geometry():
    """l is symbolic and the geometry is in units of l: the derivation evaluated at
    l' equals MuJoCo built from the file with every length scaled by l'/l."""
    data = geometry_variant_text()
    k = OVERRIDE["l"] / data["arm"]["length"]
    scaled = copy.deepcopy(data)
    arm = scaled["arm"]
    arm["length"] *= k
    arm["mount"] = [k * x for x in arm["mount"]]
    arm["end_effector"] = [k * x for x in arm["end_effector"]]
    link = arm["joints"][1]["link"]
    link["com"] = [k * x for x in link["com"]]
    num, p, _ = case("geometry")
    plant = MujocoQRM(parse(scaled, src="scaled"), {n: v for n, v in zip(PARAM_NAMES, p)})
    q, qd, _ = sample_states(np.random.default_rng(11), 50)
    for a, b in zip(q, qd):
        assert rel(plant.mj_bias(a, b), num.bias(a, b, p)) <= TOL
        assert rel(plant.end_effector(a), num.eta_ee(a, p)) <= TOL


def test_plant_step_follows_the_derived_dynamics():
    """One RK4 step of the MuJoCo plant from a state matches an RK4 step of
    q'' = M^-1 (tau - C qd - G) of the derivation (the plant API is usable as such,
    and the query helpers leave the plant's state alone)."""
    num, p, _ = case("override")
    h = 1e-3
    plant = MujocoQRM(load(), OVERRIDE, timestep=h, integrator="RK4")
    q, qd, tau = (x[0] for x in sample_states(np.random.default_rng(5), 1))
    plant.set_state(q, qd)
    plant.mj_forward_dynamics(-q, -qd, -tau)  # queries must not disturb the plant's state
    plant.end_effector(-q)
    q1, qd1 = plant.step(tau)

    def f(x):
        return np.concatenate([x[8:], num.forward_dynamics(x[:8], x[8:], tau, p)])

    x = np.concatenate([q, qd])
    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    x1 = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    assert rel(np.concatenate([q1, qd1]), x1) <= TOL
    assert plant.time == pytest.approx(h)


@pytest.mark.skipif(not os.environ.get("QRM_SLOW"), reason="set QRM_SLOW=1: derives a dense model (~15 s)")
def test_tilted_axes_agree_with_mujoco():
    """A general chain (tilted joint axes): the derivation is ~10x larger, so only
    M, G and the kinematics are compared, at fewer states (opt-in: lambdify of C is slow)."""
    model = parse(geometry_variant_text(tilted=True), src="tilted-variant")
    d = derive(model)
    A = d.alg
    q_, _, p_ = A.sympy_symbols()
    M = sp.lambdify((q_, p_), A.to_sympy(d.lag.M), modules="numpy", cse=True)
    G = sp.lambdify((q_, p_), A.to_sympy(d.lag.G), modules="numpy", cse=True)
    ee = sp.lambdify((q_, p_), A.to_sympy(d.kin.eta_ee), modules="numpy", cse=True)
    p = np.array(with_parameters(model, OVERRIDE).parameter_vector)
    plant = MujocoQRM(model, OVERRIDE)
    q, _, _ = sample_states(np.random.default_rng(13), 200)
    worst = {"M": 0.0, "G": 0.0, "eta_ee": 0.0}
    for a in q:
        worst["M"] = max(worst["M"], rel(plant.mj_mass_matrix(a), np.asarray(M(a, p), dtype=float)))
        worst["G"] = max(worst["G"], rel(plant.mj_bias(a, np.zeros(8)), np.asarray(G(a, p), dtype=float).ravel()))
        worst["eta_ee"] = max(worst["eta_ee"], rel(plant.end_effector(a), np.asarray(ee(a, p), dtype=float).ravel()))
    print(f"\ntilted: max relative error over 200 states: {worst}")
    assert max(worst.values()) <= TOL, worst
