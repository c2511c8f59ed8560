"""Where the shipped data lives: one lookup for every package that reads it.

The data directories (generated/, templates/, models/, missions/, sweeps/, examples/) are
packages of ``qrm_toolchain`` (each has an ``__init__.py``), so ``importlib.resources``
finds them in an installed wheel (``site-packages/qrm_toolchain/models``) and in a
checkout installed in editable mode (``<repo>/models``) alike.  Paths are given as in the
checkout: ``data_path("models/paper.toml")``.  The package must be installed unzipped
(every wheel pip installs is): the C compiler and MuJoCo read these files by path.
"""

from __future__ import annotations

import os
from functools import cache
from importlib.resources import files
from pathlib import Path, PurePosixPath

PACKAGE = "qrm_toolchain"
DATA_DIRS = ("generated", "templates", "models", "missions", "sweeps", "examples")


@cache
def data_dir(name: str) -> Path:
    """The directory of one data package (a real directory on disk)."""
    if name not in DATA_DIRS:
        raise ValueError(f"data directory {name!r}: must be one of {', '.join(DATA_DIRS)}")
    return Path(str(files(f"{PACKAGE}.{name}")))


def data_path(relative: str | PurePosixPath) -> Path:
    """A shipped file given by its checkout-relative path ('models/paper.toml')."""
    top, *rest = PurePosixPath(relative).parts
    return data_dir(top).joinpath(*rest)


def relative_data_path(path: Path) -> str | None:
    """The inverse of ``data_path``: 'models/paper.toml' for a shipped file, else None."""
    path = Path(path).resolve()
    for name in DATA_DIRS:
        try:
            return PurePosixPath(name, path.relative_to(data_dir(name).resolve())).as_posix()
        except ValueError:
            continue
    return None


# --------------------------------------------------------------------------- writing shipped data
class OutputRefused(ValueError):
    """A default output that would write into the installed package, or into a generated
    set that belongs to another model: the command asks for --out instead (status 2)."""


def installed_reason(directory: str | os.PathLike[str]) -> str | None:
    """Why ``directory`` (a shipped data directory) must not be written: it is inside an
    installed package (site-packages, dist-packages), not in a git checkout, or not
    writable; None in a writable checkout (the developer's ``make derive``)."""
    p = Path(directory).resolve()
    if any(part in ("site-packages", "dist-packages") for part in p.parts):
        return "it is part of the installed package"
    if not any((d / ".git").exists() for d in (p.parent, *p.parent.parents)):
        return "it is part of the installed package (not a git checkout)"
    if not os.access(p, os.W_OK):
        return "it is not writable"
    return None


def shipped_set_target(
    command: str,
    directory: str | os.PathLike[str],
    model_source: str | None,
    model_digest: str,
    what: str = "the generated set",
) -> Path:
    """The default output of ``command`` (no --out): the shipped ``directory`` (generated/),
    if writing it is allowed -- a checkout, and a model that is the one the set belongs
    to (its layout.json's model_file, or the same sha256) -- else OutputRefused naming --out."""
    directory = Path(directory)
    why = installed_reason(directory)
    if why:
        raise OutputRefused(f"{command} without --out: {directory} is not written ({why}); pass --out DIR for {what}")
    if model_source is None:
        return directory  # the default model: the set's own
    import json

    try:
        layout = json.loads((directory / "layout.json").read_text(encoding="utf-8"))
        owner, owner_digest = layout["model_file"], layout["model_sha256"]
    except (OSError, ValueError, KeyError, TypeError):
        return directory  # no set yet (a fresh checkout's first render)
    try:
        own = Path(model_source).resolve()
        theirs = (data_path(owner) if owner.split("/")[0] in DATA_DIRS else Path(owner)).resolve()
    except (OSError, ValueError, TypeError):
        own, theirs = None, None
    if own is not None and own == theirs or (model_digest and model_digest == owner_digest):
        return directory
    raise OutputRefused(
        f"{command} without --out: {directory} belongs to {owner}, not {model_source}; "
        f"pass --out DIR for {what} of another model"
    )


# --------------------------------------------------------------------------- shipped names
# The kinds of shipped data a command or an API takes by name, each a data directory of
# <name>.toml files, and what `qrm <kind>s` is called.
SHIPPED = {"model": "models", "mission": "missions", "sweep": "sweeps"}


def shipped_names(kind: str) -> list[str]:
    """The shipped names of a kind ('model', 'mission', 'sweep'), sorted: the stems of its
    data directory's .toml files."""
    return sorted(p.stem for p in data_dir(SHIPPED[kind]).glob("*.toml"))


def _exists_as_path(path: Path, kind: str) -> bool:
    """A path that is one (and so wins over a shipped name): a file, or, for a model, a
    generated directory (one holding layout.json).  A directory that merely shares a name
    (`qrm simulate point-stabilization --out point-stabilization`) does not shadow it."""
    try:
        return path.is_file() or (kind == "model" and (path / "layout.json").is_file())
    except (OSError, ValueError):  # a NUL in the name: no file
        return False


def is_path(value: str) -> bool:
    """Whether ``value`` is written as a path: it has a '/' (or the system's separator) or a
    '.toml' suffix.  Anything else is a shipped name ('six_joint', 'point-stabilization':
    a plain formats.validation.FILE_NAME without a suffix) unless a file of that name exists."""
    return any(sep and sep in value for sep in ("/", os.sep, os.altsep)) or value.endswith(".toml")


def shipped(
    kind: str,
    name_or_path: str | os.PathLike[str],
    *,
    base: str | os.PathLike[str] | None = None,
    field: str | None = None,
    error: type[Exception] = ValueError,
) -> Path:
    """The one rule by which every command and API takes a model, a mission or a sweep
    (kind: 'model', 'mission', 'sweep'): a shipped NAME or a PATH.

    An existing file (for a model, also a generated directory) wins; else a value written
    as a path (``is_path``: a '/' or a '.toml' suffix) is returned as given, relative to
    ``base`` when given (a mission's ``model =`` is read from the mission file's
    directory), for the caller's own reader to open or refuse; else it is a name: the
    shipped <data dir>/<name>.toml.  A name that is neither shipped nor anything on disk
    is ``error``, one line naming ``field`` (default: the kind) and listing the shipped
    names."""
    text = os.fspath(name_or_path)
    if not text or "\0" in text:
        raise error(f"{field or kind} = {text!r}: must be a shipped {kind}'s name or a path (non-empty, no NUL)")
    path = Path(text)
    if base is not None and not path.is_absolute():
        path = Path(base) / path
    if _exists_as_path(path, kind) or is_path(text):
        return path
    names = shipped_names(kind)
    if text in names:
        return data_dir(SHIPPED[kind]) / f"{text}.toml"
    if path.exists():  # not one (a directory without layout.json, ...): its reader says why
        return path
    where = f" in {base}" if base is not None else ""
    raise error(
        f"{field or kind} = {text!r}: unknown {kind}, and no such file{where} "
        f"(shipped: {', '.join(names)}; `qrm {SHIPPED[kind]}` lists them; a path has a '/' or a .toml suffix)"
    )
