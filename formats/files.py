"""The one writer of the tree: files and directories as units (stdlib only).

Every file the toolchain writes goes through here (formats/outputs.py re-exports it, derive/
imports it directly), so there is one rule for all of them -- the rule of git's lock
files and SQLite's journal:

* ``atomic_file(path)`` / ``write_bytes`` / ``write_text``: the content goes to a *unique*
  temporary in the target's directory, created with O_CREAT|O_EXCL (``tempfile.mkstemp``:
  a symlink or file planted at any name is never followed or reused), flushed and
  fsync'ed, renamed onto ``path`` (``os.replace``), and the directory fsync'ed.  On any
  error -- a full disk, KeyboardInterrupt, an exception of the caller -- the temporary is
  removed and ``path`` keeps its old content (or stays absent).
* ``atomic_path(path)``: the same for a writer that needs a path, not a file object
  (ffmpeg): a unique empty temporary is created and yielded.
* ``write_tree(out, files, tool)``: a *set* of files (a generated set, an exported
  controller) written as one unit.  The complete new directory is built in a private
  sibling ``.<name>.qrm-stage-XXXX/``: the new members are written there; every other entry
  of the old ``out`` (the user's own files, a lemmas.json) is hard-linked (else copied)
  into it unchanged.  Then the stage and ``out`` are exchanged in one step
  (renameat2(RENAME_EXCHANGE) on Linux; elsewhere two renames, rolled back on failure) and
  the old tree removed.  A full disk or an interrupt before the exchange leaves ``out``
  exactly as it was; after it, ``out`` is the whole new set.  ``out/.qrm-manifest.json``
  lists the members with their sha256; a member of the old manifest that the new set no
  longer has is removed only if it still holds what the tool wrote (a file the user edited,
  or any file not in the manifest, is kept) -- the rule of ``git clean`` without ``-x``.
  A directory that cannot be swapped (its parent is not writable, it is a mount point, or
  it is the working directory) is written in place instead: every member staged inside it
  first (a full disk still leaves it as it was), then renamed in one by one with each
  move undone on an error, the manifest last.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import hashlib
import json
import os
import shutil
import stat
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path, PurePosixPath
from typing import BinaryIO

MANIFEST = ".qrm-manifest.json"
STAGE_MARK = ".qrm-stage-"
# A path as the os functions take it (typeshed's StrPath).
StrPath = str | os.PathLike[str]


def fsync_dir(directory: StrPath) -> None:
    """fsync a directory (its entries are durable); a file system that cannot is ignored."""
    try:
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def unlink_quiet(path: StrPath) -> None:
    try:
        os.unlink(path)
    except FileNotFoundError:
        pass


def umask_mode() -> int:
    """0o666 less the process's umask: the mode ``open()`` would give a new file."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def _parent(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


@contextlib.contextmanager
def atomic_file(path: StrPath, mode: int | None = 0o644) -> Iterator[BinaryIO]:
    """Yield a binary file object on a unique temporary next to ``path``; on success it is
    fsync'ed, given ``mode`` (None: as ``open()`` would, 0o666 less the umask) and renamed
    onto ``path``; on any exception it is removed."""
    with _temporary(path, umask_mode() if mode is None else mode, ".tmp") as (fd, _):
        with os.fdopen(fd, "wb") as f:  # the descriptor mkstemp made: no reopen by name
            yield f
            f.flush()
            os.fsync(f.fileno())


@contextlib.contextmanager
def atomic_path(path: StrPath, mode: int = 0o644) -> Iterator[Path]:
    """Yield the Path of a unique empty temporary next to ``path`` (for a writer that opens
    a path itself); on success it is fsync'ed and renamed onto ``path``, on any exception
    removed."""
    with _temporary(path, mode, Path(path).suffix + ".tmp") as (fd, tmp):
        os.close(fd)
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())


@contextlib.contextmanager
def _temporary(path: StrPath, mode: int, suffix: str) -> Iterator[tuple[int, Path]]:
    """The one rule: a temporary created O_EXCL (mkstemp) in the target's directory, yielded
    as (its descriptor, which the body owns, its path), given mode and renamed onto path
    when the body succeeds, removed on any exception; then the directory fsync'ed."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=_parent(path), prefix=f".{path.name}.", suffix=suffix)
    try:
        yield fd, Path(tmp)
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        unlink_quiet(tmp)
        raise
    fsync_dir(_parent(path))


def write_bytes(path: StrPath, data: bytes, mode: int | None = 0o644) -> Path:
    with atomic_file(path, mode) as f:
        f.write(data)
    return Path(path)


def write_text(path: StrPath, text: str, mode: int | None = 0o644) -> Path:
    """Text as UTF-8 with the newlines as given (no platform translation)."""
    return write_bytes(path, text.encode("utf-8"), mode)


def open_regular(path: StrPath, limit: int | None = None, what: str = "file", follow: bool = True) -> BinaryIO:
    """A binary file object on path, if path is a regular file (of at most limit bytes):
    opened O_NONBLOCK (a FIFO named by data never blocks the open), without following a
    final symlink unless ``follow``, and checked on the open descriptor (fstat: no race
    with a swap); else OSError naming what it is.  The one reader of files named by data
    (manifest members, a run's model file, a cache entry's members)."""
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    if not follow:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags)
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise OSError(errno.ELOOP, f"a symbolic link, not a regular {what}") from None
        raise
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = (
                "a FIFO"
                if stat.S_ISFIFO(st.st_mode)
                else "a device"
                if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
                else "a directory"
                if stat.S_ISDIR(st.st_mode)
                else "a socket"
                if stat.S_ISSOCK(st.st_mode)
                else "not a regular file"
            )
            raise OSError(errno.EINVAL, f"{kind}, not a regular {what}")
        if limit is not None and st.st_size > limit:
            raise OSError(errno.EFBIG, f"{st.st_size} bytes, more than {limit}: not a {what}")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: StrPath) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# --------------------------------------------------------------------------- sets of files
def plain_member(rel: object) -> bool:
    """A member name: a relative POSIX path of ordinary components (no '..', no '.', not
    absolute, no NUL, no backslash), and not the manifest or a stage."""
    if not isinstance(rel, str) or not rel or "\\" in rel or "\0" in rel or rel.startswith("/"):
        return False
    parts = PurePosixPath(rel).parts
    return (
        all(p not in ("", ".", "..") for p in parts)
        and "/".join(parts) == rel
        and rel != MANIFEST
        and STAGE_MARK not in rel
    )


def read_manifest(out: StrPath) -> dict[str, str]:
    """{member: sha256} of out's manifest; {} when there is none or it is unreadable (then
    nothing is known to be the tool's, and nothing is removed)."""
    try:
        with open_regular(Path(out) / MANIFEST, 1 << 22, "manifest", follow=False) as f:
            data = json.loads(f.read())
        files = data["files"]
        return {k: v for k, v in files.items() if plain_member(k) and isinstance(v, str)}
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError):
        return {}


def manifest_text(files: dict[str, bytes], tool: str) -> str:
    """The manifest of a set: deterministic (sorted, no time), so a checked-in set stays
    byte-identical."""
    return (
        json.dumps(
            {
                "written_by": tool,
                "note": "the files this tool wrote here; others are never removed",
                "files": {rel: sha256_bytes(files[rel]) for rel in sorted(files)},
            },
            indent=2,
            sort_keys=False,
        )
        + "\n"
    )


def _renameat2_exchange(a: Path, b: Path) -> bool:
    """Atomically exchange two paths (Linux renameat2 RENAME_EXCHANGE); False if unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    AT_FDCWD, RENAME_EXCHANGE = -100, 2
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(AT_FDCWD, os.fsencode(a), AT_FDCWD, os.fsencode(b), RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, getattr(errno, "EOPNOTSUPP", errno.ENOTSUP)):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _exchange(stage: Path, out: Path) -> Path | None:
    """Put stage at out; return where the old out now is (None if there was none)."""
    if not os.path.lexists(out):
        os.rename(stage, out)  # fails if another writer created it meanwhile
        return None
    if _renameat2_exchange(stage, out):
        return stage  # the old tree now has the stage's name
    old = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}{STAGE_MARK}old-"))
    os.rmdir(old)
    os.rename(out, old)
    try:
        os.rename(stage, out)
    except BaseException:
        os.rename(old, out)
        raise
    return old


def _copy_entry(src: Path, dst: Path) -> None:
    """An entry of the old tree into the stage, unchanged: a link of the same inode, or a copy."""
    st = os.lstat(src)
    if stat.S_ISDIR(st.st_mode):
        os.mkdir(dst, stat.S_IMODE(st.st_mode) | 0o700)
        for child in sorted(os.listdir(src)):
            _copy_entry(src / child, dst / child)
        os.chmod(dst, stat.S_IMODE(st.st_mode))
    elif stat.S_ISLNK(st.st_mode):
        os.symlink(os.readlink(src), dst)
    elif stat.S_ISREG(st.st_mode):
        try:
            os.link(src, dst, follow_symlinks=False)
        except OSError:
            shutil.copy2(src, dst, follow_symlinks=False)
    else:
        raise OSError(errno.EPERM, "a special file (FIFO, socket, device) cannot be carried over", str(src))


def _same_content(path: Path, digest: str) -> bool:
    try:
        return os.path.isfile(path) and not os.path.islink(path) and sha256_file(path) == digest
    except OSError:
        return False


def write_tree(
    out: StrPath, files: dict[str, bytes | str], tool: str, keep: Iterable[str] | None = None
) -> dict[str, list[str]]:
    """Write ``files`` ({member: content}) into directory ``out`` as one unit (module
    docstring).  keep: members whose file in the old out is already what ``files`` holds
    and is carried over (same inode, mtime kept) instead of rewritten.  Returns
    {"written": [...], "removed": [...], "kept": [...]}: the members, the stale members
    removed, and the stale members kept because they were edited."""
    out = Path(os.path.realpath(Path(out)))  # a symlinked --out: the directory it names
    data = {rel: (c.encode("utf-8") if isinstance(c, str) else bytes(c)) for rel, c in files.items()}
    for rel in data:
        if not plain_member(rel):
            raise ValueError(f"{rel!r}: a member of a set is a plain relative path")
    keep = set(keep or ())
    parent = out.parent
    if os.path.lexists(out) and not out.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "not a directory", str(out))
    if out.is_dir() and not _can_swap(out):
        return _write_in_place(out, data, tool, keep)
    parent.mkdir(parents=True, exist_ok=True)
    lock_fd = os.open(parent, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    try:
        fcntl.flock(lock_fd, fcntl.LOCK_EX)  # one unit writer per parent at a time
        old_manifest = read_manifest(out) if out.is_dir() else {}
        stage = Path(tempfile.mkdtemp(dir=parent, prefix=f".{out.name}{STAGE_MARK}"))
        old_tree = None
        try:
            removed, kept_stale, carried = [], [], set()
            if out.is_dir():
                os.chmod(stage, stat.S_IMODE(os.stat(out).st_mode))
                # Every entry of the old tree that is not a member of the new set, or is a
                # member to keep, goes over unchanged; stale members are dropped only if unedited.
                for dirpath, dirnames, filenames in os.walk(out):
                    base = Path(dirpath)
                    rel_dir = base.relative_to(out).as_posix()
                    rel_dir = "" if rel_dir == "." else rel_dir + "/"
                    (stage / rel_dir).mkdir(exist_ok=True)
                    os.chmod(stage / rel_dir, stat.S_IMODE(os.lstat(base).st_mode) | 0o700)
                    for d in list(dirnames):
                        if os.path.islink(base / d):
                            dirnames.remove(d)
                            filenames.append(d)
                    for name in filenames:
                        rel = rel_dir + name
                        if rel == MANIFEST:
                            continue
                        if rel in data and rel not in keep:
                            continue
                        if rel in old_manifest and rel not in data:
                            if _same_content(base / name, old_manifest[rel]):
                                removed.append(rel)
                                continue
                            kept_stale.append(rel)
                        _copy_entry(base / name, stage / rel)
                        if rel in data:
                            carried.add(rel)
            for rel, content in data.items():
                if rel in carried:
                    continue
                dst = stage / rel
                dst.parent.mkdir(parents=True, exist_ok=True)
                if dst.is_dir() and not dst.is_symlink():
                    raise IsADirectoryError(
                        errno.EISDIR, "a member's name is a directory in the output", str(out / rel)
                    )
                if os.path.lexists(dst):
                    os.unlink(dst)
                write_bytes(dst, content)
            write_text(stage / MANIFEST, manifest_text(data, tool))
            for dirpath, _, _ in os.walk(stage):
                fsync_dir(dirpath)
            old_tree = _exchange(stage, out)
            fsync_dir(parent)
        finally:
            # Before the exchange: the stage (the new set, incomplete or not); after: the old tree.
            shutil.rmtree(old_tree if old_tree is not None else stage, ignore_errors=True)
            if os.path.isdir(stage) and stage != old_tree:
                shutil.rmtree(stage, ignore_errors=True)
    finally:
        os.close(lock_fd)
    return {"written": sorted(data), "removed": sorted(removed), "kept": sorted(kept_stale)}


def _can_swap(out: Path) -> bool:
    """Whether out (an existing directory) can be replaced by a sibling: its parent is
    writable, it is not a mount point, and it is not this process's working directory (or
    one of its ancestors: the shell would be left in the removed old tree)."""
    try:
        cwd = Path(os.getcwd()).resolve()
    except OSError:
        cwd = None
    return (
        os.access(out.parent, os.W_OK | os.X_OK)
        and not os.path.ismount(out)
        and not (cwd is not None and (cwd == out or out in cwd.parents))
    )


def _write_in_place(out: Path, data: dict[str, bytes], tool: str, keep: set[str]) -> dict[str, list[str]]:
    """write_tree for a directory that cannot be swapped (module docstring): every new
    member is written first into out/.qrm-stage-XXXX/ (a full disk stops here, out
    untouched); then each old member is moved aside into the stage and the new one renamed
    in, the manifest last; any error during that undoes the moves done (the rollback
    journal of SQLite, in memory).  Only a crash (SIGKILL, power) between two renames can
    leave a mix, and the manifest, written last, is then the old one."""
    old_manifest = read_manifest(out)
    lock_fd = os.open(out, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    stage = Path(tempfile.mkdtemp(dir=out, prefix=STAGE_MARK))
    try:
        fcntl.flock(lock_fd, fcntl.LOCK_EX)
        new, aside = stage / "new", stage / "old"
        todo = [rel for rel in sorted(data) if not (rel in keep and os.path.isfile(out / rel))]
        for rel in todo:
            if (out / rel).is_dir() and not (out / rel).is_symlink():
                raise IsADirectoryError(errno.EISDIR, "a member's name is a directory in the output", str(out / rel))
            (new / rel).parent.mkdir(parents=True, exist_ok=True)
            write_bytes(new / rel, data[rel])
        write_text(new / MANIFEST, manifest_text(data, tool))
        done: list[tuple[str, bool]] = []
        made: list[Path] = []
        try:
            for rel in [*todo, MANIFEST]:
                dst = out / rel
                for d in reversed([*dst.relative_to(out).parents][:-1]):
                    if not (out / d).is_dir():
                        (out / d).mkdir()
                        made.append(out / d)
                had = os.path.lexists(dst)
                if had:
                    (aside / rel).parent.mkdir(parents=True, exist_ok=True)
                    os.rename(dst, aside / rel)
                done.append((rel, had))
                os.rename(new / rel, dst)
        except BaseException:
            for rel, had in reversed(done):
                with contextlib.suppress(OSError):
                    if not os.path.lexists(new / rel):  # the new one was renamed in
                        unlink_quiet(out / rel)
                    if had:
                        os.rename(aside / rel, out / rel)
            for d in reversed(made):
                with contextlib.suppress(OSError):
                    os.rmdir(d)
            raise
        removed, kept_stale = [], []
        for rel, digest in old_manifest.items():
            if rel in data:
                continue
            if _same_content(out / rel, digest):
                unlink_quiet(out / rel)
                removed.append(rel)
            elif os.path.lexists(out / rel):
                kept_stale.append(rel)
        for dirpath, _, _ in os.walk(out):
            if STAGE_MARK not in dirpath:
                fsync_dir(dirpath)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        os.close(lock_fd)
    return {"written": sorted(data), "removed": sorted(removed), "kept": sorted(kept_stale)}
