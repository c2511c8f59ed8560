"""What the machine can hold: the size limits of a run, derived from its memory.

A run keeps its whole log (one row of log_width doubles per step) and, on the signal
grid (2 substeps rows per step), the reference rows, their Algorithm-1 rows and, with a
time-varying disturbance or noise, the disturbance rows.  ``run_bytes`` estimates that
peak; ``max_steps`` is the largest step count whose runs (one per worker) fit in
MEMORY_FRACTION of the memory available now (``available_memory``: MemAvailable, the
cgroup's limit and RLIMIT_AS, whichever is least), and never more than MAX_STEPS.
runtime.simulation.checks.check_run applies them for every entry point.
"""

from __future__ import annotations

import os
import resource
from pathlib import Path

MAX_STEPS = 20_000_000  # absolute cap, whatever the memory (a 20 s run at 1 us)
# The numbers themselves, before any step count is formed from them: a step of at least
# MIN_DT (1 us, MAX_STEPS steps make a 20 s run) and a duration of at most MAX_DURATION
# keep duration / dt (<= 1e15) an exact integer; what a run can hold is then MAX_STEPS
# and the memory (max_steps).  dt = 5e-324 or duration = 1e308 made duration / dt inf.
MIN_DT = 1e-6  # s
MAX_DURATION = 1e9  # s
MAX_SUBSTEPS = 16  # each substep is unrolled in the compiled step
MAX_RUNS = 1_000_000  # runs per sweep scenario
MEMORY_FRACTION = 0.5  # of the available memory, for all concurrent runs together
_FALLBACK = 4 << 30  # bytes, when the system reports nothing
DOUBLE_BYTES = 8


def _meminfo_available() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def _cgroup_available() -> int | None:
    base = Path("/sys/fs/cgroup")
    try:
        limit = (base / "memory.max").read_text().strip()
        if limit != "max":
            used = int((base / "memory.current").read_text().strip())
            return max(0, int(limit) - used)
    except (OSError, ValueError):
        pass
    return None


def available_memory() -> int:
    """Bytes this process can still allocate, as far as the system tells."""
    cands = [v for v in (_meminfo_available(), _cgroup_available()) if v is not None]
    try:
        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            cands.append(soft)
    except (ValueError, OSError):
        pass
    return min(cands) if cands else _FALLBACK


def bytes_per_step(
    log_width: int, ref_width: int, derived_width: int, dist_width: int, substeps: int, signals: bool
) -> int:
    """Peak bytes a run holds per step: the log (twice: the metrics' temporaries), and per
    signal row the reference, the derived rows and (signals) the disturbance/noise rows
    (three copies while they are assembled)."""
    rows = 2 * substeps
    per_row = ref_width + derived_width + 1 + (3 * dist_width if signals else 0)
    return DOUBLE_BYTES * (2 * log_width + rows * per_row)


def max_steps(per_step: int, workers: int = 1) -> int:
    budget = MEMORY_FRACTION * available_memory() / max(1, workers)
    return int(max(1, min(MAX_STEPS, budget // max(1, per_step))))


def gib(n_bytes: float) -> str:
    return f"{n_bytes / (1 << 30):.3g} GiB"
