"""An independent plant: the quadrotor-manipulator of a model file as a MuJoCo model.

MuJoCo shares nothing with derive/ (its own recursive Newton-Euler and
composite-rigid-body algorithms), so agreement with the Lagrangian of the
derivation (paper eq. (9), M q'' + C q' + G = tau) is evidence for both.

Layout of the MJCF (``build_mjcf``), for any chain of the format (1 to 6 joints):
  * body ``quadrotor``: slide joints x, y, z, then hinges phi_y, phi_p, phi_r about
    z, y, x.  MuJoCo applies the joints of one body in order, each in the frame left
    by the previous ones, so the slides move the CoM along inertial axes and the
    hinges compose to R0 = Rz(yaw) Ry(pitch) Rx(roll) (paper Appendix A).  Hinge
    velocities are joint rates, i.e. exactly our Euler rates, and the conjugate
    generalized forces are the Euler-coordinate forces tau[3:6].  (The model file
    reserves these six names, so no arm joint can collide with them.)
  * one body ``link<k>`` per link, in chain order, carrying its own joint and every
    massless joint before it (MuJoCo rejects massless moving bodies, and needs none).
    The format's joint frame k is F_{k-1} Trans(origin_k) Rot(axis_k, theta_k), with
    no fixed rotations.  MuJoCo moves a body with hinges i = j..k, each at ``pos`` p_i
    and ``axis`` in the frame left by the previous ones, by
    Trans(P) prod_i [Trans(p_i) Rot(axis_i, theta_i) Trans(-p_i)].  With c_i the
    position of joint i relative to F_{j-1} at zero angles (c_i = origin_j + .. +
    origin_i), the body ``pos`` P = c_k and hinge ``pos`` p_i = c_i - c_k make that
    product telescope to Trans(origin_j) Rot_j Trans(origin_{j+1}) Rot_{j+1} ..
    Trans(origin_k) Rot_k: the body frame is exactly joint k's frame F_k, in which
    the link's CoM (inertial ``pos``), its full inertia tensor about the CoM
    (``fullinertia``) and the next body's ``pos`` are given.  (For the paper's
    chain this is the one body ``link1`` at the mount with both hinges at pos 0.)
  * a site ``end_effector`` in the last joint's frame.  Massless joints after the
    last link would make M singular; they are rejected.
MuJoCo's qpos is [x, y, z, yaw, pitch, roll, theta_1..theta_n]; ours is
[x, y, z, roll, pitch, yaw, theta_1..theta_n].  ``perm(nq)`` maps one to the other
(it is its own inverse) for positions, velocities, accelerations and forces;
``PERM``/``NQ`` are the paper's (n = 2).
"""
from __future__ import annotations

import numpy as np
import mujoco

from qrm_toolchain.formats.model_file import Model, load, with_parameters

QUAD_JOINTS = (("x", "slide", "1 0 0"), ("y", "slide", "0 1 0"), ("z", "slide", "0 0 1"),
               ("phi_y", "hinge", "0 0 1"), ("phi_p", "hinge", "0 1 0"), ("phi_r", "hinge", "1 0 0"))


def perm(nq: int) -> np.ndarray:
    """ours[i] = mujoco[perm[i]] and mujoco[i] = ours[perm[i]]: the swap roll <-> yaw."""
    if nq < 7:
        raise ValueError(f"nq = {nq}: a quadrotor with at least one joint has nq >= 7")
    return np.array([0, 1, 2, 5, 4, 3, *range(6, nq)])


PERM = perm(8)   # the paper's 2-joint layout
NQ = 8


def to_mujoco(v) -> np.ndarray:
    """A vector (or the last axis of an array) in our coordinate order -> MuJoCo's dof order."""
    v = np.asarray(v, dtype=float)
    return v[..., perm(v.shape[-1])]


def from_mujoco(v) -> np.ndarray:
    """A vector in MuJoCo's dof order -> ours (the permutation is an involution)."""
    return to_mujoco(v)


def matrix_from_mujoco(A) -> np.ndarray:
    """An nv x nv matrix in MuJoCo's dof order -> ours (rows and columns)."""
    A = np.asarray(A, dtype=float)
    p = perm(A.shape[-1])
    return A[..., p[:, None], p[None, :]]


def _f(x) -> str:
    """repr round-trips a double exactly, so the MJCF is exact and reproducible."""
    return repr(float(x) + 0.0)


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def _fullinertia(J) -> str:
    """MuJoCo's fullinertia order: Ixx Iyy Izz Ixy Ixz Iyz."""
    return _vec((J[0][0], J[1][1], J[2][2], J[0][1], J[0][2], J[1][2]))


def _resolve(model: Model | None, params) -> Model:
    model = load() if model is None else model
    return model if params is None else with_parameters(model, params)


def joint_origins(m) -> list[tuple[float, float, float]]:
    """origin_k of every joint: the mount for the first, ``origin`` (default 0) after."""
    return [tuple(m.mount)] + [tuple(getattr(j, "origin", (0.0, 0.0, 0.0))) for j in m.joints[1:]]


def link_groups(m) -> list[list[int]]:
    """Joint indices per MuJoCo body: each massive joint with the massless ones before it."""
    groups, run = [], []
    for i, j in enumerate(m.joints):
        run.append(i)
        if j.link is not None:
            groups.append(run)
            run = []
    if run:
        names = ", ".join(m.joints[i].name for i in run)
        raise ValueError(f"{getattr(m, 'source', '<model>')}: arm.joints: massless joints after the last "
                         f"link ({names}) move no mass: M would be singular")
    return groups


def build_mjcf(model: Model | None = None, params=None, timestep: float = 1e-3,
               integrator: str = "RK4") -> str:
    """MJCF text of the model (``params``: a param_names mapping or vector overriding
    the symbolic parameters; the geometry scales with l as in the derivation)."""
    m = _resolve(model, params)
    origins = joint_origins(m)
    quad = "\n".join(f'      <joint name="{n}" type="{t}" axis="{a}"/>' for n, t, a in QUAD_JOINTS)
    opened, closes = [], []
    for depth, group in enumerate(link_groups(m)):
        ind = "  " * (depth + 3)
        c = np.zeros(3)
        cum = []
        for i in group:                   # c_i, relative to the parent body's frame
            c = c + np.asarray(origins[i], dtype=float)
            cum.append(c)
        ck = cum[-1]
        link = m.joints[group[-1]].link
        lines = [f'{ind}<body name="link{depth + 1}" pos="{_vec(ck)}">']
        for i, ci in zip(group, cum):
            j = m.joints[i]
            lines.append(f'{ind}  <joint name="{j.name}" type="hinge" pos="{_vec(ci - ck)}" axis="{_vec(j.axis)}"/>')
        lines.append(f'{ind}  <inertial pos="{_vec(link.com)}" mass="{_f(link.mass)}" '
                     f'fullinertia="{_fullinertia(link.inertia)}"/>')
        opened.append("\n".join(lines))
        closes.append(f"{ind}</body>")
    site_ind = "  " * (len(opened) + 2) + "  "
    opened.append(f'{site_ind}<site name="end_effector" pos="{_vec(m.end_effector)}"/>')
    arm = "\n".join(opened + closes[::-1])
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
{quad}
      <inertial pos="0 0 0" mass="{_f(m.mass)}" fullinertia="{_fullinertia(m.inertia)}"/>
{arm}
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
        self.nq = int(self.model.nv)
        assert self.nq == self.model.nq == 6 + len(self.qrm.joints)
        self._M = np.zeros((self.nq, self.nq))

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

    def bodies(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(CoM positions, orientations) of the quadrotor and of each link, inertial
        frame: rows in body order (quadrotor, link1, ..); orientations of the body
        frames (the joint frames F_k), not of MuJoCo's principal inertia frames."""
        d = _load(self._scratch, q)
        mujoco.mj_kinematics(self.model, d)
        return d.xipos[1:].copy(), d.xmat[1:].reshape(-1, 3, 3).copy()

    # --- as a plant ----------------------------------------------------------------
    def step(self, tau, n: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """Advance n timesteps holding the generalized force tau; return (q, qd)."""
        self.data.qfrc_applied[:] = to_mujoco(tau)
        mujoco.mj_step(self.model, self.data, nstep=n)
        return self.state()
