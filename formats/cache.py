"""A user cache of built things, trusted only when it is the user's own and verified
before anything is loaded from it: the one machinery of the runtime's compile cache
(runtime.model.cache: the model library, closed loops) and of the derivation's cache of
generated sets (derive.on_demand).

Root: $QRM_CACHE_DIR or $XDG_CACHE_HOME/qrm-toolchain or ~/.cache/qrm-toolchain
(``cache_root``).  Every entry goes through ``entry``: verified against its manifest
(size + sha256 of each member, ``verify``) before it is used; a missing, truncated,
empty or garbage file (or manifest) makes it rebuild; a build happens in a temporary
directory (files fsync'ed, manifest last) renamed into place, under an fcntl lock on the
entry's name, so concurrent builders build once and the others wait for it.

The manifest proves integrity, not authorship, so the cache is trusted only as ssh and
ccache trust theirs (issue 20): the cache root and every directory from it down to an
entry, the entry and every file in it, must be owned by the current (effective) user --
root included: root refuses another uid's entry too -- and not writable by group or
others, and nothing on the way may be a symbolic link (checked with lstat; files are
opened O_NOFOLLOW); the directories above the root, if writable by group or others,
must be sticky (/tmp).  Anything else is refused with one
line on stderr naming the path, its owner and mode and what is required, and the build
happens instead in a private directory of this process (mkdtemp, 0700, removed at exit)
-- pip's choice for a cache it does not own; nothing is ever loaded from the refused
place.  Directories are created 0700, files 0600 (0700 if executable: the .so).
Manifest members are relative paths of plain names (formats.validation.FILE_NAME, or one
hidden: no '..', no absolute path) read only as regular files of bounded size (lstat + S_ISREG), so
a manifest naming /dev/zero or ../../dev/zero is a damaged entry, rebuilt, never a hang.
$QRM_CACHE_DIR, if relative, is taken relative to the current directory (made absolute
when read); a relative $XDG_CACHE_HOME is ignored (the XDG spec), i.e. ~/.cache is used.
"""

from __future__ import annotations

import atexit
import errno
import hashlib
import json
import os
import re
import shutil
import stat
import sys
import tempfile
from pathlib import Path

from qrm_toolchain.formats import outputs
from qrm_toolchain.formats.files import open_regular
from qrm_toolchain.formats.validation import FILE_NAME

KEY_CHARS = 24  # hex digits of a content hash in a cache entry's name
MANIFEST = "manifest.json"
MAX_MANIFEST_BYTES = 1 << 20  # a manifest larger than this is damaged
MAX_MEMBER_BYTES = 1 << 30  # a member larger than this is damaged
# a member's path component: a plain name (formats.validation.FILE_NAME), optionally hidden
# ('.qrm-manifest.json' of a generated set); never '.', '..', empty or with a separator
MEMBER_PART = re.compile(r"\.?" + FILE_NAME.pattern)
REQUIRED = "required: owned by you (uid {uid}), not writable by group or others, no symbolic link"


def cache_root() -> Path:
    """The configured cache directory, absolute: $QRM_CACHE_DIR (a relative one is taken
    relative to the current directory), else $XDG_CACHE_HOME/qrm-toolchain if that is
    absolute (the XDG spec: a relative value is ignored), else ~/.cache/qrm-toolchain."""
    env = os.environ.get("QRM_CACHE_DIR")
    if env:
        return Path(os.path.abspath(env))
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache"
    return Path(os.path.abspath(base)) / "qrm-toolchain"


# --------------------------------------------------------------------------- trust
def _mode(st) -> str:
    return f"{stat.S_IMODE(st.st_mode):04o}"


def _untrusted(path: Path, st, kind: str = "") -> str:
    """'' if st (an lstat of path) is a directory/regular file of ours not writable by
    group/others; else why not (one line, without the requirement)."""
    uid = os.geteuid()
    if stat.S_ISLNK(st.st_mode):
        return f"{path} is a symbolic link"
    want = stat.S_ISDIR if kind == "dir" else stat.S_ISREG if kind == "file" else None
    if want is not None and not want(st.st_mode):
        return f"{path} is not a {'directory' if kind == 'dir' else 'regular file'}"
    if not (stat.S_ISDIR(st.st_mode) or stat.S_ISREG(st.st_mode)):
        return f"{path} is neither a directory nor a regular file"
    if st.st_uid != uid:
        return f"{path} is owned by uid {st.st_uid} (mode {_mode(st)})"
    if st.st_mode & 0o022:
        who = " and ".join(w for w, bit in (("group", 0o020), ("others", 0o002)) if st.st_mode & bit)
        return f"{path} is writable by {who} (mode {_mode(st)})"
    return ""


def _ancestors_untrusted(path: Path) -> str:
    """The directories above the cache root: none may be writable by group or others
    without the sticky bit (anyone could then rename the cache away and put theirs in its
    place; /tmp's sticky bit forbids it).  Their owner is not checked: a home directory
    owned by another account (a CI container's root under a mounted $HOME) is the
    administrator's arrangement, as ccache assumes; the cache root and everything below
    it must be the user's own."""
    for d in reversed(path.parents):
        try:
            st = os.stat(d)  # above the root a symlink (/var/run) is resolved
        except FileNotFoundError:
            return ""  # created below, by us
        except OSError as e:
            return f"{d}: cannot check ({e.strerror})"
        if st.st_mode & 0o022 and not st.st_mode & stat.S_ISVTX:
            return f"{d} (above the cache) is writable by group or others without the sticky bit (mode {_mode(st)})"
    return ""


def _private_dirs(top: Path, below: Path | None = None) -> str:
    """'' once top (and below, a directory under it) and every directory between them
    exist as trusted directories (missing ones are created 0700); else the first refusal."""
    chain = [top] if below is None else [top, *[top / part for part in _parts(below.relative_to(top))]]
    for d in chain:
        try:
            st = os.lstat(d)
        except FileNotFoundError:
            try:
                os.mkdir(d, 0o700)
            except FileExistsError:
                pass
            except OSError as e:
                return f"{d}: cannot create ({e.strerror})"
            try:
                st = os.lstat(d)
            except OSError as e:
                return f"{d}: cannot check ({e.strerror})"
        except OSError as e:
            return f"{d}: cannot check ({e.strerror})"
        why = _untrusted(d, st, "dir")
        if why:
            return why
    return ""


def _parts(rel: Path):
    acc = Path()
    for part in rel.parts:
        acc = acc / part
        yield acc


def _entry_untrusted(entry_dir: Path) -> str:
    """'' if entry_dir and everything in it (walked without following links) is ours,
    directories and regular files only, none writable by group/others."""
    try:
        why = _untrusted(entry_dir, os.lstat(entry_dir), "dir")
    except OSError as e:
        return f"{entry_dir}: cannot check ({e.strerror})"
    if why:
        return why
    stack = [entry_dir]
    while stack:
        d = stack.pop()
        try:
            with os.scandir(d) as it:
                items = list(it)
        except OSError as e:
            return f"{d}: cannot list ({e.strerror})"
        for item in items:
            try:
                st = item.stat(follow_symlinks=False)
            except OSError as e:
                return f"{item.path}: cannot check ({e.strerror})"
            why = _untrusted(Path(item.path), st)
            if why:
                return why
            if stat.S_ISDIR(st.st_mode):
                stack.append(Path(item.path))
    return ""


_PRIVATE: list[Path] = []
_WARNED: set[str] = set()


def _private_root() -> Path:
    """This process's private cache (mkdtemp: 0700, ours; removed at exit)."""
    if not _PRIVATE:
        d = Path(tempfile.mkdtemp(prefix="qrm-cache-"))
        atexit.register(shutil.rmtree, d, True)
        _PRIVATE.append(d)
    return _PRIVATE[0]


def _refuse(why: str) -> Path:
    """One line on stderr (once per refusal), then the private cache to build in."""
    private = _private_root()
    line = (
        f"qrm: warning: compile cache: {why}: refused ({REQUIRED.format(uid=os.geteuid())}); "
        f"building in a private directory {private} instead"
    )
    if line not in _WARNED:
        _WARNED.add(line)
        print(line, file=sys.stderr, flush=True)
    return private


def trusted_root() -> Path:
    """cache_root() if it (created 0700 if missing), and the directories above it, can be
    trusted; else (one line on stderr) this process's private cache.  The root itself is
    resolved (a symlinked $QRM_CACHE_DIR or ~/.cache is the user's choice); no link below
    it is ever followed."""
    root = Path(os.path.realpath(cache_root()))
    why = _ancestors_untrusted(root)
    if not why:
        for d in [*reversed(root.parents)][1:]:  # missing parents: created 0700
            if not d.exists():
                try:
                    os.mkdir(d, 0o700)
                except FileExistsError:
                    pass
                except OSError as e:
                    why = f"{d}: cannot create ({e.strerror})"
                    break
        why = why or _private_dirs(root)
    return _refuse(why) if why else root


# --------------------------------------------------------------------------- entries
def _read_regular(path: Path, limit: int) -> bytes:
    """The bytes of path, a regular file (never a link, FIFO or device) of at most limit
    bytes; OSError/ValueError otherwise."""
    with _open_member(path) as f:
        size = os.fstat(f.fileno()).st_size
        if size > limit:
            raise ValueError(f"has {size} bytes (more than {limit})")
        data = f.read(limit + 1)
    if len(data) > limit:
        raise ValueError(f"has more than {limit} bytes")
    return data


def _open_member(path: Path):
    """formats.files.open_regular without following a link; not regular -> ValueError."""
    try:
        return open_regular(path, what="file", follow=False)
    except OSError as e:
        if e.errno == errno.EINVAL:
            raise ValueError("is not a regular file") from None
        raise


def _member_path(entry_dir: Path, rel) -> Path | None:
    """entry_dir / rel for a member named by a relative path of plain names (each
    formats.validation.FILE_NAME: no separator, no '..', not absolute); else None."""
    if not isinstance(rel, str) or not rel:
        return None
    parts = rel.split("/")
    if not all(MEMBER_PART.fullmatch(part) for part in parts):
        return None
    return entry_dir.joinpath(*parts)


def _sha256_regular(path: Path, size: int) -> str:
    """sha256 of at most size + 1 bytes of a regular file (a longer one does not match)."""
    h = hashlib.sha256()
    with _open_member(path) as f:
        left = size + 1
        while left > 0:
            block = f.read(min(left, 1 << 20))
            if not block:
                break
            h.update(block)
            left -= len(block)
    return h.hexdigest()


def verify(entry_dir: Path, files=()) -> str:
    """'' if entry_dir's manifest lists every name in files and each listed member -- a
    relative path of plain names, a regular file (lstat) of bounded size -- has its size
    and sha256; else the first problem (one line)."""
    entry_dir = Path(entry_dir)
    name = entry_dir.name
    try:
        raw = _read_regular(entry_dir / MANIFEST, MAX_MANIFEST_BYTES)
    except FileNotFoundError:
        return f"{name}: no {MANIFEST}"
    except (OSError, ValueError) as e:
        return f"{name}: {MANIFEST} {getattr(e, 'strerror', None) or e}"
    try:
        listed = json.loads(raw.decode("utf-8"))["files"]
        assert isinstance(listed, dict)
    except (ValueError, KeyError, TypeError, AssertionError, RecursionError):
        return f"{name}: {MANIFEST} is unreadable"
    for f in files:
        if f not in listed:
            return f"{name}: {f} is not in {MANIFEST}"
    for rel, rec in listed.items():
        path = _member_path(entry_dir, rel)
        if path is None:
            return f"{name}: {MANIFEST} member {rel!r} is not a plain name inside the entry"
        try:
            size, digest = rec["size"], rec["sha256"]
            if isinstance(size, bool) or not isinstance(size, int) or not 0 <= size <= MAX_MEMBER_BYTES:
                return f"{name}: {rel}: bad size {size!r} in {MANIFEST}"
            st = os.lstat(path)
            if not stat.S_ISREG(st.st_mode):
                return f"{name}: {rel} is not a regular file"
            if st.st_size != size:
                return f"{name}: {rel} has {st.st_size} bytes, the manifest says {size}"
            if _sha256_regular(path, size) != digest:
                return f"{name}: {rel} differs from its manifest entry (sha256)"
        except FileNotFoundError:
            return f"{name}: {rel} is missing"
        except (OSError, KeyError, TypeError, ValueError) as e:
            return f"{name}: {rel}: cannot verify ({getattr(e, 'strerror', None) or e})"
    return ""


def _discard(path: Path) -> None:
    """Move a bad entry out of the way (atomically), then delete it."""
    if not os.path.lexists(path):
        return
    trash = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".trash-{path.name}-"))
    os.replace(path, trash / "entry")
    shutil.rmtree(trash, ignore_errors=True)


def _lock_down(tmp: Path) -> dict:
    """Directories 0700, files 0600 (0700 if executable), each fsync'ed; their records."""
    records = {}
    for p in sorted(tmp.rglob("*")):
        st = os.lstat(p)
        if stat.S_ISDIR(st.st_mode):
            os.chmod(p, 0o700)
        elif stat.S_ISREG(st.st_mode):
            os.chmod(p, 0o700 if st.st_mode & 0o100 else 0o600)
            fd = os.open(p, os.O_RDONLY | os.O_NOFOLLOW)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
            records[p.relative_to(tmp).as_posix()] = outputs.file_record(p)
        else:
            raise RuntimeError(f"cache build wrote {p}, neither a file nor a directory")
    return records


def _usable(final: Path, files) -> str:
    """'' if final is a trusted and verified entry; else why not, prefixed 'untrusted: '
    when it is a trust refusal (the entry is then never touched)."""
    if not os.path.lexists(final):
        return f"{final.name}: missing"
    why = _entry_untrusted(final)
    if why:
        return "untrusted: " + why
    return verify(final, files)


def entry(rel, make, files=(), info=None) -> Path:
    """The cache entry trusted_root() / rel, a trusted directory verified by its manifest;
    else make(tmp) fills a fresh private temporary directory next to it, which gets a
    manifest (size + sha256 of every file, plus ``info``) and is renamed into place.
    Under an fcntl lock on its name: concurrent callers build once; a corrupt entry is
    discarded and rebuilt; an untrusted one (or an untrusted directory above it) is
    refused in one line and the entry is built in this process's private cache."""
    rel = Path(rel)
    if rel.is_absolute() or not all(FILE_NAME.fullmatch(part) for part in rel.parts):
        raise ValueError(f"cache entry {str(rel)!r}: must be a relative path of plain names")
    final = _trusted_place(rel)
    state = _usable(final, files)
    if not state:
        return final
    if state.startswith("untrusted: "):
        root = _refuse(state.removeprefix("untrusted: "))
        final = root / rel
        _private_dirs(root, final.parent)
    with outputs.locked(final.parent / f".{final.name}.lock"):
        state = _usable(final, files)
        if not state:  # another process built it meanwhile
            return final
        if state.startswith("untrusted: "):
            raise RuntimeError(f"private cache entry {final}: {state}")
        _build(final, make, info)
    why = _usable(final, files)
    if why:
        raise RuntimeError(f"cache entry {final} does not verify after its build: {why}")
    return final


def _trusted_place(rel: Path) -> Path:
    """Where entry rel lives: under trusted_root(), its parent directories trusted (created
    0700 if missing); else (one line on stderr) under this process's private cache."""
    root = trusted_root()
    why = _private_dirs(root, (root / rel).parent)
    if why:
        root = _refuse(why)
        why = _private_dirs(root, (root / rel).parent)
        if why:
            raise RuntimeError(f"private cache {root}: {why}")
    return root / rel


def _build(final: Path, make, info) -> None:
    """make(tmp) in a private temporary directory beside final, locked down, given its
    manifest (written last) and renamed into place over whatever was there."""
    tmp = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".build-{final.name}-"))
    try:
        make(tmp)
        records = _lock_down(tmp)
        outputs.write_json(tmp / MANIFEST, {"files": records, **(info or {})})
        os.chmod(tmp / MANIFEST, 0o600)
        os.chmod(tmp, 0o700)
        outputs.fsync_dir(tmp)
        _discard(final)
        os.replace(tmp, final)
        outputs.fsync_dir(final.parent)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def newest_entry(sub: str, prefix: str, files) -> Path | None:
    """The newest trusted, verified entry trusted_root() / sub / <prefix>-* (any key after
    the prefix: a compiled entry of the same sources by any compiler), or None."""
    root = trusted_root()
    parent = root / sub if sub else root
    cands = []
    if not (_private_dirs(root, parent) if sub else "") and parent.is_dir():
        for c in parent.glob(f"{prefix}-*"):
            try:
                cands.append((os.lstat(c).st_mtime, c))
            except OSError:
                pass
    for _, c in sorted(cands, reverse=True):
        state = _usable(c, files)
        if not state:
            return c
        if state.startswith("untrusted: "):
            _refuse(state.removeprefix("untrusted: "))
    return None
