"""The C of the lock-step batched closed loop (runtime/simulation/batch.py): an emitter
of a CasADi SX function's instruction list where every scalar is a vector of LANES runs
(GCC vector extensions: one SIMD register per value, the same operation on every lane),
and the batched time loop around the integrator step emitted that way.

Each lane computes the serial step's scalar operations (the vector field emitted once
and called at each stage, as the serial step calls it), the same instructions in every
lane, so that a lane's value never depends on the others'; sin and cos are fdlibm's
kernels on vectors (< 1 ulp from libm), the other transcendental functions (atan2,
exp, ...) libm's, lane by lane.
"""

from __future__ import annotations

import math

import casadi as ca

LANES = 4  # runs per vector: two AVX2 registers (measured against 4: docs/sweeps.md)

_BINARY = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/"}
_COMPARE = {ca.OP_LT: "<", ca.OP_LE: "<=", ca.OP_EQ: "==", ca.OP_NE: "!="}
_LIBM1 = {
    ca.OP_TAN: "tan",
    ca.OP_ASIN: "asin",
    ca.OP_ACOS: "acos",
    ca.OP_ATAN: "atan",
    ca.OP_EXP: "exp",
    ca.OP_LOG: "log",
    ca.OP_SINH: "sinh",
    ca.OP_COSH: "cosh",
    ca.OP_TANH: "tanh",
    ca.OP_ASINH: "asinh",
    ca.OP_ACOSH: "acosh",
    ca.OP_ATANH: "atanh",
    ca.OP_FLOOR: "floor",
    ca.OP_CEIL: "ceil",
    ca.OP_ERF: "erf",
    ca.OP_SQRT: "sqrt",
}
_LIBM2 = {ca.OP_POW: "pow", ca.OP_CONSTPOW: "pow", ca.OP_FMOD: "fmod"}


class UnsupportedOperation(ValueError):
    """The graph holds an operation the emitter has no lane-wise form of (the batch then
    falls back to the serial loop)."""


PRELUDE = f"""#include <math.h>
#include <stdlib.h>
#include <string.h>
#define QRM_BL_LANES {LANES}
typedef double vd __attribute__((vector_size(8 * QRM_BL_LANES)));
typedef long long vl __attribute__((vector_size(8 * QRM_BL_LANES)));
#define BC(c) ((vd){{0}} + (c))
static inline vd v_sel(vl m, vd a, vd b) {{ return (vd)((m & (vl)a) | (~m & (vl)b)); }}
static inline vd v_bool(vl m) {{ return (vd)(m & (vl)BC(1.0)); }}
static inline vd v_fabs(vd a) {{ return (vd)((vl)a & ((vl){{0}} + 0x7fffffffffffffffLL)); }}
/* C's fmin/fmax: a NaN operand yields the other */
static inline vd v_fmin(vd a, vd b) {{ return v_sel((a < b) | (b != b), a, b); }}
static inline vd v_fmax(vd a, vd b) {{ return v_sel((a > b) | (b != b), a, b); }}
/* sin and cos lane-wise: fdlibm's (FreeBSD msun) three-step Cody-Waite reduction by
 * pi/2 with its tail and its k_sin/k_cos kernels (< 1 ulp), branch-free; a vector with a
 * lane beyond |x| = 2^19 (or not finite) goes to libm lane by lane. */
static inline void v_reduce(vd t, vd *y0, vd *y1, vl *n)
{{
    /* n = t 2/pi rounded to an integer (to nearest, by the 1.5 2^52 shift: AVX2 has no
     * double -> int64 conversion), its low bits read from the shifted mantissa */
    vd shifted = t * BC(6.36619772367581382433e-01) + BC(0x1.8p52), fn = shifted - BC(0x1.8p52), r, w, u;
    *n = (vl)shifted;
    r = t - fn * BC(1.57079632673412561417e+00);
    w = fn * BC(6.07710050650619224932e-11);
    u = r; w = fn * BC(6.07710050630396597660e-11); r = u - w;
    w = fn * BC(2.02226624879595063154e-21) - ((u - r) - w);
    u = r; w = fn * BC(2.02226624871116645580e-21); r = u - w;
    w = fn * BC(8.47842766036889956997e-32) - ((u - r) - w);
    *y0 = r - w;
    *y1 = (r - *y0) - w;
}}
static inline vd v_ksin(vd x, vd y)
{{
    vd z = x * x, v = z * x;
    vd r = BC(8.33333333332248946124e-03) + z * (BC(-1.98412698298579493134e-04) + z * (BC(2.75573137070700676789e-06)
           + z * (BC(-2.50507602534068634195e-08) + z * BC(1.58969099521155010221e-10))));
    return x - ((z * (BC(0.5) * y - v * r) - y) - v * BC(-1.66666666666666324348e-01));
}}
static inline vd v_kcos(vd x, vd y)
{{
    vd z = x * x;
    vd r = z * (BC(4.16666666666666019037e-02) + z * (BC(-1.38888888888741095749e-03)
           + z * (BC(2.48015872894767294178e-05) + z * (BC(-2.75573143513906633035e-07)
           + z * (BC(2.08757232129817482790e-09) + z * BC(-1.13596475577881948265e-11))))));
    vd hz = BC(0.5) * z, w = BC(1.0) - hz;
    return w + (((BC(1.0) - w) - hz) + (z * r - x * y));
}}
/* sin and cos of one argument from one reduction (the two kernels are computed for either
 * anyway): sin by n mod 4, cos(x) = sin(x + pi/2) by n + 1 */
static inline void v_sincos2(vd a, vd *s, vd *c)
{{
    vd t = v_fabs(a), y0, y1, ks, kc, rs, rc;
    vl n, big = ~(t <= BC(524288.0));  /* or not a number */
    long long any = 0;
    v_reduce(t, &y0, &y1, &n);
    ks = v_ksin(y0, y1);
    kc = v_kcos(y0, y1);
    rs = v_sel((n & 1) != 0, kc, ks);
    rs = v_sel((n & 2) != 0, -rs, rs);
    rs = (vd)((vl)rs ^ ((vl)a & ((vl){{0}} + (long long)0x8000000000000000ULL)));  /* sin is odd */
    rc = v_sel(((n + 1) & 1) != 0, kc, ks);
    rc = v_sel(((n + 1) & 2) != 0, -rc, rc);
    for (int i = 0; i < QRM_BL_LANES; ++i) any |= big[i];
    if (any)  /* only those lanes: a lane's value never depends on the others' */
        for (int i = 0; i < QRM_BL_LANES; ++i)
            if (big[i]) {{ rs[i] = sin(a[i]); rc[i] = cos(a[i]); }}
    *s = rs;
    *c = rc;
}}
static inline vd v_sincos(vd a, int cosine)
{{
    vd s, c;
    v_sincos2(a, &s, &c);
    return cosine ? c : s;
}}
/* atan2 lane-wise: fdlibm's atan (its four reduction intervals chosen by masks, one
 * polynomial) on |y/x| and its quadrant rule; a vector with a lane where x or y is zero,
 * infinite or not a number goes to libm for that lane. */
static inline vd v_atan_abs(vd t)
{{
    vl i0 = t < BC(0.6875), i1 = t < BC(1.1875), i2 = t < BC(2.4375), small = t < BC(0.4375);
    vd x = v_sel(i0, (BC(2.0) * t - BC(1.0)) / (BC(2.0) + t),
           v_sel(i1, (t - BC(1.0)) / (t + BC(1.0)),
           v_sel(i2, (t - BC(1.5)) / (BC(1.0) + BC(1.5) * t), BC(-1.0) / t)));
    vd hi = v_sel(i0, BC(4.63647609000806093515e-01), v_sel(i1, BC(7.85398163397448278999e-01),
            v_sel(i2, BC(9.82793723247329054082e-01), BC(1.57079632679489655800e+00))));
    vd lo = v_sel(i0, BC(2.26987774529616870924e-17), v_sel(i1, BC(3.06161699786838301793e-17),
            v_sel(i2, BC(1.39033110312309984516e-17), BC(6.12323399573676603587e-17))));
    vd z, w, s1, s2;
    x = v_sel(small, t, x);
    z = x * x;
    w = z * z;
    s1 = z * (BC(3.33333333333329318027e-01) + w * (BC(1.42857142725034663711e-01)
         + w * (BC(9.09088713343650656196e-02) + w * (BC(6.66107313738753120669e-02)
         + w * (BC(4.97687799461593236017e-02) + w * BC(1.62858201153657823623e-02))))));
    s2 = w * (BC(-1.99999999998764832476e-01) + w * (BC(-1.11111104054623557880e-01)
         + w * (BC(-7.69187620504482999495e-02) + w * (BC(-5.83357013379057348645e-02)
         + w * BC(-3.65315727442169155270e-02)))));
    return v_sel(small, x - x * (s1 + s2), hi - ((x * (s1 + s2) - lo) - x));
}}
static inline vd v_atan2(vd y, vd x)
{{
    vd z = v_atan_abs(v_fabs(y / x)), r;
    vl odd = (vl)x < 0, special = (x == BC(0.0)) | (y == BC(0.0)) | ~(v_fabs(x) <= BC(1.79769313486231570815e308))
             | ~(v_fabs(y) <= BC(1.79769313486231570815e308));
    long long any = 0;
    r = v_sel(odd, BC(3.1415926535897931160e+00) - (z - BC(1.2246467991473531772e-16)), z);
    r = (vd)((vl)r ^ ((vl)y & ((vl){{0}} + (long long)0x8000000000000000ULL)));  /* the sign of y */
    for (int i = 0; i < QRM_BL_LANES; ++i) any |= special[i];
    if (any)
        for (int i = 0; i < QRM_BL_LANES; ++i)
            if (special[i]) r[i] = atan2(y[i], x[i]);
    return r;
}}
#define QRM_BL_MAP1(fn, a) ({{ vd a_ = (a), r_; for (int i_ = 0; i_ < QRM_BL_LANES; ++i_) r_[i_] = fn(a_[i_]); r_; }})
#define QRM_BL_MAP2(fn, a, b) ({{ vd a_ = (a), b_ = (b), r_; \\
    for (int i_ = 0; i_ < QRM_BL_LANES; ++i_) r_[i_] = fn(a_[i_], b_[i_]); r_; }})
"""


def _const(v: float) -> str:
    if math.isnan(v):
        return "BC(NAN)"
    if math.isinf(v):
        return "BC(INFINITY)" if v > 0 else "BC(-INFINITY)"
    return f"BC({float(v).hex()})"


def _expression(f: ca.Function, k: int) -> str:
    """The right-hand side of instruction k (not an input or output)."""
    op, a = f.instruction_id(k), [f"w{i}" for i in f.instruction_input(k)]
    if op == ca.OP_CONST:
        return _const(f.instruction_constant(k))
    if op in _BINARY:
        return f"{a[0]} {_BINARY[op]} {a[1]}"
    if op in _COMPARE:
        return f"v_bool({a[0]} {_COMPARE[op]} {a[1]})"
    simple = {
        ca.OP_NEG: lambda: f"-{a[0]}",
        ca.OP_SQ: lambda: f"{a[0]} * {a[0]}",
        ca.OP_TWICE: lambda: f"BC(2.0) * {a[0]}",
        ca.OP_INV: lambda: f"BC(1.0) / {a[0]}",
        ca.OP_ASSIGN: lambda: a[0],
        ca.OP_FABS: lambda: f"v_fabs({a[0]})",
        ca.OP_SIN: lambda: f"v_sincos({a[0]}, 0)",
        ca.OP_ATAN2: lambda: f"v_atan2({a[0]}, {a[1]})",
        ca.OP_COS: lambda: f"v_sincos({a[0]}, 1)",
        ca.OP_FMIN: lambda: f"v_fmin({a[0]}, {a[1]})",
        ca.OP_FMAX: lambda: f"v_fmax({a[0]}, {a[1]})",
        ca.OP_NOT: lambda: f"v_bool({a[0]} == BC(0.0))",
        ca.OP_AND: lambda: f"v_bool(({a[0]} != BC(0.0)) & ({a[1]} != BC(0.0)))",
        ca.OP_OR: lambda: f"v_bool(({a[0]} != BC(0.0)) | ({a[1]} != BC(0.0)))",
        ca.OP_IF_ELSE_ZERO: lambda: f"v_sel({a[0]} != BC(0.0), {a[1]}, BC(0.0))",
        ca.OP_SIGN: lambda: f"v_sel({a[0]} != {a[0]}, {a[0]}, v_bool({a[0]} > BC(0.0)) - v_bool({a[0]} < BC(0.0)))",
    }
    if op in simple:
        return simple[op]()
    if op in _LIBM1:
        return f"QRM_BL_MAP1({_LIBM1[op]}, {a[0]})"
    if op in _LIBM2:
        return f"QRM_BL_MAP2({_LIBM2[op]}, {a[0]}, {a[1]})"
    raise UnsupportedOperation(f"operation {op} of {f.name()} has no lane-wise C form")


def _dense_rows(sp: ca.Sparsity) -> list[int]:
    """Nonzero index -> row of a column vector's sparsity."""
    if sp.size2() != 1:
        raise UnsupportedOperation(f"a {sp.size1()}x{sp.size2()} argument: column vectors only")
    return list(sp.row())


def _sincos_pairs(f: ca.Function) -> dict:
    """The sin and cos instructions of one argument (the same instruction's result):
    {k: (pair, which, first)} -- pair i's v_sincos2 runs at its first instruction into
    sc{i}_s, sc{i}_c (one reduction for both), which is "s" or "c"."""
    producer, seen = {}, {}
    for k in range(f.n_instructions()):
        op = f.instruction_id(k)
        if op in (ca.OP_SIN, ca.OP_COS):
            seen.setdefault(producer[f.instruction_input(k)[0]], {}).setdefault(op, k)
        if op != ca.OP_OUTPUT:
            producer[f.instruction_output(k)[0]] = k
    pairs: dict = {}
    for ks in seen.values():
        if len(ks) == 2:
            i, (ks_, kc) = len(pairs) // 2, (ks[ca.OP_SIN], ks[ca.OP_COS])
            pairs[ks_] = (i, "s", ks_ < kc)
            pairs[kc] = (i, "c", kc < ks_)
    return pairs


def emit_function(
    f: ca.Function,
    name: str,
    before=None,
    head: str = "static void",
    prologue=(),
    io=("arg", "res"),
    zero_fill: bool = True,
) -> str:
    """head name(const vd *const *arg, vd *const *res): f's instructions with every scalar
    a vector of lanes; res entries f leaves structurally zero are set to zero (unless
    zero_fill is False: nobody reads them).  before: {instruction index: C statements
    emitted before it}; prologue: statements first; io: the names the body reads its
    inputs and writes its outputs through."""
    if not f.is_a("SXFunction"):
        raise UnsupportedOperation(f"{f.name()} is not an SX function (expand it first)")
    before = before or {}
    src, dst = io
    rows_in = [_dense_rows(f.sparsity_in(i)) for i in range(f.n_in())]
    rows_out = [_dense_rows(f.sparsity_out(i)) for i in range(f.n_out())]
    pairs = _sincos_pairs(f)
    body = [f"{head} {name}(const vd *const *arg, vd *const *res)", "{", *prologue]
    if f.sz_w():
        body.append("    vd " + ", ".join(f"w{i}" for i in range(f.sz_w())) + ";")
    if pairs:
        body.append("    vd " + ", ".join(f"sc{i}_{w}" for i in range(len(pairs) // 2) for w in "sc") + ";")
    for i, rows in enumerate(rows_out):
        if zero_fill and len(rows) < f.size1_out(i):
            body.append(f"    for (int i = 0; i < {f.size1_out(i)}; ++i) {dst}[{i}][i] = BC(0.0);")
    for k in range(f.n_instructions()):
        body.extend(before.get(k, ()))
        op = f.instruction_id(k)
        if op == ca.OP_INPUT:
            i, nz = f.instruction_input(k)
            body.append(f"    w{f.instruction_output(k)[0]} = {src}[{i}][{rows_in[i][nz]}];")
        elif op == ca.OP_OUTPUT:
            i, nz = f.instruction_output(k)
            body.append(f"    {dst}[{i}][{rows_out[i][nz]}] = w{f.instruction_input(k)[0]};")
        elif k in pairs:
            i, which, first = pairs[k]
            if first:
                body.append(f"    v_sincos2(w{f.instruction_input(k)[0]}, &sc{i}_s, &sc{i}_c);")
            body.append(f"    w{f.instruction_output(k)[0]} = sc{i}_{which};")
        else:
            body.append(f"    w{f.instruction_output(k)[0]} = {_expression(f, k)};")
    body.append("}")
    return "\n".join(body) + "\n"


def split_step(step: ca.Function):
    """An MX step's calls of one SX vector field f(...) -> (xdot, log) taken out:
    (f, glue, calls) where glue(step inputs, y_0, .., y_{c-1}) -> (the c calls'
    arguments, then the step's outputs) is one SX function (y_j: call j's two outputs);
    None when the step has no such calls (it is then emitted whole)."""
    if not step.is_a("MXFunction"):
        return None
    ins = step.mx_in()
    outs = step.call(ins, True, False)
    g = ca.Function("inlined", ins, outs)
    nodes = [g.instruction_MX(k) for k in range(g.n_instructions()) if g.instruction_id(k) == ca.OP_CALL]
    fields = [c for c in nodes if c.which_function().is_a("SXFunction") and c.which_function().n_out() == 2]
    if not fields or len({c.which_function().name() for c in fields}) != 1:
        return None
    f = fields[0].which_function()
    old = [c.get_output(i) for c in fields for i in range(2)]
    ys = [ca.MX.sym(f"y{j}_{i}", f.sparsity_out(i)) for j in range(len(fields)) for i in range(2)]
    args = [c.dep(i) for c in fields for i in range(c.n_dep())]
    glue = ca.Function("glue", ins + ys, ca.graph_substitute(args + list(outs), old, ys)).expand()
    return f, glue, len(fields)


def _call_sites(glue: ca.Function, n_in: int, n_args: int, calls: int):
    """Per call j: the glue instruction before which it runs (its result's first read; all
    its arguments written before it, else None), and the log entries the glue reads of
    each call that has any read ({j: entries})."""
    first_read, last_written, log_read = {}, {}, {}
    for k in range(glue.n_instructions()):
        op = glue.instruction_id(k)
        if op == ca.OP_INPUT and glue.instruction_input(k)[0] >= n_in:
            i, nz = glue.instruction_input(k)
            y = i - n_in
            first_read.setdefault(y // 2, k)
            if y % 2:
                log_read.setdefault(y // 2, set()).add(_dense_rows(glue.sparsity_in(i))[nz])
        elif op == ca.OP_OUTPUT and glue.instruction_output(k)[0] < calls * n_args:
            last_written[glue.instruction_output(k)[0] // n_args] = k
    sites = [first_read.get(j, glue.n_instructions()) for j in range(calls)]
    if any(last_written.get(j, -1) > sites[j] for j in range(calls)):
        return None
    return sites, log_read


def step_with_calls(step: ca.Function) -> str | None:
    """qrm_bl_step as the glue calling the vector field's lane-wise form at each stage (one
    copy of it in the code, not one per stage: the step's code fits the instruction cache),
    or None (split_step's None, or calls not in that order)."""
    split = split_step(step)
    if split is None:
        return None
    f, glue, calls = split
    n_in, n_args = step.n_in(), f.n_in()
    found = _call_sites(glue, n_in, n_args, calls)
    if found is None:
        return None
    sites, log_read = found
    xdot, log = f.call(f.sx_in())
    xdot_only = ca.Function(f"{f.name()}_xdot", f.sx_in(), [xdot])
    # the log entries any stage's log is read at (a pruned step's: only its columns); the
    # others, and whatever only they need, are not computed, nor written
    read = sorted(set().union(*log_read.values())) if log_read else []
    kept = ca.SX(ca.Sparsity.triplet(log.size1(), 1, read, [0] * len(read)), log[read] if read else ca.SX(0, 1))
    field = ca.Function(f"{f.name()}_log", f.sx_in(), [xdot, kept])
    before: dict = {}
    for j, site in enumerate(sites):
        a = ", ".join(f"a{j}_{i}" for i in range(n_args))
        fn = "qrm_bl_field" if j in log_read else "qrm_bl_field_xdot"
        before.setdefault(site, []).append(
            f"    {{ const vd *fa[{n_args}] = {{{a}}}; vd *fr[2] = {{y{j}_0, y{j}_1}}; {fn}(fa, fr); }}"
        )
    prologue = []
    for j in range(calls):
        prologue.append(f"    vd y{j}_0[{f.size1_out(0)}], y{j}_1[{f.size1_out(1)}];")
        prologue += [f"    vd a{j}_{i}[{f.size1_in(i)}];" for i in range(n_args)]
    ys = ", ".join(f"y{j}_0, y{j}_1" for j in range(calls))
    ga = ", ".join(f"a{j}_{i}" for j in range(calls) for i in range(n_args))
    outs = ", ".join(f"res[{i}]" for i in range(step.n_out()))
    prologue += [
        f"    const vd *gin[{n_in + 2 * calls}] = {{{', '.join(f'arg[{i}]' for i in range(n_in))}, {ys}}};",
        f"    vd *gout[{calls * n_args + step.n_out()}] = {{{ga}, {outs}}};",
    ]
    noinline = "static __attribute__((noinline)) void"
    return (
        emit_function(field, "qrm_bl_field", head=noinline, zero_fill=False)
        + emit_function(xdot_only, "qrm_bl_field_xdot", head=noinline)
        + emit_function(glue, "qrm_bl_step", before, prologue=prologue, io=("gin", "gout"))
    )


TIME_LOOP = r"""
/* Steps k0 .. k1-1 of LANES runs in lock step.  Lane b (active[b] != 0) reads its
 * reference rows ref[b] (NDREF doubles each, row k * ROWS + j for step k) and its
 * disturbance rows dist[b] (dist_width doubles, 3 or NDIST, dist_stride[b] apart: 0 is
 * one constant row), its parameters pp[b * NPP ..], pc[b * NPC ..]; its state is
 * x[b * NX ..] (overwritten with the last finite state); step k writes its log row k,
 * the columns cols[0 .. ncols-1] of the step's log, at log[b][k * log_rs + c * log_cs].
 * A lane stops (active[b] = 0, done[b] = rows written) after step n_lane[b] - 1 or after
 * the step whose state is not finite (its log row written, as the serial loop does);
 * the others go on.  Returns 0, or -1 for a bad dist_width. */
long long qrm_bl_run(long long k0, long long k1, const long long *n_lane, long long *active, long long *done,
                     double *x, const double *const *ref, const double *const *dist, const long long *dist_stride,
                     long long dist_width, double h, const double *pp, const double *pc, double *const *log,
                     long long log_rs, long long log_cs, long long ncols, const long long *cols)
{
    vd xv[QRM_BL_NX], xn[QRM_BL_NX], rv[(QRM_BL_ROWS + 1) * QRM_BL_NDREF], dv[(QRM_BL_ROWS + 1) * QRM_BL_NDIST];
    vd hv[1], ppv[QRM_BL_NPP], pcv[QRM_BL_NPC], lg[QRM_BL_NLOG];
    const vd *arg[6] = {xv, rv, dv, hv, ppv, pcv};
    vd *res[2] = {xn, lg};
    vl finite, keep;
    long long b, i, j, k, st[QRM_BL_LANES];
    const double *dp[QRM_BL_LANES];  /* each lane's rows of this step (a stopped lane's last ones) */
    int shared = 1, varying = 0;
    if (dist_width != 3 && dist_width != QRM_BL_NDIST) return -1;
    hv[0] = BC(h);
    memset(dv, 0, sizeof dv);
    for (b = 0; b < QRM_BL_LANES; ++b) {
        for (i = 0; i < QRM_BL_NX; ++i) xv[i][b] = x[b * QRM_BL_NX + i];
        for (i = 0; i < QRM_BL_NPP; ++i) ppv[i][b] = pp[b * QRM_BL_NPP + i];
        for (i = 0; i < QRM_BL_NPC; ++i) pcv[i][b] = pc[b * QRM_BL_NPC + i];
        if (dist_stride[b] == 0)
            for (j = 0; j <= QRM_BL_ROWS; ++j)
                for (i = 0; i < dist_width; ++i) dv[j * QRM_BL_NDIST + i][b] = dist[b][i];
        dp[b] = dist[b];
        st[b] = dist_stride[b];
        varying |= dist_stride[b] != 0;
    }
    for (b = 1; b < QRM_BL_LANES; ++b) shared &= ref[b] == ref[0];
    for (k = k0; k < k1; ++k) {
        int any = 0;
        if (shared) {  /* one reference for every lane (a sweep's usual case): broadcast */
            const double *r = ref[0] + k * QRM_BL_ROWS * QRM_BL_NDREF;
            for (i = 0; i < (QRM_BL_ROWS + 1) * QRM_BL_NDREF; ++i) rv[i] = BC(r[i]);
        }
        for (b = 0; b < QRM_BL_LANES; ++b) {
            const double *r;
            if (!active[b]) continue;
            any = 1;
            r = ref[b] + k * QRM_BL_ROWS * QRM_BL_NDREF;
            if (!shared)
                for (i = 0; i < (QRM_BL_ROWS + 1) * QRM_BL_NDREF; ++i) rv[i][b] = r[i];
            dp[b] = dist[b] + k * QRM_BL_ROWS * dist_stride[b];
        }
        if (!any) break;
        /* each disturbance value of the step built as one vector from the lanes' rows (not
         * lane by lane into memory the step then reads whole) */
        if (varying)
            for (j = 0; j <= QRM_BL_ROWS; ++j)
                for (i = 0; i < dist_width; ++i) dv[j * QRM_BL_NDIST + i] = (vd)QRM_BL_GATHER;
        qrm_bl_step(arg, res);
        finite = ~(vl){0};
        for (i = 0; i < QRM_BL_NX; ++i) finite &= xn[i] - xn[i] == BC(0.0);
        keep = (vl){0};
        for (b = 0; b < QRM_BL_LANES; ++b) {
            double *out;
            if (!active[b]) continue;
            out = log[b] + k * log_rs;
            for (i = 0; i < ncols; ++i) out[i * log_cs] = lg[cols[i]][b];
            done[b] = k + 1;
            if (!finite[b]) { active[b] = 0; continue; }
            keep[b] = -1;
            if (k + 1 >= n_lane[b]) active[b] = 0;
        }
        for (i = 0; i < QRM_BL_NX; ++i) xv[i] = v_sel(keep, xn[i], xv[i]);  /* the lanes that stepped */
    }
    for (b = 0; b < QRM_BL_LANES; ++b)
        for (i = 0; i < QRM_BL_NX; ++i) x[b * QRM_BL_NX + i] = xv[i][b];
    return 0;
}
"""


def batch_source(step: ca.Function, rows: int, nlog: int) -> str:
    """The batched closed loop's C: the prelude, the SX step (x, dref, dist, h, pp, pc) ->
    (x_next, log) emitted lane-wise as qrm_bl_step, its sizes, the time loop."""
    sizes = {
        "QRM_BL_NX": step.size1_in(0),
        "QRM_BL_ROWS": rows,
        "QRM_BL_NDREF": step.size1_in(1) // (rows + 1),
        "QRM_BL_NDIST": step.size1_in(2) // (rows + 1),
        "QRM_BL_NPP": step.size1_in(4),
        "QRM_BL_NPC": step.size1_in(5),
        "QRM_BL_NLOG": nlog,
    }
    defs = "".join(f"#define {k} {v}\n" for k, v in sizes.items())
    body = step_with_calls(step)
    if body is None:
        body = emit_function(step.expand() if step.is_a("MXFunction") else step, "qrm_bl_step")
    gather = "{" + ", ".join(f"dp[{b}][j * st[{b}] + i]" for b in range(LANES)) + "}"
    return PRELUDE + defs + body + TIME_LOOP.replace("QRM_BL_GATHER", gather)
