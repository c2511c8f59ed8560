"""An independent plant: the quadrotor-manipulator of a model file as a MuJoCo model.

MuJoCo shares nothing with derive/ (its own recursive Newton-Euler and
composite-rigid-body algorithms), so agreement with the Lagrangian of the
derivation (paper eq. (9), M q'' + C q' + G = tau) is evidence for both.

Layout of the MJCF (``build_mjcf``):
  * body ``quadrotor``: slide joints x, y, z, then hinges z, y, x.  MuJoCo applies
    the joints of one body in order, each in the frame left by the previous ones,
    so the slides move the CoM along inertial axes and the hinges compose to
    R0 = Rz(yaw) Ry(pitch) Rx(roll) (paper Appendix A).  Hinge velocities are
    joint rates, i.e. exactly our Euler rates, and the conjugate generalized
    forces are the Euler-coordinate forces tau[3:6].
  * body ``link`` at ``arm.mount``: the arm's hinges in model-file order
    (paper eq. (2), R1b = Rz(theta1) Ry(theta2)) on the link body itself, which is
    exact (no massless intermediate body, which MuJoCo would reject), the link's
    full inertia tensor about its CoM ``com``, a site at the end effector.
MuJoCo's qpos is [x, y, z, yaw, pitch, roll, theta1, theta2]; ours is
[x, y, z, roll, pitch, yaw, theta1, theta2].  ``PERM`` maps one to the other
(it is its own inverse) for positions, velocities, accelerations and forces.
"""
from __future__ import annotations

import numpy as np
import mujoco

from derive.model_file import Model, load, with_parameters

# ours[i] = mujoco[PERM[i]] and mujoco[i] = ours[PERM[i]]: the swap roll <-> yaw.
PERM = np.array([0, 1, 2, 5, 4, 3, 6, 7])
NQ = 8


def to_mujoco(v) -> np.ndarray:
    """A vector (or leading axis) in our coordinate order -> MuJoCo's dof order."""
    return np.asarray(v, dtype=float)[..., PERM]


def from_mujoco(v) -> np.ndarray:
    """A vector in MuJoCo's dof order -> ours (the permutation is an involution)."""
    return np.asarray(v, dtype=float)[..., PERM]


def matrix_from_mujoco(A) -> np.ndarray:
    """An nv x nv matrix in MuJoCo's dof order -> ours (rows and columns)."""
    return np.asarray(A, dtype=float)[np.ix_(PERM, PERM)]


def _f(x) -> str:
    """repr round-trips a double exactly, so the MJCF is exact and reproducible."""
    return repr(float(x))


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def _fullinertia(J) -> str:
    """MuJoCo's fullinertia order: Ixx Iyy Izz Ixy Ixz Iyz."""
    return _vec((J[0][0], J[1][1], J[2][2], J[0][1], J[0][2], J[1][2]))


def _resolve(model: Model | None, params) -> Model:
    model = load() if model is None else model
    return model if params is None else with_parameters(model, params)


def build_mjcf(model: Model | None = None, params=None, timestep: float = 1e-3,
               integrator: str = "RK4") -> str:
    """MJCF text of the model (``params``: a PARAM_NAMES mapping or vector overriding
    the symbolic parameters; the geometry scales with l as in the derivation)."""
    m = _resolve(model, params)
    if len(m.joints) != 2 or len(m.links) != 1 or m.joints[-1].link is None:
        raise ValueError(f"{m.source}: arm.joints: only a 2-joint chain with one link on the last is supported")
    link = m.links[0]
    hinges = "\n".join(
        f'        <joint name="{j.name}" type="hinge" axis="{_vec(j.axis)}"/>' for j in m.joints)
    return f"""<mujoco model="{m.name}">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>
  <option gravity="0 0 {_f(-m.gravity)}" timestep="{_f(timestep)}" integrator="{integrator}">
    <flag contact="disable" constraint="disable" spring="disable" damper="disable"/>
  </option>
  <default>
    <joint limited="false" damping="0" armature="0" frictionloss="0" stiffness="0"/>
  </default>
  <worldbody>
    <body name="quadrotor">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <joint name="yaw" type="hinge" axis="0 0 1"/>
      <joint name="pitch" type="hinge" axis="0 1 0"/>
      <joint name="roll" type="hinge" axis="1 0 0"/>
      <inertial pos="0 0 0" mass="{_f(m.mass)}" fullinertia="{_fullinertia(m.inertia)}"/>
      <body name="link" pos="{_vec(m.mount)}">
{hinges}
        <inertial pos="{_vec(link.com)}" mass="{_f(link.mass)}" fullinertia="{_fullinertia(link.inertia)}"/>
        <site name="end_effector" pos="{_vec(m.end_effector)}"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def _load(d, q, qd=None):
    d.qpos[:] = to_mujoco(q)
    d.qvel[:] = 0.0 if qd is None else to_mujoco(qd)
    d.qfrc_applied[:] = 0.0
    return d


class MujocoQRM:
    """The model as a MuJoCo plant; every argument and result is in OUR coordinate order.

    ``.model``/``.data`` are the MuJoCo objects of the plant (``set_state``/``step``).
    The query helpers (``mj_*``, ``end_effector``, ``system_com``) work on a
    separate scratch ``MjData`` so that they never disturb a running simulation.
    """

    def __init__(self, model: Model | None = None, params=None, timestep: float = 1e-3,
                 integrator: str = "RK4"):
        self.qrm = _resolve(model, params)
        self.mjcf = build_mjcf(self.qrm, timestep=timestep, integrator=integrator)
        self.model = mujoco.MjModel.from_xml_string(self.mjcf)
        self.data = mujoco.MjData(self.model)
        self._scratch = mujoco.MjData(self.model)
        self._site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "end_effector")
        self._M = np.zeros((NQ, NQ))

    # --- state ---------------------------------------------------------------
    def set_state(self, q, qd=None) -> None:
        """Set the plant's (q, qd) (our order) and clear the applied force."""
        _load(self.data, q, qd)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return from_mujoco(self.data.qpos), from_mujoco(self.data.qvel)

    @property
    def time(self) -> float:
        return float(self.data.time)

    # --- dynamics (paper eq. (9)) ----------------------------------------------
    def mj_mass_matrix(self, q) -> np.ndarray:
        """M(q), from MuJoCo's composite-rigid-body algorithm."""
        d = _load(self._scratch, q)
        mujoco.mj_fwdPosition(self.model, d)
        mujoco.mj_fullM(self.model, d, self._M)
        return matrix_from_mujoco(self._M)

    def mj_bias(self, q, qd) -> np.ndarray:
        """C(q, qd) qd + G(q) (MuJoCo's qfrc_bias, recursive Newton-Euler)."""
        d = _load(self._scratch, q, qd)
        mujoco.mj_fwdPosition(self.model, d)
        mujoco.mj_fwdVelocity(self.model, d)
        return from_mujoco(d.qfrc_bias)

    def mj_forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """q'' = M^-1 (tau - C qd - G) with tau applied as generalized forces."""
        d = _load(self._scratch, q, qd)
        d.qfrc_applied[:] = to_mujoco(tau)
        mujoco.mj_forward(self.model, d)
        return from_mujoco(d.qacc)

    # --- kinematics --------------------------------------------------------------
    def end_effector(self, q) -> np.ndarray:
        """eta_ee (Algorithm 1, line 6), inertial frame."""
        d = _load(self._scratch, q)
        mujoco.mj_kinematics(self.model, d)
        return d.site_xpos[self._site].copy()

    def system_com(self, q) -> np.ndarray:
        """eta_qm (paper eq. (3)): the CoM of the quadrotor's subtree."""
        d = _load(self._scratch, q)
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_comPos(self.model, d)
        return d.subtree_com[1].copy()

    # --- as a plant ----------------------------------------------------------------
    def step(self, tau, n: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Advance n timesteps holding the generalized force tau; return (q, qd)."""
        self.data.qfrc_applied[:] = to_mujoco(tau)
        mujoco.mj_step(self.model, self.data, nstep=n)
        return self.state()
