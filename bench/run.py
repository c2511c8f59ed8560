"""`make bench`: speed of the generated code against Pinocchio, MuJoCo and CasADi, in ONE run.

Part 1, the paper's model (generated/):
  * generated C: a C driver (bench/c_driver.c) loops over 512 random states -- no Python;
  * runtime.load_model(): one Python call per state (numpy in, numpy out);
  * CasADi: one Python call of the SX Function per state;
  * Pinocchio: crba, nonLinearEffects and aba in a C++ loop (bench/pinocchio_bench.cpp);
  * MuJoCo: mj_forward per call from a Python loop (so it includes ~1 us of Python);
  * the mission speed (bench/mission.py).
Part 2, every example model (models/*.toml; the paper's from generated/, the others derived
into the cache by derive.on_demand.derived_set): the generated C forward_dynamics and
"M and bias" against Pinocchio's aba and "M and bias" on the same model, measured in the same
run, with the targets (paper: forward_dynamics >= 10x aba, M and bias >= 5x; six_joint:
forward_dynamics >= 3x aba).  "M and bias" is, for the generated C, the faster of the two
kernels called one after the other (mass_matrix + bias) and the one kernel computing both
(mass_matrix_and_bias); for Pinocchio, the faster of crba + nonLinearEffects and
computeAllTerms (which computes more: Jacobians, CoM, ...) -- the fastest way each has to get
M and the bias.
Then the derivatives of the dynamics on every example model (bench/derivatives.py: the
generated forward_dynamics_derivatives and inverse_dynamics_derivatives against Pinocchio's
computeABADerivatives and computeRNEADerivatives, their cost in forward_dynamics calls, the
generated C's size, six_joint's derive generate + check time) and the exported C controller.

The Pinocchio model is built from the model file (formats.model_file) with the conventions
of runtime/export/mjcf.py (mjcf_xml): the base is prismatic x, y, z then revolute z, y, x
(R0 = Rz Ry Rx), or equivalently one translation joint and one spherical-ZYX joint, with the
quadrotor (m0, I0) on the last; then each arm joint k on joint k-1, placed at its origin
(joint 0: the mount), a revolute about its axis -- RevoluteUnaligned, or RX/RY/RZ when the
axis is +-e_i (the coordinate's sign flipped for -e_i) -- with its link's inertia (mass, CoM,
inertia about the CoM, joint frame) on it; massless joints carry no body.  Every structure
(base x arm kind), build variant (PIN_VARIANTS) and convention (LOCAL / WORLD) is timed and
the fastest per algorithm per model is the anchor: a ratio against a handicapped Pinocchio
is no result.  Each structure is first checked against our M (|dM| <= 1e-10), bias and
forward dynamics at one state; a disagreement ends the bench (SystemExit).

One C++ binary per build variant serves every model (the model is read from stdin); the C
driver is compiled per generated set (sized by QRM_NQ).  Binaries are cached under
build/bench/<hash>/.  Every figure is the best of several repetitions (the machine is
shared); the repetitions last ~REP_MS each, so larger models run fewer iterations.
Ratios > 1 mean the generated code is faster.
"""

from __future__ import annotations

import hashlib
import importlib.util
import subprocess
import sys
import sysconfig
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # helpers; the package is imported as installed

from qrm_toolchain.formats import outputs as _fs  # noqa: E402 -- after the sys.path line above
from qrm_toolchain.runtime.export.mjcf import mjcf_xml, perm  # noqa: E402
from qrm_toolchain.runtime.model import cache as _cache  # noqa: E402

BENCH, GENERATED, BUILD = ROOT / "bench", ROOT / "generated", ROOT / "build" / "bench"
MODELS = ROOT / "models"
# the runtime's own flags for the model library (without the shared-library ones)
C_FLAGS = [f for f in _cache.model_cflags("gcc") if f not in ("-fPIC", "-shared")]
CXX_FLAGS = [
    "-std=c++17",
    "-O3",
    "-march=native",
    "-DNDEBUG",
    # what pinocchio's CMake config exports (boost::variant over > 20 joint types)
    "-DBOOST_MPL_LIMIT_LIST_SIZE=30",
    "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30",
    "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
    "-DBOOST_FUSION_INVOKE_MAX_ARITY=12",
]
# Pinocchio build variants; the fastest per algorithm is the anchor (a ratio against a
# handicapped build is no result).  Measured here: no vectorisation + aggressive inlining wins.
INLINE = ["--param", "max-inline-insns-single=2000", "--param", "inline-unit-growth=400"]
PIN_VARIANTS = {
    "vectorised": [],
    "EIGEN_DONT_VECTORIZE": ["-DEIGEN_DONT_VECTORIZE"],
    "EIGEN_DONT_VECTORIZE + inlining": ["-DEIGEN_DONT_VECTORIZE", *INLINE],
}
# Pinocchio model structures (bench/pinocchio_bench.cpp joint types), all timed: the base as
# six 1-dof joints or as translation + spherical ZYX; the arm's joints as RX/RY/RZ where the
# axis allows, or all RevoluteUnaligned, or with massless-joint pairs as universal joints.
BASES = {"PX PY PZ RZ RY RX": ("PX", "PY", "PZ", "RZ", "RY", "RX"), "T SZYX": ("T", "SZYX")}
ARMS = ("RX/RY/RZ", "RevoluteUnaligned", "Universal")
# What this part times of pinocchio_bench's algorithms (the derivatives: bench/derivatives.py)
PIN_ALGORITHMS = ("crba_LOCAL", "crba_WORLD", "nonLinearEffects", "crba+nonLinearEffects", "computeAllTerms")
PIN_ALGORITHMS += ("aba_LOCAL", "aba_WORLD")
REP_MS, REPS, ROUNDS = 2.0, 25, 3  # each figure: best of ROUNDS x REPS repetitions of ~REP_MS ms
# Per-model targets: (model, "fd" | "mb") -> minimum ratio Pinocchio / generated.
TARGETS = {("paper", "fd"): 10, ("paper", "mb"): 5, ("six_joint", "fd"): 3}
M_TOL = 1e-10  # |M_pin - M| the comparison needs (absolute, SI units)
DYN_TOL = 1e-9  # bias and forward dynamics, relative to their scale


# MuJoCo's and Pinocchio's order [x y z yaw pitch roll th..] vs ours [x y z roll pitch yaw th..]
# is runtime.export.mjcf.perm (an involution); PERM is the paper's (nq = 8).
PERM = perm(8)


def _cached_build(name: str, sources: list[Path], cmd_tail: list[str], compiler: str) -> Path:
    """Compile once per content hash of sources + command into build/bench/<hash>/name."""
    h = hashlib.sha256(" ".join([compiler, *cmd_tail]).encode())
    for s in sources:
        h.update(s.read_bytes())
    out = BUILD / h.hexdigest()[:16] / name
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        print(f"  compiling {name} ...", flush=True)
        with _fs.atomic_path(out, mode=0o755) as tmp:  # the one writer: unique temp, rename
            r = subprocess.run(
                [compiler, *[str(s) for s in sources if s.suffix in (".c", ".cpp")], *cmd_tail, "-o", str(tmp)],
                capture_output=True,
                text=True,
            )
            if r.returncode:
                raise SystemExit(f"bench: building {name} failed:\n{r.stderr[-3000:]}")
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


def model_files() -> list[Path]:
    """models/*.toml: the paper's first, then by number of joints and name."""
    from qrm_toolchain.formats.model_file import ModelFileError, load

    def joints(f):
        try:
            return len(load(f).joints)
        except ModelFileError:  # reported when the model is reached
            return 99

    return sorted(MODELS.glob("*.toml"), key=lambda f: (f.stem != "paper", joints(f), f.stem))


def generated_dir(model_file: Path) -> Path:
    """The generated set of a model file: generated/ for the one it was derived from (the
    paper's; what load_model() loads), else the derivation cache (derived on first use)."""
    import json

    from qrm_toolchain.derive.on_demand import derived_set

    layout = json.loads((GENERATED / "layout.json").read_text(encoding="utf-8"))
    if (ROOT / layout["model_file"]).resolve() == model_file.resolve():
        return GENERATED
    return derived_set(model_file)


def bench_generated_c(gen_dir: Path) -> dict[str, float]:
    """ns per call of the generated C of one generated set, from bench/c_driver.c."""
    c = gen_dir / "c"
    exe = _cached_build(
        "c_driver", [BENCH / "c_driver.c", c / "qrm_model.c", c / "qrm_model.h"], [*C_FLAGS, "-I", str(c), "-lm"], "gcc"
    )
    return _parse(
        subprocess.run([str(exe), repr(REP_MS), str(REPS)], capture_output=True, text=True, check=True).stdout
    )


def _pinocchio_paths():
    site = Path(sysconfig.get_paths()["purelib"])
    inc, eigen = site / "cmeel.prefix" / "include", site / "casadi" / "include" / "eigen3"
    if not (inc / "pinocchio").is_dir() or not (eigen / "Eigen").is_dir():
        return None
    return inc, eigen


def _vec(v) -> str:
    return " ".join(repr(float(x) + 0.0) for x in np.ravel(v))


def _universal_pair(m, k) -> bool:
    """Joints k, k+1 are one universal joint: k is massless, k+1's axis is orthogonal to
    k's and its origin lies on k's axis (so Rot_k Trans(o_{k+1}) = Trans(o_{k+1}) Rot_k)."""
    if k + 1 >= len(m.joints) or m.joints[k].link is not None:
        return False
    a, b = np.asarray(m.joints[k].axis, float), np.asarray(m.joints[k + 1].axis, float)
    o = np.asarray(m.joints[k + 1].origin, float)
    return abs(a @ b) <= 1e-15 and np.abs(np.cross(a, o)).max() <= 1e-15


def pinocchio_description(m, base: str, arm: str) -> tuple[str, np.ndarray]:
    """(the description bench/pinocchio_bench.cpp reads, the coordinate signs in Pinocchio's
    order) of the model file ``m`` (formats.model_file.Model) with the given structure.
    Conventions of runtime/export/mjcf.py (mjcf_xml): joint k's frame is F_{k-1}
    Trans(origin_k) Rot(axis_k, theta_k) (origin_0 = the mount), the link's CoM and inertia
    about the CoM are in F_k.  A joint about -e_i is RX/RY/RZ on -theta (sign -1); a
    universal joint (arm "Universal") replaces a pair of _universal_pair at origin_k +
    origin_{k+1}, the other joints as in "RX/RY/RZ"."""
    lines = [f"gravity {_vec([m.gravity])}"]
    lines += [f"joint {t} 0 0 0" for t in BASES[base]]
    lines.append(f"body {_vec([m.mass])} 0 0 0 {_vec(m.inertia)}")
    signs = [1.0] * 6
    k = 0
    while k < len(m.joints):
        j = m.joints[k]
        origin = np.asarray(m.mount if k == 0 else j.origin, float)
        a = np.asarray(j.axis, dtype=float)
        hit = np.flatnonzero(np.abs(a) == 1.0)
        if arm == "Universal" and _universal_pair(m, k):
            j = m.joints[k + 1]
            lines.append(f"joint U {_vec(origin + np.asarray(j.origin, float))} {_vec(a)} {_vec(j.axis)}")
            signs += [1.0, 1.0]
            k += 1
        elif arm != "RevoluteUnaligned" and len(hit) == 1 and np.count_nonzero(a) == 1:
            lines.append(f"joint R{'XYZ'[hit[0]]} {_vec(origin)}")
            signs.append(float(a[hit[0]]))
        else:
            lines.append(f"joint RU {_vec(origin)} {_vec(a)}")
            signs.append(1.0)
        if j.link is not None:
            lines.append(f"body {_vec([j.link.mass])} {_vec(j.link.com)} {_vec(j.link.inertia)}")
        k += 1
    return "\n".join(lines) + "\n", np.array(signs)


def _structures(m) -> list[tuple[str, str]]:
    """(base, arm) structures to time: "RX/RY/RZ" only if some arm axis is a coordinate
    axis, "Universal" only if some joint pair makes a universal joint."""
    has = {
        "RX/RY/RZ": any(np.count_nonzero(j.axis) == 1 for j in m.joints),
        "RevoluteUnaligned": True,
        "Universal": any(_universal_pair(m, k) for k in range(len(m.joints))),
    }
    return [(b, a) for b in BASES for a in ARMS if has[a]]


def _pinocchio_exes():
    paths = _pinocchio_paths()
    if paths is None:
        return None
    inc, eigen = paths
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=2) as pool:  # a first build takes minutes
        futures = {
            variant: pool.submit(
                _cached_build,
                "pinocchio_bench",
                [BENCH / "pinocchio_bench.cpp"],
                [*CXX_FLAGS, *flags, "-I", str(inc), "-I", str(eigen)],
                "g++",
            )
            for variant, flags in PIN_VARIANTS.items()
        }
        return {variant: f.result() for variant, f in futures.items()}


def _check(name, what, ours, theirs, tol):
    err = float(np.abs(theirs - ours).max())
    if err > tol:
        raise SystemExit(
            f"bench: {name}: the Pinocchio model ({what}) disagrees with ours "
            f"(max |d| = {err:.3g} > {tol:.3g}); the comparison would be meaningless"
        )
    return err


def bench_pinocchio(exes, m, model, rng):
    """Pinocchio on the model file ``m``, every structure x build variant x convention:
    ([(algorithm, ns, variant, base, arm, convention)], {check: max error}).  Every
    structure is checked against ``model`` (ours) at one state first."""
    nq = model.nq
    P = perm(nq)
    q, qd, tau = rng.uniform(-1, 1, nq), rng.uniform(-1, 1, nq), rng.uniform(-5, 5, nq)
    M, h, qdd = model.mass_matrix(q), model.bias(q, qd), model.forward_dynamics(q, qd, tau)
    records, errs = [], {"M": 0.0, "bias": 0.0, "forward_dynamics": 0.0}
    for base, arm in _structures(m):
        desc, sg = pinocchio_description(m, base, arm)
        state = f"state {_vec(sg * q[P])} {_vec(sg * qd[P])} {_vec(sg * tau[P])}\ntime {REP_MS!r} {REPS}\n"
        state += f"only {' '.join(PIN_ALGORITHMS)}\n"
        for variant, exe in exes.items():
            r = subprocess.run([str(exe)], input=desc + state, capture_output=True, text=True)
            if r.returncode:
                raise SystemExit(f"bench: {m.name}: pinocchio_bench failed: {r.stderr.strip()}")
            lines = r.stdout.splitlines()
            i0 = lines.index("M")
            M_pin = np.array([[float(x) for x in ln.split()] for ln in lines[i0 + 1 : i0 + 1 + nq]])
            rows = {
                ln.split()[0]: np.array([float(x) for x in ln.split()[1:]]) for ln in lines[i0 + 1 + nq : i0 + 3 + nq]
            }
            M_ours = (sg[:, None] * M_pin * sg[None, :])[np.ix_(P, P)]
            label = f"{m.name} [{base} | {arm}]"
            errs["M"] = max(errs["M"], _check(label, "M", M, M_ours, M_TOL))
            errs["bias"] = max(
                errs["bias"], _check(label, "bias", h, (sg * rows["nle"])[P], DYN_TOL * (1 + np.abs(h).max()))
            )
            errs["forward_dynamics"] = max(
                errs["forward_dynamics"],
                _check(label, "forward dynamics", qdd, (sg * rows["ddq"])[P], DYN_TOL * (1 + np.abs(qdd).max())),
            )
            for k, v in _parse(r.stdout).items():
                alg, _, conv = k.partition("_")
                records.append((alg, v, variant, base, arm, conv))
    return records, errs


def anchor(records, base=None):
    """The fastest Pinocchio per algorithm (of one base structure, or of all):
    ({algorithm: ns}, {algorithm: 'variant; base; arm joints[; convention]'})."""
    best, which = {}, {}
    for alg, v, variant, b, arm, conv in records:
        if (base is None or b == base) and v < best.get(alg, np.inf):
            best[alg], which[alg] = v, "; ".join(x for x in (variant, b, arm, conv) if x)
    return best, which


# "M and bias": the faster of the ways to get both (the generated C: two kernels or one;
# Pinocchio: crba + nonLinearEffects or computeAllTerms).
MB = "M and bias"
C_M_AND_BIAS = ("mass_matrix+bias", "mass_matrix_and_bias")
PIN_M_AND_BIAS = ("crba+nonLinearEffects", "computeAllTerms")


def with_m_and_bias(best, which, ways):
    """(best, which) with best[MB] the fastest of ``ways`` that was timed, which[MB] naming it."""
    timed = [w for w in ways if w in best]
    if not timed:
        return best, which
    w = min(timed, key=best.get)
    return {**best, MB: best[w]}, {**which, MB: f"{w} ({which[w]})" if which.get(w, w) != w else w}


def per_call_us(fn, *args, number=2000) -> float:
    fn(*args)
    return min(timeit.repeat(lambda: fn(*args), number=number, repeat=5)) / number * 1e6


def bench_mujoco(params, q, qd, tau):
    try:
        import mujoco
    except ImportError as e:
        return None, str(e)
    m = mujoco.MjModel.from_xml_string(mjcf_xml(params=params))
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:], d.qfrc_applied[:] = q[PERM], qd[PERM], tau[PERM]
    return per_call_us(mujoco.mj_forward, m, d, number=5000) * 1e3, None


def report_per_model(per_model, skipped=()) -> None:
    """The per-model table: ns per call and ratios Pinocchio / generated, with the targets."""
    print(
        "\nevery example model: generated C against Pinocchio (fastest structure, build, convention), "
        f"same run\n(ns/call, best of {ROUNDS} x {REPS} repetitions of ~{REP_MS:g} ms; "
        "ratio = Pinocchio / generated)"
    )
    hdr = (
        f"{'model':12s} {'nq':>3s} {'C fd':>8s} {'aba':>8s} {'ratio':>7s} {'target':>15s}   "
        f"{'C M&bias':>8s} {'pin M&b':>8s} {'ratio':>7s} {'target':>15s}"
    )
    print(hdr)
    print("-" * len(hdr))

    def mark(name, kind, r):
        t = TARGETS.get((name, kind))
        return "" if t is None else f">= {t:g}x {'met' if r >= t else 'NOT met'}"

    for name, nq, c, pin in per_model:
        if pin is None:
            print(
                f"{name:12s} {nq:3d} {c['forward_dynamics']:8.1f} {'-':>8s} {'':7s} {'':15s}   "
                f"{c[MB]:8.1f}   (Pinocchio skipped)"
            )
            continue
        t = pin[0]
        r_fd, r_mb = t["aba"] / c["forward_dynamics"], t[MB] / c[MB]
        print(
            f"{name:12s} {nq:3d} {c['forward_dynamics']:8.1f} {t['aba']:8.1f} {r_fd:6.1f}x "
            f"{mark(name, 'fd', r_fd):>15s}   {c[MB]:8.1f} {t[MB]:8.1f} "
            f"{r_mb:6.1f}x {mark(name, 'mb', r_mb):>15s}"
        )
    for name, why in skipped:
        print(f"{name:12s} skipped: {why}")
    print("-" * len(hdr))
    print(
        "M and bias, each way (ns/call): generated mass_matrix + bias (two calls), mass_matrix_and_bias\n"
        "(one kernel); Pinocchio crba + nonLinearEffects, computeAllTerms; the table takes the faster of each"
    )
    for name, _nq, c, pin in per_model:
        line = f"  {name:12s} M + bias {c['mass_matrix+bias']:7.1f}   mass_matrix_and_bias " + (
            f"{c['mass_matrix_and_bias']:7.1f}" if "mass_matrix_and_bias" in c else "    n/a"
        )
        if pin is not None:
            t = pin[0]
            line += f"   crba+NLE {t['crba+nonLinearEffects']:7.1f}   computeAllTerms " + (
                f"{t['computeAllTerms']:7.1f}" if "computeAllTerms" in t else "    n/a"
            )
        print(line)
    print("separately: generated mass_matrix, bias vs Pinocchio crba, nonLinearEffects (ns/call)")
    for name, _nq, c, pin in per_model:
        if pin is not None:
            t = pin[0]
            print(
                f"  {name:12s} M {c['mass_matrix']:7.1f} vs crba {t['crba']:7.1f} "
                f"({t['crba'] / c['mass_matrix']:4.1f}x)"
                f"   bias {c['bias']:7.1f} vs NLE {t['nonLinearEffects']:7.1f} "
                f"({t['nonLinearEffects'] / c['bias']:4.1f}x)"
            )
    print("the fastest Pinocchio per base structure (ns/call; ratio = Pinocchio / generated):")
    for name, _nq, c, pin in per_model:
        if pin is not None:
            print(
                f"  {name:12s} "
                + "   ".join(
                    f"[{b}] aba {t['aba']:7.1f} ({t['aba'] / c['forward_dynamics']:4.1f}x), M and bias "
                    f"{t[MB]:7.1f} ({t[MB] / c[MB]:4.1f}x)"
                    for b, (t, _) in pin[3].items()
                )
            )
    print("Pinocchio anchor per model, fastest (build variant; base; arm joints[; convention]) per algorithm,")
    print("and the check of every structure against ours at one state per round (max |d|: M, bias, forward dynamics):")
    for name, _nq, _c, pin in per_model:
        if pin is not None:
            _, which, errs, _ = pin
            print(f"  {name:12s} aba: {which['aba']}")
            print(f"  {'':12s} M and bias: {which[MB]}")
            print(
                f"  {'':12s} check: M {errs['M']:.1e}, bias {errs['bias']:.1e}, "
                f"forward dynamics {errs['forward_dynamics']:.1e}"
            )


def main() -> int:
    import casadi

    from qrm_toolchain.formats.model_file import load, with_parameters
    from qrm_toolchain.runtime.model.compiled import casadi_module
    from qrm_toolchain.runtime.model.loading import load_model

    exes = _pinocchio_exes()
    pin_err = None if exes else "pin / casadi headers not found in site-packages"
    print("generated C (C loop) and Pinocchio (C++ loop), per model ...", flush=True)
    per_model = []
    skipped, todo = [], []
    for f in model_files():
        try:
            gen = generated_dir(f)
        except ValueError as e:  # a model file the current toolchain refuses
            print(f"  {f.stem}: skipped ({e})", flush=True)
            skipped.append((f.stem, str(e)))
            continue
        qm = load_model(model=None if gen == GENERATED else gen)
        todo.append((gen, qm, with_parameters(load(f), dict(zip(qm.param_names, map(float, qm.params))))))
    # ROUNDS rounds over all models, the minimum per figure: a burst of load elsewhere on the
    # machine then spoils one round of one model, not the figure.
    c_ns, pin_rec, pin_errs = {}, {}, {}
    for rnd in range(ROUNDS):
        for gen, qm, m in todo:  # each model's own generated set
            print(f"  round {rnd + 1}/{ROUNDS}: {m.name} (nq = {qm.nq}) ...", flush=True)
            for k, v in bench_generated_c(gen).items():
                c_ns.setdefault(m.name, {})[k] = min(v, c_ns.get(m.name, {}).get(k, np.inf))
            if exes:
                rec, errs = bench_pinocchio(exes, m, qm, np.random.default_rng(rnd))
                pin_rec.setdefault(m.name, []).extend(rec)
                pin_errs[m.name] = {k: max(v, pin_errs.get(m.name, {}).get(k, 0.0)) for k, v in errs.items()}
    per_model = []
    for _gen, qm, m in todo:
        pin_m = None
        if exes:
            best, which = with_m_and_bias(*anchor(pin_rec[m.name]), PIN_M_AND_BIAS)
            pin_m = (
                best,
                which,
                pin_errs[m.name],
                {b: with_m_and_bias(*anchor(pin_rec[m.name], b), PIN_M_AND_BIAS) for b in BASES},
            )
        c = c_ns[m.name]
        c, _ = with_m_and_bias(c, {k: k for k in c}, C_M_AND_BIAS)
        per_model.append((m.name, qm.nq, c, pin_m))
    _, _, c, pin = per_model[0]  # the paper's (generated/), for the table below

    model = load_model()
    names = model.param_names
    params = dict(zip(names, map(float, model.params)))
    rng = np.random.default_rng(0)
    q, qd, tau = rng.uniform(-1, 1, 8), rng.uniform(-1, 1, 8), rng.uniform(-5, 5, 8)

    print("load_model / CasADi / MuJoCo (Python loops) ...", flush=True)
    lm = {
        k: per_call_us(getattr(model, k), *a)
        for k, a in (("mass_matrix", (q,)), ("bias", (q, qd)), ("forward_dynamics", (q, qd, tau)))
    }
    F = casadi_module().functions()
    p = np.array(model.params)
    ca = {
        k: per_call_us(F[k], *a, p, number=300)
        for k, a in (("mass_matrix", (q,)), ("bias", (q, qd)), ("forward_dynamics", (q, qd, tau)))
    }
    dm = [casadi.DM(x) for x in (q, qd, tau, p)]
    ca_dm = per_call_us(F["forward_dynamics"], *dm, number=300)
    mj, mj_err = bench_mujoco(params, q, qd, tau)

    rows = [
        ("generated C  mass_matrix", c["mass_matrix"], "ns"),
        ("generated C  bias", c["bias"], "ns"),
        ("generated C  mass_matrix + bias (two calls)", c["mass_matrix+bias"], "ns"),
        ("generated C  mass_matrix_and_bias (one kernel)", c.get("mass_matrix_and_bias", np.nan), "ns"),
        ("generated C  forward_dynamics", c["forward_dynamics"], "ns"),
    ]
    if pin is not None:
        t = pin[0]
        print(
            "Pinocchio anchor, fastest (build variant; base; arm joints[; convention]) per algorithm: "
            + ", ".join(
                f"{k}: {pin[1][k]}"
                for k in ("crba", "nonLinearEffects", "crba+nonLinearEffects", "computeAllTerms", "aba")
                if k in pin[1]
            )
        )
        rows += [
            ("Pinocchio    crba", t["crba"], "ns"),
            ("Pinocchio    nonLinearEffects", t["nonLinearEffects"], "ns"),
            ("Pinocchio    crba + nonLinearEffects", t["crba+nonLinearEffects"], "ns"),
            ("Pinocchio    computeAllTerms", t.get("computeAllTerms", np.nan), "ns"),
            ("Pinocchio    aba", t["aba"], "ns"),
        ]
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
        t = pin[0]
        ratios += [
            ("Pinocchio M and bias / generated M and bias (the faster ways)", t[MB] / c[MB], 5),
            (
                "Pinocchio crba+NLE / generated mass_matrix_and_bias",
                t["crba+nonLinearEffects"] / c.get("mass_matrix_and_bias", np.nan),
                None,
            ),
            (
                "Pinocchio crba+NLE / generated M+bias (two calls)",
                t["crba+nonLinearEffects"] / c["mass_matrix+bias"],
                None,
            ),
            (
                "Pinocchio (crba + NLE, separate) / generated (M + bias, separate)",
                (t["crba"] + t["nonLinearEffects"]) / (c["mass_matrix"] + c["bias"]),
                None,
            ),
            ("Pinocchio aba / generated forward_dynamics", t["aba"] / c["forward_dynamics"], 10),
        ]
    else:
        print(f"Pinocchio skipped: {pin_err}")
    if mj is not None:
        ratios.append(("MuJoCo mj_forward / generated forward_dynamics", mj / c["forward_dynamics"], None))
    else:
        print(f"MuJoCo skipped: {mj_err}")
    ratios.append(
        ("CasADi call / load_model() call (forward_dynamics)", ca["forward_dynamics"] / lm["forward_dynamics"], None)
    )
    for name, r, target in ratios:
        mark = "" if target is None else (f"  (target >= {target}x: {'met' if r >= target else 'NOT met'})")
        print(f"{name:66s} {r:6.1f}x{mark}")
    worst = max(lm.values())
    print(f"{'load_model() slowest call':66s} {worst:6.2f} us  (target <= 2 us: {'met' if worst <= 2 else 'NOT met'})")
    report_per_model(per_model, skipped)

    mission = BENCH / "mission.py"
    if mission.exists():
        spec = importlib.util.spec_from_file_location("bench_mission", mission)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        print("\nmission speed (bench/mission.py) ...", flush=True)
        mod.report(mod.run())

    print("\nderivatives of the dynamics (bench/derivatives.py) ...", flush=True)
    from derivatives import report as d_report
    from derivatives import run as d_run

    d_report(d_run())

    print("\nexported C controller (bench/c_controller.py) ...", flush=True)
    from c_controller import report as c_report
    from c_controller import run as c_run

    try:
        c_report(c_run())
    except (RuntimeError, OSError, subprocess.CalledProcessError) as e:
        print(f"exported C controller skipped: {e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
