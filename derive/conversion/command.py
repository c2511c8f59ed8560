"""``qrm derive from-urdf|from-mjcf``: the command's options, checked; the model file's
text of a tree (``model_text``: compose, convert, render, checked by the model-file rules);
the atomic write and the notes it prints."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from .convert import check_inertia, convert
from .render import render
from .transforms import SNAP_NOISE, compose, point_mass_base
from .tree import Tree, UrdfError, pose

Readers = dict[str, Callable[[str | Path], Tree]]  # a file suffix -> its reader (tests)

ACTUATOR_KEYS = ("thrust_coefficient", "drag_coefficient", "rotor_arm", "max_rotor_speed", "max_joint_torque")
# A description has no rotor data: models/paper.toml's placeholders unless --actuators is given.
DEFAULT_ACTUATORS = {
    "thrust_coefficient": 1.0e-5,
    "drag_coefficient": 1.0e-7,
    "rotor_arm": 0.25,
    "max_rotor_speed": 2000.0,
    "max_joint_torque": 10.0,
}
SNAP_MAX = 0.01  # rad: a wider --snap-angles would take real tilts for rounding


def actuators_table(path: str | Path | None) -> tuple[dict[str, float], str]:
    """(the [actuators] table, a note on its source): a TOML file's, or the placeholders."""
    from qrm_toolchain.formats import validation as V

    if path is None:
        return dict(DEFAULT_ACTUATORS), "models/paper.toml's placeholders (a robot description has no rotor data)"
    p = Path(path)
    # The input files' one reader: size, line length, UTF-8, TOML and nesting depth checked.
    _, data = V.load_toml(UrdfError, p, "actuators file")
    act = data.get("actuators")
    if not isinstance(act, dict):
        raise UrdfError(f"{path}: actuators = <missing>: the file needs an [actuators] table")
    if set(act) != set(ACTUATOR_KEYS):
        raise UrdfError(f"{path}: actuators = {sorted(act)}: must have exactly the keys {', '.join(ACTUATOR_KEYS)}")
    for k in ACTUATOR_KEYS:
        v = act[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
            raise UrdfError(f"{path}: actuators.{k} = {v!r}: must be a number > 0")
    return (
        {k: float(act[k]) for k in ACTUATOR_KEYS},
        f"the [actuators] table of {p.name} (its comments cite the sources)",
    )


def _numbers(option: str, text: object, n: tuple[int, ...], what: str) -> list[float]:
    parts = str(text).replace(",", " ").split()
    try:
        vals = [float(x) for x in parts]
    except ValueError:
        vals = []
    if len(vals) not in n or not all(math.isfinite(v) for v in vals):
        counts = " or ".join(str(k) for k in n)
        raise UrdfError(f"{option} = {text!r}: must be {counts} finite numbers ({what})")
    return vals


def parse_end_effector(spec: str) -> tuple[str, tuple[float, float, float]]:
    """``LINK`` or ``LINK:x,y,z`` (a point in the link's frame, m)."""
    link, sep, rest = str(spec).partition(":")
    if not link:
        raise UrdfError(f"--end-effector = {spec!r}: must be LINK or LINK:x,y,z")
    offset = _numbers("--end-effector", rest, (3,), "the point in the link's frame, m") if sep else [0.0] * 3
    return link, tuple(offset)


def parse_locks(items: Iterable[str] | None) -> dict[str, float]:
    """``JOINT=VALUE`` (rad, or m for a prismatic joint) items as a mapping."""
    out = {}
    for item in items or ():
        name, sep, value = str(item).partition("=")
        try:
            v = float(value)
        except ValueError:
            v = math.nan
        if not sep or not name or not math.isfinite(v):
            raise UrdfError(f"--lock = {item!r}: must be JOINT=VALUE (a finite number: rad, or m if prismatic)")
        if name in out:
            raise UrdfError(f"--lock = {item!r}: joint '{name}' is locked twice")
        out[name] = v
    return out


def parse_mount(text: str | None) -> np.ndarray:
    """``"x y z"`` or ``"x y z roll pitch yaw"`` (m, rad; URDF's rpy) as a 4x4."""
    if text is None:
        return np.eye(4)
    v = _numbers("--mount", text, (3, 6), "x y z [roll pitch yaw], m and rad")
    return pose(v[:3], v[3:] if len(v) == 6 else (0.0, 0.0, 0.0))


def check_snap(tol: float | None) -> float:
    if tol is None:
        return SNAP_NOISE
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not 0 <= tol <= SNAP_MAX:
        raise UrdfError(f"--snap-angles = {tol!r}: must be a tolerance in [0, {SNAP_MAX}] rad")
    return max(float(tol), SNAP_NOISE)


def base_tree(
    base: str | Path | None = None,
    base_mass: float | None = None,
    base_inertia: str | None = None,
    readers: Readers | None = None,
) -> Tree | None:
    """The vehicle of ``--base FILE`` (read by suffix) or ``--base-mass M --base-inertia ...``."""
    if base is not None and base_mass is not None:
        raise UrdfError("--base and --base-mass: give one (a vehicle file, or its mass and inertia)")
    if base is not None:
        return read_any(base, readers)
    if base_mass is None:
        if base_inertia is not None:
            raise UrdfError("--base-inertia needs --base-mass")
        return None
    if (
        isinstance(base_mass, bool)
        or not isinstance(base_mass, (int, float))
        or not (math.isfinite(base_mass) and base_mass > 0)
    ):
        raise UrdfError(f"--base-mass = {base_mass!r}: must be a number > 0 (kg)")
    if base_inertia is None:
        raise UrdfError("--base-mass needs --base-inertia 'ixx iyy izz [ixy ixz iyz]' (kg m^2, at the vehicle's CoM)")
    v = _numbers("--base-inertia", base_inertia, (3, 6), "ixx iyy izz [ixy ixz iyz], kg m^2")
    xx, yy, zz, xy, xz, yz = (*v, 0.0, 0.0, 0.0)[:6]
    J = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    check_inertia("--base-inertia", "vehicle", J)
    return point_mass_base(float(base_mass), J)


def read_any(path: str | Path, readers: Readers | None = None) -> Tree:
    """A description by its suffix: .urdf (derive/urdf.py), .xml or .mjcf (derive/mjcf.py)."""
    suffix = Path(path).suffix.lower()
    if readers and suffix in readers:
        return readers[suffix](path)
    if suffix == ".urdf":
        from ..urdf import read

        return read(path)
    if suffix in (".xml", ".mjcf"):
        from ..mjcf import read

        return read(path)
    raise UrdfError(f"{path}: not a robot description by its name (allowed: .urdf, .xml, .mjcf)")


@dataclass(frozen=True)
class ConversionOptions:
    """The command's options beside the description and its end effector (``qrm derive
    from-urdf --help``), in the order the provenance line writes them."""

    name: str | None = None
    actuators: str | Path | None = None  # a TOML file whose [actuators] table to copy
    lock: tuple | list | None = None  # JOINT=VALUE items
    base: str | Path | None = None  # the vehicle's description
    base_mass: float | None = None
    base_inertia: str | None = None  # 'ixx iyy izz [ixy ixz iyz]'
    mount: str | None = None  # 'x y z [roll pitch yaw]'
    snap_angles: float | None = None


def provenance(tree: Tree, end_effector: str, options: ConversionOptions) -> str:
    """The command line that makes the model file (file names only: no machine's paths)."""
    kind = "mjcf" if Path(tree.source.split(" on ")[0]).suffix.lower() in (".xml", ".mjcf") else "urdf"
    words = [f"qrm derive from-{kind}", tree.source.split(" on ")[0], "--end-effector", end_effector]
    for key in (f.name for f in fields(options)):
        v = getattr(options, key)
        for item in (v or []) if key == "lock" else [v]:
            if item is not None:
                item = Path(item).name if key in ("actuators", "base") else item
                words += [f"--{key.replace('_', '-')}", repr(item) if " " in str(item) else str(item)]
    return " ".join(words)


def model_text(tree: Tree, end_effector: str, options: ConversionOptions = ConversionOptions()) -> tuple[str, dict]:  # noqa: B008 -- frozen
    """(the model file's text, the conversion's data) of a tree, with the command's options;
    the text is checked by the model-file rules (formats/model_file.py) before it is returned."""
    import tomllib

    from qrm_toolchain.formats.model_file import ModelFileError, parse

    o = options
    link, offset = parse_end_effector(end_effector)
    snap = check_snap(o.snap_angles)
    vehicle = base_tree(o.base, o.base_mass, o.base_inertia)
    arm = tree
    if vehicle is not None:
        tree = compose(vehicle, tree, parse_mount(o.mount))
    elif o.mount is not None:
        raise UrdfError("--mount needs --base or --base-mass (the arm's pose on the vehicle)")
    d = convert(tree, link, offset, name=o.name, locks=parse_locks(o.lock), snap=snap)
    act, note = actuators_table(o.actuators)
    text = render(d, act, note, provenance(arm, end_effector, o))
    try:
        parse(tomllib.loads(text), src=f"the model converted from {tree.src}")
    except ModelFileError as e:
        raise UrdfError(
            f"{' '.join(str(e).split())} (the description converts to a model file the model-file rules refuse)"
        ) from None
    return text, d


def write_text(text: str, out: str | Path) -> None:
    """Write ``out`` atomically: the tree's one writer (formats.files; mode as open() gives).
    An OSError (a full disk) is not bad input: it propagates, and the command exits 1."""
    from qrm_toolchain.formats import files

    files.write_text(Path(out), text, mode=None)


def main(
    reader: Callable[[str | Path], Tree],
    path: str | Path,
    end_effector: str,
    out: str | Path,
    options: ConversionOptions = ConversionOptions(),
) -> int:  # noqa: B008 -- frozen
    """``qrm derive from-urdf|from-mjcf``: convert, check, write atomically; one line per
    note (locks, snaps) and a hint where rounded fixed rotations could be snapped."""
    text, d = model_text(reader(path), end_effector, options)
    write_text(text, out)
    for n in d["notes"]:
        print(f"note: {n}")
    if d["snap_hint"]:
        print(
            f"hint: a fixed rotation is {d['snap_hint']:.2g} rad from a multiple of pi/2 (a rounded pi/2?); "
            f"--snap-angles {10 ** math.ceil(math.log10(d['snap_hint'] * 1.01)):g} makes such rotations exact "
            "(a smaller, faster derivation)"
        )
    print(f"wrote {out}")
    return 0
