"""`make bench`: speed of the generated code against Pinocchio, MuJoCo and CasADi, in ONE run.

  * generated C: a C driver (bench/c_driver.c) loops over 512 random states -- no Python;
  * runtime.load_model(): one Python call per state (numpy in, numpy out);
  * CasADi: one Python call of the SX Function per state;
  * Pinocchio: crba, nonLinearEffects and aba in a C++ loop (bench/pinocchio_bench.cpp) on
    the same 8 coordinates (prismatic x y z, revolute z y x, arm z y), built from the same
    parameters and checked against our M at one state;
  * MuJoCo: mj_forward per call from a Python loop (so it includes ~1 us of Python).
Each figure is the best of several repetitions (the machine is shared).  Binaries are
cached under build/bench/<hash>/.  Ratios > 1 mean the generated code is faster.
"""
from __future__ import annotations

import hashlib
import importlib.util
import os
import subprocess
import sys
import sysconfig
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]
BENCH, GEN_C, BUILD = ROOT / "bench", ROOT / "generated" / "c", ROOT / "build" / "bench"
C_FLAGS = ["-std=c99", "-O3", "-march=native", "-ffp-contract=fast"]   # = runtime/_cache.py CFLAGS
CXX_FLAGS = ["-std=c++17", "-O3", "-march=native", "-DNDEBUG",
             # what pinocchio's CMake config exports (boost::variant over > 20 joint types)
             "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
             "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS", "-DBOOST_FUSION_INVOKE_MAX_ARITY=12"]
# Pinocchio build variants; the fastest per algorithm is the anchor (a ratio against a
# handicapped build is no result).  Measured here: no vectorisation + aggressive inlining wins.
INLINE = ["--param", "max-inline-insns-single=2000", "--param", "inline-unit-growth=400"]
PIN_VARIANTS = {"vectorised": [],
                "EIGEN_DONT_VECTORIZE": ["-DEIGEN_DONT_VECTORIZE"],
                "EIGEN_DONT_VECTORIZE + inlining": ["-DEIGEN_DONT_VECTORIZE", *INLINE]}
# MuJoCo's and Pinocchio's dof order [x y z yaw pitch roll th1 th2] vs ours [x y z roll pitch yaw th1 th2].
PERM = np.array([0, 1, 2, 5, 4, 3, 6, 7])


def _cached_build(name: str, sources: list[Path], cmd_tail: list[str], compiler: str) -> Path:
    """Compile once per content hash of sources + command into build/bench/<hash>/name."""
    h = hashlib.sha256(" ".join([compiler, *cmd_tail]).encode())
    for s in sources:
        h.update(s.read_bytes())
    out = BUILD / h.hexdigest()[:16] / name
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(".tmp")
        print(f"  compiling {name} ...", flush=True)
        r = subprocess.run([compiler, *[str(s) for s in sources if s.suffix in (".c", ".cpp")],
                            *cmd_tail, "-o", str(tmp)], capture_output=True, text=True)
        if r.returncode:
            raise SystemExit(f"bench: building {name} failed:\n{r.stderr[-3000:]}")
        os.replace(tmp, out)
    return out


def _parse(stdout: str) -> dict[str, float]:
    res = {}
    for line in stdout.splitlines():
        parts = line.split()
        if len(parts) == 2:
            try:
                res[parts[0]] = float(parts[1])
            except ValueError:
                pass
    return res


def bench_generated_c() -> dict[str, float]:
    exe = _cached_build("c_driver", [BENCH / "c_driver.c", GEN_C / "qrm_model.c", GEN_C / "qrm_model.h"],
                        [*C_FLAGS, "-I", str(GEN_C), "-lm"], "gcc")
    return _parse(subprocess.run([str(exe), "400"], capture_output=True, text=True, check=True).stdout)


def _pinocchio_paths():
    site = Path(sysconfig.get_paths()["purelib"])
    inc, eigen = site / "cmeel.prefix" / "include", site / "casadi" / "include" / "eigen3"
    if not (inc / "pinocchio").is_dir() or not (eigen / "Eigen").is_dir():
        return None
    return inc, eigen


def bench_pinocchio(params: dict[str, float], geometry: dict, q: np.ndarray):
    paths = _pinocchio_paths()
    if paths is None:
        return None, "pin / casadi headers not found in site-packages"
    inc, eigen = paths
    L = params["l"]
    args = [params[n] for n in ("m0", "m1", "I0xx", "I0yy", "I0zz", "I0xy", "I0xz", "I0yz",
                                "I1xx", "I1yy", "I1zz", "I1xy", "I1xz", "I1yz", "g")]
    args += [v * L for v in geometry["mount"]] + [v * L for v in geometry["coms"][0]] + list(q[PERM]) + [300]
    best, which, M_pin = {}, {}, None
    for variant, flags in PIN_VARIANTS.items():
        exe = _cached_build("pinocchio_bench", [BENCH / "pinocchio_bench.cpp"],
                            [*CXX_FLAGS, *flags, "-I", str(inc), "-I", str(eigen)], "g++")
        out = subprocess.run([str(exe), *map(repr, map(float, args))], capture_output=True, text=True, check=True)
        lines = out.stdout.splitlines()
        M_pin = np.array([[float(x) for x in ln.split()] for ln in lines[:8]])
        for k, v in _parse("\n".join(lines[8:])).items():
            if v < best.get(k, np.inf):
                best[k], which[k] = v, variant
    return (M_pin[np.ix_(PERM, PERM)], best, which), None


def per_call_us(fn, *args, number=2000) -> float:
    fn(*args)
    return min(timeit.repeat(lambda: fn(*args), number=number, repeat=5)) / number * 1e6


def bench_mujoco(params, q, qd, tau):
    try:
        import mujoco
        from mujoco_model import build_mjcf
    except ImportError as e:
        return None, str(e)
    m = mujoco.MjModel.from_xml_string(build_mjcf(params=params))
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:], d.qfrc_applied[:] = q[PERM], qd[PERM], tau[PERM]
    return per_call_us(mujoco.mj_forward, m, d, number=5000) * 1e3, None


def main() -> int:
    import casadi

    from runtime.model import casadi_module, load_model
    model = load_model()
    names = model.param_names
    params = dict(zip(names, map(float, model.params)))
    rng = np.random.default_rng(0)
    q, qd, tau = rng.uniform(-1, 1, 8), rng.uniform(-1, 1, 8), rng.uniform(-5, 5, 8)

    print("generated C (C loop) ...", flush=True)
    c = bench_generated_c()
    print("Pinocchio (C++ loop) ...", flush=True)
    pin, pin_err = bench_pinocchio(params, model.geometry, q)
    if pin is not None:
        err = np.abs(pin[0] - model.mass_matrix(q)).max()
        if err > 1e-10:
            raise SystemExit(f"bench: the Pinocchio model disagrees with our M (max |dM| = {err:.3g}); "
                             "the comparison would be meaningless")
    print("load_model / CasADi / MuJoCo (Python loops) ...", flush=True)
    lm = {k: per_call_us(getattr(model, k), *a) for k, a in
          (("mass_matrix", (q,)), ("bias", (q, qd)), ("forward_dynamics", (q, qd, tau)))}
    F = casadi_module().functions()
    p = np.array(model.params)
    ca = {k: per_call_us(F[k], *a, p, number=300) for k, a in
          (("mass_matrix", (q,)), ("bias", (q, qd)), ("forward_dynamics", (q, qd, tau)))}
    dm = [casadi.DM(x) for x in (q, qd, tau, p)]
    ca_dm = per_call_us(F["forward_dynamics"], *dm, number=300)
    mj, mj_err = bench_mujoco(params, q, qd, tau)

    rows = [("generated C  mass_matrix", c["mass_matrix"], "ns"),
            ("generated C  bias", c["bias"], "ns"),
            ("generated C  mass_matrix + bias", c["mass_matrix+bias"], "ns"),
            ("generated C  forward_dynamics", c["forward_dynamics"], "ns")]
    if pin is not None:
        t = pin[1]
        print("Pinocchio anchor, fastest build per algorithm: "
              + ", ".join(f"{k}: {v}" for k, v in pin[2].items()))
        rows += [("Pinocchio    crba", t["crba"], "ns"), ("Pinocchio    nonLinearEffects", t["nonLinearEffects"], "ns"),
                 ("Pinocchio    crba + nonLinearEffects", t["crba+nonLinearEffects"], "ns"),
                 ("Pinocchio    aba", t["aba"], "ns")]
    if mj is not None:
        rows.append(("MuJoCo       mj_forward (Python loop)", mj, "ns"))
    rows += [(f"load_model() {k} (Python call)", v * 1e3, "ns") for k, v in lm.items()]
    rows += [(f"CasADi {casadi.__version__} {k} (Python call)", v * 1e3, "ns") for k, v in ca.items()]
    rows.append((f"CasADi {casadi.__version__} forward_dynamics (DM inputs)", ca_dm * 1e3, "ns"))
    print()
    print(f"{'what':48s} {'ns/call':>10s}")
    print("-" * 60)
    for name, v, _ in rows:
        print(f"{name:48s} {v:10.1f}")
    print("-" * 60)
    ratios = []
    if pin is not None:
        t = pin[1]
        ratios += [("Pinocchio crba+NLE / generated M+bias", t["crba+nonLinearEffects"] / c["mass_matrix+bias"], 5),
                   ("Pinocchio (crba + NLE, separate) / generated (M + bias, separate)",
                    (t["crba"] + t["nonLinearEffects"]) / (c["mass_matrix"] + c["bias"]), 5),
                   ("Pinocchio aba / generated forward_dynamics", t["aba"] / c["forward_dynamics"], 10)]
    else:
        print(f"Pinocchio skipped: {pin_err}")
    if mj is not None:
        ratios.append(("MuJoCo mj_forward / generated forward_dynamics", mj / c["forward_dynamics"], None))
    else:
        print(f"MuJoCo skipped: {mj_err}")
    ratios.append(("CasADi call / load_model() call (forward_dynamics)", ca["forward_dynamics"] / lm["forward_dynamics"], None))
    for name, r, target in ratios:
        mark = "" if target is None else (f"  (target >= {target}x: {'met' if r >= target else 'NOT met'})")
        print(f"{name:66s} {r:6.1f}x{mark}")
    worst = max(lm.values())
    print(f"{'load_model() slowest call':66s} {worst:6.2f} us  (target <= 2 us: {'met' if worst <= 2 else 'NOT met'})")

    mission = BENCH / "mission.py"
    if mission.exists():
        spec = importlib.util.spec_from_file_location("bench_mission", mission)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        print("\nmission speed (bench/mission.py) ...", flush=True)
        mod.report(mod.run())
    return 0


if __name__ == "__main__":
    sys.exit(main())
