"""Compiled code in the user cache (formats.cache: trusted, verified, built once under a lock).

Entries, under formats.cache.trusted_root():
  <source key>-<compiler key>/            the model library (``build``):
      libqrm_model.so                     the plain C library (for ctypes users),
      qrm_ext<EXT_SUFFIX>                 the CPython extension (qrm_model.c compiled in),
      manifest.json                       size + sha256 of each, the compiler, the CPU;
  closed_loop/<name>_<source key>-<compiler key>/lib.so (+ manifest.json)   (``build_library``).

The source key hashes the sources, the flags, the Python ABI and the CPU that
-march=native compiles for (read from /proc/cpuinfo: no compiler needed); the compiler
key hashes the compiler's identity (its resolved path and ``--version``; $CC first).
With no compiler at all, a verified entry of the same sources and CPU built by any
compiler is used (a warm cache needs no compiler); without one the error says so in
one line (CompilerNotFound; the closed loop catches it and runs in CasADi's evaluator
instead, runtime/simulation/driver.py).
"""

from __future__ import annotations

import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import sys
import sysconfig
from functools import cache
from pathlib import Path

from qrm_toolchain.formats import cache as store
from qrm_toolchain.formats.resources import data_dir

C_DIR = data_dir("generated") / "c"
SOURCES = ("qrm_model.h", "qrm_model.c", "qrm_pyext.c")
# -ffp-contract=fast: ISO C mode disables FMA contraction; allowing it is ~10% faster.
CFLAGS = ("-std=c99", "-O3", "-march=native", "-ffp-contract=fast", "-fPIC", "-shared")
# GCC's x86 tunings move doubles into general-purpose registers when the 32 vector registers
# run out (vmovq, issued on the FP ports that these straight-line kernels saturate); spilled
# to memory they use the load/store ports instead: paper forward_dynamics 54.6 -> 52.4 ns,
# mass_matrix 40.1 -> 39.1 ns (docs/benchmarks.md; Pinocchio gains nothing from it).  Added
# only where the compiler accepts it (``model_cflags``).
SPILL_TUNING = ("-mtune-ctrl=^inter_unit_moves_to_vec,^inter_unit_moves_from_vec",)
CC_KEY_CHARS = 12  # hex digits of the compiler identity in an entry's name
LIB_NAME = "libqrm_model.so"
EXT_NAME = "qrm_ext"
IDENTITY_TIMEOUT_S = 30  # for `cc --version`


class CompilerNotFound(RuntimeError):
    """No C compiler: install gcc (or set $CC), or use load_model(backend='casadi')."""


class CompileError(RuntimeError):
    """The compiler refused a source; one line (the first error) and the command."""


def compiler() -> str:
    """The C compiler: $CC (which may carry arguments, e.g. "ccache gcc"), else cc, gcc,
    clang on PATH.  Returns the command line as one string (shlex-quoted)."""
    cc = os.environ.get("CC", "").strip()
    if cc:
        argv = shlex.split(cc)
        exe = shutil.which(argv[0])
        if not exe:
            raise CompilerNotFound(
                f"CC = {cc!r}: not found (set $CC to a C compiler, or unset it; or use load_model(backend='casadi'))"
            )
        return shlex.join([exe, *argv[1:]])
    for cand in ("cc", "gcc", "clang"):
        if shutil.which(cand):
            return shutil.which(cand)
    raise CompilerNotFound(
        "no C compiler found (looked for $CC, cc, gcc, clang): install gcc or use load_model(backend='casadi')"
    )


def _argv(cc: str) -> list[str]:
    return shlex.split(cc)


@cache
def compiler_identity(cc: str) -> str:
    """What distinguishes one compiler's output from another's: the resolved executable
    and its --version / -dumpmachine (run once per process per compiler)."""
    argv = _argv(cc)
    exe = shutil.which(argv[0]) or argv[0]
    parts = [os.path.realpath(exe), *argv[1:]]
    for flag in ("--version", "-dumpmachine"):
        try:
            r = subprocess.run([*argv, flag], capture_output=True, text=True, timeout=IDENTITY_TIMEOUT_S)
            parts.append((r.stdout.strip().splitlines() or [""])[0])
        except (OSError, subprocess.SubprocessError):
            parts.append("?")
    return " | ".join(parts)


@cache
def cpu_identity() -> str:
    """The CPU -march=native targets, without a compiler: /proc/cpuinfo's vendor, family,
    model and feature flags of the first processor (elsewhere: platform's machine)."""
    keep = (
        "vendor_id",
        "cpu family",
        "model",
        "flags",
        "CPU implementer",
        "CPU architecture",
        "CPU variant",
        "CPU part",
        "Features",
        "isa",
        "uarch",
    )
    try:
        first = Path("/proc/cpuinfo").read_text(errors="replace").split("\n\n")[0]
        fields = [ln.split(":", 1) for ln in first.splitlines() if ":" in ln]
        picked = [f"{k.strip()}={v.strip()}" for k, v in fields if k.strip() in keep]
        if picked:
            return f"{platform.machine()} " + " ".join(picked)
    except OSError:
        pass
    return f"{platform.machine()} {platform.processor()}"


def _abi() -> str:
    return "\0".join((sysconfig.get_config_var("EXT_SUFFIX") or "", sys.version))


def source_key(texts, flags) -> str:
    """Hash of what the compiled code depends on besides the compiler."""
    h = hashlib.sha256()
    for t in texts:
        h.update(t if isinstance(t, bytes) else t.encode())
        h.update(b"\0")
    h.update("\0".join((*flags, _abi(), cpu_identity())).encode())
    return h.hexdigest()[: store.KEY_CHARS]


def compiler_key(cc: str) -> str:
    return hashlib.sha256(compiler_identity(cc).encode()).hexdigest()[:CC_KEY_CHARS]


@cache
def accepts(cc: str, flags: tuple) -> bool:
    """Whether compiler cc compiles a C file with ``flags`` without a warning."""
    try:
        r = subprocess.run(
            [*_argv(cc), "-Werror", *flags, "-x", "c", "-c", "-", "-o", os.devnull],
            input="int qrm_probe;\n",
            capture_output=True,
            text=True,
            timeout=IDENTITY_TIMEOUT_S,
        )
    except (OSError, subprocess.SubprocessError):
        return False
    return r.returncode == 0


def model_cflags(cc: str) -> tuple:
    """The flags the model library is compiled with by cc: CFLAGS, and SPILL_TUNING where
    cc accepts it (GCC on x86)."""
    return CFLAGS + (SPILL_TUNING if accepts(cc, SPILL_TUNING) else ())


def _model_texts(src_dir: Path):
    return [name.encode() + b"\0" + (src_dir / name).read_bytes() for name in SOURCES]


def _source_base(src_dir: Path) -> str:
    """The source key of the model library: its sources and the flag policy (CFLAGS and
    SPILL_TUNING; which of them a compiler gets follows from the compiler key)."""
    return source_key(_model_texts(src_dir), CFLAGS + SPILL_TUNING)


def _key(cc: str, src_dir: Path) -> str:
    """The model library's entry name for compiler cc: <source key>-<compiler key>."""
    return f"{_source_base(src_dir)}-{compiler_key(cc)}"


def _run(cmd, what: str):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode:
        lines = [ln for ln in r.stderr.splitlines() if "error" in ln] or r.stderr.splitlines() or ["(no output)"]
        raise CompileError(f"compiling {what} failed ({shlex.join(cmd[:1])} exit {r.returncode}): {lines[0].strip()}")


def _without_compiler(sub: str, prefix: str, files, error: CompilerNotFound) -> Path:
    """A trusted, verified entry of the same sources and CPU by any compiler (newest
    first) in the cache's sub directory; else CompilerNotFound naming the cache."""
    found = store.newest_entry(sub, prefix, files)
    if found is not None:
        return found
    root = store.trusted_root()
    parent = root / sub if sub else root
    raise CompilerNotFound(f"{error} (and no verified compiled copy in the cache {parent})") from None


def _info(cc: str) -> dict:
    return {"compiler": compiler_identity(cc), "cpu": cpu_identity(), "python": _abi().replace("\0", " ")}


# --------------------------------------------------------------------------- builders
def extension_file() -> str:
    return EXT_NAME + (sysconfig.get_config_var("EXT_SUFFIX") or ".so")


def build(src_dir: Path = C_DIR) -> Path:
    """The cache directory holding the compiled library and extension (built if missing,
    rebuilt if it does not verify)."""
    src_dir = Path(src_dir)
    base = _source_base(src_dir)
    files = (LIB_NAME, extension_file())
    try:
        cc = compiler()
    except CompilerNotFound as e:
        return _without_compiler("", base, files, e)

    def make(tmp: Path):
        inc = sysconfig.get_paths()["include"]
        obj = str(tmp / "qrm_model.o")
        flags = model_cflags(cc)
        compile_only = [f for f in flags if f != "-shared"]
        argv = _argv(cc)
        _run(
            [*argv, *compile_only, "-c", "-I", str(src_dir), str(src_dir / "qrm_model.c"), "-o", obj],
            "the model (qrm_model.c)",
        )
        _run([*argv, *flags, obj, "-o", str(tmp / LIB_NAME), "-lm"], "the model library")
        _run(
            [
                *argv,
                *flags,
                "-I",
                str(src_dir),
                "-I",
                inc,
                str(src_dir / "qrm_pyext.c"),
                obj,
                "-o",
                str(tmp / extension_file()),
                "-lm",
            ],
            "the model extension (qrm_pyext.c)",
        )
        os.unlink(obj)

    return store.entry(f"{base}-{compiler_key(cc)}", make, files, _info(cc))


def extension_path(build_dir: Path) -> Path:
    return build_dir / extension_file()


def build_library(name: str, source: str, cflags, ldflags) -> Path:
    """A shared library compiled from one C source into the cache: the verified entry
    closed_loop/<name>_<source key>-<compiler key>/lib.so (built, or rebuilt, if needed)."""
    base = f"{name}_{source_key([source], (*cflags, '|', *ldflags))}"
    try:
        cc = compiler()
    except CompilerNotFound as e:
        return _without_compiler("closed_loop", base, ("lib.so",), e) / "lib.so"

    def make(tmp: Path):
        (tmp / f"{name}.c").write_text(source)
        obj = tmp / f"{name}.o"
        argv = _argv(cc)
        _run([*argv, *cflags, "-c", "-o", str(obj), str(tmp / f"{name}.c")], f"{name}.c")
        _run([*argv, *ldflags, "-o", str(tmp / "lib.so"), str(obj), "-lm"], f"{name} (link)")
        obj.unlink()
        (tmp / f"{name}.c").unlink()

    return store.entry(f"closed_loop/{base}-{compiler_key(cc)}", make, ("lib.so",), _info(cc)) / "lib.so"
