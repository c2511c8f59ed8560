"""The model object's numpy methods: one per generated function, numpy in / numpy out.

Every method accepts one state (1-D arrays) or a batch with states as rows ((N, n)
arrays; inputs of length n broadcast), takes no parameter argument (the model's vector
is bound) and returns fresh arrays.  "c" methods call the generated CPython extension
(buffer protocol, checks in C: ~1 us a call); "casadi" methods the SX Functions (a batch
through Function.map).  ``forward_dynamics`` refuses states where the Euler chart is
singular (``guard_pitch``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from qrm_toolchain.runtime.model.compiled import Kernels

PITCH = "phi_p"  # the ZYX Euler chart is singular where cos(pitch) = 0
PITCH_SINGULAR_COS = 1e-6  # |cos(pitch)| below this: forward_dynamics refuses (cond(M) ~ 1/cos^2)
PITCH_INDEX = 4  # q[4] is the pitch of the base's ZYX chart when no coordinate is named so


def numpy_methods(kernels: Kernels, params: np.ndarray, coordinate_names) -> dict[str, Callable]:
    """name -> method for every function of kernels.signatures, with params bound."""
    build = _c_method if kernels.backend == "c" else _casadi_method
    coords = tuple(coordinate_names)
    k = coords.index(PITCH) if PITCH in coords else PITCH_INDEX
    methods = {}
    for name, ins, outs in kernels.signatures:
        method = build(name, ins, outs, kernels.kernel(name), params)
        methods[name] = guard_pitch(method, k) if name == "forward_dynamics" else method
    return methods


def _shape(rows, cols):
    return (rows,) if cols == 1 else (rows, cols)


def _out_shape(outs):
    ((_, rows, cols),) = outs
    return _shape(rows, cols)


def _returns(name, user_ins, outs):
    """The method's docstring: its arguments and what it returns."""
    res = ", ".join(f"{o} {_shape(r, c)}" for o, r, c in outs)
    return f"{name}({', '.join(a for a, _ in user_ins)}) -> " + (f"({res})" if len(outs) > 1 else res)


def _batch_rows(name, ins, args):
    """Convert arguments to float arrays; the row count of a batch call (None: one state)."""
    conv = [np.ascontiguousarray(a, dtype=float) for a in args]
    rows = None
    for (arg, size), a in zip(ins, conv):
        if a.ndim > 2 or a.shape[-1:] != (size,):
            raise ValueError(f"{name}: {arg} has shape {a.shape}, expected ({size},) or (N, {size})")
        if a.ndim == 2:
            if rows is not None and a.shape[0] != rows:
                raise ValueError(f"{name}: {arg} has {a.shape[0]} rows, other inputs {rows}")
            rows = a.shape[0]
    return conv, rows


def _split_params(ins, p):
    """(the caller's inputs, the trailing parameter argument or ()): pure kinematics
    such as ``attitude`` take no parameter vector."""
    if ins and ins[-1][0] == "p":
        return ins[:-1], (p,)
    return ins, ()


def _splitter(outs):
    """For a function with several outputs (mass_matrix_and_bias -> (M, h)), which the
    extension writes one after the other into each row of one buffer: (the buffer's row
    length, out -> the tuple of arrays); one state: views of the fresh buffer, a batch:
    contiguous copies.  One output: (None, None), the buffer is the result."""
    if len(outs) == 1:
        return None, None
    shapes = [_shape(r, c) for _, r, c in outs]
    bounds = np.cumsum([0, *(r * c for _, r, c in outs)])

    def split(out):
        if out.ndim == 1:
            return tuple(out[a:b].reshape(s) for a, b, s in zip(bounds[:-1], bounds[1:], shapes))
        return tuple(
            np.ascontiguousarray(out[:, a:b]).reshape(len(out), *s) for a, b, s in zip(bounds[:-1], bounds[1:], shapes)
        )

    return int(bounds[-1]), split


def _c_method(name, ins, outs, ext_fn, p):
    total, split = _splitter(outs)
    shape = _out_shape(outs) if split is None else (total,)
    user_ins, pa = _split_params(ins, p)
    n = len(user_ins)
    ndarray, empty = np.ndarray, np.empty

    def method(*args):
        if len(args) != n:
            raise TypeError(f"{name}() takes {n} arguments ({', '.join(a for a, _ in user_ins)}), got {len(args)}")
        a0 = args[0]
        if type(a0) is ndarray and a0.ndim == 1 and all(type(a) is ndarray and a.ndim == 1 for a in args):
            out = empty(shape)
            try:
                ext_fn(out, *args, *pa)
                return out if split is None else split(out)
            except (TypeError, ValueError):  # not float64 / not contiguous (or a bad value,
                pass  # named again below): take the general path
        conv, rows = _batch_rows(name, user_ins, args)
        out = empty(shape if rows is None else (rows, *shape))
        if rows != 0:  # a 0-row batch: nothing to evaluate
            ext_fn(out, *conv, *pa)
        return out if split is None else split(out)

    method.__name__ = name
    method.__doc__ = _returns(name, user_ins, outs)
    return method


def _casadi_method(name, ins, outs, fn, p):
    shapes = [_shape(r, c) for _, r, c in outs]
    user_ins, pa = _split_params(ins, p)
    maps = {}

    def batched(res, rows, shape):
        # map() concatenates each output horizontally: rows x (N * cols)
        res = np.asarray(res, dtype=float)
        if len(shape) == 1:
            return res.T.copy()
        return res.reshape(shape[0], rows, shape[1]).transpose(1, 0, 2).copy()

    def method(*args):
        if len(args) != len(user_ins):
            raise TypeError(f"{name}() takes {len(user_ins)} arguments, got {len(args)}")
        conv, rows = _batch_rows(name, user_ins, args)
        for (arg, _), a in zip(user_ins, conv):
            bad = np.argwhere(~np.isfinite(a))
            if len(bad):
                idx = ", ".join(str(int(i)) for i in bad[0])
                raise ValueError(
                    f"{name}: {arg}[{idx}] = {float(a[tuple(bad[0])])!r} is not finite (inputs must be finite)"
                )
        if rows is None:
            res = fn(*conv, *pa)
            res = (res,) if len(shapes) == 1 else res
            out = tuple(np.asarray(r, dtype=float).reshape(s) for r, s in zip(res, shapes))
        elif rows == 0:  # a 0-row batch (CasADi's map(0) is refused)
            out = tuple(np.empty((0, *s)) for s in shapes)
        else:
            if rows not in maps:
                maps[rows] = fn.map(rows)
            res = maps[rows](*[a.T if a.ndim == 2 else a for a in conv], *pa)
            res = (res,) if len(shapes) == 1 else res
            out = tuple(batched(r, rows, s) for r, s in zip(res, shapes))
        return out[0] if len(shapes) == 1 else out

    method.__name__ = name
    method.__doc__ = _returns(name, user_ins, outs)
    return method


def guard_pitch(method, k: int):
    """forward_dynamics refusing a state where the ZYX Euler chart is singular (|cos(q[k])|
    < PITCH_SINGULAR_COS: the mass matrix in Euler rates is singular, so there is no unique
    qdd and the kernels' numbers would be rounding noise); ValueError naming q."""
    ndarray, cos = np.ndarray, math.cos
    name = method.__name__

    def fail(where, v):
        raise ValueError(
            f"{name}: {where} ({PITCH}) = {v!r}: |cos({PITCH})| = {abs(cos(v)):.3g} < "
            f"{PITCH_SINGULAR_COS:g}, where the Euler-angle chart is singular (M is singular: "
            f"no unique qdd); keep {PITCH} away from pi/2 + k pi"
        )

    def guarded(q, *args):
        out = method(q, *args)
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

    guarded.__name__ = name
    guarded.__doc__ = (
        f"{method.__doc__}\n\nRaises ValueError where |cos({PITCH})| < {PITCH_SINGULAR_COS:g} "
        "(the Euler-angle chart's singularity: no unique qdd)."
    )
    return guarded
