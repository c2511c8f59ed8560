"""One run of a one-scenario sweep of mission 1 per controller (run_one: the sweep's own path),
for the tests of a law in sweeps (test_lqr, test_nmpc)."""

from __future__ import annotations

from qrm_toolchain.runtime.sweep.one_run import run_one
from qrm_toolchain.runtime.sweep.spec import parse_spec


def rows_of(controllers: list[str], name: str = "smoke") -> list[dict]:
    spec = parse_spec(
        {
            "name": name,
            "mission": "point-stabilization",
            "runs": 1,
            "seed": 7,
            "duration": 1.0,
            "controllers": controllers,
            "scenario": [{"name": "initial", "initial": {"com": 0.3, "attitude": 0.1, "joints": 0.2}}],
        }
    )
    return [run_one(spec, 0, 0, c) for c in spec.controllers]
