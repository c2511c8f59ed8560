"""load_model(): the generated dynamics as numpy-in / numpy-out methods (issue 3).

Backends: "c" -- generated/c compiled on first use (runtime/model/cache.py) and called
through a tiny generated CPython extension (buffer protocol, checks in C: ~1 us a
call); "casadi" -- the SX Functions of generated/casadi/qrm_casadi.py.  Every
method accepts one state (1-D arrays) or a batch with states as rows ((N, n)
arrays; inputs of length n broadcast).  The parameter vector is fixed per model
object (Pinocchio's "model"); outputs are fresh arrays.  Never imports sympy.
"""
from __future__ import annotations

import ast
import ctypes
import errno
import importlib.util
import json
import math
import os
import stat
from collections.abc import Callable, Mapping, Sequence
from functools import cache
from numbers import Real
from pathlib import Path

import numpy as np

from qrm_toolchain.formats.files import open_regular
from qrm_toolchain.formats.resources import DATA_DIRS, data_dir, data_path
from qrm_toolchain.formats.validation import FILE_NAME
from qrm_toolchain.runtime.model import cache as _cache

GENERATED = data_dir("generated")
BACKENDS = ("c", "casadi")
MAX_LAYOUT_BYTES = 16 << 20     # a layout.json larger than this is not one
PITCH = "phi_p"                 # the ZYX Euler chart is singular where cos(pitch) = 0
PITCH_SINGULAR_COS = 1e-6       # |cos(pitch)| below this: forward_dynamics refuses (cond(M) ~ 1/cos^2)
BASE_COORDINATES = 6            # x, y, z, phi_r, phi_p, phi_y before the joints


@cache
def casadi_module(gen_dir: Path = GENERATED):
    """<gen_dir>/casadi/qrm_casadi.py, imported by path (generated/ is not a package)."""
    spec = importlib.util.spec_from_file_location(f"qrm_casadi_{_tag(gen_dir)}",
                                                  Path(gen_dir) / "casadi" / "qrm_casadi.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _tag(gen_dir) -> str:
    import hashlib
    return hashlib.sha256(str(Path(gen_dir).resolve()).encode()).hexdigest()[:12]


@cache
def c_extension(gen_dir: Path = GENERATED):
    """(extension module, build directory) for <gen_dir>/c, compiled once per content hash.
    Each build is imported under its own full name, ``_qrm_<build>.qrm_ext`` (the part after
    the last dot names PyInit_qrm_ext): CPython re-imports a single-phase extension found
    again by copying its dict into sys.modules[full name], so under one shared name loading
    the paper's build a second time (generated/ and a derived paper.toml share it) rewrote
    the module object of another model loaded in between -- its methods then computed the
    paper's dynamics."""
    build_dir = _cache.build(Path(gen_dir) / "c")
    path = _cache.extension_path(build_dir)
    unique = "".join(ch if ch.isalnum() else "_" for ch in build_dir.name)
    spec = importlib.util.spec_from_file_location(f"_qrm_{unique}.{_cache.EXT_NAME}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod, build_dir


def library_path(gen_dir: Path = GENERATED) -> Path:
    """Path of the compiled plain C library (libqrm_model.so) for ctypes users."""
    return c_extension(gen_dir)[1] / _cache.LIB_NAME


@cache
def c_library(gen_dir: Path = GENERATED) -> ctypes.CDLL:
    """A ctypes handle on libqrm_model.so with argtypes set for every qrm_* function."""
    lib = ctypes.CDLL(str(library_path(gen_dir)))
    ext, _ = c_extension(gen_dir)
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
    from qrm_toolchain.formats.model_file import check_chain, load
    model = load(path)
    check_chain(model, geometry, ValueError, "params", "pass the file as load_model(model=...)")
    vals = model.parameters
    return np.array([vals[n] for n in names], dtype=float)


def _check_physical(p, names, source) -> None:
    """Masses and l > 0, g >= 0, inertias symmetric positive-definite with the triangle
    inequality: the model file's rules (formats.model_file), so that a parameter vector
    can never describe a body the file format would refuse."""
    from qrm_toolchain.formats.model_file import load, with_parameters
    with_parameters(load(source), dict(zip(names, (float(v) for v in p))))


def resolve_params(params, names, defaults, geometry, source=None) -> np.ndarray:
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
            _fail("vector", [float(v) if isinstance(v, Real) else v for v in vals][:20],
                  f"must have {len(names)} values in the order {' '.join(names)}, got {len(vals)}")
        p = np.array([_finite(f"[{i}] ({n})", v) for i, (n, v) in enumerate(zip(names, vals))])
    _check_physical(p, names, source)
    p.setflags(write=False)
    return p


def _shape(rows, cols):
    return (rows,) if cols == 1 else (rows, cols)


def _out_shape(outs):
    (_, rows, cols), = outs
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
        return tuple(np.ascontiguousarray(out[:, a:b]).reshape(len(out), *s)
                     for a, b, s in zip(bounds[:-1], bounds[1:], shapes))
    return int(bounds[-1]), split


def _c_method(name, ins, outs, ext_fn, p):
    total, split = _splitter(outs)
    shape = _out_shape(outs) if split is None else (total,)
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
                return out if split is None else split(out)
            except (TypeError, ValueError):   # not float64 / not contiguous (or a bad value,
                pass                          # named again below): take the general path
        conv, rows = _batch_rows(name, user_ins, args)
        out = empty(shape if rows is None else (rows, *shape))
        if rows != 0:                   # a 0-row batch: nothing to evaluate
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
                raise ValueError(f"{name}: {arg}[{idx}] = {float(a[tuple(bad[0])])!r} is not finite "
                                 "(inputs must be finite)")
        if rows is None:
            res = fn(*conv, *pa)
            res = (res,) if len(shapes) == 1 else res
            out = tuple(np.asarray(r, dtype=float).reshape(s) for r, s in zip(res, shapes))
        elif rows == 0:                 # a 0-row batch (CasADi's map(0) is refused)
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


def read_layout(gen_dir) -> dict:
    """<gen_dir>/layout.json, read as a regular file of bounded size (never a FIFO or a
    device) and parsed; ValueError (one line naming the file) otherwise."""
    path = Path(gen_dir) / "layout.json"
    try:
        with open_regular(path, what="layout") as f:
            size = os.fstat(f.fileno()).st_size
            if size > MAX_LAYOUT_BYTES:
                raise ValueError(f"{path}: {size} bytes (a layout has at most {MAX_LAYOUT_BYTES})")
            raw = f.read(MAX_LAYOUT_BYTES + 1)
    except OSError as e:
        if e.errno == errno.EINVAL:
            raise ValueError(f"{path}: not a regular file ({e.strerror})") from None
        raise ValueError(f"{path}: cannot read ({e.strerror})") from None
    try:
        layout = json.loads(raw.decode("utf-8"))
    except (ValueError, RecursionError) as e:
        raise ValueError(f"{path}: not a JSON layout ({type(e).__name__})") from None
    if not isinstance(layout, dict):
        raise ValueError(f"{path}: not a JSON object")
    return layout


def _names(path, layout, key, count=None) -> tuple:
    v = layout.get(key)
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v) or len(set(v)) != len(v):
        raise ValueError(f"{path}: {key} = {str(v)[:80]}: must be a list of distinct names")
    if count is not None and len(v) != count:
        raise ValueError(f"{path}: {key} has {len(v)} names, the compiled library's model has {count}")
    return tuple(v)


def _function_names() -> tuple:
    """The functions every generated set provides (QRMModel's annotated methods)."""
    return tuple(k for k, v in QRMModel.__annotations__.items() if "Callable" in str(v))


def check_layout(gen_dir, layout: dict, signatures, param_names, has_function=None) -> dict:
    """layout (of gen_dir/layout.json) against the compiled library it describes: nq and ns
    against the sizes of q and zeta its functions take, the parameter names and count
    against its parameter vector, the function names it must provide (has_function(name):
    the library really has it).  ValueError, one line naming the file and the mismatch."""
    path = Path(gen_dir) / "layout.json"
    sizes: dict = {}
    for name, ins, _outs in signatures:
        for arg, size in ins:
            sizes.setdefault(arg, (size, name))
    missing = [f for f in _function_names() if f not in {sig[0] for sig in signatures}]
    if has_function is not None:
        missing += [sig[0] for sig in signatures if not has_function(sig[0])]
    if missing:
        raise ValueError(f"{path}: the compiled library lacks {', '.join(missing)}")
    for key, arg in (("nq", "q"), ("ns", "zeta")):
        v = layout.get(key)
        lib, fn = sizes.get(arg, (None, None))
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"{path}: {key} = {v!r}: must be an integer ({lib} for the compiled library)")
        if v != lib:
            raise ValueError(f"{path}: {key} = {v}, but the compiled library's {fn} takes {arg} of size {lib}")
    nq = layout["nq"]
    _names(path, layout, "coordinate_names", nq)
    _names(path, layout, "joint_names", nq - BASE_COORDINATES)
    names = _names(path, layout, "param_names")
    lib_names = tuple(param_names)
    p_size = sizes.get("p", (len(lib_names), None))[0]
    if len(names) != p_size or len(lib_names) != p_size:
        raise ValueError(f"{path}: param_names has {len(names)} parameters, the compiled library takes {p_size}")
    if names != lib_names:
        diff = next(f"{a!r} where the library has {b!r}" for a, b in zip(names, lib_names) if a != b)
        raise ValueError(f"{path}: param_names differ from the compiled library's: {diff}")
    index = layout.get("param_index")
    if index is not None and index != {n: i for i, n in enumerate(names)}:
        raise ValueError(f"{path}: param_index does not number param_names 0..{len(names) - 1} in order")
    return layout


def _guard_pitch(method, k: int):
    """forward_dynamics refusing a state where the ZYX Euler chart is singular (|cos(q[k])|
    < PITCH_SINGULAR_COS: the mass matrix in Euler rates is singular, so there is no unique
    qdd and the kernels' numbers would be rounding noise); ValueError naming q."""
    ndarray, cos = np.ndarray, math.cos
    name = method.__name__

    def fail(where, v):
        raise ValueError(f"{name}: {where} ({PITCH}) = {v!r}: |cos({PITCH})| = {abs(cos(v)):.3g} < "
                         f"{PITCH_SINGULAR_COS:g}, where the Euler-angle chart is singular (M is singular: "
                         f"no unique qdd); keep {PITCH} away from pi/2 + k pi")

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
    guarded.__doc__ = (f"{method.__doc__}\n\nRaises ValueError where |cos({PITCH})| < {PITCH_SINGULAR_COS:g} "
                       "(the Euler-angle chart's singularity: no unique qdd).")
    return guarded


class QRMModel:
    """The generated model with a fixed parameter vector.  Methods: one per generated
    function (mass_matrix, coriolis_matrix, gravity, bias, mass_matrix_and_bias -> (M, h),
    forward_dynamics, locked_map, B, shape_mass_matrix, shape_coriolis_matrix,
    locked_map_rate, system_com, end_effector, end_effector_jacobian,
    system_com_jacobian, com_reference), without the trailing parameter argument.  The layout (nq,
    coordinate_names, joint_names, param_names) is read from layout.json and checked against
    the compiled library (``check_layout``: a layout that disagrees is one ValueError).

    The base attitude is ZYX Euler angles, a chart singular at pitch = pi/2 + k pi, where
    the mass matrix in these coordinates is singular: ``forward_dynamics`` raises ValueError
    naming q there (|cos(phi_p)| < PITCH_SINGULAR_COS = 1e-6; beyond it cond(M) ~ 1/cos^2
    stays below ~1e12); every other method is well defined there and returns its value.
    The simulation's closed loop does not go through these methods (it is compiled C of
    its own), so missions are unaffected."""

    # One method per generated function, attached per instance from the signatures (each
    # takes the states as 1-D arrays or as rows of 2-D batches and returns a fresh array, or
    # a tuple of them for a function with several outputs).
    mass_matrix: Callable[..., np.ndarray]
    coriolis_matrix: Callable[..., np.ndarray]
    gravity: Callable[..., np.ndarray]
    bias: Callable[..., np.ndarray]
    mass_matrix_and_bias: Callable[..., tuple[np.ndarray, np.ndarray]]
    forward_dynamics: Callable[..., np.ndarray]
    locked_map: Callable[..., np.ndarray]
    B: Callable[..., np.ndarray]
    shape_mass_matrix: Callable[..., np.ndarray]
    shape_coriolis_matrix: Callable[..., np.ndarray]
    locked_map_rate: Callable[..., np.ndarray]
    attitude: Callable[..., np.ndarray]
    euler_rate_map: Callable[..., np.ndarray]
    system_com: Callable[..., np.ndarray]
    end_effector: Callable[..., np.ndarray]
    chain_points: Callable[..., np.ndarray]
    end_effector_jacobian: Callable[..., np.ndarray]
    system_com_jacobian: Callable[..., np.ndarray]
    com_reference: Callable[..., np.ndarray]

    backend: str
    params: np.ndarray
    param_names: tuple[str, ...]
    nq: int
    coordinate_names: tuple[str, ...]
    joint_names: tuple[str, ...]

    def __init__(self, backend: str, params: np.ndarray, layout: dict, signatures, geometry: dict,
                 gen_dir: Path) -> None:
        self.backend = backend
        self.params = params
        self.layout = layout
        self.param_names = tuple(layout["param_names"])
        self.nq = int(layout["nq"])
        self.coordinate_names = tuple(layout["coordinate_names"])
        self.joint_names = tuple(layout["joint_names"])
        self.signatures = signatures
        self.geometry = geometry
        self.generated = Path(gen_dir)

    def __repr__(self):
        return (f"<QRMModel {self.layout['name']!r} nq={self.nq} backend={self.backend!r} "
                f"params={dict(zip(self.param_names, self.params))}>")

    @property
    def library_path(self) -> Path:
        """The compiled plain C library (any backend; compiles on first use)."""
        return library_path(self.generated)

    @property
    def lib(self) -> ctypes.CDLL:
        """ctypes handle on the C library: lib.qrm_mass_matrix(q_ptr, p_ptr, M_ptr), ..."""
        return c_library(self.generated)


@cache
def _toolchain_digest() -> str:
    """sha256 of what a derivation depends on besides the model file (derive/, formats/,
    templates/): a cached generated set is reused only if both match."""
    import hashlib
    from importlib.resources import files
    h = hashlib.sha256()
    for base in ("derive", "formats", "templates"):
        root = Path(str(files(f"qrm_toolchain.{base}")))
        for f in sorted(root.rglob("*")):
            if f.is_file() and f.suffix in (".py", ".jinja"):
                h.update(f"{base}/{f.relative_to(root).as_posix()}".encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def derived_directory(model_file) -> Path:
    """The generated set of a model file, derived on first use into the cache
    (``qrm derive generate --model FILE --out DIR`` in a subprocess: runtime/
    never imports derive/; sympy is needed only then) and reused by content hash --
    a cache entry like the compiled ones (runtime.model.cache.entry: verified by its
    manifest before use, rebuilt when it does not verify, built once under a lock)."""
    import hashlib
    import subprocess
    import sys
    path = Path(model_file)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise ValueError(f"load_model: model = {str(model_file)!r}: cannot read ({e.strerror})") from None
    key = hashlib.sha256(raw + b"\0" + _toolchain_digest().encode()).hexdigest()[:_cache.KEY_CHARS]
    # the child runs in tmp: a relative $QRM_CACHE_DIR is passed on as the absolute one
    cache_env = {"QRM_CACHE_DIR": str(_cache.cache_root())} if os.environ.get("QRM_CACHE_DIR") else {}

    def make(tmp: Path):
        r = subprocess.run([sys.executable, "-m", "qrm_toolchain.derive", "generate", "--model", str(path.resolve()),
                            "--out", str(tmp)], capture_output=True, text=True, cwd=tmp,
                           env={**os.environ, "QRM_PROGRESS": "0", **cache_env})
        if r.returncode:
            msg = (r.stderr.strip().splitlines() or ["derivation failed"])[-1]
            raise ValueError(f"load_model: model = {str(model_file)!r}: {msg.removeprefix('qrm derive: error: ')}")
        (tmp / "model.toml").write_bytes(raw)       # the parameter checks need it later
    return _cache.entry(f"models/{key}", make, ("layout.json", "model.toml"))


def _generated_dir(model) -> Path:
    if model is None:
        return GENERATED
    p = Path(model)
    if p.is_dir():
        if not (p / "layout.json").is_file():
            raise ValueError(f"load_model: model = {str(model)!r}: a directory must be a generated set "
                             "(layout.json, c/, casadi/; see `qrm derive generate --out DIR`)")
        return p
    return derived_directory(p)


def _model_source(gen_dir: Path, layout: dict) -> Path:
    """The model file a generated set was derived from: its model.toml (a cache entry),
    else layout.json's model_file (relative: the package data), which must be a regular
    file (a FIFO or device named there is refused, never opened)."""
    source = gen_dir / "model.toml"
    if not source.is_file():
        named = layout.get("model_file")
        if not isinstance(named, str) or not named or "\0" in named:
            raise ValueError(f"{gen_dir / 'layout.json'}: model_file = {str(named)[:80]!r}: must be a path")
        if Path(named).is_absolute():
            source = Path(named)
        else:                                # shipped data: plain names only, no '..'
            parts = named.split("/")
            if not all(FILE_NAME.fullmatch(part) for part in parts) or parts[0] not in DATA_DIRS:
                raise ValueError(f"{gen_dir / 'layout.json'}: model_file = {named[:80]!r}: a relative "
                                 f"model_file must name a shipped file (e.g. models/paper.toml)")
            source = data_path(named)
        try:
            regular = stat.S_ISREG(os.stat(source).st_mode)
        except OSError as e:
            raise ValueError(f"{gen_dir / 'layout.json'}: model_file = {named!r}: cannot read ({e.strerror})") from None
        if not regular:
            raise ValueError(f"{gen_dir / 'layout.json'}: model_file = {named!r}: not a regular file")
    return source


def load_model(model: str | Path | None = None,
               params: str | Path | Mapping[str, float] | Sequence[float] | None = None,
               backend: str = "c") -> QRMModel:
    """The generated dynamics as a numpy model object.

    model: None (the checked-in generated/), a generated directory, or a model file
    (derived and compiled on first use, cached by content hash).  For compatibility a
    dict or vector in first position is taken as ``params``.
    params: None (the model file's values), a model-file path (same arm geometry),
    a dict of overrides keyed by param_names, or a full vector.
    backend: "c" (compiled generated C, the fast path) or "casadi"."""
    if model is not None and not isinstance(model, (str, Path)):
        model, params = None, model if params is None else params
    if backend not in BACKENDS:
        raise ValueError(f"load_model: backend = {backend!r}: must be one of {', '.join(BACKENDS)}")
    gen_dir = _generated_dir(model)
    layout = read_layout(gen_dir)
    if backend == "c":
        ext, _ = c_extension(gen_dir)
        sigs = ast.literal_eval(ext.SIGNATURES)
        names, geometry = ast.literal_eval(ext.PARAM_NAMES), ast.literal_eval(ext.GEOMETRY)
        defaults = ext.default_params()
        check_layout(gen_dir, layout, sigs, names, lambda f: callable(getattr(ext, f, None)))
        if len(defaults) != len(names):
            raise ValueError(f"{gen_dir / 'c'}: the compiled library has {len(defaults)} default parameters "
                             f"for {len(names)} names")
        make = [(name, ins, outs, _c_method, getattr(ext, name)) for name, ins, outs in sigs]
    else:
        mod = casadi_module(gen_dir)
        funcs = mod.functions()
        sigs, names, geometry, defaults = mod.SIGNATURES, mod.PARAM_NAMES, mod.GEOMETRY, mod.DEFAULT_PARAMS

        def kernel_takes(f):               # the CasADi Function's own input sizes
            fn = funcs.get(f)
            ins = next(sig[1] for sig in sigs if sig[0] == f)
            return fn is not None and fn.n_in() == len(ins) and all(
                fn.numel_in(i) == size for i, (_, size) in enumerate(ins))
        check_layout(gen_dir, layout, sigs, names, kernel_takes)
        make = [(name, ins, outs, _casadi_method, funcs[name]) for name, ins, outs in sigs]
    source = _model_source(gen_dir, layout)
    p = resolve_params(params, names, defaults, geometry, source)
    out = QRMModel(backend, p, layout, sigs, geometry, gen_dir)
    coords = tuple(layout["coordinate_names"])
    k = coords.index(PITCH) if PITCH in coords else 4
    for name, ins, outs, builder, fn in make:
        method = builder(name, ins, outs, fn, p)
        setattr(out, name, _guard_pitch(method, k) if name == "forward_dynamics" else method)
    return out
