"""The exported C controller's cost (issue 13, docs/c-controller.md): the step alone (one
call, warm, ns), the CasADi operation count, object size, stack bound, float64 and
float32; float32 mission 1 against float64.  `python bench/c_controller.py` or `make bench`."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

ROOT = Path(__file__).resolve().parent.parent

from qrm_toolchain.runtime.export import controller_c as ec  # noqa: E402
from qrm_toolchain.runtime.simulation import loop as cl  # noqa: E402
from qrm_toolchain.runtime.simulation.overrides import prepare  # noqa: E402

TARGETS = {"ns": 1000.0, "object": 64 * 1024, "stack": 4096, "float32_m": 1e-3}


NOT_OPS = ("OP_CONST", "OP_INPUT", "OP_OUTPUT", "OP_ASSIGN", "OP_PARAMETER")


def operations(f) -> int:
    """Arithmetic and elementary-function operations of an SX function (its instructions
    minus constants, inputs, outputs and copies)."""
    skip = {getattr(ca, n) for n in NOT_OPS}
    return sum(f.instruction_id(k) not in skip for k in range(f.n_instructions()))


def run(calls: int = 200000) -> dict:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise RuntimeError("no C compiler")
    P = prepare("point-stabilization")
    law = ec.law_function(P.model, P.mission.controller, P.plant_model.actuators)
    alg = cl.reference_row_function(P.model, "qrm_ctrl_alg1")
    out = {"ops_law": operations(law), "ops_alg1": operations(alg)}
    with tempfile.TemporaryDirectory() as tmp:
        trajs = {}
        for variant, f32 in (("float64", False), ("float32", True)):
            d = Path(tmp, variant)
            ec.export(d / "ctrl", "point-stabilization", float32=f32)
            b = ec.build_programs(d / "ctrl", ROOT / "generated" / "c", d / "bin", cc=cc)
            words = subprocess.run(
                [str(b["bench_step"]), str(calls)], check=True, capture_output=True, text=True
            ).stdout.split()
            sizes = [
                int(
                    subprocess.run(["size", str(o)], check=True, capture_output=True, text=True)
                    .stdout.splitlines()[1]
                    .split()[0]
                )
                for o in b["objects"]
            ]
            subprocess.run([str(b["mission1"]), str(d / "traj.bin")], check=True, capture_output=True)
            trajs[variant] = np.fromfile(d / "traj.bin").reshape(-1, 7)
            out[variant] = dict(
                ns=float(words[1]),
                state_bytes=int(words[3]),
                object=sum(sizes),
                objects=dict(zip((o.name for o in b["objects"]), sizes)),
                stack=ec.stack_bound(b["stack_usage"]),
            )
        out["float32_m"] = float(np.abs(trajs["float32"][:, 1:] - trajs["float64"][:, 1:]).max())
    return out


def report(r: dict) -> None:
    def ok(v, k):
        return "met" if v <= TARGETS[k] else "NOT met"

    print(
        f"exported C controller (paper's arm, mission 1 gains; gcc -O2; ops: law {r['ops_law']}, "
        f"Algorithm 1 {r['ops_alg1']} operations)"
    )
    for v in ("float64", "float32"):
        x = r[v]
        print(
            f"  {v}: step {x['ns']:7.1f} ns/call ({ok(x['ns'], 'ns')} <= 1 us), object {x['object'] / 1024:5.1f} KB "
            f"({ok(x['object'], 'object')} <= 64 KB), stack <= {x['stack']} B ({ok(x['stack'], 'stack')} <= 4 KB), "
            f"state struct {x['state_bytes']} B"
        )
    print(
        f"  float32 mission 1: max |position - float64| {r['float32_m']:.2e} m "
        f"({ok(r['float32_m'], 'float32_m')} <= 1 mm)"
    )


if __name__ == "__main__":
    report(run())
