"""Crash-safe outputs: the runtime's output units and the compile cache's entries are
written through here.  It sits in formats/, the bottom layer, because the runtime's
subpackages (export, simulation, sweep) and the compile cache all write with it.

* ``atomic_file(path)``, ``atomic_path``, ``write_bytes``, ``write_text``, ``fsync_dir``:
  the tree's one writer, ``formats.files`` (a unique O_EXCL temporary in the target's
  directory, fsync, rename, cleanup on any error), re-exported; ``write_json`` wraps it.
* ``Unit``: several files that belong together (a run's npz, json and figures) staged in
  a private directory, then moved into place under the output directory's lock, with a
  manifest (size and sha256 of every member) written last: a reader can tell a complete
  unit from an interrupted one (``verify_manifest``), and two concurrent writers never
  interleave their members.
* ``locked(path)``: an exclusive ``fcntl`` lock on a lock file (concurrent builders,
  concurrent commits).
* ``output_path(out, name, suffix)``: a file name made from a name in an input (mission,
  scenario, spec) -- checked against ``formats.validation.FILE_NAME`` and resolved under
  ``out``; anything else is refused (``OutputError``).  ``check_output_dir(out)``: an
  output directory made and proved writable, or refused in one wording (``OutputError``);
  ``check_output_file(out)``: the same for a file's directory.
* ``json_safe``: JSON without NaN/inf (strict parsers reject them): non-finite numbers
  become null.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import math
import os
import shutil
import stat
import tempfile
from pathlib import Path

import numpy as np

from qrm_toolchain.formats import validation as V
from qrm_toolchain.formats.files import (  # noqa: F401 -- the one writer, re-exported
    atomic_file,
    atomic_path,
    fsync_dir,
    open_regular,
    sha256_file,
    write_bytes,
    write_text,
    write_tree,
)
from qrm_toolchain.formats.files import unlink_quiet as _unlink

MANIFEST_SUFFIX = ".manifest.json"
LOCK_NAME = ".qrm-output.lock"


class OutputError(ValueError):
    """An output path that is not a plain file name under the output directory."""


def output_path(out, name, suffix: str = "", field: str = "name") -> Path:
    """out / (name + suffix), for a name that is a FILE_NAME; the result is inside out
    whatever the name (no separator, no '..', no absolute path, no NUL)."""
    if not isinstance(name, str) or not V.FILE_NAME.fullmatch(name):
        raise OutputError(f"{field} = {V.show(name)}: {V.FILE_NAME_RULE}")
    out = Path(out)
    path = out / f"{name}{suffix}"
    if path.parent != out or os.sep in name:  # the pattern excludes it; checked anyway
        raise OutputError(f"{field} = {V.show(name)}: resolves outside {str(out)!r}")
    return path


def check_output_dir(out, field: str = "--out", create: bool = True) -> Path:
    """out as an output directory, or OutputError in the one wording every command uses
    (``--out = 'x': output directory is not writable (<why>)``, why: a file is there, a
    parent is a file, or the system's reason).  create: make it and prove it writable
    with a probe file (nothing else is written); else check only what exists, so that a
    refused command leaves no directory behind."""
    out = Path(out)
    try:
        if create:
            out.mkdir(parents=True, exist_ok=True)
            write_bytes(out / f".write-probe-{os.getpid()}", b"").unlink()
        else:
            _probe_existing(out)
    except OSError as e:
        raise OutputError(f"{field} = {V.show(str(out))}: output directory is not writable ({_why(out, e)})") from None
    return out


def check_output_file(out, field: str = "--out") -> Path:
    """out as a file to write whose directory may be made (export-mjcf, animate): that
    directory checked as check_output_dir(create=False) would, refused in its wording,
    naming the file."""
    out = Path(out)
    try:
        _probe_existing(out.parent)
    except OSError as e:
        raise OutputError(f"{field} = {V.show(str(out))}: output directory is not writable ({_why(out, e)})") from None
    return out


def _probe_existing(out: Path) -> None:
    """The nearest existing path of out, checked as check_output_dir's create would find it."""
    p = out
    while not os.path.lexists(p) and p != p.parent:
        p = p.parent
    if not p.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(p))
    if not os.access(p if str(p) else ".", os.W_OK | os.X_OK):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(p))


def _why(out: Path, e: OSError) -> str:
    """A refused output directory's reason: the file in the way, by name, else strerror."""
    for p in (out, *out.parents):
        if os.path.lexists(p) and not p.is_dir():
            what = "a file" if p.is_file() else "not a directory"
            return f"it is {what}" if p == out else f"{str(p)!r} is {what}"
    return e.strerror or str(e)


def json_safe(o):
    """o with numpy scalars/arrays as Python values and every non-finite float as None."""
    if isinstance(o, dict):
        return {str(k): json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    if isinstance(o, np.ndarray):
        return json_safe(o.tolist())
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (int, np.integer)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        v = float(o)
        return v if math.isfinite(v) else None
    return o


def dumps_json(obj, indent=2) -> str:
    """Strict JSON (allow_nan=False) of json_safe(obj), newline-terminated."""
    return json.dumps(json_safe(obj), indent=indent, allow_nan=False) + "\n"


def write_json(path, obj) -> Path:
    return write_text(path, dumps_json(obj))


@contextlib.contextmanager
def locked(lock_path):
    """An exclusive fcntl lock held for the block (blocks until it is free)."""
    lock_path = Path(lock_path)
    fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


def file_record(path) -> dict:
    return {"size": os.stat(path).st_size, "sha256": sha256_file(path)}


def verify_manifest(manifest: Path, base: Path | None = None, skip=lambda rel: False) -> str:
    """'' if every member of a manifest (but those skip(rel) names) has its recorded size
    and sha256, else the first problem (one line).  Every member, skipped or not, must be
    a plain name inside base and a regular file (or absent, if skipped): data never names
    what is opened -- not /dev/zero, '../..', a FIFO or a link out."""
    base = manifest.parent if base is None else base
    try:
        files = _manifest_files(manifest)
    except OSError as e:
        return f"{manifest.name} is unreadable ({getattr(e, 'strerror', None) or e})"
    except (ValueError, KeyError, TypeError, AssertionError, RecursionError):
        return f"{manifest.name} is unreadable"
    for rel in files:
        if not _inside(rel):
            return f"member {V.show(rel)} is not a plain name inside {str(base)!r}"
    for rel, rec in files.items():
        if skip(rel):
            with contextlib.suppress(FileNotFoundError):
                if not stat.S_ISREG(os.lstat(base / rel).st_mode):
                    return f"member {rel!r} is not a regular file"
            continue
        try:
            size, digest = _size_and_sha256(base / rel, rec["size"])
            if size != rec["size"]:
                return f"{rel} has {size} bytes, the manifest says {rec['size']}"
            if digest != rec["sha256"]:
                return f"{rel} differs from its manifest entry (sha256)"
        except FileNotFoundError:
            return f"{rel} is missing"
        except OSError as e:
            if e.errno in (errno.EINVAL, errno.ELOOP):
                return f"member {rel!r} is not a regular file ({e.strerror})"
            return f"{rel}: cannot verify ({e.strerror or e})"
        except (KeyError, TypeError) as e:
            return f"{rel}: cannot verify ({e})"
    return ""


def _manifest_files(manifest: Path) -> dict:
    """The members of a manifest, read as a regular file of bounded size."""
    with open_regular(manifest, V.MAX_INPUT_BYTES, "manifest", follow=False) as f:
        files = json.loads(f.read().decode("utf-8"))["files"]
    assert isinstance(files, dict)
    return files


def _size_and_sha256(path: Path, expected) -> tuple[int, str]:
    """(size, sha256) of a regular file (no FIFO, device or final link), from one
    descriptor; a file larger than the manifest says is not hashed."""
    with open_regular(path, what="member", follow=False) as f:
        size = os.fstat(f.fileno()).st_size
        if not isinstance(expected, int) or size != expected:
            return size, ""
        h = hashlib.sha256()
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
        return size, h.hexdigest()


class Unit:
    """The files of one result, written together.

        with Unit(out, "point-stabilization") as u:
            with atomic_file(u.stage("point-stabilization.npz")) as f: ...
        u.paths   # the final paths

    Files are staged in out/.stage-<name>-XXXX/ (fsync'ed as they are written); on a
    clean exit they are moved into place under out's lock, the old manifest removed
    first and out/<name>.manifest.json (size + sha256 of each member) written last.  On
    any exception the staging directory is removed and out is left as it was.
    keep_others=False (a new result): members of the previous manifest that this unit
    does not write (e.g. its figures, now that a run is saved without them) are removed,
    so that nothing stale is left beside the new result; True (re-plotted figures): they
    stay, with their manifest entries."""

    def __init__(self, out, name: str, field: str = "name", keep_others: bool = False):
        self.out = Path(out)
        self.keep_others = keep_others  # True: members of the old manifest not restaged stay
        self.name = name
        self.manifest = output_path(self.out, name, MANIFEST_SUFFIX, field)
        self.members: list[str] = []
        self.paths: list[Path] = []
        self.dir: Path | None = None

    def __enter__(self):
        self.out.mkdir(parents=True, exist_ok=True)
        self.dir = Path(tempfile.mkdtemp(dir=self.out, prefix=f".stage-{self.name}-"))
        return self

    def stage(self, rel: str) -> Path:
        """The staging path of a member, rel relative to out (e.g. 'figures/x.png')."""
        p = self.dir / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        if rel not in self.members:
            self.members.append(rel)
        return p

    def stage_dir(self, rel: str) -> Path:
        """A staging sub-directory (its files are members once ``add``ed)."""
        p = self.dir / rel
        p.mkdir(parents=True, exist_ok=True)
        return p

    def add(self, rel: str) -> None:
        """A member written into the staging directory by someone else (e.g. a plotter)."""
        if not (self.dir / rel).is_file():
            raise FileNotFoundError(f"{rel}: not staged")
        if rel not in self.members:
            self.members.append(rel)

    def __exit__(self, exc_type, exc, tb):
        try:
            if exc_type is None:
                self._commit()
        finally:
            shutil.rmtree(self.dir, ignore_errors=True)
        return False

    def _commit(self):
        records = {rel: file_record(self.dir / rel) for rel in self.members}
        old = {}
        with locked(self.out / LOCK_NAME):
            try:
                old = _manifest_files(self.manifest)
            except (OSError, ValueError, AttributeError, RecursionError):
                old = {}
            _unlink(self.manifest)  # a crash from here on leaves no manifest: incomplete
            fsync_dir(self.out)
            dirs = set()
            for rel in self.members:
                dst = self.out / rel
                dst.parent.mkdir(parents=True, exist_ok=True)
                os.replace(self.dir / rel, dst)
                dirs.add(dst.parent)
                self.paths.append(dst)
            for d in dirs:
                fsync_dir(d)
            kept = {}
            for rel, rec in old.items():
                if rel in records or not _inside(rel):
                    continue
                if self.keep_others:
                    if (self.out / rel).exists():
                        kept[rel] = rec
                else:
                    _unlink(self.out / rel)
            write_json(self.manifest, {"name": self.name, "files": {**kept, **records}})


def _inside(rel) -> bool:
    """A manifest member: a relative path of FILE_NAME components (never '..')."""
    parts = str(rel).split("/") if isinstance(rel, str) else []
    return bool(parts) and all(V.FILE_NAME.fullmatch(p) for p in parts)
