"""The generated derivatives of the dynamics (issue 23) checked from outside, on every example model.

The kernels: ``forward_dynamics_derivatives(q, qd, tau) -> (dqdd_dq, dqdd_dqd, Minv, qdd)``,
``inverse_dynamics(q, qd, qdd) -> tau`` (M qdd + C qd + G, eq. (1)) and
``inverse_dynamics_derivatives(q, qd, qdd) -> (dtau_dq, dtau_dqd)``.  Three references that
share nothing with the derivation but the model file:

* Pinocchio (``computeABADerivatives``, ``computeRNEADerivatives``, ``rnea``, ``computeMinverse``)
  on a model built here from the model file with the conventions of runtime/export/mjcf.py
  (those of bench/run.py): the base as prismatic x, y, z then revolute z, y, x (R0 = Rz Ry Rx)
  with the quadrotor (m0, I0) on the last, then each arm joint a RevoluteUnaligned about its
  axis at its origin (joint 0: the mount), its link's mass, CoM and inertia about the CoM on
  it.  Its coordinates are ours with roll and yaw swapped (``perm``, an involution), its
  velocities our Euler rates and its generalized forces our Euler-coordinate forces, so every
  vector maps by q_pin = q[P] and every derivative by D_ours = D_pin[P][:, P], one to one.
  (Pinocchio's derivatives on a SphericalZYX or Universal joint are not the partial
  derivatives in those coordinates -- bench/derivatives.py measures it -- so only 1-dof
  joints are used.)  Agreement: Frobenius-relative |ours - theirs|_F / |theirs|_F <= 1e-9.
* Central differences of the generated ``forward_dynamics`` (the kernel that bench/ and
  test_real_robots check against Pinocchio and MuJoCo).  In q: O(h^2) truncation + O(eps / h)
  rounding, so FD_TOL_Q below, not 1e-9.  qdd is affine in tau and quadratic in qd
  (qdd = M^-1 (tau - C(q, qd) qd - G), eq. (1)), so their central differences have no
  truncation error at any step: a unit step leaves rounding alone (FD_TOL_V).
* The identities between the kernels: at qdd = FD(q, qd, tau), dqdd/dq = -M^-1 dtau/dq and
  dqdd/dqd = -M^-1 dtau/dqd (differentiate M(q) FD + h(q, qd) = tau), and M^-1 M = I.

States: attitude away from the Euler chart's singularity (|pitch| <= 1.3), arm joints far from
zero (|theta| in [0.5, 3]), non-trivial qd and tau.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from qrm_toolchain.formats.model_file import load, with_parameters
from qrm_toolchain.runtime import load_model
from qrm_toolchain.runtime.export.mjcf import perm

ROOT = Path(__file__).resolve().parent.parent
MODELS = sorted(f.stem for f in (ROOT / "models").glob("*.toml"))
TOL = 1e-9  # Frobenius-relative, against Pinocchio and between the kernels
# Central differences in q: truncation h^2 |f'''| / 6 against rounding ~eps |f| / h.  Measured
# over these states and all models (exact derivatives as the reference), Frobenius-relative:
# h = 1e-5: 2e-9..2e-8, 3e-6: 1e-10..1.1e-9, 1e-6: 3e-10..2e-9 (rounding takes over) -- the
# trigonometry of the attitude and the arm makes f''' large, so the step is 3e-6 rad (m for
# x, y, z, on which nothing depends) and FD_TOL_Q a decade and more above the worst measured,
# still far below any real mistake (a wrong entry is O(1) relative).  In qd and tau: exact up
# to rounding (measured <= 3.4e-13 with the unit step).
FD_STEP_Q, FD_TOL_Q = 3e-6, 2e-8
FD_STEP_V, FD_TOL_V = 1.0, 1e-10
STATES = 4
# prismatic x, y, z, revolute z, y, x: R0 = Rz(yaw) Ry(pitch) Rx(roll), Pinocchio's q = our q[perm]
BASE = (pin.JointModelPX, pin.JointModelPY, pin.JointModelPZ, pin.JointModelRZ, pin.JointModelRY, pin.JointModelRX)
FDD, ID, IDD = "forward_dynamics_derivatives", "inverse_dynamics", "inverse_dynamics_derivatives"


def rel(ours, theirs) -> float:
    """Frobenius-relative difference."""
    return float(np.linalg.norm(np.asarray(ours) - theirs) / max(np.linalg.norm(theirs), 1e-300))


def pinocchio_model(m, base=BASE) -> pin.Model:
    """Pinocchio's model of the model file ``m`` (the module docstring's structure)."""
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -m.gravity])
    j = 0
    for k, joint in enumerate(base):
        j = model.addJoint(j, joint(), pin.SE3.Identity(), f"base{k}")
    model.appendBodyToJoint(j, pin.Inertia(m.mass, np.zeros(3), np.array(m.inertia, float)), pin.SE3.Identity())
    for k, joint in enumerate(m.joints):
        origin = np.array(m.mount if k == 0 else joint.origin, float)
        axis = pin.JointModelRevoluteUnaligned(np.array(joint.axis, float))
        j = model.addJoint(j, axis, pin.SE3(np.eye(3), origin), joint.name)
        if joint.link is not None:
            link = joint.link
            inertia = pin.Inertia(link.mass, np.array(link.com, float), np.array(link.inertia, float))
            model.appendBodyToJoint(j, inertia, pin.SE3.Identity())
    return model


class Reference:
    """Pinocchio's derivatives in OUR coordinates (the module docstring's mapping)."""

    def __init__(self, m, **kw):
        self.model = pinocchio_model(m, **kw)
        self.data = self.model.createData()
        self.P = perm(self.model.nv)

    def _mat(self, D) -> np.ndarray:
        return np.array(D)[np.ix_(self.P, self.P)]

    def forward_dynamics_derivatives(self, q, qd, tau):
        P = self.P
        pin.computeABADerivatives(self.model, self.data, q[P], qd[P], tau[P])
        Minv = np.triu(self.data.Minv) + np.triu(self.data.Minv, 1).T  # the upper triangle is filled
        return self._mat(self.data.ddq_dq), self._mat(self.data.ddq_dv), self._mat(Minv), self.data.ddq[P].copy()

    def inverse_dynamics(self, q, qd, qdd):
        return pin.rnea(self.model, self.data, q[self.P], qd[self.P], qdd[self.P])[self.P].copy()

    def inverse_dynamics_derivatives(self, q, qd, qdd):
        P = self.P
        pin.computeRNEADerivatives(self.model, self.data, q[P], qd[P], qdd[P])
        return self._mat(self.data.dtau_dq), self._mat(self.data.dtau_dv)

    def minverse(self, q):
        Minv = pin.computeMinverse(self.model, self.data, q[self.P])
        return self._mat(np.triu(Minv) + np.triu(Minv, 1).T)


def states(nq: int, n: int, seed: int):
    """n random (q, qd, tau, qdd), the module docstring's ranges."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        arm = rng.choice([-1.0, 1.0], nq - 6) * rng.uniform(0.5, 3.0, nq - 6)
        q = np.r_[rng.normal(0, 1, 3), rng.uniform(-math.pi, math.pi), rng.uniform(-1.3, 1.3), rng.uniform(-3, 3), arm]
        yield q, rng.normal(0, 2, nq), rng.normal(0, 10, nq), rng.normal(0, 5, nq)


@pytest.fixture(scope="module", params=MODELS)
def case(request):
    """(our model object, Pinocchio's reference) of one example model file."""
    f = ROOT / "models" / f"{request.param}.toml"
    model = load_model(f)
    m = with_parameters(load(f), dict(zip(model.param_names, map(float, model.params))))
    return model, Reference(m)


def test_forward_dynamics_derivatives_against_pinocchio(case):
    model, ref = case
    worst = dict.fromkeys(("dqdd_dq", "dqdd_dqd", "Minv", "qdd"), 0.0)
    for q, qd, tau, _ in states(model.nq, STATES, seed=1):
        for k, a, b in zip(
            worst, model.forward_dynamics_derivatives(q, qd, tau), ref.forward_dynamics_derivatives(q, qd, tau)
        ):
            worst[k] = max(worst[k], rel(a, b))
    print(f"\n{model.nq=}: " + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert max(worst.values()) <= TOL, worst


def test_inverse_dynamics_and_its_derivatives_against_pinocchio(case):
    model, ref = case
    worst = dict.fromkeys(("tau", "dtau_dq", "dtau_dqd", "Minv"), 0.0)
    for q, qd, _, qdd in states(model.nq, STATES, seed=2):
        ours = (model.inverse_dynamics(q, qd, qdd), *model.inverse_dynamics_derivatives(q, qd, qdd))
        theirs = (ref.inverse_dynamics(q, qd, qdd), *ref.inverse_dynamics_derivatives(q, qd, qdd))
        ours += (model.forward_dynamics_derivatives(q, qd, qdd)[2],)
        theirs += (ref.minverse(q),)
        for k, a, b in zip(worst, ours, theirs):
            worst[k] = max(worst[k], rel(a, b))
    print(f"\n{model.nq=}: " + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert max(worst.values()) <= TOL, worst


def test_the_kernels_agree_with_each_other(case):
    """At qdd = FD: dqdd/dq = -M^-1 dtau/dq, dqdd/dqd = -M^-1 dtau/dqd, tau = ID(q, qd, FD),
    M^-1 M = I; qdd is forward_dynamics' own."""
    model, _ = case
    eye = np.eye(model.nq)
    for q, qd, tau, _ in states(model.nq, STATES, seed=3):
        dq, dqd, Minv, qdd = model.forward_dynamics_derivatives(q, qd, tau)
        dtq, dtqd = model.inverse_dynamics_derivatives(q, qd, qdd)
        assert rel(dq, -Minv @ dtq) <= TOL
        assert rel(dqd, -Minv @ dtqd) <= TOL
        assert rel(model.inverse_dynamics(q, qd, qdd), tau) <= TOL
        assert rel(Minv @ model.mass_matrix(q), eye) <= TOL
        assert rel(qdd, model.forward_dynamics(q, qd, tau)) <= TOL


def _central(f, args, i: int, h: float) -> np.ndarray:
    """d f / d args[i] by central differences of step h, one batched call of f (the other
    arguments broadcast to every row)."""
    x = args[i]
    n = len(x)
    rows = list(args)
    rows[i] = np.vstack([x + h * np.eye(n), x - h * np.eye(n)])
    F = f(*rows)
    return ((F[:n] - F[n:]) / (2 * h)).T


def test_forward_dynamics_derivatives_against_central_differences(case):
    model, _ = case
    worst = dict.fromkeys(("dqdd_dq", "dqdd_dqd", "Minv"), 0.0)
    for q, qd, tau, _ in states(model.nq, STATES, seed=4):
        ours = model.forward_dynamics_derivatives(q, qd, tau)[:3]
        for i, k in enumerate(worst):
            num = _central(model.forward_dynamics, (q, qd, tau), i, FD_STEP_Q if i == 0 else FD_STEP_V)
            worst[k] = max(worst[k], rel(ours[i], num))
    print(f"\n{model.nq=}: " + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))
    assert worst["dqdd_dq"] <= FD_TOL_Q and max(worst["dqdd_dqd"], worst["Minv"]) <= FD_TOL_V, worst


def test_a_batch_is_the_states_one_by_one(case):
    model, _ = case
    q, qd, tau, qdd = (np.array(x) for x in zip(*states(model.nq, 3, seed=5)))
    for name, third in ((FDD, tau), (IDD, qdd), (ID, qdd)):
        batch = getattr(model, name)(q, qd, third)
        for i in range(len(q)):
            one = getattr(model, name)(q[i], qd[i], third[i])
            for b, o in zip(batch if isinstance(batch, tuple) else (batch,), one if isinstance(one, tuple) else (one,)):
                assert b.shape == (len(q), *o.shape)
                np.testing.assert_array_equal(b[i], o)


# --- the comparison can fail ------------------------------------------------------------


def test_the_comparison_sees_a_wrong_euler_convention():
    """Pinocchio's base with revolute x, y, z (R0 = Rx Ry Rz, not ours) is off by far more
    than the tolerance: the mapping above is what makes the agreement."""
    f = ROOT / "models" / "paper.toml"
    model = load_model(f)
    m = with_parameters(load(f), dict(zip(model.param_names, map(float, model.params))))
    wrong = Reference(m, base=(*BASE[:3], *BASE[3:][::-1]))  # revolute x, y, z
    q, qd, tau, _ = next(states(model.nq, 1, seed=6))
    assert (
        rel(model.forward_dynamics_derivatives(q, qd, tau)[0], wrong.forward_dynamics_derivatives(q, qd, tau)[0]) > 1e-3
    )


# --- bad input: one clear error naming the argument ---------------------------------------


@pytest.fixture(scope="module", params=["c", "casadi"])
def paper(request):
    return load_model(backend=request.param)


def _args(model):
    q, qd, tau, qdd = next(states(model.nq, 1, seed=7))
    return {FDD: (q, qd, tau), ID: (q, qd, qdd), IDD: (q, qd, qdd)}


@pytest.mark.parametrize("name", [FDD, ID, IDD])
@pytest.mark.parametrize("which", [0, 1, 2])
def test_a_wrong_shape_is_named(paper, name, which):
    args = list(_args(paper)[name])
    arg = ("q", "qd", "tau" if name == FDD else "qdd")[which]
    args[which] = args[which][:-1]
    with pytest.raises(ValueError, match=rf"^{name}: {arg} has shape \({paper.nq - 1},\), expected \({paper.nq},\)"):
        getattr(paper, name)(*args)
    args = list(_args(paper)[name])
    args[which] = np.zeros((2, paper.nq))
    args[(which + 1) % 3] = np.zeros((3, paper.nq))
    with pytest.raises(ValueError, match=rf"^{name}: \w+ has \d rows, other inputs \d"):
        getattr(paper, name)(*args)


@pytest.mark.parametrize("name", [FDD, ID, IDD])
@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_non_finite_value_is_named(paper, name, bad):
    for which in range(3):
        args = [np.array(a) for a in _args(paper)[name]]
        arg = ("q", "qd", "tau" if name == FDD else "qdd")[which]
        args[which][6] = bad
        with pytest.raises(ValueError, match=rf"^{name}: {arg}\[6\] = {bad!r} is not finite"):
            getattr(paper, name)(*args)


@pytest.mark.parametrize("pitch", [math.pi / 2, -math.pi / 2, 3 * math.pi / 2])
def test_the_singular_euler_chart_is_refused_by_the_forward_derivatives(paper, pitch):
    q, qd, tau = _args(paper)[FDD]
    q = q.copy()
    q[4] = pitch
    with pytest.raises(ValueError, match=rf"^{FDD}: q\[4\] \(phi_p\) = .* Euler-angle chart is singular"):
        paper.forward_dynamics_derivatives(q, qd, tau)
    batch = np.vstack([_args(paper)[FDD][0], q])
    with pytest.raises(ValueError, match=rf"^{FDD}: q\[1, 4\] \(phi_p\)"):
        paper.forward_dynamics_derivatives(batch, qd, tau)


def test_the_inverse_dynamics_are_defined_on_the_singular_chart(paper):
    """M q'' + C q' + G needs no M^-1: at pitch = pi/2 the inverse dynamics and their
    derivatives are finite and still Pinocchio's (only the forward ones refuse the state)."""
    f = ROOT / "models" / "paper.toml"
    ref = Reference(with_parameters(load(f), dict(zip(paper.param_names, map(float, paper.params)))))
    q, qd, qdd = _args(paper)[ID]
    q = q.copy()
    q[4] = math.pi / 2
    assert rel(paper.inverse_dynamics(q, qd, qdd), ref.inverse_dynamics(q, qd, qdd)) <= TOL
    for a, b in zip(paper.inverse_dynamics_derivatives(q, qd, qdd), ref.inverse_dynamics_derivatives(q, qd, qdd)):
        assert np.isfinite(a).all() and rel(a, b) <= TOL
