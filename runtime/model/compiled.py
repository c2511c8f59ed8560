"""A generated set's compiled code: its CasADi module, its C extension and plain C library
(compiled on first use into the cache, runtime.model.cache), and ``kernels``: one backend's
view of them -- the signatures, parameter names, geometry and defaults the code declares,
and its callable kernels -- which the model object's numpy methods wrap.
"""

from __future__ import annotations

import ast
import ctypes
import dataclasses
import hashlib
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Any

from qrm_toolchain.runtime.model import cache as compile_cache
from qrm_toolchain.runtime.model.sets import GENERATED

BACKENDS = ("c", "casadi")


@cache
def casadi_module(directory: Path = GENERATED) -> ModuleType:
    """<directory>/casadi/qrm_casadi.py, imported by path (generated/ is not a package)."""
    spec = importlib.util.spec_from_file_location(
        f"qrm_casadi_{_tag(directory)}", Path(directory) / "casadi" / "qrm_casadi.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _tag(directory: Path) -> str:
    return hashlib.sha256(str(Path(directory).resolve()).encode()).hexdigest()[:12]


@cache
def c_extension(directory: Path = GENERATED) -> tuple[ModuleType, Path]:
    """(extension module, build directory) for <directory>/c, compiled once per content hash.
    Each build is imported under its own full name, ``_qrm_<build>.qrm_ext`` (the part after
    the last dot names PyInit_qrm_ext): CPython re-imports a single-phase extension found
    again by copying its dict into sys.modules[full name], so under one shared name loading
    the paper's build a second time (generated/ and a derived paper.toml share it) rewrote
    the module object of another model loaded in between -- its methods then computed the
    paper's dynamics."""
    build_dir = compile_cache.build(Path(directory) / "c")
    path = compile_cache.extension_path(build_dir)
    unique = "".join(ch if ch.isalnum() else "_" for ch in build_dir.name)
    spec = importlib.util.spec_from_file_location(f"_qrm_{unique}.{compile_cache.EXT_NAME}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod, build_dir


def library_path(directory: Path = GENERATED) -> Path:
    """Path of the compiled plain C library (libqrm_model.so) for ctypes users."""
    return c_extension(directory)[1] / compile_cache.LIB_NAME


@cache
def c_library(directory: Path = GENERATED) -> ctypes.CDLL:
    """A ctypes handle on libqrm_model.so with argtypes set for every qrm_* function."""
    lib = ctypes.CDLL(str(library_path(directory)))
    ext, _ = c_extension(directory)
    dp = ctypes.POINTER(ctypes.c_double)
    for name, ins, outs in ast.literal_eval(ext.SIGNATURES):
        fn = getattr(lib, "qrm_" + name)
        fn.argtypes = [dp] * (len(ins) + len(outs))
        fn.restype = None
    lib.qrm_param_count.restype = ctypes.c_int
    lib.qrm_default_params.argtypes = [dp]
    return lib


@dataclass(frozen=True)
class Kernels:
    """One backend's compiled code of a generated set, as the code itself declares it.
    signatures: (name, ((arg, size), ...), ((out, rows, cols), ...)) per function -- the one
    list of the set's functions; kernel(name): the callable; has_function(name): the
    library really provides it (checked by sets.check_layout)."""

    backend: str
    signatures: tuple
    param_names: tuple[str, ...]
    geometry: dict
    defaults: tuple[float, ...]
    kernel: Callable[[str], Any]
    has_function: Callable[[str], bool] | None


def kernels(directory: Path, backend: str, check_functions: bool = True) -> Kernels:
    """The compiled code of backend ("c": the extension, compiled on first use; "casadi":
    the SX Functions, built on first use) for the generated set at directory.
    check_functions=False: has_function is None (the layout check then reads the
    declarations only: the closed loop's cheap view)."""
    found = _c_kernels(Path(directory)) if backend == "c" else _casadi_kernels(Path(directory))
    return found if check_functions else dataclasses.replace(found, has_function=None)


def _c_kernels(directory: Path) -> Kernels:
    ext, _ = c_extension(directory)
    names = tuple(ast.literal_eval(ext.PARAM_NAMES))
    defaults = tuple(ext.default_params())
    if len(defaults) != len(names):
        raise ValueError(
            f"{directory / 'c'}: the compiled library has {len(defaults)} default parameters for {len(names)} names"
        )
    return Kernels(
        "c",
        tuple(ast.literal_eval(ext.SIGNATURES)),
        names,
        ast.literal_eval(ext.GEOMETRY),
        defaults,
        lambda name: getattr(ext, name),
        lambda name: callable(getattr(ext, name, None)),
    )


def _casadi_kernels(directory: Path) -> Kernels:
    mod = casadi_module(directory)
    signatures = tuple(mod.SIGNATURES)

    def kernel(name: str) -> Any:
        return mod.functions()[name]

    def takes_its_signature(name: str) -> bool:  # the CasADi Function's own input sizes
        fn = mod.functions().get(name)
        ins = next(sig[1] for sig in signatures if sig[0] == name)
        return (
            fn is not None and fn.n_in() == len(ins) and all(fn.numel_in(i) == size for i, (_, size) in enumerate(ins))
        )

    return Kernels(
        "casadi",
        signatures,
        tuple(mod.PARAM_NAMES),
        mod.GEOMETRY,
        tuple(mod.DEFAULT_PARAMS),
        kernel,
        takes_its_signature,
    )
