"""The one writer (formats.files): files and sets of files as units (issue 20, class 3).

A planted symlink at any temporary name never redirects a write; a full disk mid-write
leaves a file or a whole set (``derive generate --out``, ``export-controller``) exactly as
it was, with no temporary behind; the user's own files in an output directory survive;
nothing writes into the installed package, nor into a generated set another model owns;
a full disk under from-urdf exits 1."""

from __future__ import annotations

import errno
import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest

from qrm_toolchain.derive import commands, lemmas
from qrm_toolchain.derive.codegen import generate
from qrm_toolchain.formats import files
from qrm_toolchain.formats.resources import OutputRefused, shipped_set_target

ROOT = Path(__file__).resolve().parent.parent
GEN = ROOT / "generated"


def tree(d: Path) -> dict[str, bytes | str]:
    """Every entry under d: file bytes, 'link -> target', or 'dir'."""
    out = {}
    for p in sorted(Path(d).rglob("*")):
        rel = p.relative_to(d).as_posix()
        if p.is_symlink():
            out[rel] = f"link -> {os.readlink(p)}"
        elif p.is_dir():
            out[rel] = "dir"
        else:
            out[rel] = p.read_bytes()
    return out


def leftovers(*dirs: Path) -> list[str]:
    """Temporaries or stages of the writer in dirs (recursively)."""
    found = []
    for d in dirs:
        for p in Path(d).rglob("*"):
            if p.name.endswith(".tmp") or files.STAGE_MARK in p.name:
                found.append(str(p))
    return found


class _FullFile:
    """A file object whose write fails like a full disk."""

    def __init__(self, f):
        self._f = f

    def write(self, data):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    def __getattr__(self, name):
        return getattr(self._f, name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._f.close()
        return False


def disk_full_after(monkeypatch, n_files: int):
    """os.fdopen: the first n_files files write normally, every later one hits ENOSPC."""
    real = os.fdopen
    count = {"n": 0}

    def fdopen(fd, *a, **k):
        f = real(fd, *a, **k)
        count["n"] += 1
        return f if count["n"] <= n_files else _FullFile(f)

    monkeypatch.setattr(os, "fdopen", fdopen)
    return count


# --------------------------------------------------------------------------- one file
def test_a_symlink_planted_at_the_temporary_name_is_not_followed(tmp_path, monkeypatch):
    outside = tmp_path / "outside.txt"
    outside.write_text("precious\n")
    d = tmp_path / "out"
    d.mkdir()
    names = iter(["planted", "fresh"])
    monkeypatch.setattr(tempfile, "_get_candidate_names", lambda: names)
    (d / ".x.txt.planted.tmp").symlink_to(outside)
    files.write_text(d / "x.txt", "new\n")
    assert outside.read_text() == "precious\n"
    assert (d / "x.txt").read_text() == "new\n" and not (d / "x.txt").is_symlink()
    assert (d / ".x.txt.planted.tmp").is_symlink(), "someone else's entry is not ours to remove"
    assert not (d / ".x.txt.fresh.tmp").exists()


@pytest.mark.parametrize("exc", [OSError(errno.ENOSPC, "No space left on device"), KeyboardInterrupt()])
def test_a_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path, exc):
    p = tmp_path / "f.json"
    p.write_text("old\n")
    with pytest.raises(type(exc)):
        with files.atomic_file(p) as f:
            f.write(b"half")
            raise exc
    assert p.read_text() == "old\n" and leftovers(tmp_path) == []


def test_full_disk_on_one_file(tmp_path, monkeypatch):
    p = tmp_path / "f.txt"
    disk_full_after(monkeypatch, 0)
    with pytest.raises(OSError) as e:
        files.write_text(p, "x" * 1000)
    assert e.value.errno == errno.ENOSPC and not p.exists() and leftovers(tmp_path) == []


# --------------------------------------------------------------------------- sets of files
def _old_set(d: Path) -> None:
    """A set an earlier run wrote (with its manifest), the user's own files beside it, one
    stale member unedited and one the user edited."""
    files.write_tree(
        d,
        {
            "layout.json": "{}\n",
            "c/qrm_model.c": "/* old */\n",
            "c/old_kernel.c": "int k;\n",
            "c/edited.c": "int e;\n",
            "casadi/qrm_casadi.py": "# old\n",
        },
        generate.TOOL,
    )
    (d / "c" / "main.c").write_text("int main(void) { return 0; }\n")
    (d / "casadi" / "notes.py").write_text("# mine\n")
    (d / "c" / "edited.c").write_text("int e = 1;   /* the user's edit */\n")
    (d / "lemmas.json").write_text("[]\n")
    (d / "link").symlink_to("c/main.c")


def test_write_tree_keeps_users_files_and_removes_only_unedited_stale_members(tmp_path):
    d = tmp_path / "set"
    _old_set(d)
    before = tree(d)
    res = files.write_tree(
        d,
        {"layout.json": '{"new": 1}\n', "c/qrm_model.c": "/* new */\n", "casadi/qrm_casadi.py": "# new\n"},
        generate.TOOL,
    )
    after = tree(d)
    for user in ("c/main.c", "casadi/notes.py", "lemmas.json", "link", "c/edited.c"):
        assert after[user] == before[user], user
    assert "c/old_kernel.c" not in after and res["removed"] == ["c/old_kernel.c"]
    assert res["kept"] == ["c/edited.c"]
    assert after["c/qrm_model.c"] == b"/* new */\n"
    assert set(files.read_manifest(d)) == {"layout.json", "c/qrm_model.c", "casadi/qrm_casadi.py"}
    assert leftovers(tmp_path) == []


def test_a_directory_without_manifest_loses_nothing(tmp_path):
    d = tmp_path / "mine"
    (d / "c").mkdir(parents=True)
    (d / "c" / "stray.c").write_text("int x;\n")
    files.write_tree(d, {"c/qrm_model.c": "a\n"}, generate.TOOL)
    assert (d / "c" / "stray.c").read_text() == "int x;\n" and (d / "c" / "qrm_model.c").read_text() == "a\n"


@pytest.mark.parametrize("n_ok", [0, 2, 4])
def test_write_tree_on_a_full_disk_leaves_the_directory_as_it_was(tmp_path, monkeypatch, n_ok):
    d = tmp_path / "set"
    _old_set(d)
    before = tree(d)
    disk_full_after(monkeypatch, n_ok)
    with pytest.raises(OSError):
        files.write_tree(d, {f"c/f{i}.c": f"int f{i};\n" for i in range(6)}, generate.TOOL)
    assert tree(d) == before and leftovers(tmp_path) == []


def test_write_tree_interrupted_before_the_swap(tmp_path, monkeypatch):
    d = tmp_path / "set"
    _old_set(d)
    before = tree(d)

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(files, "_exchange", interrupted)
    with pytest.raises(KeyboardInterrupt):
        files.write_tree(d, {"c/qrm_model.c": "new\n"}, generate.TOOL)
    assert tree(d) == before and leftovers(tmp_path) == []


def test_write_tree_through_a_symlinked_out(tmp_path):
    real = tmp_path / "real"
    _old_set(real)
    (tmp_path / "alias").symlink_to(real)
    files.write_tree(tmp_path / "alias", {"c/qrm_model.c": "new\n"}, generate.TOOL)
    assert (tmp_path / "alias").is_symlink() and (real / "c" / "qrm_model.c").read_text() == "new\n"
    assert (real / "c" / "main.c").is_file()


def test_manifest_members_are_plain_names(tmp_path):
    d = tmp_path / "set"
    d.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("v\n")
    (d / files.MANIFEST).write_text(
        json.dumps({"files": {"../victim.txt": files.sha256_file(victim), "/etc/passwd": "0"}})
    )
    assert files.read_manifest(d) == {}
    files.write_tree(d, {"a.txt": "a\n"}, generate.TOOL)
    assert victim.read_text() == "v\n"
    with pytest.raises(ValueError):
        files.write_tree(d, {"../b.txt": "b\n"}, generate.TOOL)


# --------------------------------------------------------------------------- derive generate
@pytest.fixture(scope="module")
def rendered():
    return generate.render_all()


def test_generate_keeps_the_users_files(tmp_path, monkeypatch, rendered, capsys):
    monkeypatch.setattr(generate, "render_all", lambda model=None: rendered)
    d = tmp_path / "gen"
    _old_set(d)
    assert generate.main(out=d) == 0
    assert (d / "c" / "main.c").read_text().startswith("int main") and (d / "casadi" / "notes.py").is_file()
    assert (d / "lemmas.json").read_text() == "[]\n" and (d / "c" / "edited.c").is_file()
    assert not (d / "c" / "old_kernel.c").exists()
    assert {k: v for k, v in generate.existing_files(d).items() if k in rendered} == rendered
    assert "1 stale removed" in capsys.readouterr().out


@pytest.mark.parametrize("n_ok", [0, 3, 7])
def test_generate_on_a_full_disk_leaves_out_as_it_was(tmp_path, monkeypatch, rendered, capsys, n_ok):
    monkeypatch.setattr(generate, "render_all", lambda model=None: rendered)
    d = tmp_path / "gen"
    _old_set(d)
    before = tree(d)
    disk_full_after(monkeypatch, n_ok)
    assert commands.main(["generate", "--out", str(d), "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert "No space left on device" in err and err.count("\n") == 1
    assert tree(d) == before, "a full disk left a mix of two sets"
    assert leftovers(tmp_path) == []


def test_the_checked_in_set_has_its_manifest():
    owned = files.read_manifest(GEN)
    assert set(owned) == set(generate.existing_files(GEN)) - {files.MANIFEST}
    for rel, digest in owned.items():
        assert files.sha256_file(GEN / rel) == digest, rel
    assert ".qrm-manifest.json" in (ROOT / "pyproject.toml").read_text()


# --------------------------------------------------------------------------- the shipped set
def _fake_package(root: Path, checkout: bool) -> Path:
    """A copy of generated/ inside root (a checkout if asked, else site-packages)."""
    base = root / "repo" if checkout else root / "lib" / "python3.12" / "site-packages" / "qrm_toolchain"
    gen = base / "generated"
    shutil.copytree(GEN, gen, ignore=shutil.ignore_patterns("__pycache__", "lemmas.json"))
    if checkout:
        (base / ".git").mkdir()
    (gen / "lemmas.json").write_text('["the paper\'s record"]\n')
    return gen


@pytest.mark.parametrize(
    "cmd",
    [
        ["generate"],
        ["check"],
        ["generate", "--model", "models/paper.toml"],
        ["check", "--model", "models/three_joint.toml"],
    ],
)
def test_nothing_writes_into_an_installed_package(tmp_path, monkeypatch, capsys, cmd):
    gen = _fake_package(tmp_path, checkout=False)
    before = tree(gen)
    monkeypatch.setattr(generate, "GENERATED", gen)
    monkeypatch.setattr(lemmas, "GENERATED", gen)
    monkeypatch.chdir(ROOT)
    assert commands.main([*cmd, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "installed package" in err and err.count("\n") == 1
    assert tree(gen) == before


def test_a_read_only_or_non_checkout_package_is_refused(tmp_path):
    plain = tmp_path / "somewhere" / "generated"
    plain.mkdir(parents=True)
    with pytest.raises(OutputRefused, match="not a git checkout"):
        shipped_set_target("generate", plain, None, "")


@pytest.mark.parametrize(
    "cmd", [["check", "--model", "models/three_joint.toml"], ["generate", "--model", "models/three_joint.toml"]]
)
def test_another_model_never_writes_into_the_shipped_set(tmp_path, monkeypatch, capsys, cmd):
    gen = _fake_package(tmp_path, checkout=True)
    before = tree(gen)
    monkeypatch.setattr(generate, "GENERATED", gen)
    monkeypatch.setattr(lemmas, "GENERATED", gen)
    monkeypatch.chdir(ROOT)
    assert commands.main([*cmd, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "belongs to models/paper.toml" in err and "--out" in err
    assert tree(gen) == before and (gen / "lemmas.json").read_text() == '["the paper\'s record"]\n'


def test_the_sets_own_model_may_write_it_in_a_checkout(tmp_path, monkeypatch):
    gen = _fake_package(tmp_path, checkout=True)
    monkeypatch.setattr(generate, "GENERATED", gen)
    assert generate.target(None, None) == gen
    assert generate.target(None, str(ROOT / "models" / "paper.toml")) == gen
    copy = tmp_path / "paper-copy.toml"
    shutil.copy(ROOT / "models" / "paper.toml", copy)  # same bytes: the same model
    assert generate.target(None, str(copy)) == gen
    assert generate.target(str(tmp_path / "o"), str(ROOT / "models" / "three_joint.toml")) == tmp_path / "o"


# --------------------------------------------------------------------------- export-controller
def test_export_controller_ignores_a_planted_temp_and_survives_a_full_disk(tmp_path, monkeypatch):
    from qrm_toolchain.runtime.export import controller_c as ec

    outside = tmp_path / "outside.h"
    outside.write_text("precious\n")
    d = tmp_path / "ctrl"
    d.mkdir()
    for name in ("qrm_controller.h", "qrm_controller.c", "qrm_controller_config.h", "qrm_controller_casadi.c"):
        (d / f".{name}.tmp").symlink_to(outside)  # the old fixed temp names
    (d / "main.c").write_text("/* the user's program */\n")
    ec.export(d)
    assert outside.read_text() == "precious\n"
    assert (d / "main.c").read_text() == "/* the user's program */\n"
    assert set(files.read_manifest(d)) == {
        "qrm_controller.h",
        "qrm_controller.c",
        "qrm_controller_config.h",
        "qrm_controller_casadi.c",
    }
    for planted in d.glob(".*.tmp"):
        assert planted.is_symlink()  # left alone: not the writer's
        planted.unlink()
    before = tree(d)
    disk_full_after(monkeypatch, 2)
    with pytest.raises(OSError):
        ec.export(d, float32=True)
    assert tree(d) == before and leftovers(tmp_path) == []


# --------------------------------------------------------------------------- from-urdf
def test_from_urdf_on_a_full_disk_exits_1(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    out = tmp_path / "m.toml"
    disk_full_after(monkeypatch, 0)
    code = commands.main(
        [
            "from-urdf",
            "models/urdf/lsh330.urdf",
            "--end-effector",
            "end_effector",
            "--actuators",
            "models/urdf/lsh330_actuators.toml",
            "--out",
            str(out),
        ]
    )
    err = capsys.readouterr().err
    assert code == 1, err
    assert "No space left on device" in err and err.count("\n") == 1
    assert not out.exists() and leftovers(tmp_path) == []


@pytest.mark.parametrize("where", ["missing/m.toml", "."])
def test_from_urdf_to_an_impossible_out_is_bad_input(tmp_path, monkeypatch, capsys, where):
    monkeypatch.chdir(ROOT)
    out = tmp_path if where == "." else tmp_path / where
    code = commands.main(["from-urdf", "models/urdf/lsh330.urdf", "--end-effector", "end_effector", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "--out" in err and err.count("\n") == 1, err
    assert leftovers(tmp_path) == []


# --------------------------------------------------------------------------- a directory that cannot be swapped
def test_the_working_directory_is_written_in_place(tmp_path, monkeypatch):
    d = tmp_path / "set"
    _old_set(d)
    monkeypatch.chdir(d)  # out is the cwd: not swapped away
    ino = os.stat(d).st_ino
    res = files.write_tree(
        ".",
        {"layout.json": '{"new": 1}\n', "c/qrm_model.c": "/* new */\n", "casadi/sub/x.py": "# new\n"},
        generate.TOOL,
    )
    assert os.stat(d).st_ino == ino and res["removed"] == ["c/old_kernel.c", "casadi/qrm_casadi.py"]
    assert (d / "c" / "main.c").is_file() and (d / "casadi" / "notes.py").is_file()
    assert (d / "c" / "edited.c").is_file()
    assert (d / "casadi" / "sub" / "x.py").read_text() == "# new\n"
    assert set(files.read_manifest(d)) == {"layout.json", "c/qrm_model.c", "casadi/sub/x.py"}
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("fail", ["disk", "rename"])
def test_in_place_failures_leave_the_directory_as_it_was(tmp_path, monkeypatch, fail):
    d = tmp_path / "set"
    _old_set(d)
    before = tree(d)
    monkeypatch.chdir(d)
    if fail == "disk":
        disk_full_after(monkeypatch, 2)
    else:  # the third rename into d fails
        real, n = os.rename, {"n": 0}

        def rename(a, b, *k, **kw):
            if Path(b).resolve().parent.parent == d.resolve() or Path(b).resolve().parent == d.resolve():
                if files.STAGE_MARK not in str(b):
                    n["n"] += 1
                    if n["n"] == 3:
                        raise OSError(errno.EIO, "Input/output error")
            return real(a, b, *k, **kw)

        monkeypatch.setattr(os, "rename", rename)
    with pytest.raises(OSError, match="Input/output error|No space left"):
        files.write_tree(
            ".",
            {
                "layout.json": '{"new": 1}\n',
                "c/qrm_model.c": "/* new */\n",
                "c/z.c": "int z;\n",
                "casadi/qrm_casadi.py": "# new\n",
            },
            generate.TOOL,
        )
    monkeypatch.undo()
    assert tree(d) == before and leftovers(tmp_path) == []
