"""Mission 1 (point stabilization) through the compiled closed loop vs the natural
alternative, measured in the same run: MuJoCo (runtime/export/mjcf.py, tests/mujoco_plant.py) as the plant,
stepped from Python, with the same controller evaluated per RK4 stage from Python
(the same CasADi closed-loop graph, called through CasADi's VM) and the same step.

The alternative integrates the same continuous-time loop: MuJoCo's forward dynamics
replaces the generated forward dynamics inside each RK4 stage, the controller and
observer come from runtime.control (laws.py, observer.py).  ``run()`` returns a dict for bench/run.py.

    .venv/bin/python bench/mission.py [--duration S]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # helpers; the package is imported as installed

from qrm_toolchain.runtime.control.laws import control_law  # noqa: E402
from qrm_toolchain.runtime.control.mixer import Actuation  # noqa: E402
from qrm_toolchain.runtime.control.references import COM_COLUMNS  # noqa: E402
from qrm_toolchain.runtime.model.params import resolve_params  # noqa: E402
from qrm_toolchain.runtime.model.shared import shared_model  # noqa: E402
from qrm_toolchain.runtime.simulation import loop as cl  # noqa: E402
from qrm_toolchain.runtime.simulation import mission as missions  # noqa: E402
from qrm_toolchain.runtime.simulation.run import simulate  # noqa: E402
from qrm_toolchain.runtime.simulation.state import initial_state  # noqa: E402


def _controller_function(S, mission, actuators):
    """(q, qd, z, ref row, pc) -> (tau, zdot): the loop's controller and Algorithm 1."""
    q, qd, z = ca.SX.sym("q", S.nq), ca.SX.sym("qd", S.nq), ca.SX.sym("z", 3)
    ref, pc = ca.SX.sym("ref", cl.ref_width(S)), ca.SX.sym("pc", S.n_params)
    com = cl.com_reference_derivatives(S, ref, pc)
    shape = ref[COM_COLUMNS : COM_COLUMNS + 3 * cl.n_refs(S)]
    c = control_law(S, q, qd, z, ca.vertcat(com, shape), pc, mission.controller, Actuation(actuators))
    return ca.Function("ctrl", [q, qd, z, ref, pc], [c["tau"], c["zdot"]])


def mujoco_loop(mission, duration, pp, actuators, h):
    """RK4 at step h with MuJoCo's mj_forward as the plant and the controller per stage, in Python."""
    from mujoco_plant import MujocoQRM

    S = shared_model()
    if mission.plant != "coupled":
        raise ValueError(f"bench/mission.py: plant {mission.plant!r}: the MuJoCo loop integrates [q, q']")
    plant = MujocoQRM(params=dict(zip(S.param_names, pp)))
    ctrl = _controller_function(S, mission, actuators)
    n, nq = int(round(duration / h)), S.nq
    ref = mission.reference().sample(np.arange(2 * n + 1) * h / 2)
    d = np.asarray(mission.disturbance, float)
    x = initial_state(mission, ref[0], pp, pp, S)

    def f(x, r):
        q, qd, z = x[0:nq], x[nq : 2 * nq], x[2 * nq : 2 * nq + 3]
        tau, zdot = ctrl(q, qd, z, r, pp)
        tau = np.asarray(tau).ravel()
        qdd = plant.mj_forward_dynamics(q, qd, tau + np.r_[d, np.zeros(nq - 3)])
        return np.r_[qd, qdd, np.asarray(zdot).ravel()]

    t0 = time.perf_counter()
    for k in range(n):
        a, m, b = ref[2 * k], ref[2 * k + 1], ref[2 * k + 2]
        k1 = f(x, a)
        k2 = f(x + h / 2 * k1, m)
        k3 = f(x + h / 2 * k2, m)
        k4 = f(x + h * k3, b)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return time.perf_counter() - t0, x


# Plain RK4 inside its stability edge (0.875 ms): the step the natural alternative can take.
RK4 = dict(dt=5e-4, method="rk4")


def run(duration: float = 2.0, repeats: int = 3) -> dict:
    """Mission 1 wall times, all in this run: the mission's own integrator (etd4, 2 ms) and
    compiled RK4 at 0.5 ms for the full 20 s; MuJoCo + Python with the same controller and
    RK4 at 0.5 ms over `duration` (extrapolated to 20 s); the fast path's error against RK4
    at 0.0625 ms."""
    m = missions.load("point-stabilization")
    pp, _, model = resolve_params(None)
    for kw in ({}, RK4):
        simulate(m, duration=0.01, **kw)  # build / load the compiled loops
    fast = fast_path(m, repeats)
    rk4_full = min(simulate(m, **RK4).metrics["wall_time_s"] for _ in range(repeats))
    rk4_short = min(simulate(m, duration=duration, **RK4).metrics["wall_time_s"] for _ in range(repeats))
    alt, x_alt = mujoco_loop(m, duration, pp, model.actuators, RK4["dt"])
    r = simulate(m, duration=duration, **RK4)
    alt_full = alt * m.duration / duration
    return {
        **fast,
        "arms": arms(repeats=max(repeats, 9)),
        "mission": m.name,
        "bench_duration_s": duration,
        "compiled_rk4_0.5ms_full_mission_wall_s": rk4_full,
        "compiled_rk4_0.5ms_wall_s": rk4_short,
        "mujoco_python_rk4_0.5ms_wall_s": alt,
        "mujoco_python_full_mission_estimate_s": alt_full,
        "ratio_same_step": alt / rk4_short,
        "ratio_vs_mission_default": alt_full / fast["fast_full_mission_wall_s"],
        "final_state_difference_vs_mujoco_plant": float(np.abs(r["q"][-1] - x_alt[0 : len(r["q"][-1])]).max()),
    }


def fast_path(m, repeats: int) -> dict:
    """Mission 1 with its own integrator (etd4 at 2 ms), timed warm, and its error against
    RK4 at 0.0625 ms, computed in the same run."""
    for _ in range(3):
        simulate(m)  # warm: rows cached, heap grown
    walls, calls = [], []
    for _ in range(max(repeats, 9)):
        t0 = time.perf_counter()
        walls.append(simulate(m).metrics["wall_time_s"])
        calls.append(time.perf_counter() - t0)  # the whole call, metrics included
    fast = simulate(m)
    h = RK4["dt"] / 8
    tight = simulate(m, dt=h, method="rk4")
    s = int(round(m.dt / h))
    n = len(fast["t"])
    err = {k: float(np.abs(fast[k] - tight[k][::s][:n]).max()) for k in ("eta_qm", "eta_ee")}
    return {
        "mission_integrator": f"{m.method} dt = {m.dt}",
        "mission_wall_s": min(walls),
        "mission_wall_median_s": float(np.median(walls)),
        "mission_call_wall_median_s": float(np.median(calls)),
        "mission_call_wall_min_s": min(calls),
        "fast_full_mission_wall_s": min(walls),
        "com_error_vs_rk4_0.0625ms_m": err["eta_qm"],
        "ee_error_vs_rk4_0.0625ms_m": err["eta_ee"],
        "final_com_error": fast.metrics["final_com_error"],
        "observer_time_to_1pct": fast.metrics["observer_time_to_1pct"],
    }


# Real-time factors for the example arms' point stabilization (issue 9's targets).
ARM_TARGETS = {
    "three-joint-point-stabilization": 300.0,
    "six-joint-point-stabilization": 100.0,
    "lsh330-point-stabilization": None,
}
MISSION1_TARGET_MS = 30.0


def arms(repeats: int = 9) -> dict:
    """Warm wall time of each example arm's point stabilization inside runtime.simulate
    (its own integrator and step), best of `repeats`, and its real-time factor."""
    out = {}
    for name in ARM_TARGETS:
        m = missions.load(name)
        simulate(m)  # build / load the compiled loop, warm rows
        wall = min(simulate(m).metrics["wall_time_s"] for _ in range(repeats))
        out[name] = {"wall_s": wall, "real_time_factor": m.duration / wall}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0)
    a = ap.parse_args()
    report(run(a.duration))


def report(res: dict) -> None:
    for k, v in res.items():
        print(f"{k:40s} {v}")
    print(f"compiled RK4 vs MuJoCo + Python (same controller, RK4, same 0.5 ms step): {res['ratio_same_step']:.0f}x")
    print(
        f"mission 1 as simulate() runs it ({res['mission_integrator']}): {1e3 * res['mission_wall_s']:.1f} ms warm, "
        f"{res['ratio_vs_mission_default']:.0f}x faster than the MuJoCo + Python loop (target >= 20x)"
    )
    ms = 1e3 * res["mission_wall_s"]
    print(
        f"mission 1 warm inside runtime.simulate: {ms:.1f} ms (target <= {MISSION1_TARGET_MS:g} ms: "
        f"{'met' if ms <= MISSION1_TARGET_MS else 'NOT met'})"
    )
    for name, a in res.get("arms", {}).items():
        target = ARM_TARGETS[name]
        met = target is not None and a["real_time_factor"] >= target
        mark = "" if target is None else f" (target >= {target:g}x: {'met' if met else 'NOT met'})"
        print(f"{name}: {1e3 * a['wall_s']:.1f} ms warm for 20 s, {a['real_time_factor']:.0f}x real time{mark}")


if __name__ == "__main__":
    main()
