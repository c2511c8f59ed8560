"""The compile cache (runtime/model/cache.py, on formats/cache.py) trusts nothing it finds: every entry is verified
against its manifest (size + sha256) before it is loaded, rebuilt when it does not
verify, built once under a lock by concurrent builders; a warm cache needs no
compiler; $CC is honoured and the compiler and CPU are part of the key."""

from __future__ import annotations

import ctypes
import json
import multiprocessing as mp
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from qrm_toolchain.formats import cache as store
from qrm_toolchain.runtime.model import cache as compile_cache

ROOT = Path(__file__).resolve().parent.parent
SOURCE = "double qrm_cache_probe(double x) { return 2.0 * x + %d; }\n"
FLAGS, LDFLAGS = ("-O1", "-fPIC"), ("-shared",)


@pytest.fixture
def cold(tmp_path, monkeypatch):
    monkeypatch.setenv("QRM_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _probe(lib: Path, x=1.0):
    f = ctypes.CDLL(str(lib)).qrm_cache_probe
    f.restype, f.argtypes = ctypes.c_double, [ctypes.c_double]
    return f(x)


def _wrapper(tmp_path, name="cc-wrapper") -> Path:
    """A compiler that logs each call and runs the real one."""
    log = tmp_path / f"{name}.log"
    w = tmp_path / name
    real = compile_cache.compiler()
    w.write_text(f'#!/bin/sh\necho "$@" >> {log}\nexec {real} "$@"\n')
    w.chmod(w.stat().st_mode | stat.S_IEXEC)
    return w


@pytest.mark.parametrize("damage", ["truncate", "empty", "garbage", "no-manifest", "bad-manifest"])
def test_a_damaged_entry_is_rebuilt_not_loaded(cold, damage):
    lib = compile_cache.build_library("probe", SOURCE % 1, FLAGS, LDFLAGS)
    good = lib.read_bytes()
    if damage == "truncate":
        lib.write_bytes(good[: len(good) // 2])  # dlopen of this: SIGBUS, no message
    elif damage == "empty":
        lib.write_bytes(b"")
    elif damage == "garbage":
        lib.write_bytes(os.urandom(len(good)))  # same size: only the hash tells
    elif damage == "no-manifest":
        (lib.parent / store.MANIFEST).unlink()
    else:
        (lib.parent / store.MANIFEST).write_text("{not json")
    assert store.verify(lib.parent, ("lib.so",)) != ""
    again = compile_cache.build_library("probe", SOURCE % 1, FLAGS, LDFLAGS)
    assert again == lib and store.verify(lib.parent, ("lib.so",)) == ""
    assert _probe(again) == 3.0


def test_the_model_library_is_verified_too(cold):
    """build() of generated/c: a truncated extension is rebuilt, and load_model works in a
    fresh process (no SIGBUS)."""
    d = compile_cache.build()
    ext = compile_cache.extension_path(d)
    ext.write_bytes(ext.read_bytes()[:4096])
    code = "import runtime, numpy as np; print(runtime.load_model().mass_matrix(np.zeros(8))[0, 0])"
    r = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )
    assert r.returncode == 0, r.stderr
    assert float(r.stdout) == pytest.approx(6.0)  # m0 + m1
    assert store.verify(d, (compile_cache.LIB_NAME, compile_cache.extension_file())) == ""


def _build_in_process(args):
    root, cc = args
    os.environ["QRM_CACHE_DIR"] = root
    os.environ["CC"] = cc
    return str(compile_cache.build_library("probe", SOURCE % 7, FLAGS, LDFLAGS))


def test_concurrent_builders_build_once(cold, tmp_path):
    w = _wrapper(tmp_path)
    with mp.get_context("spawn").Pool(4) as pool:
        paths = pool.map(_build_in_process, [(str(cold), str(w))] * 4)
    assert len(set(paths)) == 1 and _probe(Path(paths[0])) == 9.0
    calls = (tmp_path / "cc-wrapper.log").read_text().splitlines()
    builds = [c for c in calls if " -c " in f" {c} "]
    assert len(builds) == 1, calls  # one compile; the others waited
    assert not list(cold.rglob(".build-*"))


def test_a_warm_cache_needs_no_compiler(tmp_path):
    """With PATH emptied and CC unset, the compiled model and closed loop load from the
    (warm) cache; a simulation runs."""
    code = (
        "import runtime, numpy as np; runtime.load_model().bias(np.zeros(8), np.ones(8)); "
        "r = runtime.simulate('point-stabilization', duration=0.02); print(r.metrics['status'])"
    )
    env = dict(os.environ, PYTHONPATH=str(ROOT), PATH=str(tmp_path))
    env.pop("CC", None)
    subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        check=True,
        capture_output=True,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )  # warm it
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "completed"


def test_a_cold_cache_without_compiler_runs_with_one_line(tmp_path):
    """No compiler and nothing compiled in the cache: the run completes in CasADi's
    evaluator, and says so in one line (no traceback)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), PATH=str(tmp_path), QRM_CACHE_DIR=str(tmp_path / "c"))
    env.pop("CC", None)
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "qrm_toolchain.runtime",
            "simulate",
            "point-stabilization",
            "--out",
            str(tmp_path / "o"),
            "--duration",
            "0.02",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env=env,
    )
    assert r.returncode == 0, r.stderr
    err = r.stderr.strip()
    assert len(err.splitlines()) == 1 and "no C compiler found" in err and "evaluator" in err, err


def test_cc_is_honoured_and_is_part_of_the_key(cold, tmp_path, monkeypatch):
    plain = compile_cache.build_library("probe", SOURCE % 2, FLAGS, LDFLAGS)
    w = _wrapper(tmp_path)
    monkeypatch.setenv("CC", str(w))
    assert compile_cache.compiler() == str(w)
    wrapped = compile_cache.build_library("probe", SOURCE % 2, FLAGS, LDFLAGS)
    assert wrapped != plain  # another compiler, another entry
    assert (tmp_path / "cc-wrapper.log").read_text().count(" -c ") == 1
    info = json.loads((wrapped.parent / store.MANIFEST).read_text())
    assert str(w) in info["compiler"] and info["cpu"] == compile_cache.cpu_identity()
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.raises(compile_cache.CompilerNotFound, match=r"CC = .*no-such-cc.*not found"):
        compile_cache.compiler()


def test_the_cpu_target_is_part_of_the_key(monkeypatch):
    k = compile_cache.source_key(["x"], FLAGS)
    monkeypatch.setattr(compile_cache, "cpu_identity", lambda: "another cpu")
    assert compile_cache.source_key(["x"], FLAGS) != k


def test_no_temporary_is_left_by_a_failed_build(cold):
    with pytest.raises(compile_cache.CompileError) as e:
        compile_cache.build_library("broken", "this is not C;\n", FLAGS, LDFLAGS)
    assert "\n" not in str(e.value) and "broken.c" in str(e.value)
    assert not [p for p in (cold / "closed_loop").iterdir() if not p.name.endswith(".lock")]
