"""The controller alone as freestanding C99 (issue 13, docs/c-controller.md): the export
compiles -std=c99 -pedantic -Wall -Wextra -Werror, calls no libm beyond sqrt/sin/cos/atan2,
has no mutable static data; the C-only closed loop of mission 1 (examples/c/mission1.c:
generated model + exported controller) reproduces runtime.simulate to <= 1e-9 m in every
logged position; the float32 export stays within 1 mm of it.  Compiled once per module."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from runtime import export_controller as ec

ROOT = Path(__file__).resolve().parent.parent
CC = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
pytestmark = pytest.mark.skipif(not CC or not shutil.which(CC), reason="no C compiler (cc/gcc or $CC)")
LIBM = {"sqrt", "sin", "cos", "atan2"}


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    out = {}
    for variant, f32 in (("float64", False), ("float32", True)):
        d = tmp_path_factory.mktemp(variant)
        ec.export(d / "ctrl", "point-stabilization", float32=f32)
        progs = ec.build_programs(d / "ctrl", ROOT / "generated" / "c", d / "bin", cc=CC)
        traj = d / "traj.bin"
        run = subprocess.run([str(progs["mission1"]), str(traj)], capture_output=True, text=True, timeout=60)
        assert run.returncode == 0, run.stderr
        out[variant] = dict(progs, stdout=run.stdout, traj=np.fromfile(traj).reshape(-1, 7))
    return out


@pytest.fixture(scope="module")
def reference():
    import runtime
    return runtime.simulate("point-stabilization", method="rk4", dt=0.0005)


@pytest.mark.skipif(not shutil.which("nm") or not shutil.which("size"), reason="binutils (nm, size) not installed")
@pytest.mark.parametrize("variant", ["float64", "float32"])
def test_export_is_freestanding(builds, variant):
    suffix = "f" if variant == "float32" else ""
    for obj in builds[variant]["objects"]:
        undefined = set(subprocess.run(["nm", "-u", "--format=just-symbols", str(obj)], check=True,
                                       capture_output=True, text=True).stdout.split())
        external = undefined - {"qrm_ctrl_alg1", "qrm_ctrl_law"}
        assert external <= {f + suffix for f in LIBM}, f"{obj.name} calls {sorted(external)}"
        text, data, bss = subprocess.run(["size", str(obj)], check=True, capture_output=True,
                                         text=True).stdout.splitlines()[1].split()[:3]
        assert int(data) == 0 and int(bss) == 0, f"{obj.name}: mutable static data ({data} data, {bss} bss)"
        assert int(text) <= 64 * 1024
    assert ec.stack_bound(builds[variant]["stack_usage"]) <= 4096


def test_c_loop_reproduces_simulate(builds, reference):
    a = reference.arrays
    T = builds["float64"]["traj"]
    assert T.shape[0] == a["q"].shape[0] == 40001
    np.testing.assert_array_equal(T[:, 0], a["t"])
    assert np.abs(T[:, 1:4] - a["q"][:, 0:3]).max() <= 1e-9
    assert np.abs(T[:, 4:7] - a["eta_ee"]).max() <= 1e-9
    words = builds["float64"]["stdout"].replace(",", " ").split()
    com, ee = float(words[words.index("CoM") + 2]), float(words[words.index("EE") + 2])
    assert abs(com - reference.metrics["final_com_error"]) < 1e-6
    assert abs(ee - reference.metrics["final_ee_error"]) < 1e-6
    assert ee < 0.05            # the mission is solved, not only reproduced


def test_float32_within_a_millimetre(builds):
    d = np.abs(builds["float32"]["traj"][:, 1:] - builds["float64"]["traj"][:, 1:]).max()
    assert 0 < d <= 1e-3        # float32 did run in float (not bit-identical), within 1 mm


def test_step_benchmark_runs(builds):
    run = subprocess.run([str(builds["float64"]["bench_step"]), "2000"], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 0, run.stderr
    assert float(run.stdout.split()[1]) > 0


def test_cli_bad_mission_is_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "runtime", "export-controller", "--mission", "no-such-mission",
                        "--out", str(tmp_path / "x")], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not (tmp_path / "x").exists()
