"""The closed loop's state: its components' names and its initial value."""

from __future__ import annotations

from functools import cache

import casadi as ca
import numpy as np

from qrm_toolchain.runtime.model.qrm_model import QRMModel
from qrm_toolchain.runtime.model.shared import shared_model
from qrm_toolchain.runtime.plant import dynamics as plant_mod
from qrm_toolchain.runtime.plant import options as physics
from qrm_toolchain.runtime.simulation import loop as cl
from qrm_toolchain.runtime.simulation.driver import ClosedLoop, LoopInputs
from qrm_toolchain.runtime.simulation.mission import Mission


@cache
def _alg1_function(model: QRMModel):
    ref = ca.SX.sym("ref", cl.ref_width(model))
    p = ca.SX.sym("p", model.n_params)
    return ca.Function("alg1_num", [ref, p], [cl.com_reference_derivatives(model, ref, p)])


def initial_state(mission: Mission, ref0: np.ndarray, pp, pc, model: QRMModel | None = None) -> np.ndarray:
    """x(0): q from the initial CoM (eta0 = eta_qm - offset(zeta)), zero velocities,
    observer z(0) = -gamma m S_l(0) so that the estimate starts at tau_hat(0) = 0."""
    model = shared_model() if model is None else model
    F = model.functions
    zeta0 = np.concatenate([mission.attitude0, mission.joints0])
    offset = np.asarray(F["system_com"](np.r_[0, 0, 0, zeta0], pp)).ravel()
    q0 = np.r_[mission.com0 - offset, zeta0]
    qd0 = np.zeros(model.nq)
    xp = np.asarray(plant_mod.from_generalized(model, ca.DM(q0), ca.DM(qd0), ca.DM(pp), mission.plant)).ravel()
    z0 = np.zeros(3)
    if mission.controller.observer:
        g = mission.controller.gains
        mass = model.mass(pc)
        com_ref = np.asarray(_alg1_function(model)(ref0, pc)).ravel()
        x1 = np.asarray(F["system_com"](q0, pc)).ravel()
        e1, e2 = x1 - com_ref[0:3], -com_ref[3:6]
        z0 = -g.gamma_l * mass * (e2 + np.asarray(g.lambda_l) * e1)
    return np.r_[xp, z0]


def ee_start(mission: Mission, pc, model: QRMModel | None = None) -> np.ndarray:
    """p0 of a waypoint mission starting "initial": the end-effector point whose
    Algorithm-1 CoM is the initial CoM (reference posture at t = 0)."""
    model = shared_model() if model is None else model
    sh = mission.reference(np.zeros(3)).shape.sample([0.0])[0, 0]
    zeta_d = np.r_[0.0, 0.0, sh]
    off = np.asarray(model.functions["com_reference"](np.zeros(3), zeta_d, pc)).ravel()
    return mission.com0 - off


def state_names(model: QRMModel, plant: str, features: physics.Features = physics.NONE) -> tuple[str, ...]:
    """The closed-loop state's components: the plant's, then the observer's z (then the
    rotor speeds, with rotor dynamics)."""
    if plant == "coupled":
        pos = model.coordinate_names
    else:
        pos = ("com_x", "com_y", "com_z", *model.shape_names)
    rotors = tuple(f"rotor_speed_{i + 1}" for i in range(physics.ROTORS)) if features.rotors else ()
    return (*pos, *(f"{c}_dot" for c in pos), "observer_z_x", "observer_z_y", "observer_z_z", *rotors)


def initial_rotor_speeds(loop: ClosedLoop, mission: Mission, x, inputs: LoopInputs, actuators) -> np.ndarray:
    """w(0) (runtime.plant.options): "command", the rotor command at the initial state (x' of the
    rotor rows at w = 0 is w_cmd / tau_m), or "hover", sqrt(m g / (4 a)) of the plant."""
    po, model, pp = mission.plant_options, loop.model, inputs.plant_params
    if po.rotor_initial == "hover":
        return physics.hover_rotor_speeds(float(model.mass(pp)), float(model.gravity_acceleration(pp)), actuators)
    d0 = inputs.dist if inputs.dist.ndim == 1 else inputs.dist[0]
    xdot = loop.rhs(np.r_[x, np.zeros(physics.ROTORS)], None, d0, pp, inputs.controller_params, alg1_row=inputs.alg1[0])
    return xdot[physics.rotor_state_slice(model)] * po.rotor_time_constant
