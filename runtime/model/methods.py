"""The model object's numpy methods: one per generated function, numpy in / numpy out.

Every method accepts one state (1-D arrays) or a batch with states as rows ((N, n)
arrays; inputs of length n broadcast), takes the model's parameter vector unless
``params=`` gives another (a vector, rows of vectors, or overrides by name) and returns
fresh arrays.  "c" methods call the generated CPython extension (buffer protocol, checks
in C: ~1 us a call); "casadi" methods the SX Functions (a batch through Function.map).
The kernels that need M^-1 (``PITCH_GUARDED``: ``forward_dynamics``, its derivatives) refuse
states where the Euler chart is singular (``guard_pitch``).

Each method's signature (``inspect.signature``, ``help(model)``) and docstring come from
the generated set: the arguments and sizes from its SIGNATURES, what each function
computes and each argument means from the derivation's own comments in c/qrm_model.h
(written from the kernels' descriptions, derive/codegen/kernels.py: the one table of
them).  The units are the runtime's (``ARGUMENT_UNITS``, ``OUTPUT_UNITS``): the generated
code carries none; a name in neither table is documented without units.
"""

from __future__ import annotations

import inspect
import math
import re
import textwrap
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from qrm_toolchain.runtime.model.compiled import Kernels

PITCH = "phi_p"  # the ZYX Euler chart is singular where cos(pitch) = 0
PITCH_SINGULAR_COS = 1e-6  # |cos(pitch)| below this: forward_dynamics refuses (cond(M) ~ 1/cos^2)
PITCH_INDEX = 4  # q[4] is the pitch of the base's ZYX chart when no coordinate is named so
PITCH_GUARDED = ("forward_dynamics", "forward_dynamics_derivatives")  # the kernels that need M^-1

Signature = tuple[str, tuple[tuple[str, int], ...], tuple[tuple[str, int, int], ...]]
Method = Callable[..., Any]

# What an argument means where the generated comment does not say (forward_dynamics' header
# line lists the sizes only), and each argument's units; keyed by the generated names.
ARGUMENT_MEANINGS = {
    "q": "generalized coordinates",
    "qd": "generalized velocities",
    "tau": "generalized forces",
    "zeta": "shape variables",
    "zeta_dot": "shape velocities",
    "zeta_d": "desired shape variables",
    "eta_ee_d": "desired end-effector position",
}
ARGUMENT_UNITS = {
    "q": "m (x, y, z) and rad (the Euler angles, the joints)",
    "qd": "m/s and rad/s",
    "tau": "N on x, y, z; N m on the Euler coordinates (Euler-coordinate forces) and the joints",
    "zeta": "rad",
    "zeta_d": "rad",
    "zeta_dot": "rad/s",
    "eta_ee_d": "m, inertial frame, z up",
    "qdd": "m/s^2 and rad/s^2",
}
OUTPUT_UNITS = {
    "M": "kg on the position block, kg m on the coupling blocks, kg m^2 on the angle block",
    "C": "M's units per second (C q' has tau's units)",
    "G": "as tau: N, N m",
    "h": "as tau: N, N m",
    "qdd": "m/s^2 and rad/s^2",
    "N": "m (per rad)",
    "B": "dimensionless blocks and N's m",
    "M_S": "kg m^2",
    "C_S": "kg m^2/s",
    "Ndot_zd": "m/s^2",
    "R0": "dimensionless (body to inertial)",
    "T": "dimensionless",
    "eta_qm": "m, inertial frame",
    "eta_ee": "m, inertial frame",
    "eta_qm_d": "m, inertial frame",
    "P": "m, inertial frame",
    "J_ee": "m per rad on the angles, dimensionless on x, y, z",
    "J_qm": "m per rad on the angles, dimensionless on x, y, z",
    "tau": "N on x, y, z; N m on the Euler coordinates and the joints",
    "dtau_dq": "tau's units per m (x, y, z columns: zero) or per rad",
    "dtau_dqd": "tau's units per (m/s) or per (rad/s)",
    "dqdd_dq": "q''s units per m (x, y, z columns: zero) or per rad",
    "dqdd_dqd": "q''s units per (m/s) or per (rad/s)",
    "Minv": "M's inverse units: 1/kg, 1/(kg m), 1/(kg m^2) by block",
}


@dataclass(frozen=True)
class KernelDoc:
    """What a generated function computes (summary, with the paper's equation) and what
    each argument means (by argument name), as the derivation wrote them."""

    summary: str
    arguments: Mapping[str, str]


_HEADER_BLOCK = re.compile(r"/\* ((?:(?!\*/).)*?)\*/\s*void qrm_(\w+)\(", re.S)
_ARGUMENT_LINE = re.compile(r"^(\w+)\[[^\]]*\]: (.+)$")


@cache
def kernel_docs(directory: Path) -> dict[str, KernelDoc]:
    """name -> KernelDoc read from <directory>/c/qrm_model.h, the generated header's comment
    above each qrm_<name> (summary lines, then one "  arg[size]: meaning" line per argument
    and output).  A set without the header (or a function without a comment) has none:
    its methods are documented from their signatures alone."""
    try:
        text = (Path(directory) / "c" / "qrm_model.h").read_text(encoding="utf-8")
    except OSError:
        return {}
    docs = {}
    for block, name in _HEADER_BLOCK.findall(text):
        lines = [line.strip().removeprefix("*").rstrip() for line in block.splitlines()]
        summary, arguments = [], {}
        for line in lines:
            if line.startswith("   "):  # an argument or output line, indented under the summary
                found = _ARGUMENT_LINE.match(line.strip())
                if found and not found.group(2).endswith("(output)"):
                    arguments[found.group(1)] = found.group(2)
            elif line.strip():
                summary.append(line.strip())
        docs[name] = KernelDoc(" ".join(summary), arguments)
    # an argument described for one function describes it for all (forward_dynamics' comment
    # gives the sizes only)
    known: dict[str, str] = {}
    for doc in docs.values():
        known.update((k, v) for k, v in doc.arguments.items() if k not in known)
    return {name: KernelDoc(doc.summary, {**known, **doc.arguments}) for name, doc in docs.items()}


def _array(size: int) -> str:
    return f"array ({size},) or (N, {size})"


def _output(rows: int, cols: int) -> str:
    one = _shape(rows, cols)
    return f"ndarray {one}, or {('N', *one)} for a batch".replace("'", "")


def method_signature(sig: Signature) -> inspect.Signature:
    """The numpy method's signature: its arguments, then ``params=None`` when the generated
    function takes the parameter vector.  Unannotated, as NumPy's are: the docstring gives
    each argument's shape and units."""
    _, ins, _ = sig
    user_ins, takes_p = _user_inputs(ins)
    kind = inspect.Parameter.POSITIONAL_OR_KEYWORD
    ps = [inspect.Parameter(a, kind) for a, _ in user_ins]
    if takes_p:
        ps.append(inspect.Parameter("params", kind, default=None))
    return inspect.Signature(ps)


def method_doc(sig: Signature, doc: KernelDoc | None, param_names: Sequence[str] = ()) -> str:
    """The numpy method's docstring (numpydoc): the summary, each argument's shape, meaning
    and units, what it returns, and how a batch is given."""
    name, ins, outs = sig
    user_ins, takes_p = _user_inputs(ins)
    call = ", ".join([a for a, _ in user_ins] + (["params=None"] if takes_p else []))
    summary = doc.summary if doc and doc.summary else f"The generated function {name}."
    parts = [f"{name}({call})", "", summary, "", "Parameters", "----------"]
    for arg, size in user_ins:
        meaning = (doc.arguments.get(arg) if doc else None) or ARGUMENT_MEANINGS.get(arg, arg)
        units = ARGUMENT_UNITS.get(arg)
        parts += [f"{arg} : {_array(size)}", f"    {meaning}"] + ([f"    Units: {units}."] if units else [])
    if takes_p:
        size = dict(ins)["p"]
        order = " ".join(param_names) if param_names else "of the model's param_names"
        text = (
            f"The parameters for this call, in the order {order}: None uses the model's ``params``, "
            "a dict overrides some of them by name, rows give each state of a batch its own."
        )
        parts += [
            f"params : {_array(size)}, dict or None",
            *textwrap.wrap(text, 88, initial_indent="    ", subsequent_indent="    "),
        ]
    parts += ["", "Returns", "-------"]
    for out, rows, cols in outs:
        units = OUTPUT_UNITS.get(out)
        parts += [f"{out} : {_output(rows, cols)}"] + ([f"    Units: {units}."] if units else [])
    if len(outs) > 1:
        parts += ["    (a tuple, in this order)"]
    parts += [
        "",
        "Inputs are one state (1-D) or a batch with states as rows (2-D, N rows; a 1-D input",
        "broadcasts to every row); the result is a fresh array with a leading N for a batch.",
    ]
    return "\n".join(parts)


def numpy_methods(
    kernels: Kernels, params: np.ndarray, coordinate_names: Sequence[str], directory: Path | None = None
) -> dict[str, Method]:
    """name -> method for every function of kernels.signatures, params bound as the default,
    each with its signature and docstring (``method_signature``, ``method_doc``; the
    kernels' descriptions from directory's header)."""
    build = _c_method if kernels.backend == "c" else _casadi_method
    coords = tuple(coordinate_names)
    k = coords.index(PITCH) if PITCH in coords else PITCH_INDEX
    docs = kernel_docs(Path(directory)) if directory is not None else {}
    names = tuple(kernels.param_names)
    methods = {}
    for sig in kernels.signatures:
        name, ins, outs = sig
        method = build(name, ins, outs, kernels.kernel(name), _Params(params, names))
        if name in PITCH_GUARDED:
            method = guard_pitch(method, k, name)
        method.__name__ = name
        method.__qualname__ = f"QRMModel.{name}"
        method.__doc__ = method_doc(sig, docs.get(name), names) + (method.__doc__ or "")
        method.__signature__ = method_signature(sig)  # type: ignore[attr-defined]
        methods[name] = method
    return methods


class _Params:
    """The bound parameter vector and its names: ``params=`` of a call resolved against them."""

    def __init__(self, vector: np.ndarray, names: tuple[str, ...]) -> None:
        self.vector = vector
        self.names = names

    def resolve(self, fn: str, params: Any) -> np.ndarray:
        """params= of a call: a dict of overrides by name, or an array (checked as an input)."""
        if isinstance(params, Mapping):
            p = np.array(self.vector, dtype=float)
            for key, value in params.items():
                if key not in self.names:
                    raise ValueError(f"{fn}: params[{key!r}]: unknown parameter (allowed: {', '.join(self.names)})")
                p[self.names.index(key)] = value
            return p
        return np.asarray(params, dtype=float)


def _user_inputs(ins: Sequence[tuple[str, int]]) -> tuple[tuple[tuple[str, int], ...], bool]:
    """(the caller's inputs, whether a trailing parameter argument follows): pure kinematics
    such as ``attitude`` take no parameter vector."""
    ins = tuple(ins)
    if ins and ins[-1][0] == "p":
        return ins[:-1], True
    return ins, False


def _call_args(
    name: str, names: Sequence[str], takes_p: bool, args: tuple[Any, ...], kw: dict[str, Any]
) -> tuple[tuple[Any, ...], Any]:
    """(the arguments in order, params or None) of a call by position and/or keyword, as
    Python binds ``name(*names, params=None)``."""
    n = len(names)
    params = kw.pop("params", None) if takes_p else None
    if takes_p and len(args) == n + 1:
        if "params" in kw or params is not None:
            raise TypeError(f"{name}() got multiple values for argument 'params'")
        args, params = args[:n], args[n]
    missing = [arg for arg in names[len(args) :] if arg not in kw]
    if len(args) > n or missing:
        got = f"{len(args)}" + (f" (missing {', '.join(map(repr, missing))})" if kw and missing else "")
        raise TypeError(f"{name}() takes {n} arguments ({', '.join(names)}), got {got}")
    given = [*args, *(kw.pop(arg) for arg in names[len(args) :])]
    if kw:
        raise TypeError(f"{name}() got an unexpected keyword argument {next(iter(kw))!r}")
    return tuple(given), params


def _shape(rows: int, cols: int) -> tuple[int, ...]:
    return (rows,) if cols == 1 else (rows, cols)


def _batch_rows(name: str, ins: Sequence[tuple[str, int]], args: Sequence[Any]) -> tuple[list[np.ndarray], int | None]:
    """Convert arguments to float arrays; the row count of a batch call (None: one state)."""
    conv = [np.ascontiguousarray(a, dtype=float) for a in args]
    rows = None
    for (arg, size), a in zip(ins, conv):
        if a.ndim > 2 or a.shape[-1:] != (size,):
            shown = "params" if arg == "p" else arg
            raise ValueError(f"{name}: {shown} has shape {a.shape}, expected ({size},) or (N, {size})")
        if a.ndim == 2:
            if rows is not None and a.shape[0] != rows:
                raise ValueError(f"{name}: {arg} has {a.shape[0]} rows, other inputs {rows}")
            rows = a.shape[0]
    return conv, rows


def _splitter(
    outs: Sequence[tuple[str, int, int]],
) -> tuple[int | None, Callable[[np.ndarray], tuple[np.ndarray, ...]] | None]:
    """For a function with several outputs (mass_matrix_and_bias -> (M, h)), which the
    extension writes one after the other into each row of one buffer: (the buffer's row
    length, out -> the tuple of arrays); one state: views of the fresh buffer, a batch:
    contiguous copies.  One output: (None, None), the buffer is the result."""
    if len(outs) == 1:
        return None, None
    shapes = [_shape(r, c) for _, r, c in outs]
    bounds = [int(b) for b in np.cumsum([0, *(r * c for _, r, c in outs)])]

    def split(out: np.ndarray) -> tuple[np.ndarray, ...]:
        if out.ndim == 1:
            return tuple(out[a:b].reshape(s) for a, b, s in zip(bounds[:-1], bounds[1:], shapes))
        return tuple(
            np.ascontiguousarray(out[:, a:b]).reshape(len(out), *s) for a, b, s in zip(bounds[:-1], bounds[1:], shapes)
        )

    return bounds[-1], split


def _c_method(
    name: str, ins: Sequence[tuple[str, int]], outs: Sequence[tuple[str, int, int]], ext_fn: Any, bound: _Params
) -> Method:
    total, split = _splitter(outs)
    shape = _shape(outs[0][1], outs[0][2]) if split is None or total is None else (total,)
    user_ins, takes_p = _user_inputs(ins)
    all_ins = (*user_ins, *ins[len(user_ins) :])
    pa = (bound.vector,) if takes_p else ()
    n, names = len(user_ins), tuple(a for a, _ in user_ins)
    ndarray, empty = np.ndarray, np.empty

    def method(*args: Any, **kw: Any) -> Any:
        params = None
        if kw or len(args) != n:
            args, params = _call_args(name, names, takes_p, args, kw)
        if params is None:
            a0 = args[0] if args else None
            if type(a0) is ndarray and a0.ndim == 1 and all(type(a) is ndarray and a.ndim == 1 for a in args):
                out = empty(shape)
                try:
                    ext_fn(out, *args, *pa)
                    return out if split is None else split(out)
                except (TypeError, ValueError):  # not float64 / not contiguous (or a bad value,
                    pass  # named again below): take the general path
            conv, rows = _batch_rows(name, all_ins, (*args, *pa))
        else:
            conv, rows = _batch_rows(name, all_ins, (*args, bound.resolve(name, params)))
        out = empty(shape if rows is None else (rows, *shape))
        if rows != 0:  # a 0-row batch: nothing to evaluate
            ext_fn(out, *conv)
        return out if split is None else split(out)

    return method


def _casadi_method(
    name: str, ins: Sequence[tuple[str, int]], outs: Sequence[tuple[str, int, int]], fn: Any, bound: _Params
) -> Method:
    shapes = [_shape(r, c) for _, r, c in outs]
    user_ins, takes_p = _user_inputs(ins)
    all_ins = tuple(ins)
    n, names = len(user_ins), tuple(a for a, _ in user_ins)
    maps: dict[int, Any] = {}

    def batched(res: Any, rows: int, shape: tuple[int, ...]) -> np.ndarray:
        # map() concatenates each output horizontally: rows x (N * cols)
        a = np.asarray(res, dtype=float)
        if len(shape) == 1:
            return a.T.copy()
        return a.reshape(shape[0], rows, shape[1]).transpose(1, 0, 2).copy()

    def method(*args: Any, **kw: Any) -> Any:
        params = None
        if kw or len(args) != n:
            args, params = _call_args(name, names, takes_p, args, kw)
        p = () if not takes_p else (bound.vector if params is None else bound.resolve(name, params),)
        conv, rows = _batch_rows(name, all_ins, (*args, *p))
        for (arg, _), a in zip(all_ins, conv):
            bad = np.argwhere(~np.isfinite(a))
            if len(bad):
                idx = ", ".join(str(int(i)) for i in bad[0])
                shown = "params" if arg == "p" else arg
                raise ValueError(
                    f"{name}: {shown}[{idx}] = {float(a[tuple(bad[0])])!r} is not finite (inputs must be finite)"
                )
        if rows is None:
            res = fn(*conv)
            res = (res,) if len(shapes) == 1 else res
            out = tuple(np.asarray(r, dtype=float).reshape(s) for r, s in zip(res, shapes))
        elif rows == 0:  # a 0-row batch (CasADi's map(0) is refused)
            out = tuple(np.empty((0, *s)) for s in shapes)
        else:
            if rows not in maps:
                maps[rows] = fn.map(rows)
            res = maps[rows](*[a.T if a.ndim == 2 else a for a in conv])
            res = (res,) if len(shapes) == 1 else res
            out = tuple(batched(r, rows, s) for r, s in zip(res, shapes))
        return out[0] if len(shapes) == 1 else out

    return method


def guard_pitch(method: Method, k: int, name: str = "forward_dynamics") -> Method:
    """The kernel ``name`` of PITCH_GUARDED refusing a state where the ZYX Euler chart is
    singular (|cos(q[k])| < PITCH_SINGULAR_COS: the mass matrix in Euler rates is singular, so
    there is no unique qdd and the kernels' numbers would be rounding noise); ValueError naming q."""
    ndarray, cos = np.ndarray, math.cos

    def fail(where: str, v: float) -> None:
        raise ValueError(
            f"{name}: {where} ({PITCH}) = {v!r}: |cos({PITCH})| = {abs(cos(v)):.3g} < "
            f"{PITCH_SINGULAR_COS:g}, where the Euler-angle chart is singular (M is singular: "
            f"no unique qdd); keep {PITCH} away from pi/2 + k pi"
        )

    def guarded(*args: Any, **kwargs: Any) -> Any:
        out = method(*args, **kwargs)
        q = args[0] if args else kwargs.get("q")
        if type(q) is ndarray and q.ndim == 1:
            v = float(q[k])
            if abs(cos(v)) < PITCH_SINGULAR_COS:
                fail(f"q[{k}]", v)
            return out
        a = np.asarray(q, dtype=float)
        pitch = a[..., k]
        bad = np.flatnonzero(np.abs(np.cos(pitch)) < PITCH_SINGULAR_COS)
        if len(bad):
            if a.ndim == 1:
                fail(f"q[{k}]", float(pitch))
            fail(f"q[{int(bad[0])}, {k}]", float(pitch.ravel()[bad[0]]))
        return out

    guarded.__doc__ = (
        f"\n\nRaises ValueError where |cos({PITCH})| < {PITCH_SINGULAR_COS:g} "
        "(the Euler-angle chart's singularity: no unique qdd)."
    )
    return guarded
