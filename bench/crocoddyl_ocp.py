"""The NMPC's Crocoddyl anchor (issue 24, "Anchors"): the bench OCP of a spec file, solved by Crocoddyl.

Run with the Crocoddyl venv (bench/crocoddyl_env.sh), never the project's: it imports neither
qrm_toolchain nor .venv's pin 4.1.0 (crocoddyl 3.2.1 needs pin 4.0.0's ABI)::

    $(bash bench/crocoddyl_env.sh | cut -d' ' -f1) bench/crocoddyl_ocp.py SPEC.json [--threads 1]

Prints one JSON object: the equivalence errors against the spec's "check" point, the cost of
the same trajectories under the spec's and Crocoddyl's conventions, and per solver (BoxFDDP,
FDDP without the bounds, mim-solvers' CSQP) the time per iteration, the iterations and time
to converge, the final cost, bound violation and terminal errors, and the warm-started
one-iteration MPC step.  docs/nmpc-anchor.md reports the numbers and the mapping.

The model (built here from the model file, the conventions of bench/run.py): a FreeFlyer base
named ``root_joint`` (what crocoddyl's thruster actuation looks for) carrying the quadrotor
(m0, I0), then each arm joint a RevoluteUnaligned about its axis at its origin (joint 1: the
mount) with its link, and an operational frame at the end effector.  The same physical system
as the spec's (paper eq. (1), (9)) in other coordinates:

* q_pin = [p, quaternion(R0(Phi)), theta], R0 = Rz(phi_y) Ry(phi_p) Rx(phi_r);
  v_pin = [R0^T pdot, omega_b = T(Phi) Phidot, thetadot] (body twist, Pinocchio's local frame).
* Accelerations: pddot = R0 (a_lin + omega_b x v_lin), Phiddot = T^-1 (a_ang - Tdot Phidot).
* Input: ActuationModelFloatingBaseThrusters, thruster i at (x_i, y_i, 0) = (-A[2][i], A[1][i], 0)
  pushing along body z with yaw torque A[3][i] f_i (A the spec's thrust_map): the body wrench is
  [0 0 u_t, tau_b] = A f, the spec's (u_t R0 e3 in the world is R0 [0 0 u_t] in the body; T^T tau_b
  is the same body torque's Euler-coordinate force); the joint torques pass through.
* Cost: the end-effector and input residuals are the spec's exactly; the state residual is
  Pinocchio's difference (the tangent-space log, ordered [p, R, theta, v_lin, omega, thetadot]
  like our x) with the spec's weights index by index: equal to the spec's (x - xbar) to first
  order at a level reference, not beyond (the JSON's "cost" section measures how far).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
COMPLEX_STEP = 1e-30  # Tdot by the complex step: exact to rounding, T is analytic
CONVERGE_MAXITER = 500
FIXED_ITERATIONS = 10
REFERENCE_TH_STOP = 1e-14  # the reference solution: BoxFDDP converged as far as it goes
NEVER = 1e-300  # a stop tolerance never met (crocoddyl refuses 0)


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec", type=Path, help="the OCP spec (JSON)")
    ap.add_argument("--model-file", type=Path, help="default: models/<spec model>.toml")
    ap.add_argument("--threads", type=int, default=1, help="OMP_NUM_THREADS and the problem's nthreads")
    ap.add_argument("--repeats", type=int, default=200, help="repeats of the fixed-iteration and MPC-step solves")
    ap.add_argument("--converge-repeats", type=int, default=50, help="repeats of the solves to convergence")
    ap.add_argument("--th-stop", type=float, default=1e-9, help="(Box)FDDP's stop: sum |Q_u|^2 below this")
    ap.add_argument("--kkt-tol", type=float, default=1e-4, help="CSQP's termination_tolerance (KKT inf-norm)")
    args = ap.parse_args(argv)
    if args.threads < 1:
        ap.error(f"--threads: {args.threads}: must be >= 1")
    return args


# ---------------------------------------------------------------- coordinates (no pinocchio)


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
    z = 0.0 * cr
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
    nv = xp.size - (xp.size - 1) // 2 - 1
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
    hz = spec.get("horizon", {})
    if not (isinstance(hz.get("steps"), int) and hz["steps"] >= 1):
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


class Anchor:
    """The spec's OCP in Crocoddyl: state, actuation, the differential models, the problems."""

    def __init__(self, croc, pin, spec, mf, threads):
        self.croc, self.pin, self.spec, self.threads = croc, pin, spec, threads
        self.model, self.fid = pinocchio_model(pin, mf)
        self.state = croc.StateMultibody(self.model)
        self.actuation = croc.ActuationModelFloatingBaseThrusters(self.state, self.thrusters())
        self.nu = self.actuation.nu
        self.h, self.N = spec["horizon"]["step"], spec["horizon"]["steps"]
        self.lb, self.ub = np.array(spec["bounds"]["u_lower"]), np.array(spec["bounds"]["u_upper"])
        self.phi_ref = np.array(spec["state_reference"][3:6])

    def thrusters(self):
        A = np.array(self.spec["thrust_map"])
        if not np.allclose(A[0], 1.0):
            raise SystemExit(f"crocoddyl_ocp: thrust_map row 0 {A[0].tolist()}: rotors must push along body z")
        out = []
        for i in range(A.shape[1]):
            pose = self.pin.SE3(np.eye(3), np.array([-A[2, i], A[1, i], 0.0]))
            kind = self.croc.ThrusterType.CW if A[3, i] >= 0 else self.croc.ThrusterType.CCW
            out.append(self.croc.Thruster(pose, abs(A[3, i]), kind))  # CW adds +c f_i e3, CCW -c f_i e3
        return out

    def costs(self, terminal):
        c, s, w = self.croc, self.spec, self.spec["weights"]
        wee, wx = (w["terminal_ee"], w["terminal_state"]) if terminal else (w["ee"], w["state"])
        costs = c.CostModelSum(self.state, self.nu)
        ee = c.ResidualModelFrameTranslation(self.state, self.fid, np.array(s["ee_reference"]), self.nu)
        costs.addCost("ee", c.CostModelResidual(self.state, c.ActivationModelWeightedQuad(np.array(wee)), ee), 1.0)
        xbar = to_pin(np.array(s["state_reference"]))
        xres = c.ResidualModelState(self.state, xbar, self.nu)
        costs.addCost("state", c.CostModelResidual(self.state, c.ActivationModelWeightedQuad(np.array(wx)), xres), 1.0)
        if not terminal:
            ures = c.ResidualModelControl(self.state, np.array(s["input_reference"]))
            wu = c.ActivationModelWeightedQuad(np.array(w["input"]))
            costs.addCost("input", c.CostModelResidual(self.state, wu, ures), 1.0)
        return costs

    def differential(self, terminal=False, constrained=False):
        c = self.croc
        if not constrained:
            return c.DifferentialActionModelFreeFwdDynamics(self.state, self.actuation, self.costs(terminal))
        cons = c.ConstraintModelManager(self.state, self.nu)
        ures = c.ResidualModelControl(self.state, self.nu)
        cons.addConstraint("u_bounds", c.ConstraintModelResidual(self.state, ures, self.lb, self.ub))
        return c.DifferentialActionModelFreeFwdDynamics(self.state, self.actuation, self.costs(terminal), cons)

    def integrated(self, dam, step, euler=False):
        c = self.croc
        if euler:
            return c.IntegratedActionModelEuler(dam, step)
        return c.IntegratedActionModelRK(dam, c.RKType.four, step)

    def problem(self, bounds=True, constrained=False, euler=False):
        """The shooting problem: N RK4 intervals (Euler for the cost comparison), the terminal cost."""
        running = self.integrated(self.differential(constrained=constrained), self.h, euler)
        if bounds:
            running.u_lb, running.u_ub = self.lb, self.ub
        terminal = self.integrated(self.differential(terminal=True), 0.0, euler)
        x0 = to_pin(np.array(self.spec["x0"]))
        p = self.croc.ShootingProblem(x0, [running] * self.N, terminal)
        p.nthreads = self.threads
        return p

    def guess(self):
        g = self.spec["initial_guess"]
        return [to_pin(np.array(x)) for x in g["X"]], [np.array(u, float) for u in g["U"]]

    def ee(self, x_ours):
        pin, data = self.pin, self.model.createData()
        pin.framesForwardKinematics(self.model, data, to_pin(x_ours)[: self.model.nq])
        return data.oMf[self.fid].translation.copy()


# ---------------------------------------------------------------- equivalence and costs


def vector_field(an, dam, data, x, u):
    """Our x' = [qd; qdd] from Crocoddyl's differential model at our x."""
    dam.calc(data, to_pin(x), u)
    return np.r_[x[x.size // 2 :], accel_ours(x, np.array(data.xout))]


def rk4_ours(f, x, u, h):
    """One RK4 step in OUR coordinates (the spec's discretization) of the vector field f."""
    k1 = f(x, u)
    k2 = f(x + 0.5 * h * k1, u)
    k3 = f(x + 0.5 * h * k2, u)
    k4 = f(x + h * k3, u)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def equivalence(an):
    """Crocoddyl's model at the spec's check point against the spec's x', RK4 step and ee."""
    chk = an.spec["check"]
    x, u = np.array(chk["x"]), np.array(chk["u"])
    dam = an.differential()
    data = dam.createData()
    xdot = vector_field(an, dam, data, x, u)
    iam = an.integrated(an.differential(), an.h)
    idata = iam.createData()
    iam.calc(idata, to_pin(x), u)
    lie = from_pin(np.array(idata.xnext), x[3:6])
    euler = rk4_ours(lambda y, v: vector_field(an, dam, data, y, v), x, u, an.h)
    rk4, xd = np.array(chk["rk4"]), np.array(chk["xdot"])
    return {
        "xdot_max_abs_error": float(np.abs(xdot - xd).max()),
        "xdot_max_rel_error": float(np.abs(xdot - xd).max() / np.abs(xd).max()),
        "roundtrip_max_abs_error": float(np.abs(from_pin(to_pin(x), x[3:6]) - x).max()),
        "ee_max_abs_error": float(np.abs(an.ee(x) - np.array(chk["ee"])).max()),
        "rk4_our_coordinates_max_abs_error": float(np.abs(euler - rk4).max()),
        "rk4_crocoddyl_lie_group_max_abs_difference": float(np.abs(lie - rk4).max()),
        "rk4_step_max_abs_change": float(np.abs(rk4 - x).max()),
    }


def spec_cost(an, X, U):
    """The spec's J on a trajectory in our coordinates (rectangle rule, Euler-coordinate residual)."""
    s, w = an.spec, an.spec["weights"]
    xbar, ubar, pee = (np.array(s[k]) for k in ("state_reference", "input_reference", "ee_reference"))

    def stage(x, wee, wx):
        return np.dot(wee, (an.ee(x) - pee) ** 2) + np.dot(wx, (x - xbar) ** 2)

    run = sum(stage(x, w["ee"], w["state"]) + np.dot(w["input"], (u - ubar) ** 2) for x, u in zip(X[:-1], U))
    return float(an.h * 0.5 * run + 0.5 * stage(X[-1], w["terminal_ee"], w["terminal_state"]))


def costs(an, xs, us):
    """One trajectory's cost: the spec's, Crocoddyl's with Euler steps (the state residual alone
    differs) and Crocoddyl's with RK4 (also the running cost integrated over the RK stages)."""
    X = [from_pin(np.array(x), an.phi_ref) for x in xs]
    return {
        "spec": spec_cost(an, X, [np.array(u) for u in us]),
        "crocoddyl_euler": float(an.problem(euler=True).calc(xs, us)),
        "crocoddyl_rk4": float(an.problem().calc(xs, us)),
    }


# ---------------------------------------------------------------- solvers


def make_solver(an, kind, args):
    c = an.croc
    if kind == "boxfddp":
        s = c.SolverBoxFDDP(an.problem())
    elif kind == "fddp":
        s = c.SolverFDDP(an.problem(bounds=False))
    else:
        import mim_solvers

        s = mim_solvers.SolverCSQP(an.problem(bounds=False, constrained=True))
    set_tolerance(s, kind, args)
    return s


def set_tolerance(s, kind, args, off=False):
    """The stop test; off: never met, for solves of a fixed iteration count."""
    if kind == "csqp":
        s.termination_tolerance = NEVER if off else args.kkt_tol
    else:
        s.th_stop = NEVER if off else args.th_stop


def median_time(fn, repeats):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts)


def summary(an, s, kind):
    """Final cost, stop value, bounds, gaps and terminal errors of a solver's last solution."""
    us = np.array(s.us)
    xN = from_pin(np.array(s.xs[-1]), an.phi_ref)
    viol = np.maximum(np.maximum(an.lb - us, us - an.ub), 0.0).max()
    return {
        "iterations": int(s.iter),
        "cost": float(s.cost),
        "stop": float(s.stop) if kind != "csqp" else float(s.KKT),
        "max_bound_violation": float(viol),
        "max_gap": float(s.ffeas),
        "terminal_ee_error": float(np.linalg.norm(an.ee(xN) - np.array(an.spec["ee_reference"]))),
        "terminal_state_max_abs_error": float(np.abs(xN - np.array(an.spec["state_reference"])).max()),
    }


def reference_solution(an):
    """BoxFDDP at REFERENCE_TH_STOP: the bounded OCP's solution that every solver is measured from."""
    s = an.croc.SolverBoxFDDP(an.problem())
    s.th_stop = REFERENCE_TH_STOP
    xs0, us0 = an.guess()
    s.solve(xs0, us0, CONVERGE_MAXITER, False)
    return {"iterations": int(s.iter), "stop": float(s.stop), "cost": float(s.cost)}, np.array(s.us)


def measure(an, kind, args, u_ref):
    """Converge (time, iterations, the solution's numbers), fixed-count iterations and the MPC step."""
    s = make_solver(an, kind, args)
    xs0, us0 = an.guess()
    converged = bool(s.solve(xs0, us0, CONVERGE_MAXITER, False))
    out = {"converged": converged, **summary(an, s, kind)}
    out["max_abs_du_from_reference"] = float(np.abs(np.array(s.us) - u_ref).max())
    if kind == "csqp":
        out.update(qp_iterations_last=int(s.qp_iters), eps_abs=float(s.eps_abs), eps_rel=float(s.eps_rel))
    sol_xs, sol_us = [np.array(x) for x in s.xs], [np.array(u) for u in s.us]
    out["solve_s"] = median_time(lambda: s.solve(xs0, us0, CONVERGE_MAXITER, False), args.converge_repeats)
    out["solve_per_iteration_s"] = out["solve_s"] / max(out["iterations"], 1)
    set_tolerance(s, kind, args, off=True)
    out["fixed_s"] = median_time(lambda: s.solve(xs0, us0, FIXED_ITERATIONS, False), args.repeats)
    out["fixed_iterations"] = int(s.iter)
    out["per_iteration_s"] = out["fixed_s"] / max(int(s.iter), 1)
    x0 = np.array(s.problem.x0)
    s.problem.x0 = sol_xs[1]
    warm_x, warm_u = sol_xs[1:] + [sol_xs[-1]], sol_us[1:] + [sol_us[-1]]
    out["mpc_step_1iter_s"] = median_time(lambda: s.solve(warm_x, warm_u, 1, False), args.repeats)
    s.problem.x0 = x0
    return out, (sol_xs, sol_us)


def problem_times(an, repeats):
    """One calc (the rollout's cost and dynamics) and one calcDiff (all derivatives) of the problem."""
    p, (xs, us) = an.problem(), an.guess()
    return {
        "calc_s": median_time(lambda: p.calc(xs, us), repeats),
        "calcDiff_s": median_time(lambda: p.calcDiff(xs, us), repeats),
    }


def versions(croc, pin):
    from importlib.metadata import PackageNotFoundError, version

    out = {"crocoddyl": croc.__version__, "pinocchio": pin.__version__, "python": sys.version.split()[0]}
    try:
        out["mim_solvers"] = version("mim-solvers")
    except PackageNotFoundError:
        out["mim_solvers"] = None
    return out


def main(argv=None):
    args = parse_args(argv)
    os.environ["OMP_NUM_THREADS"] = str(args.threads)  # before libgomp starts (crocoddyl's import)
    import crocoddyl
    import pinocchio

    load0 = list(os.getloadavg())
    spec = json.loads(args.spec.read_text())
    model_path, mf = read_model_file(spec, args.model_file)
    validate_spec(spec, mf)
    an = Anchor(crocoddyl, pinocchio, spec, mf, args.threads)
    report = {
        "spec": str(args.spec),
        "model_file": str(model_path),
        "versions": versions(crocoddyl, pinocchio),
        "threads": {"OMP_NUM_THREADS": os.environ["OMP_NUM_THREADS"], "problem_nthreads": an.problem().nthreads},
        "horizon": {"steps": an.N, "step": an.h, "nx_pin": an.state.nx, "ndx": an.state.ndx, "nu": an.nu},
        "settings": {
            "th_stop": args.th_stop,
            "kkt_tol": args.kkt_tol,
            "repeats": args.repeats,
            "converge_repeats": args.converge_repeats,
            "fixed_iterations": FIXED_ITERATIONS,
        },
        "equivalence": equivalence(an),
        "solvers": {},
    }
    report["cost_initial_guess"] = costs(an, *an.guess())
    report["problem"] = problem_times(an, args.repeats)
    report["reference_solution"], u_ref = reference_solution(an)
    kinds = ["boxfddp", "fddp"] + (["csqp"] if report["versions"]["mim_solvers"] else [])
    for kind in kinds:
        report["solvers"][kind], sol = measure(an, kind, args, u_ref)
        report["solvers"][kind]["cost_of_solution"] = costs(an, *sol)
    report["load_average"] = {"start": load0, "end": list(os.getloadavg()), "cpus": os.cpu_count()}
    json.dump(report, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
