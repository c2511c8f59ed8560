"""The NMPC anchor's spec and coordinates (docs/nmpc-anchor.md), numpy and tomllib only.

bench/crocoddyl_ocp.py builds Crocoddyl's OCP from these; they import neither crocoddyl nor
qrm_toolchain, so the project's tests check them in the project's venv against the generated
model (tests/test_crocoddyl_anchor.py) and the anchor runs them in its own.

The model (the conventions of bench/run.py): a FreeFlyer base named ``root_joint`` (what
crocoddyl's thruster actuation looks for) carrying the quadrotor (m0, I0), then each arm joint a
RevoluteUnaligned about its axis at its origin (joint 1: the mount) with its link, and an
operational frame at the end effector.  The same physical system as the spec's (paper eq. (1),
(9)) in other coordinates:

* q_pin = [p, quaternion(R0(Phi)) (x, y, z, w), theta], R0 = Rz(phi_y) Ry(phi_p) Rx(phi_r);
  v_pin = [R0^T pdot, omega_b = T(Phi) Phidot, thetadot] (the body twist, Pinocchio's local frame).
* Accelerations: Pinocchio's a = d/dt v_pin, so pddot = R0 (a_lin + omega_b x v_lin) and
  Phiddot = T^-1 (a_ang - Tdot Phidot).
* Input: thruster i at (x_i, y_i, 0) = (-A[2][i], A[1][i], 0) pushing along body z with yaw torque
  A[3][i] f_i (A the spec's thrust_map, row 0 all ones): the body wrench is [0 0 u_t, tau_b] with
  [u_t; tau_b] = A f, the spec's (its u_t R0 e3 in the world is [0 0 u_t] in the body, its
  T^T tau_b the same body torque's Euler-coordinate force); the joint torques pass through.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
COMPLEX_STEP = 1e-30  # Tdot by the complex step: exact to rounding, T is analytic


def rotation_zyx(phi):
    """R0(Phi) = Rz(phi_y) Ry(phi_p) Rx(phi_r) (works on complex input, for the complex step)."""
    (cr, cp, cy), (sr, sp, sy) = np.cos(phi), np.sin(phi)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def omega_map(phi):
    """T(Phi): omega_b = T(Phi) Phidot for R0 = Rz Ry Rx (body angular velocity from Euler rates)."""
    cr, sr, cp, sp = np.cos(phi[0]), np.sin(phi[0]), np.cos(phi[1]), np.sin(phi[1])
    z = 0.0 * cr  # a zero of phi's dtype: complex under the complex step
    return np.array([[1.0 + z, z, -sp], [z, cr, sr * cp], [z, -sr, cr * cp]])


def omega_map_rate(phi, phid):
    """Tdot = sum_k dT/dPhi_k Phidot_k, by the complex step."""
    return np.imag(omega_map(np.asarray(phi) + 1j * COMPLEX_STEP * np.asarray(phid))) / COMPLEX_STEP


def euler_zyx(R, near):
    """(roll, pitch, yaw) of R, each angle on the branch nearest ``near``."""
    phi = np.array(
        [math.atan2(R[2, 1], R[2, 2]), math.asin(max(-1.0, min(1.0, -R[2, 0]))), math.atan2(R[1, 0], R[0, 0])]
    )
    return phi + 2 * math.pi * np.round((np.asarray(near) - phi) / (2 * math.pi))


def quaternion_xyzw(R):
    """Unit quaternion (x, y, z, w), w >= 0, of a rotation matrix (Shepperd's method)."""
    t = np.trace(R)
    i = int(np.argmax([t, R[0, 0], R[1, 1], R[2, 2]]))
    if i == 0:
        w = 0.5 * math.sqrt(1 + t)
        q = [(R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w]
    else:
        a, b, c = i - 1, i % 3, (i + 1) % 3
        s = 0.5 * math.sqrt(1 + R[a, a] - R[b, b] - R[c, c])
        q = [0.0] * 3 + [(R[c, b] - R[b, c]) / (4 * s)]
        q[a], q[b], q[c] = s, (R[b, a] + R[a, b]) / (4 * s), (R[c, a] + R[a, c]) / (4 * s)
    q = np.array(q)
    return q if q[3] >= 0 else -q


def quaternion_matrix(qx):
    x, y, z, w = qx
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def to_pin(x):
    """Our x = [p, Phi, theta, pdot, Phidot, thetadot] -> Crocoddyl's [q_pin, v_pin]."""
    n = x.size // 2
    q, qd = x[:n], x[n:]
    R = rotation_zyx(q[3:6])
    v = np.r_[R.T @ qd[:3], omega_map(q[3:6]) @ qd[3:6], qd[6:]]
    return np.r_[q[:3], quaternion_xyzw(R), q[6:], v]


def from_pin(xp, near_phi):
    """Crocoddyl's [q_pin, v_pin] -> our x (Euler angles on the branch nearest near_phi)."""
    nv = (xp.size - 1) // 2  # nq = nv + 1: the quaternion's fourth number
    q, v = xp[: xp.size - nv], xp[xp.size - nv :]
    R = quaternion_matrix(q[3:7] / np.linalg.norm(q[3:7]))
    phi = euler_zyx(R, near_phi)
    qd = np.r_[R @ v[:3], np.linalg.solve(omega_map(phi), v[3:6]), v[6:]]
    return np.r_[q[:3], phi, q[7:], qd]


def accel_ours(x, a_pin):
    """Our qddot from Pinocchio's a = d/dt v_pin at our state x."""
    n = x.size // 2
    phi, pd, phid = x[3:6], x[n : n + 3], x[n + 3 : n + 6]
    R, T = rotation_zyx(phi), omega_map(phi)
    v_lin, omega = R.T @ pd, T @ phid
    pdd = R @ (a_pin[:3] + np.cross(omega, v_lin))
    phidd = np.linalg.solve(T, a_pin[3:6] - omega_map_rate(phi, phid) @ phid)
    return np.r_[pdd, phidd, a_pin[6:]]


# ---------------------------------------------------------------- the model and the OCP


def read_model_file(spec, override):
    path = override or ROOT / "models" / f"{spec.get('model')}.toml"
    if not path.is_file():
        raise SystemExit(f"crocoddyl_ocp: model file {path}: not found (the spec's 'model' or --model-file)")
    with open(path, "rb") as f:
        return path, tomllib.load(f)


def _numbers(value, field, n, what):
    """value as n finite numbers, or one line naming the field, the value and what is allowed."""
    ok = isinstance(value, list) and len(value) == n
    ok = ok and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value)
    if not ok:
        raise SystemExit(f"crocoddyl_ocp: spec field '{field}': {str(value)[:60]}: must be {n} finite numbers ({what})")
    return np.array(value, float)


def _field(spec, dotted):
    v = spec
    for k in dotted.split("."):
        v = v.get(k) if isinstance(v, dict) else None
    return v


def validate_spec(spec, mf):
    """Every field the anchor reads, checked once (sizes from the model file's joints)."""
    n = 6 + len(mf["arm"]["joints"])
    hz = spec.get("horizon") if isinstance(spec.get("horizon"), dict) else {}
    if not (type(hz.get("steps")) is int and hz["steps"] >= 1):
        raise SystemExit(f"crocoddyl_ocp: spec field 'horizon.steps': {hz.get('steps')}: must be an integer >= 1")
    if not (isinstance(hz.get("step"), (int, float)) and 0 < hz["step"] < math.inf):
        raise SystemExit(f"crocoddyl_ocp: spec field 'horizon.step': {hz.get('step')}: must be a number > 0 (s)")
    if hz.get("integrator", "rk4") != "rk4":
        raise SystemExit(f"crocoddyl_ocp: spec field 'horizon.integrator': {hz['integrator']}: must be 'rk4'")
    nu, N, what = n - 2, hz["steps"], f"{n} coordinates, {n - 2} inputs"
    sizes = {"x0": 2 * n, "state_reference": 2 * n, "input_reference": nu, "ee_reference": 3, "weights.ee": 3,
             "weights.state": 2 * n, "weights.input": nu, "weights.terminal_ee": 3, "weights.terminal_state": 2 * n,
             "bounds.u_lower": nu, "bounds.u_upper": nu, "check.x": 2 * n, "check.u": nu, "check.xdot": 2 * n,
             "check.rk4": 2 * n, "check.ee": 3}  # fmt: skip
    for key, size in sizes.items():
        _numbers(_field(spec, key), key, size, what)
    A = spec.get("thrust_map")
    if not (isinstance(A, list) and len(A) == 4):
        raise SystemExit(f"crocoddyl_ocp: spec field 'thrust_map': {str(A)[:60]}: must be 4 rows of 4 numbers")
    for k, row in enumerate(A):
        _numbers(row, f"thrust_map[{k}]", 4, "[u_t; tau_b] = thrust_map f")
    for key, rows, size in (("X", N + 1, 2 * n), ("U", N, nu)):
        g = _field(spec, f"initial_guess.{key}")
        if not (isinstance(g, list) and len(g) == rows):
            raise SystemExit(f"crocoddyl_ocp: spec field 'initial_guess.{key}': must be {rows} rows (horizon.steps)")
        for k, row in enumerate(g):
            _numbers(row, f"initial_guess.{key}[{k}]", size, what)


def pinocchio_model(pin, mf):
    """(Pinocchio's model of the model file, the end effector's frame id); the module docstring."""
    model = pin.Model()
    model.gravity.linear = np.array([0.0, 0.0, -float(mf["gravity"])])
    quad, arm = mf["quadrotor"], mf["arm"]
    j = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root_joint")
    model.appendBodyToJoint(
        j, pin.Inertia(quad["mass"], np.zeros(3), np.array(quad["inertia"], float)), pin.SE3.Identity()
    )
    for k, joint in enumerate(arm["joints"]):
        origin = np.array(arm["mount"] if k == 0 else joint.get("origin", [0.0, 0.0, 0.0]), float)
        axis = np.array(joint["axis"], float)
        j = model.addJoint(
            j, pin.JointModelRevoluteUnaligned(axis / np.linalg.norm(axis)), pin.SE3(np.eye(3), origin), joint["name"]
        )
        if "link" in joint:
            link = joint["link"]
            inertia = pin.Inertia(link["mass"], np.array(link["com"], float), np.array(link["inertia"], float))
            model.appendBodyToJoint(j, inertia, pin.SE3.Identity())
    ee = pin.SE3(np.eye(3), np.array(arm["end_effector"], float))
    fid = model.addFrame(pin.Frame("end_effector", j, model.getFrameId(joint["name"]), ee, pin.FrameType.OP_FRAME))
    return model, fid


def thruster_geometry(thrust_map):
    """[(x_i, y_i, c_i)]: rotor i's position in the body plane and yaw torque per newton, from the
    spec's thrust_map (the module docstring); one line if a rotor does not push along body z."""
    A = np.asarray(thrust_map, float)
    if not np.allclose(A[0], 1.0):
        raise SystemExit(f"crocoddyl_ocp: spec field 'thrust_map[0]': {A[0].tolist()}: must be ones (thrust along z)")
    return [(-A[2, i], A[1, i], A[3, i]) for i in range(A.shape[1])]


def body_wrench(geometry, f):
    """The body-frame wrench [force; torque] of rotor thrusts f on rotors of thruster_geometry."""
    w = np.zeros(6)
    for (x, y, c), fi in zip(geometry, f):
        w[2] += fi
        w[3:] += fi * np.array([y, -x, c])  # [x, y, 0] x e3 = [y, -x, 0], and the drag torque c e3
    return w


def rk4_ours(f, x, u, h):
    """One RK4 step in OUR coordinates (the spec's discretization) of the vector field f."""
    k1 = f(x, u)
    k2 = f(x + 0.5 * h * k1, u)
    k3 = f(x + 0.5 * h * k2, u)
    k4 = f(x + h * k3, u)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
