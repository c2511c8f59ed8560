"""`make bench`'s sweep-scale part: a sweep's cost against its run count, each size in a fresh
process, measured in one run (issue 25, item 4).

``python bench/sweep_scale.py [--runs 1000 10000 100000] [--workers 2] [--duration 0.01]``

Per run count N: the smoke spec (every perturbation) with one controller, N runs of
DURATION seconds, swept by ``main_sweep`` (`qrm sweep`'s work: draws, the local process
pool, the journal, the streamed summary, the figures) in a child process of its own.
Printed: the wall time of the runs and of the summary and files after them, the wall per
run, the parent's peak RSS (VmHWM: the journal's offsets, the summary's state; what would
grow with N) and the largest worker's; then, between each pair of sizes, the marginal cost
of a run -- wall, and parent peak RSS per 1,000 runs: a linear cost is the same marginal
wall at every size (the fixed costs, pool start and figures, cancel out)."""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from qrm_toolchain.runtime.sweep.spec import SWEEP_DIR


def _spec(directory: Path, runs: int, duration: float) -> Path:
    text = (SWEEP_DIR / "smoke.toml").read_text()
    text = text.replace("runs = 2\n", f"runs = {runs}\n").replace("duration = 2.0", f"duration = {duration}")
    text = text.replace('controllers = ["ndobc", "no-observer", "pd"]', 'controllers = ["ndobc"]')
    path = directory / f"scale-{runs}.toml"
    path.write_text(text)
    return path


def _hwm_kib() -> int:
    """This process's peak resident set (VmHWM), KiB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1])
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss


def one(spec: str, out: str, workers: int) -> dict:
    """The child's work: one sweep, its walls and peaks."""
    from qrm_toolchain.runtime.sweep.campaign import main_sweep

    t0 = time.perf_counter()
    summary, _, wall = main_sweep(spec, out, "processes", workers, progress=False)
    total = time.perf_counter() - t0
    runs = sum(g["runs"] for g in summary["groups"])
    return {
        "runs": runs,
        "run_s": wall,
        "summary_s": total - wall,
        "parent_kib": _hwm_kib(),
        "worker_kib": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss,
        "journal_bytes": (Path(out) / "runs.csv").stat().st_size,
    }


def measure(runs: int, workers: int, duration: float, directory: Path) -> dict:
    spec = _spec(directory, runs, duration)
    r = subprocess.run(
        [sys.executable, __file__, "--one", str(spec), str(directory / f"out-{runs}"), "--workers", str(workers)],
        capture_output=True,
        text=True,
        check=False,
    )
    if r.returncode:
        raise SystemExit(f"sweep of {runs} runs failed ({r.returncode}): {r.stderr.strip()[-400:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, nargs="+", default=[1000, 10000])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=0.01, help="seconds of each run (short: the sweep's own cost)")
    ap.add_argument("--one", nargs=2, metavar=("SPEC", "OUT"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        print(json.dumps(one(*a.one, a.workers)))
        return
    results = []
    with tempfile.TemporaryDirectory(prefix="qrm-sweep-scale-") as d:
        measure(min(a.runs), a.workers, a.duration, Path(d))  # warm: the loops compiled, the caches filled
        for n in sorted(a.runs):
            m = measure(n, a.workers, a.duration, Path(d))
            results.append(m)
            print(
                f"sweep-scale {m['runs']:>7} runs ({a.workers} workers, {a.duration:g}-s runs): "
                f"wall {m['run_s']:7.1f} s "
                f"+ summary and files {m['summary_s']:5.1f} s = {1e3 * (m['run_s'] + m['summary_s']) / m['runs']:.2f} "
                f"ms a run; peak RSS parent {m['parent_kib'] / 1024:6.1f} MiB, largest worker "
                f"{m['worker_kib'] / 1024:6.1f} MiB; runs.csv {m['journal_bytes'] / 2**20:.1f} MiB",
                flush=True,
            )
    # linear: the same marginal cost a run (wall and parent RSS) between each pair of sizes
    for lo, hi in zip(results, results[1:]):
        dn = hi["runs"] - lo["runs"]
        wall = (hi["run_s"] + hi["summary_s"] - lo["run_s"] - lo["summary_s"]) / dn
        summ = (hi["summary_s"] - lo["summary_s"]) / dn
        rss = (hi["parent_kib"] - lo["parent_kib"]) / dn * 1000
        print(
            f"sweep-scale {lo['runs']} -> {hi['runs']} runs: {1e3 * wall:.2f} ms a further run (summary and files "
            f"{1e6 * summ:.0f} us of it), parent peak RSS {rss:+.1f} KiB per 1,000 further runs"
        )


if __name__ == "__main__":
    main()
