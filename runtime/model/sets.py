"""Generated sets: the one resolver of a model argument to a generated directory, and the
set's layout (``layout.json``), read and checked against the compiled library it describes.

A generated set is a directory holding layout.json, c/ and casadi/ (``qrm derive generate
--out DIR``); the checked-in one is the package data ``generated/``.  The runtime only
ever receives generated sets: a model file that is not the checked-in set's is derived
by the *deriver* installed with ``set_deriver`` (the composition root, qrm_toolchain,
installs the derivation's; without one the error names the extra to install).  Imports
nothing heavy: the composition root imports this module when the package is imported.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import stat
from collections.abc import Callable
from functools import cache
from pathlib import Path

from qrm_toolchain.formats.files import open_regular
from qrm_toolchain.formats.resources import DATA_DIRS, data_dir, data_path, shipped
from qrm_toolchain.formats.validation import FILE_NAME

GENERATED = data_dir("generated")
MAX_LAYOUT_BYTES = 16 << 20  # a layout.json larger than this is not one
BASE_COORDINATES = 6  # x, y, z, phi_r, phi_p, phi_y before the joints
DERIVE_EXTRA = "pip install 'qrm-toolchain[derive]'"

_deriver: Callable[[Path], Path] | None = None


def set_deriver(deriver: Callable[[Path], Path] | None) -> None:
    """Install the function that turns a model file into its generated set (None: none)."""
    global _deriver
    _deriver = deriver


def generated_set(model: str | os.PathLike[str] | None = None, who: str = "load_model") -> Path:
    """The generated directory of a model: None -> the checked-in generated/; a shipped
    model's name ('three_joint': models/three_joint.toml, formats.resources.shipped) or a
    model file -> the checked-in set if the file is the one it was generated from (its
    sha256 is layout.json's model_sha256), else the deriver's set; a generated directory
    -> itself.  who: the caller named in a file's read error ('' for none)."""
    if model is None:
        return GENERATED
    path = shipped("model", model, field=f"{who}: model" if who else "model")
    if path.is_dir():
        if not (path / "layout.json").is_file():
            raise ValueError(
                f"load_model: model = {str(model)!r}: a directory must be a generated set "
                "(layout.json, c/, casadi/; see `qrm derive generate --out DIR`)"
            )
        return path
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as e:
        prefix = f"{who}: " if who else ""
        raise ValueError(f"{prefix}model = {str(model)!r}: cannot read ({e.strerror})") from None
    if _checked_in_sha256() == digest:
        return GENERATED
    if _deriver is None:
        raise ValueError(
            f"load_model: model = {str(model)!r}: deriving a model file needs the derivation ({DERIVE_EXTRA})"
        )
    return _deriver(path)


@cache
def _checked_in_sha256() -> str | None:
    """The model_sha256 of the checked-in set (the package data does not change while running)."""
    return read_layout(GENERATED).get("model_sha256")


def read_layout(directory: str | os.PathLike[str]) -> dict:
    """<directory>/layout.json, read as a regular file of bounded size (never a FIFO or a
    device) and parsed; ValueError (one line naming the file) otherwise."""
    path = Path(directory) / "layout.json"
    try:
        with open_regular(path, what="layout") as f:
            size = os.fstat(f.fileno()).st_size
            if size > MAX_LAYOUT_BYTES:
                raise ValueError(f"{path}: {size} bytes (a layout has at most {MAX_LAYOUT_BYTES})")
            raw = f.read(MAX_LAYOUT_BYTES + 1)
    except OSError as e:
        if e.errno == errno.EINVAL:
            raise ValueError(f"{path}: not a regular file ({e.strerror})") from None
        raise ValueError(f"{path}: cannot read ({e.strerror})") from None
    try:
        layout = json.loads(raw.decode("utf-8"))
    except (ValueError, RecursionError) as e:
        raise ValueError(f"{path}: not a JSON layout ({type(e).__name__})") from None
    if not isinstance(layout, dict):
        raise ValueError(f"{path}: not a JSON object")
    return layout


def _names(path: Path, layout: dict, key: str, count: int | None = None) -> tuple[str, ...]:
    v = layout.get(key)
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v) or len(set(v)) != len(v):
        raise ValueError(f"{path}: {key} = {str(v)[:80]}: must be a list of distinct names")
    if count is not None and len(v) != count:
        raise ValueError(f"{path}: {key} has {len(v)} names, the compiled library's model has {count}")
    return tuple(v)


def check_layout(
    directory: str | os.PathLike[str],
    layout: dict,
    signatures,
    param_names,
    has_function: Callable[[str], bool] | None = None,
) -> dict:
    """layout (of directory/layout.json) against the compiled library it describes: nq and
    ns against the sizes of q and zeta its functions take, the parameter names and count
    against its parameter vector, every function its signatures name (has_function(name):
    the library really has it).  ValueError, one line naming the file and the mismatch."""
    path = Path(directory) / "layout.json"
    sizes: dict = {}
    for name, ins, _outs in signatures:
        for arg, size in ins:
            sizes.setdefault(arg, (size, name))
    missing = [] if has_function is None else [sig[0] for sig in signatures if not has_function(sig[0])]
    if missing:
        raise ValueError(f"{path}: the compiled library lacks {', '.join(missing)}")
    for key, arg in (("nq", "q"), ("ns", "zeta")):
        v = layout.get(key)
        lib, fn = sizes.get(arg, (None, None))
        if isinstance(v, bool) or not isinstance(v, int):
            raise ValueError(f"{path}: {key} = {v!r}: must be an integer ({lib} for the compiled library)")
        if v != lib:
            raise ValueError(f"{path}: {key} = {v}, but the compiled library's {fn} takes {arg} of size {lib}")
    nq = layout["nq"]
    _names(path, layout, "coordinate_names", nq)
    _names(path, layout, "joint_names", nq - BASE_COORDINATES)
    _check_param_names(path, layout, sizes, tuple(param_names))
    return layout


def _check_param_names(path: Path, layout: dict, sizes: dict, lib_names: tuple[str, ...]) -> None:
    names = _names(path, layout, "param_names")
    p_size = sizes.get("p", (len(lib_names), None))[0]
    if len(names) != p_size or len(lib_names) != p_size:
        raise ValueError(f"{path}: param_names has {len(names)} parameters, the compiled library takes {p_size}")
    if names != lib_names:
        diff = next(f"{a!r} where the library has {b!r}" for a, b in zip(names, lib_names) if a != b)
        raise ValueError(f"{path}: param_names differ from the compiled library's: {diff}")
    index = layout.get("param_index")
    if index is not None and index != {n: i for i, n in enumerate(names)}:
        raise ValueError(f"{path}: param_index does not number param_names 0..{len(names) - 1} in order")


def model_source(directory: str | os.PathLike[str], layout: dict) -> Path:
    """The model file a generated set was derived from: its model.toml (a derived set keeps
    a copy), else layout.json's model_file (relative: the package data), which must be a
    regular file (a FIFO or device named there is refused, never opened)."""
    directory = Path(directory)
    source = directory / "model.toml"
    if source.is_file():
        return source
    where = directory / "layout.json"
    named = layout.get("model_file")
    if not isinstance(named, str) or not named or "\0" in named:
        raise ValueError(f"{where}: model_file = {str(named)[:80]!r}: must be a path")
    if Path(named).is_absolute():
        source = Path(named)
    else:  # shipped data: plain names only, no '..'
        parts = named.split("/")
        if not all(FILE_NAME.fullmatch(part) for part in parts) or parts[0] not in DATA_DIRS:
            raise ValueError(
                f"{where}: model_file = {named[:80]!r}: a relative "
                f"model_file must name a shipped file (e.g. models/paper.toml)"
            )
        source = data_path(named)
    try:
        regular = stat.S_ISREG(os.stat(source).st_mode)
    except OSError as e:
        raise ValueError(f"{where}: model_file = {named!r}: cannot read ({e.strerror})") from None
    if not regular:
        raise ValueError(f"{where}: model_file = {named!r}: not a regular file")
    return source
