"""A logged run's arrays, loaded and checked once for the figures and the animation.

A run is a file (DIR/<mission>.npz, written by ``qrm simulate``) or a Result in memory;
``run_arrays`` gives the arrays of either, checked by ``check_arrays``: each failure is one
RunFileError line naming the file (or the run) and the array.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from qrm_toolchain.formats import outputs as _fs
from qrm_toolchain.formats import validation as V
from qrm_toolchain.formats.files import open_regular  # the one reader of files data names
from qrm_toolchain.formats.model_file import JOINT_NAME


class RunFileError(ValueError):
    """A logged run (DIR/<mission>.npz) that cannot be plotted; one line naming the file."""


# What the figures read, with the width of each row (None: any; "nq": the run's
# coordinates, "ns": its shape variables); every array has one row per logged step.
REQUIRED = {
    "t": (),
    "q": ("nq",),
    "eta0": (3,),
    "eta_ee": (3,),
    "eta_ee_ref": (3,),
    "eta_qm": (3,),
    "eta_qm_ref": (3,),
    "zeta_ref": ("ns",),
    "tau": ("nq",),
    "u_ct": (3,),
    "thrust": (),
    "tau_S": ("ns",),
    "tau_hat": (3,),
    "tau_d": (3,),
    "NT_tau_hat": ("ns",),
    "NT_tau_d": ("ns",),
    "rotor_speed": (4,),
}


MAX_RUN_BYTES = 1 << 31  # the arrays of a run file, uncompressed (a zip bomb is refused unread)
# The arrays a figure or an animation draws:
# every value finite and at most MAX_MAGNITUDE in magnitude (a norm or an axis range of
# 1e308 overflows inside matplotlib: "Singular matrix").
DRAWN = (*REQUIRED, "chain_points", "waypoints_ee", "payload_mass", "observer_gamma")
MAX_MAGNITUDE = 1e100


def _index(i) -> str:
    return ", ".join(str(int(v)) for v in np.atleast_1d(i))


def check_arrays(a: dict, src: str) -> dict:
    """The one check of a loaded run's arrays (a run file's, or a Result's): what the
    figures and the animation need -- the arrays present, float, of one row per step
    and their widths; every drawn value finite; t increasing; chain_points 3 numbers
    per point of the chain (base, each joint, end effector); the mission name a file
    name; the layout JSON with one joint name per joint.  Each failure is one
    RunFileError line naming src and the array:
    ``out/x.npz: t: must be increasing (t[41] = 0.08 <= t[40] = 0.082)``."""

    def bad(why):
        raise RunFileError(f"{src}: {why}")

    n, nq = _check_required(a, bad)
    _check_optional(a, n, nq, bad)
    _check_drawn(a, bad)
    t = a["t"]
    if (d := np.flatnonzero(np.diff(t) <= 0)).size:
        i = int(d[0])
        bad(f"t: must be increasing (t[{i + 1}] = {t[i + 1]:.6g} <= t[{i}] = {t[i]:.6g})")
    _check_texts(a, nq, bad)
    return a


def _check_required(a: dict, bad) -> tuple[int, int]:
    """REQUIRED present, float, one row per step of its width; (steps, nq)."""
    for k in REQUIRED:
        if k not in a:
            bad(f"array {k!r} is missing (not a run written by `python -m runtime simulate`)")
        if a[k].dtype.kind != "f":
            bad(f"array {k!r} has dtype {a[k].dtype}, expected float")
    q = a["q"]
    if q.ndim != 2 or q.shape[1] < 7:
        bad(f"array 'q' has shape {q.shape}, expected (steps, 6 + joints)")
    n, nq = q.shape
    if n < 2:
        bad(f"{n} logged step(s): a figure needs at least 2")
    sizes = {"nq": nq, "ns": nq - 3}
    for k, cols in REQUIRED.items():
        want = (n, *(sizes.get(c, c) for c in cols))
        if a[k].shape != want:
            bad(f"array {k!r} has shape {a[k].shape}, expected {want}")
    return n, nq


def _check_optional(a: dict, n: int, nq: int, bad) -> None:
    """The arrays only some runs log: float, of the shape a run logs them in."""
    points = 3 * (nq - 6 + 2)  # base, every joint's origin, the end effector
    optional = {
        "chain_points": ((n, points), lambda x: x.shape == (n, points)),
        "waypoints_ee": (("waypoints", 3), lambda x: x.ndim == 2 and x.shape[1:] == (3,)),
        "payload_mass": ((n,), lambda x: x.shape == (n,)),
        "observer_gamma": ((), lambda x: x.shape == ()),
    }
    for k, (want, ok) in optional.items():
        if k in a and (a[k].dtype.kind != "f" or not ok(a[k])):
            bad(f"array {k!r} has shape {a[k].shape} and dtype {a[k].dtype}: not what a run logs (float, shape {want})")


def _check_drawn(a: dict, bad) -> None:
    """Every drawn value finite and at most MAX_MAGNITUDE in magnitude."""
    for k in DRAWN:
        if k in a and not (fin := np.abs(a[k]) <= MAX_MAGNITUDE).all():  # False for NaN too
            i = np.argwhere(~fin)[0]
            x = a[k][tuple(i)]
            bad(
                f"{k}: must be finite{'' if not np.isfinite(x) else f', at most {MAX_MAGNITUDE:g} in magnitude'} "
                f"({f'{k}[{_index(i)}]' if a[k].ndim else k} = {x})"
            )


def _check_texts(a: dict, nq: int, bad) -> None:
    """The JSON and text arrays: params (with g), the mission name, the layout's joint names."""
    if "params" in a:  # the payload figure reads g from it
        try:
            g = json.loads(str(a["params"])).get("g", 9.81)
            assert isinstance(g, (int, float)) and not isinstance(g, bool) and 0 < abs(g) <= MAX_MAGNITUDE
        except (ValueError, AttributeError, AssertionError, RecursionError):
            bad("array 'params' is not the run's parameters (JSON with a finite, non-zero g)")
    if "mission" in a:
        name = a["mission"]
        if name.shape != () or name.dtype.kind != "U" or not V.FILE_NAME.fullmatch(str(name)):
            bad(f"mission = {V.show(name.tolist() if name.size < 8 else name)}: {V.FILE_NAME_RULE}")
    if "layout" in a:
        try:
            layout = json.loads(str(a["layout"]))
            names = layout.get("joint_names", []) if layout else [f"theta{i + 1}" for i in range(nq - 6)]
            assert isinstance(names, list) and len(names) == nq - 6 and all(isinstance(x, str) for x in names)
        except (ValueError, AttributeError, AssertionError, RecursionError):
            bad("array 'layout' is not the run's layout (JSON with joint_names, one per joint)")
        for x in names:  # drawn in labels (mathtext): a model file's joint names only
            if not JOINT_NAME.fullmatch(x):
                bad(
                    f"layout: joint name {V.show(x)} is not a joint name (a letter, then up to 31 "
                    "letters, digits or '_')"
                )


def load_run(npz) -> dict:
    """The arrays of a logged run, checked once (check_arrays): a file that is not a
    regular file (a FIFO, a device: refused, never read), unreadable or truncated,
    larger than MAX_RUN_BYTES uncompressed, or whose arrays fail check_arrays is one
    RunFileError line naming the file."""

    def bad(why):
        raise RunFileError(f"{npz}: {why}")

    try:
        fobj = open_regular(npz, what="run file")
    except OSError as e:
        bad(f"cannot read ({e.strerror or e})")
    try:
        with fobj, np.load(fobj, allow_pickle=False) as f:
            if not hasattr(f, "zip"):
                bad("not a readable run file (a single array, not a run's .npz)")
            if (size := sum(i.file_size for i in f.zip.infolist())) > MAX_RUN_BYTES:
                bad(f"not a readable run file ({size} bytes of arrays uncompressed, more than {MAX_RUN_BYTES})")
            a = {k: f[k] for k in f.files}
    except RunFileError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError, RecursionError, MemoryError) as e:
        bad(f"not a readable run file ({type(e).__name__}: {' '.join(str(e).split())[:120]})")
    except Exception as e:  # zlib.error, struct.error ... from a corrupt archive member
        bad(f"not a readable run file ({type(e).__name__}: {' '.join(str(e).split())[:120]})")
    return check_arrays(a, str(npz))


def run_arrays(run) -> tuple[dict, str]:
    """(arrays, mission name) of a logged run: a .npz (load_run) or a
    runtime.simulation.result.Result (its arrays with its layout and mission, as a saved run
    holds them); both checked by check_arrays (one RunFileError line)."""
    if not hasattr(run, "arrays"):
        a = load_run(run)
        return a, str(a["mission"]) if "mission" in a else Path(run).stem
    a = {**run.arrays, "layout": np.array(_fs.dumps_json(run.layout)), "mission": np.array(run.mission)}
    return check_arrays(a, f"run {run.mission!r}"), run.mission


def joint_names(a) -> tuple[str, ...]:
    """The run's joint names (its layout; older runs without one: theta1..thetan)."""
    if "layout" in a:
        layout = json.loads(str(a["layout"]))
        if layout:
            return tuple(layout["joint_names"])
    return tuple(f"theta{i + 1}" for i in range(a["q"].shape[1] - 6))
