"""The example model files (models/*.toml) in MuJoCo, for any chain of the format.

1. The product's MJCF (runtime/export/mjcf.py) of an n-joint model against an independent numpy
   reference written here (the format's forward kinematics, frames
   F_k = F_{k-1} Trans(origin_k) Rot(axis_k, theta_k), Rodrigues): M as
   sum_b m_b Jv_b^T Jv_b + Jw_b^T I_b Jw_b with the Jacobians by complex-step
   differentiation of the forward kinematics (exact to rounding), G = dV/dq the same
   way, and C qd = Mdot qd - 1/2 d(qd^T M qd)/dq with dM/dq by central differences.
   This checks MuJoCo's semantics that the MJCF relies on (several hinges on one
   body, each at its own ``pos``, applied in order), the coordinate permutation and
   the inertias (fullinertia at the CoM).
2. The real cross-check, once runtime.load_model accepts ``model=PATH``: for every
   example file, 1000 random states, MuJoCo's M, C qd + G (qfrc_bias) and qdd
   against the generated code, worst relative error (max|a - b| / max|b| per state)
   <= 1e-9.  Skipped (with the reason) while load_model has no ``model`` argument.

Pitch is sampled in (-1.4, 1.4) (the ZYX chart is singular at +-pi/2), a few states
pinned at the edges, as in tests/test_mujoco.py.
"""

from __future__ import annotations

import inspect
import tomllib
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from mujoco_plant import MujocoQRM

from qrm_toolchain.formats.model_file import load, parse
from qrm_toolchain.runtime.export.mjcf import mjcf_xml, perm

ROOT = Path(__file__).resolve().parent.parent
MODEL_FILES = sorted((ROOT / "models").glob("*.toml"))
EXAMPLES = [p.stem for p in MODEL_FILES]
TOL = 1e-9
N_STATES = 1000
MEASURED: dict[str, dict[str, float]] = {}


def rel(a, b) -> float:
    return float(np.abs(np.asarray(a) - b).max() / np.abs(b).max())


def sample_states(rng: np.random.Generator, n: int, nq: int):
    """q, qd, tau in our order: [x, y, z, roll, pitch, yaw, theta_1..]."""
    q = np.empty((n, nq))
    q[:, 0:3] = rng.uniform(-5.0, 5.0, (n, 3))
    q[:, 3] = rng.uniform(-np.pi, np.pi, n)
    q[:, 4] = rng.uniform(-1.4, 1.4, n)
    q[:, 5] = rng.uniform(-np.pi, np.pi, n)
    q[:, 6:] = rng.uniform(-np.pi, np.pi, (n, nq - 6))
    q[:2, 4], q[-2:, 4] = 1.4, -1.4
    return q, rng.normal(0.0, 2.0, (n, nq)), rng.normal(0.0, 20.0, (n, nq))


# --- the independent reference ---------------------------------------------------------


def _rot(axis, t):
    """Rodrigues, complex-safe: I + sin t K + (1 - cos t) K^2."""
    a = np.asarray(axis, dtype=float)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(t) * K + (1.0 - np.cos(t)) * (K @ K)


class Reference:
    """The format's rigid bodies (quadrotor, then each link) as numpy, q in our order."""

    def __init__(self, m):
        self.m = m
        self.nq = 6 + len(m.joints)
        self.masses = [m.mass] + [j.link.mass for j in m.joints if j.link is not None]
        self.inertias = [np.array(m.inertia)] + [np.array(j.link.inertia) for j in m.joints if j.link is not None]

    def fk(self, q):
        """([CoM of each body], [orientation of each body frame], end effector), inertial."""
        m = self.m
        R = _rot([0, 0, 1], q[5]) @ _rot([0, 1, 0], q[4]) @ _rot([1, 0, 0], q[3])
        o = q[0:3] + 0.0 * R[0]
        coms, frames = [o], [R]
        for k, j in enumerate(m.joints):
            origin = m.mount if k == 0 else j.origin
            o = o + R @ np.asarray(origin, dtype=float)
            R = R @ _rot(j.axis, q[6 + k])
            if j.link is not None:
                coms.append(o + R @ np.asarray(j.link.com, dtype=float))
                frames.append(R)
        return coms, frames, o + R @ np.asarray(m.end_effector, dtype=float)

    def _jacobians(self, q):
        """Per body: (Jv 3xnq, Jw 3xnq), by complex step (h = 1e-30: exact to rounding)."""
        h = 1e-30
        coms, frames, _ = self.fk(np.asarray(q, dtype=float))
        Jv = [np.zeros((3, self.nq)) for _ in coms]
        Jw = [np.zeros((3, self.nq)) for _ in coms]
        for i in range(self.nq):
            dq = np.asarray(q, dtype=complex)
            dq[i] += 1j * h
            c_i, f_i, _ = self.fk(dq)
            for b in range(len(coms)):
                Jv[b][:, i] = c_i[b].imag / h
                W = (f_i[b].imag / h) @ frames[b].T  # dR/dq_i R^T = [w_i]x
                Jw[b][:, i] = (W[2, 1], W[0, 2], W[1, 0])
        return Jv, Jw, frames

    def mass_matrix(self, q):
        Jv, Jw, frames = self._jacobians(q)
        M = np.zeros((self.nq, self.nq))
        for b, (mb, Ib) in enumerate(zip(self.masses, self.inertias)):
            Iw = frames[b] @ Ib @ frames[b].T
            M += mb * Jv[b].T @ Jv[b] + Jw[b].T @ Iw @ Jw[b]
        return M

    def gravity(self, q):
        h = 1e-30
        G = np.zeros(self.nq)
        for i in range(self.nq):
            dq = np.asarray(q, dtype=complex)
            dq[i] += 1j * h
            coms, _, _ = self.fk(dq)
            G[i] = self.m.gravity * sum(mb * c[2].imag for mb, c in zip(self.masses, coms)) / h
        return G

    def bias(self, q, qd, h=1e-5):
        """C qd + G from the Lagrangian: (d/dt M) qd - 1/2 d(qd^T M qd)/dq + G."""
        q, qd = np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        dM = []
        for i in range(self.nq):
            e = np.zeros(self.nq)
            e[i] = h
            dM.append((self.mass_matrix(q + e) - self.mass_matrix(q - e)) / (2 * h))
        Mdot = sum(qd[i] * dM[i] for i in range(self.nq))
        grad = np.array([qd @ dM[i] @ qd for i in range(self.nq)])
        return Mdot @ qd - 0.5 * grad + self.gravity(q)


@cache
def example(name: str):
    model = load(ROOT / "models" / f"{name}.toml")
    return model, MujocoQRM(model)


def massless_run_variant():
    """six_joint with the shoulder's link removed: three massless joints (with offsets
    between them) on one MuJoCo body before the elbow."""
    data = tomllib.loads((ROOT / "models" / "six_joint.toml").read_text())
    del data["arm"]["joints"][1]["link"]
    return parse(data, src="six_joint (massless run)")


REFERENCE_CASES = EXAMPLES + ["massless_run"]


def reference_case(name):
    if name == "massless_run":
        model = massless_run_variant()
        return model, MujocoQRM(model)
    return example(name)


def test_permutation_is_an_involution():
    for nq in range(7, 13):
        p = perm(nq)
        assert (p[p] == np.arange(nq)).all()
        assert list(p[:6]) == [0, 1, 2, 5, 4, 3] and list(p[6:]) == list(range(6, nq))


def test_mjcf_is_exact_and_reproducible():
    """repr floats: the MJCF carries the file's doubles bit for bit."""
    model, _ = example("six_joint")
    text = mjcf_xml(model)
    assert text == mjcf_xml(model)
    assert 'fullinertia="0.0012 0.0014 0.0005 -0.0001 0.0002 0.0001"' in text
    assert text.count("<body ") == 1 + len(model.links)


def test_trailing_massless_joint_is_rejected():
    data = tomllib.loads((ROOT / "models" / "three_joint.toml").read_text())
    data["arm"]["joints"].append({"name": "spin", "axis": [0.0, 0.0, 1.0]})
    with pytest.raises(ValueError, match="spin"):
        mjcf_xml(parse(data, src="trailing"))


@pytest.mark.parametrize("name", REFERENCE_CASES)
def test_mujoco_matches_the_numpy_reference(name):
    """Kinematics (CoMs, frames, end effector) and M, G to rounding; C qd + G and qdd
    to the central differences' accuracy (h = 1e-5; measured ~1e-11, tolerance 1e-9)."""
    model, plant = reference_case(name)
    ref = Reference(model)
    assert plant.nq == ref.nq
    rng = np.random.default_rng(99 + REFERENCE_CASES.index(name))
    q, qd, tau = sample_states(rng, 12, ref.nq)
    worst = dict.fromkeys(("kinematics", "M", "G", "C qd + G", "qdd"), 0.0)
    for a, b, t in zip(q, qd, tau):
        coms, frames, ee = ref.fk(a)
        mj_com, mj_frames = plant.bodies(a)
        worst["kinematics"] = max(
            worst["kinematics"],
            rel(mj_com, np.array(coms)),
            rel(mj_frames, np.array(frames)),
            rel(plant.end_effector(a), ee),
        )
        M = ref.mass_matrix(a)
        worst["M"] = max(worst["M"], rel(plant.mj_mass_matrix(a), M))
        worst["G"] = max(worst["G"], rel(plant.mj_bias(a, np.zeros(ref.nq)), ref.gravity(a)))
        bias = ref.bias(a, b)
        worst["C qd + G"] = max(worst["C qd + G"], rel(plant.mj_bias(a, b), bias))
        worst["qdd"] = max(worst["qdd"], rel(plant.mj_forward_dynamics(a, b, t), np.linalg.solve(M, t - bias)))
    print(
        f"\n{name}: MuJoCo vs numpy reference, worst relative error over {len(q)} states: "
        + ", ".join(f"{k} {v:.1e}" for k, v in worst.items())
    )
    assert max(worst["kinematics"], worst["M"], worst["G"]) <= 1e-12, worst
    assert max(worst["C qd + G"], worst["qdd"]) <= 1e-9, worst


def test_reference_has_teeth():
    """A wrong hinge anchor (the massless upper_roll joint's pos dropped: it is off its
    x axis by 1 cm in y) is far outside the tolerance."""
    model, plant = example("six_joint")
    ref = Reference(model)
    wrong = mjcf_xml(model).replace('pos="0.0 -0.01 0.01999999999999999"', 'pos="0 0 0"')
    assert wrong != mjcf_xml(model)
    import mujoco

    mm = mujoco.MjModel.from_xml_string(wrong)
    d = mujoco.MjData(mm)
    q, _, _ = sample_states(np.random.default_rng(1), 3, ref.nq)
    for a in q:
        d.qpos[:] = a[perm(ref.nq)]
        mujoco.mj_kinematics(mm, d)
        assert rel(d.site_xpos[0], ref.fk(a)[2]) > 1e-3


# --- the cross-check against the generated code ------------------------------------------


def _load_model_takes_model() -> bool:
    from qrm_toolchain import runtime

    try:
        return "model" in inspect.signature(runtime.load_model).parameters
    except (TypeError, ValueError):
        return False


@pytest.mark.skipif(
    not _load_model_takes_model(),
    reason="runtime.load_model(model=PATH) does not exist yet (no 'model' parameter): "
    "the n-joint generated code has not landed",
)
@pytest.mark.parametrize("name", EXAMPLES)
def test_generated_code_agrees_with_mujoco(name):
    from qrm_toolchain import runtime

    path = ROOT / "models" / f"{name}.toml"
    _, plant = example(name)
    rt = runtime.load_model(model=path)
    assert rt.nq == plant.nq
    q, qd, tau = sample_states(np.random.default_rng(20250101 + EXAMPLES.index(name)), N_STATES, plant.nq)
    M = np.asarray(rt.mass_matrix(q))
    bias = np.asarray(rt.bias(q, qd))
    qdd = np.asarray(rt.forward_dynamics(q, qd, tau))
    assert M.shape == (N_STATES, plant.nq, plant.nq) and bias.shape == qdd.shape == q.shape
    worst = dict.fromkeys(("M", "C qd + G", "qdd"), 0.0)
    for i in range(N_STATES):
        worst["M"] = max(worst["M"], rel(plant.mj_mass_matrix(q[i]), M[i]))
        worst["C qd + G"] = max(worst["C qd + G"], rel(plant.mj_bias(q[i], qd[i]), bias[i]))
        worst["qdd"] = max(worst["qdd"], rel(plant.mj_forward_dynamics(q[i], qd[i], tau[i]), qdd[i]))
    MEASURED[name] = worst
    print(
        f"\n{name}: generated code vs MuJoCo, worst relative error over {N_STATES} states: "
        + ", ".join(f"{k} {v:.1e}" for k, v in worst.items())
    )
    assert max(worst.values()) <= TOL, worst
