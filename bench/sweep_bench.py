"""`make bench`'s sweep part: Monte Carlo at the speed of the batched closed loop, in ONE run.

Prints, all measured in this run:
  * mission1-mc, RUNS runs (default its 1,000), wall time of `qrm sweep` with WORKERS local
    processes (default 2): the real path, process start-up, drawing, journal and summary
    included; with --serial the same sweep with $QRM_SWEEP_SERIAL=1 (simulate per run);
  * CPU per 20-s mission inside a sweep (one process, thread CPU time of a worker's
    executors.run_chunk over TASKS tasks, and of one_run.run_one over the same tasks: the
    same-run ratio), the paper's arm and the six-joint arm (a six-joint mission1-mc: the
    same scenario on six-joint-point-stabilization);
  * the closed loop alone: microseconds per step of the serial compiled loop
    (driver.ClosedLoop.run) and per lane-step of the sweep's batched one (batch.BatchLoop.run,
    computing only the log columns a row reads), the best of REPS repetitions of STEPS
    steps, and the batch's share of the machine's floating-point peak: operations per step
    (the arithmetic instructions of that step's
    SX expansion: +, -, *, /, sqrt, sin, ... each one operation; a fused multiply-add is
    two of them) x steps / time on one core, against one core's peak: the clock
    (/proc/cpuinfo) x 16 double operations per cycle (AVX2: two 4-wide FMA pipes; the
    flags are read and the width stated) -- the machine's share with every core busy.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

from qrm_toolchain.formats.resources import shipped
from qrm_toolchain.runtime.simulation import batch, batch_run
from qrm_toolchain.runtime.simulation.batch_c import LANES
from qrm_toolchain.runtime.sweep import one_run
from qrm_toolchain.runtime.sweep.executors import run_chunk
from qrm_toolchain.runtime.sweep.spec import SweepError, load_spec, parse_spec

_NOT_OPS = {ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST}


def _spec_for(mission: str | None):
    """mission1-mc, or its scenario on another mission (a 20-s mission of another arm)."""
    if mission is None:
        return load_spec("mission1-mc")
    import tomllib

    text = shipped("sweep", "mission1-mc", field="spec", error=SweepError).read_text()
    data = tomllib.loads(text.replace('mission = "point-stabilization"', f'mission = "{mission}"'))
    return parse_spec(data, src=f"mission1-mc on {mission}")


def sweep_wall(runs: int, workers: int, serial: bool) -> float:
    """Wall seconds of `qrm sweep` (RUNS runs of mission1-mc) in a fresh process."""
    text = shipped("sweep", "mission1-mc", field="spec", error=SweepError).read_text()
    with tempfile.TemporaryDirectory() as tmp:
        spec = Path(tmp, "mc.toml")
        spec.write_text(text.replace("runs = 1000", f"runs = {runs}"))
        env = dict(os.environ, **({batch.SERIAL_ENV: "1"} if serial else {}))
        argv = [sys.executable, "-m", "qrm_toolchain.runtime", "sweep", str(spec), "--out", str(Path(tmp, "o"))]
        argv += ["--workers", str(workers), "--no-progress"]
        t = time.perf_counter()
        subprocess.run(argv, check=True, env=env, stdout=subprocess.DEVNULL)
        return time.perf_counter() - t


def mission_cpu(spec, tasks: int) -> tuple[float, float]:
    """CPU seconds per mission (this thread) of a sweep worker's chunk (executors.run_chunk:
    the batch, LANES tasks per run_batch) and of run_one over the same tasks."""
    todo = [(0, r, spec.controllers[0]) for r in range(tasks)]
    run_chunk(spec, todo[:LANES])  # warm: the loops and the batched loop compiled or loaded
    t = time.thread_time()
    batched = run_chunk(spec, todo)
    tb = time.thread_time() - t
    t = time.thread_time()
    serial = [one_run.run_one(spec, *task) for task in todo]
    ts = time.thread_time() - t
    assert [r["success"] for r in batched] == [r["success"] for r in serial]
    return tb / tasks, ts / tasks


def step_ops(step) -> int:
    """Arithmetic operations of one step (its SX expansion; an FMA-able pair counts two)."""
    e = step.expand()
    return sum(1 for k in range(e.n_instructions()) if e.instruction_id(k) not in _NOT_OPS)


def _best(fn, reps: int) -> float:
    best = np.inf
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def loop_speed(spec, steps: int, reps: int) -> tuple[float, float, int, int]:
    """(serial us per step, batched us per lane-step, operations per step of the serial
    step and of the sweep's batched step: only the log columns its rows read)."""
    spec = dataclasses.replace(spec, duration=steps * (spec.dt or 0.002) + 0.1)
    setups = [batch_run.setup(*one_run._task_run(spec, 0, r, spec.controllers[0])) for r in range(LANES)]
    loop = setups[0].loop
    lanes = [batch.Lane(s.x0, s.inputs, steps) for s in setups]
    cols, _ = batch_run.field_columns(loop, one_run.ROW_FIELDS)
    bl = batch.batch_loop(loop, cols)
    h, rows = setups[0].mission.dt, loop.rows_per_step
    serial = _best(lambda: loop.run(lanes[0].x0, lanes[0].inputs.rows(0, rows * steps + 1), h, steps), reps)
    batched = _best(lambda: bl.run(lanes, h), reps)
    ops = step_ops(loop.step_function), step_ops(batch.pruned_step(loop.step_function, cols))
    return serial / steps * 1e6, batched / steps / LANES * 1e6, *ops


def peak() -> tuple[float, int, str]:
    """The machine's double-precision peak (operations/s), its cores, how it was reckoned."""
    info = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    mhz = max((float(line.split(":")[1]) for line in info.splitlines() if line.startswith("cpu MHz")), default=0.0)
    flags = next((line.split(":")[1].split() for line in info.splitlines() if line.startswith("flags")), [])
    cores = len(os.sched_getaffinity(0))
    width = 8 if "avx512f" in flags else 4 if "avx2" in flags else 2
    per_cycle = 2 * width * (2 if "fma" in flags else 1)  # two FMA pipes
    unit = "FMA" if "fma" in flags else "mul+add"
    text = f"{cores} cores x {mhz:.0f} MHz x {per_cycle} (2 pipes x {width}-wide {unit})"
    return cores * mhz * 1e6 * per_cycle, cores, text


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=1000, help="mission1-mc runs for the wall time (default 1000)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--tasks", type=int, default=4 * LANES, help="missions for the CPU figures")
    p.add_argument("--serial", action="store_true", help="also the wall time of the serial path")
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--reps", type=int, default=40)
    p.add_argument("--no-six-joint", action="store_true")
    a = p.parse_args(argv)
    print(f"sweep bench: LANES = {LANES}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    arms = [("paper", None)] + ([] if a.no_six_joint else [("six_joint", "six-joint-point-stabilization")])
    flops, cores, how = peak()
    for name, mission in arms:
        spec = _spec_for(mission)
        tb, ts = mission_cpu(spec, a.tasks)
        us_s, us_b, ops_all, ops = loop_speed(spec, a.steps, a.reps)
        rate = ops / (us_b * 1e-6) / (flops / cores)  # one core's rate over one core's peak
        print(
            f"{name:9s} CPU per 20-s mission in a sweep: batched {tb * 1e3:.1f} ms, serial {ts * 1e3:.1f} ms "
            f"(serial / batched {ts / tb:.2f}); the loop alone: serial {us_s:.3f} us/step, batched "
            f"{us_b:.3f} us/lane-step ({us_s / us_b:.2f}x); {ops} ops/step (the serial step's {ops_all}) -> "
            f"{ops / us_b * 1e-3:.2f} Gop/s per core = {100 * rate:.1f} % of the peak"
        )
    print(f"peak: {flops * 1e-9:.1f} Gop/s = {how}")
    wall = sweep_wall(a.runs, a.workers, False)
    line = f"mission1-mc {a.runs} runs, {a.workers} workers, qrm sweep wall: batched {wall:.1f} s"
    if a.serial:
        ws = sweep_wall(a.runs, a.workers, True)
        line += f", serial {ws:.1f} s (serial / batched {ws / wall:.2f})"
    print(line + " (target <= 5 s)")


if __name__ == "__main__":
    main()
