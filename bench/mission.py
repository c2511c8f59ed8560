"""Mission 1 (point stabilization) through the compiled closed loop vs the natural
alternative, measured in the same run: MuJoCo (tests/mujoco_model.py) as the plant,
stepped from Python, with the same controller evaluated per RK4 stage from Python
(the same CasADi closed-loop graph, called through CasADi's VM) and the same step.

The alternative integrates the same continuous-time loop: MuJoCo's forward dynamics
replaces the generated forward dynamics inside each RK4 stage, the controller and
observer come from runtime.controller.  ``run()`` returns a dict for bench/run.py.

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
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from runtime import closed_loop as cl  # noqa: E402
from runtime import missions  # noqa: E402
from runtime.controller import control_law  # noqa: E402
from runtime.simulation import initial_state, resolve_params, simulate  # noqa: E402


def _controller_function(mission, actuators):
    """(q, qd, z, ref30, pc) -> (tau, zdot): the loop's controller and Algorithm 1."""
    q, qd, z = ca.SX.sym("q", 8), ca.SX.sym("qd", 8), ca.SX.sym("z", 3)
    ref, pc = ca.SX.sym("ref", 30), ca.SX.sym("pc", cl.NP)
    com = cl.com_reference_derivatives(ref, pc)
    c = control_law(q, qd, z, ca.vertcat(com, ref[15:24]), pc, mission.controller, actuators)
    return ca.Function("ctrl", [q, qd, z, ref, pc], [c["tau"], c["zdot"]])


def mujoco_loop(mission, duration, pp, actuators):
    """RK4 with MuJoCo's mj_forward as the plant and the controller per stage, in Python."""
    from mujoco_model import MujocoQRM
    plant = MujocoQRM(params=dict(zip(
        ("m0", "m1", "I0xx", "I0yy", "I0zz", "I0xy", "I0xz", "I0yz", "I1xx", "I1yy", "I1zz",
         "I1xy", "I1xz", "I1yz", "l", "g"), pp)))
    ctrl = _controller_function(mission, actuators)
    h = mission.dt
    n = int(round(duration / h))
    ref = mission.reference().sample(np.arange(2 * n + 1) * h / 2)
    d = np.asarray(mission.disturbance, float)
    x = initial_state(mission, ref[0], pp, pp)

    def f(x, r):
        q, qd, z = x[0:8], x[8:16], x[16:19]
        tau, zdot = ctrl(q, qd, z, r, pp)
        tau = np.asarray(tau).ravel()
        qdd = plant.mj_forward_dynamics(q, qd, tau + np.r_[d, np.zeros(5)])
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


def run(duration: float = 2.0, repeats: int = 3) -> dict:
    """Wall times of the compiled loop (full mission and `duration`) and of the MuJoCo +
    Python loop over `duration` (extrapolated per simulated second), same step."""
    m = missions.load("point-stabilization")
    pp, _, model = resolve_params(None)
    simulate(m, duration=0.01)                      # build / load the compiled loop
    full = min(simulate(m).metrics["wall_time_s"] for _ in range(repeats))
    short = min(simulate(m, duration=duration).metrics["wall_time_s"] for _ in range(repeats))
    alt, x_alt = mujoco_loop(m, duration, pp, model.actuators)
    r = simulate(m, duration=duration)
    agree = float(np.abs(r["q"][-1] - x_alt[0:8]).max())
    fast = fast_path(m, repeats)
    return {**fast,
        "mission": m.name, "dt": m.dt, "bench_duration_s": duration,
        "compiled_full_mission_wall_s": full, "compiled_wall_s": short,
        "mujoco_python_wall_s": alt, "ratio": alt / short,
        "mujoco_python_full_mission_estimate_s": alt * m.duration / duration,
        "final_state_difference": agree,
    }


FAST = dict(dt=2e-3, method="etd4")     # mission 1's speed configuration (docs/reproduction.md)


def fast_path(m, repeats: int) -> dict:
    """Mission 1 through the exponential integrator at 2 ms, timed warm, and its error
    against RK4 at the mission's dt / 8 (0.0625 ms), computed in the same run."""
    simulate(m, duration=0.01, **FAST)
    walls = [simulate(m, **FAST).metrics["wall_time_s"] for _ in range(max(repeats, 5))]
    fast = simulate(m, **FAST)
    tight = simulate(m, dt=m.dt / 8)
    s = int(round(FAST["dt"] / (m.dt / 8)))
    n = len(fast["t"])
    err = {k: float(np.abs(fast[k] - tight[k][::s][:n]).max()) for k in ("eta_qm", "eta_ee")}
    return {"fast_path": f"{FAST['method']} dt = {FAST['dt']}", "fast_full_mission_wall_s": min(walls),
            "fast_full_mission_wall_median_s": float(np.median(walls)),
            "fast_com_error_vs_rk4_dt/8_m": err["eta_qm"], "fast_ee_error_vs_rk4_dt/8_m": err["eta_ee"],
            "fast_final_com_error": fast.metrics["final_com_error"],
            "fast_observer_time_to_1pct": fast.metrics["observer_time_to_1pct"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0)
    a = ap.parse_args()
    res = run(a.duration)
    for k, v in res.items():
        print(f"{k:40s} {v}")
    print(f"speed-up of the compiled closed loop over MuJoCo + Python (same controller, RK4, same step): {res['ratio']:.0f}x")
    print(f"fast path ({res['fast_path']}): mission 1 in {1e3 * res['fast_full_mission_wall_s']:.1f} ms warm, "
          f"{res['mujoco_python_full_mission_estimate_s'] / res['fast_full_mission_wall_s']:.0f}x the MuJoCo + Python loop")


if __name__ == "__main__":
    main()
