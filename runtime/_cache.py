"""Compile generated/c once per content hash into a user cache (no sympy, no setuptools).

Layout: $QRM_CACHE_DIR or $XDG_CACHE_HOME/qrm-toolchain or ~/.cache/qrm-toolchain,
then <sha256 of sources + compiler + flags + Python ABI>/ holding
  libqrm_model.so   the plain C library (for ctypes users),
  qrm_ext<EXT_SUFFIX>   the CPython extension (qrm_model.c compiled in).
A build happens in a temporary sibling directory renamed into place, so a
crashed or concurrent build never leaves a half-written entry.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
C_DIR = ROOT / "generated" / "c"
SOURCES = ("qrm_model.h", "qrm_model.c", "qrm_pyext.c")
# -ffp-contract=fast: ISO C mode disables FMA contraction; allowing it is ~10% faster.
CFLAGS = ("-std=c99", "-O3", "-march=native", "-ffp-contract=fast", "-fPIC", "-shared")
KEY_CHARS = 24          # hex digits of a content hash in a cache entry's name
LIB_NAME = "libqrm_model.so"
EXT_NAME = "qrm_ext"


class CompilerNotFound(RuntimeError):
    """No C compiler: install gcc (or set $CC), or use load_model(backend='casadi')."""


def cache_root() -> Path:
    if os.environ.get("QRM_CACHE_DIR"):
        return Path(os.environ["QRM_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "qrm-toolchain"


def compiler() -> str:
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return shutil.which(cand)
    raise CompilerNotFound("no C compiler found (looked for $CC, cc, gcc, clang): "
                           "install gcc or use load_model(backend='casadi')")


def _key(cc: str, src_dir: Path) -> str:
    h = hashlib.sha256()
    for name in SOURCES:
        h.update(name.encode() + b"\0" + (src_dir / name).read_bytes() + b"\0")
    abi = sysconfig.get_config_var("EXT_SUFFIX") or ""
    h.update("\0".join((cc, *CFLAGS, abi, sys.version)).encode())
    return h.hexdigest()[:KEY_CHARS]


def _run(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        raise RuntimeError(f"compiling failed ({' '.join(cmd)}):\n{r.stderr.strip()}")


def build(src_dir: Path = C_DIR) -> Path:
    """The cache directory holding the compiled library and extension (built if missing)."""
    cc = compiler()
    final = cache_root() / _key(cc, src_dir)
    ext = EXT_NAME + (sysconfig.get_config_var("EXT_SUFFIX") or ".so")
    if (final / LIB_NAME).is_file() and (final / ext).is_file():
        return final
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=final.parent, prefix=".build-"))
    try:
        inc = sysconfig.get_paths()["include"]
        obj = str(tmp / "qrm_model.o")
        compile_only = [f for f in CFLAGS if f != "-shared"]
        _run([cc, *compile_only, "-c", "-I", str(src_dir), str(src_dir / "qrm_model.c"), "-o", obj])
        _run([cc, *CFLAGS, obj, "-o", str(tmp / LIB_NAME), "-lm"])
        _run([cc, *CFLAGS, "-I", str(src_dir), "-I", inc, str(src_dir / "qrm_pyext.c"), obj,
              "-o", str(tmp / ext), "-lm"])
        (tmp / "qrm_model.o").unlink()
        try:
            os.rename(tmp, final)
        except OSError:        # another process won the race: use its build
            if not (final / ext).is_file():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return final


def extension_path(build_dir: Path) -> Path:
    return build_dir / (EXT_NAME + (sysconfig.get_config_var("EXT_SUFFIX") or ".so"))


def build_library(name: str, source: str, cflags, ldflags) -> Path:
    """A shared library compiled from one C source into the cache, keyed by the source,
    compiler and flags (name_<key>.so); built in a temporary directory and renamed
    into place, so a crashed or concurrent build never leaves a half-written file."""
    cc = compiler()
    key = hashlib.sha256("\0".join((source, cc, *cflags, *ldflags)).encode()).hexdigest()[:KEY_CHARS]
    out = cache_root() / "closed_loop" / f"{name}_{key}.so"
    if out.is_file():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out.parent, prefix=".build-"))
    try:
        (tmp / f"{name}.c").write_text(source)
        obj = tmp / f"{name}.o"
        _run([cc, *cflags, "-c", "-o", str(obj), str(tmp / f"{name}.c")])
        _run([cc, *ldflags, "-o", str(tmp / "lib.so"), str(obj), "-lm"])
        os.replace(tmp / "lib.so", out)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out
