"""Where the shipped data lives: one lookup for every package that reads it.

The data directories (generated/, templates/, models/, missions/, sweeps/, examples/) are
packages of ``qrm_toolchain`` (each has an ``__init__.py``), so ``importlib.resources``
finds them in an installed wheel (``site-packages/qrm_toolchain/models``) and in a
checkout installed in editable mode (``<repo>/models``) alike.  Paths are given as in the
checkout: ``data_path("models/paper.toml")``.  The package must be installed unzipped
(every wheel pip installs is): the C compiler and MuJoCo read these files by path.
"""
from __future__ import annotations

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
