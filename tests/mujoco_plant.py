"""The quadrotor-manipulator of a model file as a MuJoCo plant (a test and bench helper).

The MJCF is the product's (qrm_toolchain.runtime.export.mjcf, the one builder: its docstring
gives the layout and the coordinate permutation); this wraps the compiled model with
queries in OUR coordinate order: M (CRBA), C q' + G (RNEA), forward dynamics,
kinematics, and stepping as a plant.  MuJoCo shares nothing with derive/, so agreement
with the generated code is evidence for both.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from qrm_toolchain.formats.model_file import Model
from qrm_toolchain.runtime.export.mjcf import from_mujoco, matrix_from_mujoco, mjcf_xml, resolve, to_mujoco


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

    def __init__(
        self, model: Model | str | Path | None = None, params=None, timestep: float = 1e-3, integrator: str = "RK4"
    ):
        self.qrm = resolve(model, params)
        self.mjcf = mjcf_xml(self.qrm, timestep=timestep, integrator=integrator)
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
