"""The controller alone as freestanding C99 (issue 13): ``qrm export-controller``.

Writes into --out
  qrm_controller_casadi.c   CasADi's code of two functions, re-entrant (every work array
                            is the caller's), libm calls routed through QRM_SQRT/QRM_SIN/
                            QRM_COS/QRM_ATAN2 and fabs/fmin/fmax through inline helpers:
      qrm_ctrl_alg1(ref[NREF], p[NP]) -> dref[NDREF]   Algorithm 1 with derivatives
                                       (runtime.simulation.loop.reference_row_function)
      qrm_ctrl_law(q, qd, z, dref, p) -> tau, zdot, u_t, tau_b, rotor_speed_sq, tau_hat
                                       (runtime.control.laws.control_law)
  qrm_controller_config.h   the sizes and work-array sizes as macros, the gains the law was
                            built with (compiled in: they are constants of the SX graph),
                            the nominal parameter vector, the real type (double, or float
                            with --float32);
  qrm_controller.h, .c      the documented API, rendered at derive time from
                            templates/c99/qrm_controller.{h,c}.jinja (the generated set's
                            c/), generic: sized by the macros above.
The same files with --float32 are the float variant (casadi_real = float, float libm).
"""

from __future__ import annotations

import os
import re
import tempfile
from dataclasses import replace
from pathlib import Path

import casadi as ca
import numpy as np

from qrm_toolchain.formats import outputs as _fs
from qrm_toolchain.formats.resources import data_path
from qrm_toolchain.runtime.control.gains import symbolic_gains
from qrm_toolchain.runtime.control.laws import control_law
from qrm_toolchain.runtime.control.mixer import Actuation
from qrm_toolchain.runtime.control.options import has_observer
from qrm_toolchain.runtime.control.references import COM_COLUMNS
from qrm_toolchain.runtime.simulation import loop as cl

API_FILES = ("qrm_controller.h", "qrm_controller.c")
OUTPUTS = ("tau", "zdot", "u_t", "tau_b", "rotor_speed_sq", "tau_hat")
# libm names CasADi may emit -> what the exported code calls instead.
_MATH = {
    "sqrt": "QRM_SQRT",
    "sin": "QRM_SIN",
    "cos": "QRM_COS",
    "atan2": "QRM_ATAN2",
    "fabs": "qrm_fabs",
    "fmin": "qrm_fmin",
    "fmax": "qrm_fmax",
}
_LIBM = {
    "exp",
    "expm1",
    "log",
    "log1p",
    "log10",
    "log2",
    "pow",
    "tan",
    "asin",
    "acos",
    "atan",
    "sinh",
    "cosh",
    "tanh",
    "asinh",
    "acosh",
    "atanh",
    "floor",
    "ceil",
    "fmod",
    "round",
    "trunc",
    "erf",
    "erfc",
    "copysign",
    "hypot",
    "cbrt",
    "lgamma",
    "tgamma",
    "remainder",
    "isnan",
    "isinf",
    "printf",
    "malloc",
    "free",
    "memcpy",
    "memset",
}


class ExportError(ValueError):
    """The exported code would not be freestanding (a libm call beyond the allowed set)."""


def law_function(model, opts, actuators, name: str = "qrm_ctrl_law", joint_torque=None) -> ca.Function:
    """(q, qd, z, dref, p, gains) -> OUTPUTS: the law with the gains as a run-time input
    (runtime.control.gains.GAIN_ORDER; the mission's choices -- observer, yaw, attitude
    derivatives, law, saturation -- are compiled in, and so are the actuator limits:
    joint_torque, each joint's torque limit, None: actuators.max_joint_torque)."""
    nd = COM_COLUMNS + 3 * cl.n_refs(model)
    q, qd = ca.SX.sym("q", model.nq), ca.SX.sym("qd", model.nq)
    z, dref, p = ca.SX.sym("z", 3), ca.SX.sym("dref", cl.derived_width(model)), ca.SX.sym("p", model.n_params)
    G, Gv = symbolic_gains(model.ns)
    c = control_law(model, q, qd, z, dref[0:nd], p, replace(opts, gains=G), Actuation(actuators, joint_torque))
    c.setdefault("rotor_speed_sq", ca.SX.zeros(4))
    outs = ca.cse([ca.densify(ca.vertcat(c[k])) for k in OUTPUTS])
    return ca.Function(name, [q, qd, z, dref, p, Gv], outs, ["q", "qd", "z", "dref", "p", "gains"], list(OUTPUTS))


def casadi_source(fns, real: str) -> str:
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(
            "qrm_controller_casadi.c",
            {"with_header": False, "casadi_real": real, "casadi_int": "int", "with_mem": False},
        )
        for f in fns:
            cg.add(f)
        cg.generate(tmp + os.sep)
        src = Path(tmp, "qrm_controller_casadi.c").read_text()
    return _freestanding(src, real)


def _freestanding(src: str, real: str) -> str:
    # No libm beyond sqrt/sin/cos/atan2 (the object file's undefined symbols are checked
    # too, tests/test_c_controller.py).
    called = set(re.findall(r"\b([A-Za-z_]\w*)\s*\(", src))
    bad = sorted(called & _LIBM)
    if bad:
        raise ExportError(
            f"the controller's CasADi code calls {', '.join(bad)}: "
            "not in the freestanding set (sqrt, sin, cos, atan2, fabs, fmin, fmax)"
        )
    for name, repl in _MATH.items():
        src = re.sub(rf"(?<![\w.]){name}\s*\(", f"{repl}(", src)
    if real == "float":  # float literals: the arithmetic stays in float
        src = re.sub(r"(?<![\w.])(\d+\.\d*(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)(?![\w.])", r"\1f", src)
    # -Wall -Wextra -Werror: CasADi's unused work-array and memory arguments.
    src = re.sub(
        r"(static int casadi_f\d+\(const casadi_real\*\* arg, casadi_real\*\* res, "
        r"casadi_int\* iw, casadi_real\* w, int mem\) \{)",
        r"\1\n  (void)arg; (void)res; (void)iw; (void)w; (void)mem;",
        src,
    )
    src = re.sub(r"(_release\(int mem\) \{)", r"\1\n  (void)mem;", src)
    helpers = ['#include "qrm_controller_config.h"\n']
    inline = {
        "qrm_fabs": "static casadi_real qrm_fabs(casadi_real x) { return x < 0 ? -x : x; }\n",
        "qrm_fmin": "static casadi_real qrm_fmin(casadi_real a, casadi_real b) { return b < a ? b : a; }\n",
        "qrm_fmax": "static casadi_real qrm_fmax(casadi_real a, casadi_real b) { return b > a ? b : a; }\n",
    }
    helpers += [text for name, text in inline.items() if f"{name}(" in src]
    return "".join(helpers) + src


def config_header(model, opts, p, fns, real: str, model_name: str, mission_name: str) -> str:
    """qrm_controller_config.h: the sizes, the work-array sizes of fns = (alg, law), the
    mission's gains and the nominal parameter vector p, in the real type."""
    alg, law = fns
    suffix = "f" if real == "float" else ""

    def num(x):
        return repr(float(x)) + suffix

    def arr(v):
        return "{" + ", ".join(num(x) for x in np.ravel(v)) + "}"

    g = opts.gains
    lines = [
        f"/* Exported controller configuration: model {model_name!r}, mission {mission_name!r}. */",
        "/* Written by qrm export-controller; do not edit. */",
        "#ifndef QRM_CONTROLLER_CONFIG_H",
        "#define QRM_CONTROLLER_CONFIG_H",
        f"#define casadi_real {real}",
        "#define casadi_int int",
        f"#define QRM_CTRL_FLOAT32 {1 if real == 'float' else 0}",
        *(f"#define QRM_{f.upper()} {f}{'f' if real == 'float' else ''}" for f in ("sqrt", "sin", "cos", "atan2")),
        f"#define QRM_CTRL_NQ {model.nq}",
        f"#define QRM_CTRL_NS {model.ns}",
        f"#define QRM_CTRL_NR {cl.n_refs(model)}",
        f"#define QRM_CTRL_NP {model.n_params}",
        f"#define QRM_CTRL_NREF {cl.ref_width(model)}",
        f"#define QRM_CTRL_NDREF {cl.derived_width(model)}",
        f"#define QRM_CTRL_OBSERVER {1 if has_observer(opts) else 0}",
        f"#define QRM_CTRL_ALG {alg.name()}",
        f"#define QRM_CTRL_LAW {law.name()}",
        *_work_sizes(alg, law),
        f"#define QRM_CTRL_NG {law.size1_in(5)}   /* gains, runtime.control.gains.GAIN_ORDER */",
        "/* The mission's gains: qrm_controller_default_params (the law takes any at run time). */",
        f"#define QRM_CTRL_GAIN_K_L_BAR {arr(g.K_l_bar)}",
        f"#define QRM_CTRL_GAIN_K_S_BAR {arr(g.K_s_bar)}",
        f"#define QRM_CTRL_GAIN_LAMBDA_L {arr(g.lambda_l)}",
        f"#define QRM_CTRL_GAIN_LAMBDA_S {arr(g.lambda_s)}",
        f"#define QRM_CTRL_GAIN_GAMMA {num(g.gamma_l)}",
        f"#define QRM_CTRL_GAIN_EPS1 {num(g.eps1)}",
        f"#define QRM_CTRL_GAIN_EPS2 {num(g.eps2)}",
        "/* The nominal model's parameter vector (layout param_names order). */",
        f"#define QRM_CTRL_NOMINAL_PARAMS {arr(p)}",
        "#endif",
        "",
    ]
    return "\n".join(lines)


def _work_sizes(alg, law) -> list[str]:
    """Each function's CasADi work-array sizes, and the largest of the two (one shared work area)."""
    sz = {tag: (f.sz_arg(), f.sz_res(), f.sz_iw(), f.sz_w()) for tag, f in (("ALG", alg), ("LAW", law))}
    lines = []
    for tag, (a, r, iw, w) in sz.items():
        lines += [
            f"#define QRM_CTRL_{tag}_SZ_ARG {a}",
            f"#define QRM_CTRL_{tag}_SZ_RES {r}",
            f"#define QRM_CTRL_{tag}_SZ_IW {max(iw, 1)}",
            f"#define QRM_CTRL_{tag}_SZ_W {max(w, 1)}",
        ]
    return lines + [
        f"#define QRM_CTRL_SZ_ARG {max(sz['ALG'][0], sz['LAW'][0])}",
        f"#define QRM_CTRL_SZ_RES {max(sz['ALG'][1], sz['LAW'][1])}",
        f"#define QRM_CTRL_SZ_IW {max(1, sz['ALG'][2], sz['LAW'][2])}",
        f"#define QRM_CTRL_SZ_W {max(1, sz['ALG'][3], sz['LAW'][3])}",
    ]


def export(out: Path, mission: str = "point-stabilization", model=None, float32: bool = False) -> list[Path]:
    """Write the exported controller into out (created); returns the written paths."""
    from qrm_toolchain.runtime.simulation.overrides import prepare

    P = prepare(mission, model=model)
    model, m, pc = P.model, P.mission, P.controller_params
    real = "float" if float32 else "double"
    alg = cl.reference_row_function(model, "qrm_ctrl_alg1")
    law = law_function(model, m.controller, P.plant_model.actuators, joint_torque=P.plant_model.joint_torque_limits)
    api = [model.directory / "c" / f for f in API_FILES]
    for f in api:
        if not f.is_file():
            raise FileNotFoundError(
                f"{f}: the controller API is missing from the generated set (regenerate: qrm derive generate)"
            )
    files = {
        "qrm_controller_casadi.c": casadi_source((alg, law), real),
        "qrm_controller_config.h": config_header(model, m.controller, pc, (alg, law), real, model.name, m.name),
    }
    for f in api:
        files[f.name] = f.read_text()
    # One unit (formats.files.write_tree): staged beside out and swapped in whole, so a
    # full disk or Ctrl-C leaves out as it was; files the export did not write are kept.
    out = Path(out)
    res = _fs.write_tree(out, files, "qrm export-controller")
    return [out / name for name in res["written"]]


# --------------------------------------------------------------------------- building
# The flags the exported code is held to (examples/c/Makefile has the same): pure C99,
# every warning an error; -fno-builtin-sin/cos keeps gcc from merging sin and cos into
# glibc's sincos(f) (the object's libm is then sqrt, sin, cos, atan2 only).
STRICT_CFLAGS = (
    "-std=c99",
    "-pedantic",
    "-Wall",
    "-Wextra",
    "-Werror",
    "-fno-builtin-sin",
    "-fno-builtin-cos",
    "-fno-builtin-sinf",
    "-fno-builtin-cosf",
)
EXAMPLES = data_path("examples/c")


def build_programs(
    ctrl: Path, model_c: Path, out: Path, cc: str = "cc", opt: str = "-O2", programs=("mission1", "bench_step")
) -> dict:
    """Compile an export (ctrl) with STRICT_CFLAGS and -fstack-usage, and link
    examples/c/mission1.c (the paper's mission 1, with the generated model
    model_c/qrm_model.c) and bench_step.c (any arm), those named in ``programs``.
    Returns {"objects": [...], "mission1": path, "bench_step": path, "stack_usage": [.su paths]}."""
    import subprocess

    ctrl, out = Path(ctrl), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    flags = [opt, *STRICT_CFLAGS, f"-I{ctrl}", f"-I{model_c}"]
    objs = []
    for src in ("qrm_controller.c", "qrm_controller_casadi.c"):
        obj = out / (src[:-2] + ".o")
        subprocess.run(
            [cc, *flags, "-fstack-usage", "-c", str(ctrl / src), "-o", str(obj)],
            check=True,
            cwd=out,
            capture_output=True,
            text=True,
        )
        objs.append(obj)
    progs = {}
    for name, extra in (("mission1", [str(Path(model_c) / "qrm_model.c")]), ("bench_step", [])):
        if name not in programs:
            continue
        exe = out / name
        subprocess.run(
            [cc, *flags, "-o", str(exe), str(EXAMPLES / f"{name}.c"), *extra, *map(str, objs), "-lm"],
            check=True,
            capture_output=True,
            text=True,
        )
        progs[name] = exe
    return dict(objects=objs, stack_usage=sorted(out.glob("qrm_controller*.su")), **progs)


def stack_bound(su_files) -> int:
    """An upper bound on the controller's stack: the sum of every frame in its objects
    (-fstack-usage; no recursion, so any call chain uses at most that).  Refuses a
    dynamic frame."""
    total = 0
    for f in su_files:
        for line in Path(f).read_text().splitlines():
            _, size, kind = line.rsplit("\t", 2)
            if kind.strip() != "static":
                raise ExportError(f"{f}: {line.strip()}: a frame of non-static size")
            total += int(size)
    return total
