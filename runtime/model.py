"""load_model(): the generated dynamics as numpy-in / numpy-out methods (issue 3).

Backends: "c" -- generated/c compiled on first use (runtime/_cache.py) and called
through a tiny generated CPython extension (buffer protocol, checks in C: ~1 us a
call); "casadi" -- the SX Functions of generated/casadi/qrm_casadi.py.  Every
method accepts one state (1-D arrays) or a batch with states as rows ((N, n)
arrays; inputs of length n broadcast).  The parameter vector is fixed per model
object (Pinocchio's "model"); outputs are fresh arrays.  Never imports sympy.
"""
from __future__ import annotations

import ast
import ctypes
import importlib.util
import math
from functools import lru_cache
from numbers import Real
from pathlib import Path

import numpy as np

from . import _cache

ROOT = Path(__file__).resolve().parent.parent
CASADI_MODULE = ROOT / "generated" / "casadi" / "qrm_casadi.py"
BACKENDS = ("c", "casadi")


@lru_cache(maxsize=None)
def casadi_module():
    """generated/casadi/qrm_casadi.py, imported by path (generated/ is not a package)."""
    spec = importlib.util.spec_from_file_location("qrm_casadi", CASADI_MODULE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@lru_cache(maxsize=None)
def c_extension():
    """(extension module, build directory) for generated/c, compiled once per content hash."""
    build_dir = _cache.build()
    path = _cache.extension_path(build_dir)
    spec = importlib.util.spec_from_file_location(_cache.EXT_NAME, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod, build_dir


def library_path() -> Path:
    """Path of the compiled plain C library (libqrm_model.so) for ctypes users."""
    return c_extension()[1] / _cache.LIB_NAME


@lru_cache(maxsize=None)
def c_library() -> ctypes.CDLL:
    """A ctypes handle on libqrm_model.so with argtypes set for every qrm_* function."""
    lib = ctypes.CDLL(str(library_path()))
    ext, _ = c_extension()
    dp = ctypes.POINTER(ctypes.c_double)
    for name, ins, outs in ast.literal_eval(ext.SIGNATURES):
        fn = getattr(lib, "qrm_" + name)
        fn.argtypes = [dp] * (len(ins) + len(outs))
        fn.restype = None
    lib.qrm_param_count.restype = ctypes.c_int
    lib.qrm_default_params.argtypes = [dp]
    return lib


def _fail(field, value, allowed):
    raise ValueError(f"params: {field} = {value!r}: {allowed}")


def _finite(field, v):
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, bool) or not isinstance(v, Real) or not math.isfinite(float(v)):
        _fail(field, v, "must be a finite number")
    return float(v)


def _from_model_file(path, names, geometry):
    from derive.codegen.params import param_values   # numpy/tomllib only
    from derive.model_file import load
    model = load(path)
    L, link = model.length, model.links[0]
    have = {"mount": tuple(v / L for v in model.mount), "com": tuple(v / L for v in link.com),
            "end_effector": tuple(v / L for v in model.end_effector),
            "axes": tuple(tuple(j.axis) for j in model.joints)}
    for key, want in geometry.items():
        if not np.allclose(np.asarray(have[key], float), np.asarray(want, float), rtol=0, atol=1e-12):
            _fail(f"{path}: arm {key} (in units of l)", have[key],
                  f"generated/ was derived for {want}; run `python -m derive generate --model {path}`")
    vals = param_values(model)
    return np.array([vals[n] for n in names], dtype=float)


def _check_physical(p, names) -> None:
    """Masses and l > 0, g >= 0, inertias symmetric positive-definite with the triangle
    inequality: the model file's rules (derive.model_file, numpy/tomllib only), so that a
    parameter vector can never describe a body the file format would refuse."""
    from derive.model_file import load, with_parameters
    with_parameters(load(), dict(zip(names, (float(v) for v in p))))


def resolve_params(params, names, defaults, geometry) -> np.ndarray:
    """None -> model defaults; a model-file path; a dict of overrides by name; or a full vector."""
    names = tuple(names)
    if params is None:
        p = np.array(defaults, dtype=float)
    elif isinstance(params, (str, Path)):
        p = _from_model_file(params, names, geometry)
    elif isinstance(params, dict):
        p = np.array(defaults, dtype=float)
        for k, v in params.items():
            if k not in names:
                _fail(f"[{k!r}]", v, f"unknown parameter (allowed: {', '.join(names)})")
            p[names.index(k)] = _finite(f"[{k!r}]", v)
    else:
        vals = list(np.asarray(params, dtype=object).ravel()) if np.ndim(params) else [params]
        if len(vals) != len(names):
            _fail("vector", [float(v) if isinstance(v, Real) else v for v in vals][:20], f"must have {len(names)} values in the order {' '.join(names)}, "
                                    f"got {len(vals)}")
        p = np.array([_finite(f"[{i}] ({n})", v) for i, (n, v) in enumerate(zip(names, vals))])
    _check_physical(p, names)
    p.setflags(write=False)
    return p


def _out_shape(outs):
    (_, rows, cols), = outs
    return (rows,) if cols == 1 else (rows, cols)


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


def _c_method(name, ins, outs, ext_fn, p):
    shape = _out_shape(outs)
    user_ins, pa = _split_params(ins, p)
    n = len(user_ins)
    ndarray, empty = np.ndarray, np.empty

    def method(*args):
        if len(args) != n:
            raise TypeError(f"{name}() takes {n} arguments ({', '.join(a for a, _ in user_ins)}), "
                            f"got {len(args)}")
        a0 = args[0]
        if type(a0) is ndarray and a0.ndim == 1 and all(type(a) is ndarray and a.ndim == 1 for a in args):
            out = empty(shape)
            try:
                ext_fn(out, *args, *pa)
                return out
            except TypeError:       # not float64 / not contiguous: take the general path
                pass
        conv, rows = _batch_rows(name, user_ins, args)
        out = empty(shape if rows is None else (rows, *shape))
        ext_fn(out, *conv, *pa)
        return out

    method.__name__ = name
    method.__doc__ = f"{name}({', '.join(a for a, _ in user_ins)}) -> {outs[0][0]} {shape}"
    return method


def _casadi_method(name, ins, outs, fn, p):
    shape = _out_shape(outs)
    user_ins, pa = _split_params(ins, p)
    maps = {}

    def method(*args):
        if len(args) != len(user_ins):
            raise TypeError(f"{name}() takes {len(user_ins)} arguments, got {len(args)}")
        conv, rows = _batch_rows(name, user_ins, args)
        for (arg, _), a in zip(user_ins, conv):
            bad = np.argwhere(~np.isfinite(a))
            if len(bad):
                idx = ", ".join(str(int(i)) for i in bad[0])
                raise ValueError(f"{name}: {arg}[{idx}] = {float(a[tuple(bad[0])])!r} is not finite "
                                 "(inputs must be finite)")
        if rows is None:
            return np.asarray(fn(*conv, *pa), dtype=float).reshape(shape)
        if rows not in maps:
            maps[rows] = fn.map(rows)
        cols = [a.T if a.ndim == 2 else a for a in conv]
        # map() concatenates the outputs horizontally: rows x (N * cols)
        res = np.asarray(maps[rows](*cols, *pa), dtype=float)
        if len(shape) == 1:
            return res.T.copy()
        return res.reshape(shape[0], rows, shape[1]).transpose(1, 0, 2).copy()

    method.__name__ = name
    method.__doc__ = f"{name}({', '.join(a for a, _ in user_ins)}) -> {outs[0][0]} {shape}"
    return method


class QRMModel:
    """The generated model with a fixed parameter vector.  Methods: one per generated
    function (mass_matrix, coriolis_matrix, gravity, bias, forward_dynamics,
    locked_map, B, shape_mass_matrix, shape_coriolis_matrix, locked_map_rate,
    system_com, end_effector, end_effector_jacobian, system_com_jacobian,
    com_reference), without the trailing parameter argument."""

    def __init__(self, backend, params, param_names, signatures, geometry):
        self.backend = backend
        self.params = params
        self.param_names = tuple(param_names)
        self.signatures = signatures
        self.geometry = geometry

    def __repr__(self):
        return f"<QRMModel backend={self.backend!r} params={dict(zip(self.param_names, self.params))}>"

    @property
    def library_path(self) -> Path:
        """The compiled plain C library (any backend; compiles on first use)."""
        return library_path()

    @property
    def lib(self) -> ctypes.CDLL:
        """ctypes handle on the C library: lib.qrm_mass_matrix(q_ptr, p_ptr, M_ptr), ..."""
        return c_library()


def load_model(params=None, backend: str = "c") -> QRMModel:
    """The generated dynamics as a numpy model object.

    params: None (the model file's values), a model-file path (same arm geometry
    as generated/), a dict of overrides keyed by PARAM_NAMES, or a full vector.
    backend: "c" (compiled generated/c, the fast path) or "casadi"."""
    if backend == "c":
        ext, _ = c_extension()
        sigs = ast.literal_eval(ext.SIGNATURES)
        names, geometry = ast.literal_eval(ext.PARAM_NAMES), ast.literal_eval(ext.GEOMETRY)
        p = resolve_params(params, names, ext.default_params(), geometry)
        model = QRMModel(backend, p, names, sigs, geometry)
        for name, ins, outs in sigs:
            setattr(model, name, _c_method(name, ins, outs, getattr(ext, name), p))
    elif backend == "casadi":
        mod = casadi_module()
        funcs = mod.functions()
        p = resolve_params(params, mod.PARAM_NAMES, mod.DEFAULT_PARAMS, mod.GEOMETRY)
        model = QRMModel(backend, p, mod.PARAM_NAMES, mod.SIGNATURES, mod.GEOMETRY)
        for name, ins, outs in mod.SIGNATURES:
            setattr(model, name, _casadi_method(name, ins, outs, funcs[name], p))
    else:
        raise ValueError(f"load_model: backend = {backend!r}: must be one of {', '.join(BACKENDS)}")
    return model
