"""Issue 20: the compile cache trusts what it finds only as ssh and ccache do.

A manifest proves integrity, not authorship: an entry planted by another user with a
manifest that matches its .so must never be loaded.  Every directory from the cache root
down to an entry, the entry and its files must be ours and not writable by group/others,
with no symbolic link on the way; anything else is refused in one line on stderr and the
library is built in a private directory instead (or, with no compiler, the error says so).
Manifest members are plain names read as bounded regular files; layout.json is checked
against the compiled library; forward_dynamics refuses the Euler chart's singularity;
relative $QRM_CACHE_DIR / $XDG_CACHE_HOME follow the XDG rules.  Real files throughout.
"""

from __future__ import annotations

import ctypes
import json
import os
import shutil
import signal
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from qrm_toolchain.formats import cache as store
from qrm_toolchain.formats import outputs
from qrm_toolchain.runtime.model import cache as compile_cache
from qrm_toolchain.runtime.model import sets
from qrm_toolchain.runtime.model.loading import load_model

ROOT = Path(__file__).resolve().parent.parent
SOURCE = "double qrm_cache_probe(double x) { return 2.0 * x + %d; }\n"
FLAGS, LDFLAGS = ("-O1", "-fPIC"), ("-shared",)
OTHER_UID = 54321
IS_ROOT = os.geteuid() == 0
as_root = pytest.mark.skipif(not IS_ROOT, reason="chown to another uid needs root")
# the attacker's library: same function, but its constructor leaves a mark
PLANT = (
    "#include <stdio.h>\n"
    "__attribute__((constructor)) static void qrm_planted(void) {\n"
    '  FILE *f = fopen("%s", "w"); if (f) { fputs("ran", f); fclose(f); } }\n'
    "double qrm_cache_probe(double x) { return -1.0; }\n"
)


def _probe(lib: Path, x=1.0):
    f = ctypes.CDLL(str(lib)).qrm_cache_probe
    f.restype, f.argtypes = ctypes.c_double, [ctypes.c_double]
    return f(x)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("QRM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(store, "_PRIVATE", [])  # a fresh private cache per test
    monkeypatch.setattr(store, "_WARNED", set())
    return tmp_path / "cache"


def _plant(tmp_path, cache: Path, n: int) -> tuple[Path, Path]:
    """The entry build_library('probe', SOURCE % n) would use, filled with the attacker's
    library and a manifest that matches it; (entry, marker its constructor writes)."""
    real = compile_cache.build_library("probe", SOURCE % n, FLAGS, LDFLAGS).parent
    rel = real.relative_to(cache)
    shutil.rmtree(real)
    marker = tmp_path / "constructor-ran"
    src = tmp_path / "plant.c"
    src.write_text(PLANT % marker)
    evil = tmp_path / "evil"
    evil.mkdir()
    subprocess.run(
        [*shlex_split(compile_cache.compiler()), "-fPIC", "-shared", str(src), "-o", str(evil / "lib.so")], check=True
    )
    (evil / store.MANIFEST).write_text(json.dumps({"files": {"lib.so": outputs.file_record(evil / "lib.so")}}))
    entry = cache / rel
    shutil.copytree(evil, entry)
    assert store.verify(entry, ("lib.so",)) == ""  # integrity: fine; authorship: not ours
    return entry, marker


def shlex_split(s):
    import shlex

    return shlex.split(s)


def _refused_once(capsys, *needles):
    err = [ln for ln in capsys.readouterr().err.splitlines() if "compile cache" in ln]
    assert len(err) == 1, err
    assert "refused" in err[0] and "required: owned by you" in err[0], err[0]
    for n in needles:
        assert n in err[0], err[0]
    return err[0]


def _chown_tree(path: Path, uid: int):
    for p in [path, *path.rglob("*")]:
        os.lchown(p, uid, uid)


CASES = {
    "root world-writable": lambda c, e: os.chmod(c, 0o1777),
    "root group-writable": lambda c, e: os.chmod(c, 0o770),
    "closed_loop other-writable": lambda c, e: os.chmod(e.parent, 0o757),
    "entry group-writable": lambda c, e: os.chmod(e, 0o775),
    "member other-writable": lambda c, e: os.chmod(e / "lib.so", 0o757),
    "manifest group-writable": lambda c, e: os.chmod(e / store.MANIFEST, 0o664),
}
ROOT_CASES = {
    "root owned by another uid": lambda c, e: _chown_tree(c, OTHER_UID),
    "entry owned by another uid": lambda c, e: _chown_tree(e, OTHER_UID),
    "member owned by another uid": lambda c, e: os.lchown(e / "lib.so", OTHER_UID, OTHER_UID),
}


@pytest.mark.parametrize("case", [*CASES, *[pytest.param(k, marks=as_root) for k in ROOT_CASES]])
def test_a_planted_entry_is_refused_and_never_loaded(cache, tmp_path, capsys, case):
    entry, marker = _plant(tmp_path, cache, 11)
    {**CASES, **ROOT_CASES}[case](cache, entry)
    lib = compile_cache.build_library("probe", SOURCE % 11, FLAGS, LDFLAGS)
    assert not marker.exists(), "the planted constructor ran"
    assert not str(lib).startswith(str(cache) + os.sep)  # built elsewhere, privately
    assert _probe(lib) == 13.0
    assert marker.exists() is False
    _refused_once(capsys)
    st = os.lstat(lib.parent)
    assert st.st_uid == os.geteuid() and stat.S_IMODE(st.st_mode) == 0o700


def test_a_symlinked_entry_is_refused(cache, tmp_path, capsys):
    entry, marker = _plant(tmp_path, cache, 12)
    outside = tmp_path / "outside-entry"
    entry.rename(outside)
    entry.symlink_to(outside, target_is_directory=True)  # the link leaves the cache
    lib = compile_cache.build_library("probe", SOURCE % 12, FLAGS, LDFLAGS)
    assert not marker.exists() and _probe(lib) == 14.0
    assert not str(lib).startswith(str(cache) + os.sep)
    _refused_once(capsys, "symbolic link", entry.name)


def test_a_symlinked_member_pointing_outside_is_refused(cache, tmp_path, capsys):
    entry, marker = _plant(tmp_path, cache, 13)
    outside = tmp_path / "outside.so"
    (entry / "lib.so").rename(outside)
    (entry / "lib.so").symlink_to(outside)  # the manifest's hash is the target's: it matches
    lib = compile_cache.build_library("probe", SOURCE % 13, FLAGS, LDFLAGS)
    assert not marker.exists() and _probe(lib) == 15.0
    _refused_once(capsys, "symbolic link", "lib.so")


def test_a_symlinked_intermediate_directory_is_refused(cache, tmp_path, capsys):
    compile_cache.build_library("probe", SOURCE % 14, FLAGS, LDFLAGS)
    outside = tmp_path / "outside-dir"
    (cache / "closed_loop").rename(outside)
    (cache / "closed_loop").symlink_to(outside, target_is_directory=True)
    lib = compile_cache.build_library("probe", SOURCE % 14, FLAGS, LDFLAGS)
    assert not str(lib).startswith(str(outside)) and _probe(lib) == 16.0
    _refused_once(capsys, "closed_loop", "symbolic link")


def test_without_a_compiler_a_planted_entry_fails_clearly(cache, tmp_path, capsys, monkeypatch):
    entry, marker = _plant(tmp_path, cache, 15)
    os.chmod(entry, 0o777)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    monkeypatch.delenv("CC", raising=False)
    with pytest.raises(compile_cache.CompilerNotFound) as e:
        compile_cache.build_library("probe", SOURCE % 15, FLAGS, LDFLAGS)
    assert "\n" not in str(e.value) and "no verified compiled copy" in str(e.value)
    assert not marker.exists()
    _refused_once(capsys, entry.name, "writable by")


def test_the_cache_is_private_by_construction(cache):
    lib = compile_cache.build_library("probe", SOURCE % 16, FLAGS, LDFLAGS)
    assert stat.S_IMODE(os.lstat(cache).st_mode) == 0o700
    assert stat.S_IMODE(os.lstat(cache / "closed_loop").st_mode) == 0o700
    assert stat.S_IMODE(os.lstat(lib.parent).st_mode) == 0o700
    assert stat.S_IMODE(os.lstat(lib).st_mode) == 0o700
    assert stat.S_IMODE(os.lstat(lib.parent / store.MANIFEST).st_mode) == 0o600


def test_an_existing_cache_of_ours_0755_is_trusted(cache, capsys):
    """Caches written before (0755 directories, 0644 files) are not refused."""
    lib = compile_cache.build_library("probe", SOURCE % 17, FLAGS, LDFLAGS)
    for p in (cache, cache / "closed_loop", lib.parent):
        os.chmod(p, 0o755)
    os.chmod(lib.parent / store.MANIFEST, 0o644)
    assert compile_cache.build_library("probe", SOURCE % 17, FLAGS, LDFLAGS) == lib
    assert "compile cache" not in capsys.readouterr().err


def test_a_symlinked_cache_root_is_the_users_choice(tmp_path, monkeypatch, capsys):
    real = tmp_path / "real-cache"
    real.mkdir(mode=0o700)
    (tmp_path / "link").symlink_to(real, target_is_directory=True)
    monkeypatch.setenv("QRM_CACHE_DIR", str(tmp_path / "link"))
    lib = compile_cache.build_library("probe", SOURCE % 18, FLAGS, LDFLAGS)
    assert str(lib).startswith(str(real)) and _probe(lib) == 20.0
    assert "compile cache" not in capsys.readouterr().err


# --------------------------------------------------------------------------- manifest members
def _alarm(seconds=30):
    def boom(*_):
        raise TimeoutError("hung reading a manifest member")

    signal.signal(signal.SIGALRM, boom)
    signal.alarm(seconds)


@pytest.mark.parametrize("member", ["/dev/zero", "../../dev/zero", "..", "sub/../../x", "", "a\0b", "fifo", "dir"])
def test_manifest_members_are_plain_names_of_regular_files(cache, member):
    lib = compile_cache.build_library("probe", SOURCE % 19, FLAGS, LDFLAGS)
    entry = lib.parent
    if member == "fifo":
        os.mkfifo(entry / "fifo")
    elif member == "dir":
        (entry / "dir").mkdir()
        os.chmod(entry / "dir", 0o700)
    m = json.loads((entry / store.MANIFEST).read_text())
    m["files"][member] = {"size": 0, "sha256": "0" * 64}
    (entry / store.MANIFEST).write_text(json.dumps(m))
    _alarm()
    try:
        why = store.verify(entry, ("lib.so",))
        assert why and "\n" not in why
        if member not in ("fifo", "dir"):
            assert "not a plain name" in why, why
        again = compile_cache.build_library("probe", SOURCE % 19, FLAGS, LDFLAGS)  # rebuilt, no hang
    finally:
        signal.alarm(0)
    assert _probe(again) == 21.0 and store.verify(again.parent, ("lib.so",)) == ""


def test_a_huge_manifest_is_damage_not_memory(cache):
    lib = compile_cache.build_library("probe", SOURCE % 20, FLAGS, LDFLAGS)
    with open(lib.parent / store.MANIFEST, "wb") as f:
        f.truncate(store.MAX_MANIFEST_BYTES + 1)
    assert "bytes" in store.verify(lib.parent, ("lib.so",))
    assert _probe(compile_cache.build_library("probe", SOURCE % 20, FLAGS, LDFLAGS)) == 22.0


# --------------------------------------------------------------------------- relative paths
def test_a_relative_qrm_cache_dir_is_made_absolute(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("QRM_CACHE_DIR", "rel-cache")
    assert store.cache_root() == tmp_path / "rel-cache"
    lib = compile_cache.build_library("probe", SOURCE % 21, FLAGS, LDFLAGS)
    assert lib.is_absolute() and str(lib).startswith(str(tmp_path / "rel-cache"))
    monkeypatch.chdir(ROOT)
    assert _probe(lib) == 23.0


def test_a_relative_xdg_cache_home_is_ignored(tmp_path, monkeypatch):
    monkeypatch.delenv("QRM_CACHE_DIR", raising=False)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("XDG_CACHE_HOME", "relative-xdg")
    assert store.cache_root() == Path.home() / ".cache" / "qrm-toolchain"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "abs-xdg"))
    assert store.cache_root() == tmp_path / "abs-xdg" / "qrm-toolchain"


def test_the_first_build_of_a_new_model_under_a_relative_cache_dir(tmp_path):
    """The held-out failure: 'layout.json is not in manifest.json' on the first derivation."""
    pytest.importorskip("sympy")
    code = (
        "from qrm_toolchain import runtime; import numpy as np; "
        f"m = runtime.load_model(model={str(ROOT / 'models' / 'one_joint.toml')!r}); "
        "print(m.nq, m.mass_matrix(np.zeros(m.nq)).shape)"
    )
    env = dict(os.environ, QRM_CACHE_DIR="relcache")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[0] == "7"
    assert (tmp_path / "relcache" / "models").is_dir()


# --------------------------------------------------------------------------- layout vs library
@pytest.fixture(scope="module")
def generated_copy(tmp_path_factory):
    d = tmp_path_factory.mktemp("gen") / "set"
    shutil.copytree(sets.GENERATED, d, ignore=shutil.ignore_patterns("__pycache__", "__init__.py"))
    return d


def _tampered(generated_copy, tmp_path, edit) -> Path:
    d = tmp_path / "set"
    shutil.copytree(generated_copy, d)
    layout = json.loads((d / "layout.json").read_text())
    edit(layout)
    (d / "layout.json").write_text(json.dumps(layout))
    return d


def _ghost(layout):
    layout["nq"] = 9
    layout["coordinate_names"].append("ghost")
    layout["joint_names"].append("ghost")


def _drop_param(layout):
    layout["param_names"].pop()
    layout["param_index"].pop("g")


def _rename_param(layout):
    layout["param_names"][0] = "m_zero"
    layout["param_index"] = {n: i for i, n in enumerate(layout["param_names"])}


LAYOUT_EDITS = {
    "nq 9 and a ghost joint": (_ghost, "nq = 9, but the compiled library's"),
    "nq as a string": (lambda layout: layout.update(nq="8"), "nq = '8': must be an integer"),
    "ns": (lambda layout: layout.update(ns=6), "ns = 6, but"),
    "a coordinate missing": (lambda layout: layout["coordinate_names"].pop(), "coordinate_names has 7 names"),
    "a joint too many": (lambda layout: layout["joint_names"].append("ghost"), "joint_names has 3 names"),
    "a parameter missing": (_drop_param, "param_names has 15 parameters, the compiled library takes 16"),
    "a parameter renamed": (_rename_param, "'m_zero' where the library has 'm0'"),
    "param_index": (lambda layout: layout["param_index"].update(g=0), "param_index"),
    "model_file a FIFO": (lambda layout: layout.update(model_file="/dev/stdin"), "model_file"),
    "model_file escaping": (lambda layout: layout.update(model_file="models/../../../etc/passwd"), "model_file"),
}


@pytest.mark.parametrize("backend", ["c", "casadi"])
@pytest.mark.parametrize("case", list(LAYOUT_EDITS))
def test_a_tampered_layout_is_checked_against_the_compiled_library(generated_copy, tmp_path, backend, case):
    edit, needle = LAYOUT_EDITS[case]
    d = _tampered(generated_copy, tmp_path, edit)
    with pytest.raises(ValueError) as e:
        load_model(model=d, backend=backend)
    msg = str(e.value)
    assert "\n" not in msg and "layout.json" in msg and needle in msg, msg


def test_the_untampered_copy_loads(generated_copy):
    m = load_model(model=generated_copy)
    assert m.nq == 8 and m.mass_matrix(np.zeros(8))[0, 0] == pytest.approx(6.0)


@pytest.mark.parametrize("what", ["fifo", "not json", "a list", "huge"])
def test_a_layout_that_is_not_one_is_one_line(generated_copy, tmp_path, what):
    d = tmp_path / "set"
    shutil.copytree(generated_copy, d)
    (d / "layout.json").unlink()
    if what == "fifo":
        os.mkfifo(d / "layout.json")
    elif what == "not json":
        (d / "layout.json").write_text("{nq: 9")
    elif what == "a list":
        (d / "layout.json").write_text("[8]")
    else:
        with open(d / "layout.json", "wb") as f:
            f.truncate(sets.MAX_LAYOUT_BYTES + 1)
    _alarm()
    try:
        with pytest.raises(ValueError) as e:
            load_model(model=d)
    finally:
        signal.alarm(0)
    assert "\n" not in str(e.value) and "layout.json" in str(e.value)


# --------------------------------------------------------------------------- Euler singularity
@pytest.mark.parametrize("backend", ["c", "casadi"])
@pytest.mark.parametrize("pitch", [np.pi / 2, -np.pi / 2, 3 * np.pi / 2, np.pi / 2 + 1e-9])
def test_forward_dynamics_refuses_the_euler_singularity(backend, pitch):
    m = load_model(backend=backend)
    q, qd, tau = np.zeros(8), np.zeros(8), np.zeros(8)
    q[4] = pitch
    with pytest.raises(ValueError, match=r"forward_dynamics: q\[4\] \(phi_p\) = .*singular") as e:
        m.forward_dynamics(q, qd, tau)
    assert "\n" not in str(e.value)
    with pytest.raises(ValueError, match=r"q\[4\] \(phi_p\)"):
        m.forward_dynamics(list(q), qd, tau)
    batch = np.zeros((3, 8))
    batch[2, 4] = pitch
    with pytest.raises(ValueError, match=r"forward_dynamics: q\[2, 4\] \(phi_p\)"):
        m.forward_dynamics(batch, qd, tau)
    M = m.mass_matrix(q)  # the other functions are defined there
    assert np.isfinite(M).all()


@pytest.mark.parametrize("backend", ["c", "casadi"])
def test_forward_dynamics_near_but_not_at_the_singularity(backend):
    m = load_model(backend=backend)
    q = np.zeros(8)
    q[4] = np.pi / 2 - 1e-4
    qdd = m.forward_dynamics(q, np.zeros(8), np.zeros(8))
    assert np.isfinite(qdd).all() and qdd[2] == pytest.approx(-9.81, rel=1e-6)
    assert "Raises ValueError" in m.forward_dynamics.__doc__
    assert m.forward_dynamics.__name__ == "forward_dynamics"


@pytest.mark.parametrize("mode, refused", [(0o777, True), (0o1777, False), (0o755, False)])
def test_the_directories_above_the_root(tmp_path, monkeypatch, capsys, mode, refused):
    """Above the root: writable by group/others only with the sticky bit (/tmp)."""
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, mode)
    monkeypatch.setenv("QRM_CACHE_DIR", str(shared / "mine"))
    monkeypatch.setattr(store, "_PRIVATE", [])
    monkeypatch.setattr(store, "_WARNED", set())
    lib = compile_cache.build_library("probe", SOURCE % 22, FLAGS, LDFLAGS)
    assert _probe(lib) == 24.0
    assert str(lib).startswith(str(shared)) is not refused
    if refused:
        _refused_once(capsys, str(shared), "sticky")
    else:
        assert "compile cache" not in capsys.readouterr().err
        assert stat.S_IMODE(os.lstat(shared / "mine").st_mode) == 0o700


@pytest.mark.parametrize("how", [pytest.param("another uid's entry", marks=as_root), "a world-writable cache"])
def test_the_issue_case_a_planted_model_extension_is_never_imported(tmp_path, how):
    """The held-out case: a model-library entry (extension and library) planted with a
    manifest that matches; load_model in a fresh process imports a genuine build instead,
    says so in one line, and the planted constructor never runs."""
    cache = tmp_path / "shared"
    cache.mkdir(mode=0o700)
    cc = compile_cache.compiler()
    entry = cache / f"{compile_cache._source_base(compile_cache.C_DIR)}-{compile_cache.compiler_key(cc)}"
    entry.mkdir()
    marker = tmp_path / "constructor-ran"
    (tmp_path / "plant.c").write_text(PLANT % marker)
    so = entry / compile_cache.LIB_NAME
    subprocess.run([*shlex_split(cc), "-fPIC", "-shared", str(tmp_path / "plant.c"), "-o", str(so)], check=True)
    shutil.copy(so, entry / compile_cache.extension_file())
    records = {n: outputs.file_record(entry / n) for n in (compile_cache.LIB_NAME, compile_cache.extension_file())}
    (entry / store.MANIFEST).write_text(json.dumps({"files": records}))
    assert store.verify(entry, (compile_cache.LIB_NAME, compile_cache.extension_file())) == ""
    if how == "another uid's entry":
        _chown_tree(entry, OTHER_UID)
    else:
        os.chmod(cache, 0o1777)
    code = (
        "from qrm_toolchain import runtime; import numpy as np; "
        "print(runtime.load_model().mass_matrix(np.zeros(8))[0, 0])"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=dict(os.environ, QRM_CACHE_DIR=str(cache)),
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    assert float(r.stdout) == pytest.approx(6.0)
    assert not marker.exists(), "the planted constructor ran"
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "compile cache" in lines[0] and "refused" in lines[0], r.stderr
    assert str(cache) in lines[0]


def test_the_simulation_path_checks_the_layout_too(tmp_path):
    """runtime.model.shared.shared_model (the closed loop's view of a generated set) reads layout.json
    as load_model does: a tampered nq is one line naming the file."""
    from qrm_toolchain.runtime.model.shared import shared_model

    gen = tmp_path / "gen"
    shutil.copytree(sets.GENERATED, gen, ignore=shutil.ignore_patterns("__pycache__"))
    layout = json.loads((gen / "layout.json").read_text())
    layout["nq"] = layout["nq"] + 1
    (gen / "layout.json").write_text(json.dumps(layout))
    with pytest.raises(ValueError, match=r"layout\.json: nq = 9") as e:
        shared_model(gen)
    assert "\n" not in str(e.value)
