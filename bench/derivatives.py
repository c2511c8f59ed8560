"""`make bench`'s derivatives section (issue 23); alone: `python bench/derivatives.py` (`make bench-derivatives`).

For every example model (models/*.toml, each its own generated set as in bench/run.py):

  * the generated C `forward_dynamics_derivatives` (dqdd/dq, dqdd/dqd, M^-1 and qdd in one call)
    against Pinocchio's `computeABADerivatives`, `inverse_dynamics_derivatives` (dtau/dq,
    dtau/dqd) against `computeRNEADerivatives`, `inverse_dynamics` against `rnea`; targets:
    paper >= 5x and six_joint >= 2x for the first, paper >= 5x for the second;
  * each derivative kernel's cost in `forward_dynamics` calls (same binary, same run);
  * the size of the set's c/qrm_model.c (six_joint <= 1.5 MB);
  * once: `derive generate` + `derive check` of six_joint into a temporary directory (<= 60 s).

The generated C is bench/c_derivatives.c, compiled with the flags of bench/c_driver.c (the
runtime's own).  Pinocchio is bench/pinocchio_bench.cpp, every build variant and joint
structure of bench/run.py, and for `computeABADerivatives` the faster of its two ways (one call,
or `aba` then `computeABADerivatives(model, data)` reusing aba's quantities).  Each structure's
derivatives at a random state are first compared with ours (Frobenius-relative, DERIV_TOL):
Pinocchio's derivative algorithms treat each joint's motion subspace S as constant in the joint
frame, so on the multi-dof joints whose S turns with their own coordinates (SphericalZYX,
Universal) its d/dq are not the partial derivatives in these coordinates -- those structures
cannot anchor a derivative (their aba and rnea can, and `rnea` is anchored over all of them).
The reference structure (six 1-dof base joints, RevoluteUnaligned arm) must agree, or the bench
ends (SystemExit): the comparison would be meaningless.  Ratios > 1: the generated code is
faster.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import run as B  # bench/run.py: the builds, the Pinocchio descriptions, the model list

DERIV_TOL = 1e-9  # Frobenius-relative agreement of every derivative with Pinocchio's
REFERENCE = ("PX PY PZ RZ RY RX", "RevoluteUnaligned")  # the structure that must agree
TARGETS = {("paper", "fdd"): 5, ("six_joint", "fdd"): 2, ("paper", "idd"): 5}
C_SIZE_LIMIT = {"six_joint": 1.5e6}  # bytes of c/qrm_model.c
GENERATION_MODEL, GENERATION_LIMIT_S = "six_joint", 60.0
ABA_D = "computeABADerivatives"
ABA_D_WAYS = ("computeABADerivatives", "aba+computeABADerivatives")
DERIV_ALGS = (*ABA_D_WAYS, "computeRNEADerivatives", "aba_LOCAL", "aba_WORLD")
KERNEL = "qrm_forward_dynamics_derivatives("  # a generated set's header that declares it has them


def has_derivatives(gen: Path) -> bool:
    return KERNEL in (gen / "c" / "qrm_model.h").read_text(encoding="utf-8")


def bench_c(gen: Path) -> dict[str, float]:
    """ns per call of the generated derivative kernels (and forward_dynamics) of one set."""
    c = gen / "c"
    exe = B._cached_build(
        "c_derivatives",
        [B.BENCH / "c_derivatives.c", c / "qrm_model.c", c / "qrm_model.h"],
        [*B.C_FLAGS, "-I", str(c), "-lm"],
        "gcc",
    )
    out = subprocess.run([str(exe), repr(B.REP_MS), str(B.REPS)], capture_output=True, text=True, check=True)
    return B._parse(out.stdout)


def rel(a, b) -> float:
    """Frobenius-relative difference |a - b| / |b|."""
    return float(np.linalg.norm(np.asarray(a) - b) / max(np.linalg.norm(b), 1e-300))


def ours_at(model, q, qd, tau) -> dict[str, np.ndarray]:
    """Our derivatives at one state, named as pinocchio_bench.cpp prints Pinocchio's."""
    dq, dqd, Minv, qdd = model.forward_dynamics_derivatives(q, qd, tau)
    dtq, dtqd = model.inverse_dynamics_derivatives(q, qd, qdd)
    return {
        "ddq": qdd,
        "ddq_dq": dq,
        "ddq_dv": dqd,
        "Minv": Minv,
        "tau": model.inverse_dynamics(q, qd, qdd),
        "dtau_dq": dtq,
        "dtau_dv": dtqd,
        "dtau_da": model.mass_matrix(q),
    }


def _rows(stdout: str, nq: int) -> dict[str, np.ndarray]:
    """The named vectors and one-line matrices of pinocchio_bench's output."""
    out = {}
    for line in stdout.splitlines():
        parts = line.split()
        if len(parts) in (nq + 1, nq * nq + 1) and parts[0][0].isalpha():
            v = np.array([float(x) for x in parts[1:]])
            out[parts[0]] = v if len(v) == nq else v.reshape(nq, nq)
    return out


def _pinocchio_run(exe, desc: str, state: str, only) -> str:
    r = subprocess.run(
        [str(exe)], input=desc + state + f"only {' '.join(only) or 'none'}\n", capture_output=True, text=True
    )
    if r.returncode:
        raise SystemExit(f"bench: pinocchio_bench failed: {r.stderr.strip()}")
    return r.stdout


def check_structures(exe, m, model, rng) -> dict[tuple[str, str], float]:
    """(base, arm) -> the worst Frobenius-relative difference of Pinocchio's derivatives (and
    rnea) at one random state from ours (nothing timed)."""
    nq = model.nq
    P = B.perm(nq)
    q, qd, tau = rng.uniform(-3, 3, nq), rng.uniform(-1, 1, nq), rng.uniform(-5, 5, nq)
    q[P[4]] = rng.uniform(-1.3, 1.3)  # pitch away from the chart's singularity
    ours = ours_at(model, q, qd, tau)
    worst = {}
    for base, arm in B._structures(m):
        desc, sg = B.pinocchio_description(m, base, arm)
        A = np.diag(sg) @ np.eye(nq)[P]  # ours -> Pinocchio's coordinates (orthogonal)
        state = f"state {B._vec(A @ q)} {B._vec(A @ qd)} {B._vec(A @ tau)}\ntime 0.01 1\n"
        theirs = _rows(_pinocchio_run(exe, desc, state, ()), nq)
        errs = {
            k: rel(A.T @ theirs[k] @ A if v.ndim == 2 else A.T @ theirs[k], v) for k, v in ours.items() if k != "tau"
        }
        errs["tau"] = rel(A.T @ theirs["tau"], tau)  # rnea at Pinocchio's own ddq
        worst[(base, arm)] = max(errs.values())
        if (base, arm) == REFERENCE and worst[(base, arm)] > DERIV_TOL:
            raise SystemExit(
                f"bench: {m.name}: Pinocchio [{base} | {arm}] disagrees with our derivatives "
                f"({', '.join(f'{k} {v:.2g}' for k, v in errs.items())} > {DERIV_TOL:g}); "
                "the comparison would be meaningless"
            )
    return worst


def bench_pinocchio(exes, m) -> list[tuple]:
    """Timings of every build variant x structure (those whose derivatives disagree with ours
    too, for the record): [(algorithm, ns, variant, base, arm, convention)]."""
    nq = len(m.joints) + 6
    records = []
    for base, arm in B._structures(m):
        desc, _ = B.pinocchio_description(m, base, arm)
        only = (*DERIV_ALGS, "rnea")
        state = f"state {' '.join(['0.1'] * 3 * nq)}\ntime {B.REP_MS!r} {B.REPS}\n"
        for variant, exe in exes.items():
            for k, v in B._parse(_pinocchio_run(exe, desc, state, only)).items():
                alg, _, conv = k.partition("_")
                records.append((alg, v, variant, base, arm, conv))
    return records


def fastest_way(best: dict, which: dict, ways, key: str) -> tuple[dict, dict]:
    """(best, which) with best[key] the fastest of ``ways`` that was timed, which[key] naming it."""
    timed = [w for w in ways if w in best]
    if not timed:
        return best, which
    w = min(timed, key=best.get)
    return {**best, key: best[w]}, {**which, key: f"{w} ({which[w]})"}


def time_generation(model_file: Path) -> dict[str, float]:
    """Seconds of `derive generate` and of `derive check` of model_file into a temporary
    directory (fresh processes, as a user runs them), and the size of the rendered C."""
    out = {}
    with tempfile.TemporaryDirectory(prefix="qrm-bench-") as tmp:
        for step in ("generate", "check"):
            t0 = time.perf_counter()
            r = subprocess.run(
                [sys.executable, "-m", "qrm_toolchain.derive", step, "--model", str(model_file)]
                + ["--out", str(Path(tmp) / step), "--no-progress"],
                capture_output=True,
                text=True,
            )
            out[step] = time.perf_counter() - t0
            if r.returncode:
                raise SystemExit(f"bench: derive {step} --model {model_file} failed: {r.stderr.strip()[-2000:]}")
        out["c_bytes"] = float((Path(tmp) / "generate" / "c" / "qrm_model.c").stat().st_size)
    out["load"] = os.getloadavg()[0]
    return out


def _models():
    """[(generated set, model object, model file with the set's parameters)], [(name, why skipped)]."""
    from qrm_toolchain.formats.model_file import load, with_parameters
    from qrm_toolchain.runtime.model.loading import load_model

    todo, skipped = [], []
    for f in B.model_files():
        try:
            gen = B.generated_dir(f)
        except ValueError as e:  # a model file the current toolchain refuses
            skipped.append((f.stem, str(e)))
            continue
        if not has_derivatives(gen):
            skipped.append((f.stem, f"its generated set ({gen}) has no derivative kernels"))
            continue
        qm = load_model(model=None if gen == B.GENERATED else gen)
        todo.append((gen, qm, with_parameters(load(f), dict(zip(qm.param_names, map(float, qm.params))))))
    return todo, skipped


def run() -> dict:
    """Every model's figures (best of ROUNDS rounds over all models, as bench/run.py)."""
    exes = B._pinocchio_exes()
    todo, skipped = _models()
    checks = {}
    if exes:
        exe = next(iter(exes.values()))
        for _gen, qm, m in todo:
            print(f"  checking Pinocchio's derivatives against ours: {m.name} ...", flush=True)
            checks[m.name] = check_structures(exe, m, qm, np.random.default_rng(0))
    c_ns, records = {}, {}
    for rnd in range(B.ROUNDS):
        for gen, qm, m in todo:
            print(f"  round {rnd + 1}/{B.ROUNDS}: {m.name} (nq = {qm.nq}) ...", flush=True)
            for k, v in bench_c(gen).items():
                c_ns.setdefault(m.name, {})[k] = min(v, c_ns.get(m.name, {}).get(k, np.inf))
            if exes:
                records.setdefault(m.name, []).extend(bench_pinocchio(exes, m))
    pin, pin_any = {}, {}
    for name, rec in records.items():
        agree = {s for s, e in checks[name].items() if e <= DERIV_TOL}
        best, which = B.anchor([r for r in rec if r[0] == "rnea" or (r[3], r[4]) in agree])
        pin[name] = fastest_way(best, which, ABA_D_WAYS, ABA_D)
        pin_any[name] = fastest_way(*B.anchor(rec), ABA_D_WAYS, ABA_D)
    f = B.MODELS / f"{GENERATION_MODEL}.toml"
    print(f"  derive generate + derive check, {GENERATION_MODEL} (fresh processes) ...", flush=True)
    generation = time_generation(f) if f.exists() else None
    return dict(
        models=[(m.name, qm.nq) for _, qm, m in todo],
        c=c_ns,
        pin=pin,
        pin_any=pin_any,
        checks=checks,
        sizes={m.name: (gen / "c" / "qrm_model.c").stat().st_size for gen, _, m in todo},
        generation=generation,
        skipped=skipped,
        pin_err=None if exes else "pin / casadi headers not found in site-packages",
    )


def _mark(name: str, kind: str, r: float) -> str:
    t = TARGETS.get((name, kind))
    return "" if t is None else f">= {t:g}x {'met' if r >= t else 'NOT met'}"


def report(res: dict) -> None:
    print(
        "\nderivatives of the dynamics: generated C against Pinocchio (fastest build, structure, way), same run\n"
        f"(ns/call, best of {B.ROUNDS} x {B.REPS} repetitions of ~{B.REP_MS:g} ms; ratio = Pinocchio / generated)"
    )
    hdr = (
        f"{'model':12s} {'nq':>3s} {'C fd_der':>9s} {'ABA der':>9s} {'ratio':>7s} {'target':>14s}   "
        f"{'C id_der':>9s} {'RNEA der':>9s} {'ratio':>7s} {'target':>14s}   {'C id':>7s} {'rnea':>7s} {'ratio':>6s}"
    )
    print(hdr)
    print("-" * len(hdr))
    for name, nq in res["models"]:
        c, t = res["c"][name], res["pin"].get(name, ({}, {}))[0]
        line = f"{name:12s} {nq:3d} {c['forward_dynamics_derivatives']:9.1f} "
        if ABA_D in t:
            r1 = t[ABA_D] / c["forward_dynamics_derivatives"]
            r2 = t["computeRNEADerivatives"] / c["inverse_dynamics_derivatives"]
            r3 = t["rnea"] / c["inverse_dynamics"]
            line += (
                f"{t[ABA_D]:9.1f} {r1:6.1f}x {_mark(name, 'fdd', r1):>14s}   "
                f"{c['inverse_dynamics_derivatives']:9.1f} {t['computeRNEADerivatives']:9.1f} {r2:6.1f}x "
                f"{_mark(name, 'idd', r2):>14s}   {c['inverse_dynamics']:7.1f} {t['rnea']:7.1f} {r3:5.1f}x"
            )
        else:
            line += f"{'-':>9s}   (Pinocchio: {res['pin_err'] or 'no structure agrees'})"
        print(line)
    for name, why in res["skipped"]:
        print(f"{name:12s} skipped: {why}")
    print("-" * len(hdr))
    print("cost in forward_dynamics calls (same binary, same run; generated C), and Pinocchio's in aba calls:")
    for name, _nq in res["models"]:
        c, t = res["c"][name], res["pin"].get(name, ({}, {}))[0]
        fd = c["forward_dynamics"]
        line = (
            f"  {name:12s} forward_dynamics {fd:6.1f} ns: forward_dynamics_derivatives "
            f"{c['forward_dynamics_derivatives'] / fd:5.1f}, inverse_dynamics {c['inverse_dynamics'] / fd:4.2f}, "
            f"inverse_dynamics_derivatives {c['inverse_dynamics_derivatives'] / fd:5.1f}"
        )
        if ABA_D in t:
            line += f"   | Pinocchio computeABADerivatives {t[ABA_D] / t['aba']:4.1f} aba (same structures)"
        print(line)
    print("generated C size (c/qrm_model.c of each model's set):")
    for name, _nq in res["models"]:
        size, limit = res["sizes"][name], C_SIZE_LIMIT.get(name)
        mark = "" if limit is None else f"  (target <= {limit / 1e6:g} MB: {'met' if size <= limit else 'NOT met'})"
        print(f"  {name:12s} {size / 1e6:7.3f} MB{mark}")
    g = res["generation"]
    if g is not None:
        total = g["generate"] + g["check"]
        met = "met" if total <= GENERATION_LIMIT_S else "NOT met"
        print(
            f"derive generate + derive check, {GENERATION_MODEL}: {g['generate']:.1f} s + {g['check']:.1f} s = "
            f"{total:.1f} s (target <= {GENERATION_LIMIT_S:g} s: {met}; "
            f"load average {g['load']:.1f} on {os.cpu_count()} cores; its qrm_model.c {g['c_bytes'] / 1e6:.3f} MB)"
        )
    print("Pinocchio anchor per model (build variant; base; arm joints[; convention]), and the structures whose")
    print(f"derivatives disagree with ours (Frobenius-relative > {DERIV_TOL:g}; not used for the derivative anchors):")
    for name, _nq in res["models"]:
        if name not in res["pin"]:
            continue
        which = res["pin"][name][1]
        print(f"  {name:12s} {ABA_D}: {which[ABA_D]}")
        print(f"  {'':12s} computeRNEADerivatives: {which['computeRNEADerivatives']}; rnea: {which['rnea']}")
        checks = res["checks"][name]
        agree = max(e for e in checks.values() if e <= DERIV_TOL)
        off = [f"[{b} | {a}] {e:.2g}" for (b, a), e in checks.items() if e > DERIV_TOL]
        print(f"  {'':12s} agree: worst {agree:.1e}; disagree: {', '.join(off) or 'none'}")
        if off:
            t, w, c = res["pin_any"][name][0], res["pin_any"][name][1], res["c"][name]
            rnea_d = t["computeRNEADerivatives"]
            print(
                f"  {'':12s} (the fastest of all, those too: {ABA_D} {t[ABA_D]:.1f} ns, "
                f"{t[ABA_D] / c['forward_dynamics_derivatives']:.1f}x, {w[ABA_D]}; computeRNEADerivatives "
                f"{rnea_d:.1f} ns, {rnea_d / c['inverse_dynamics_derivatives']:.1f}x)"
            )


def main() -> int:
    print("derivative kernels against Pinocchio, per model ...", flush=True)
    report(run())
    return 0


if __name__ == "__main__":
    sys.exit(main())
