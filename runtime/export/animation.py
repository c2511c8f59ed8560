"""Animations of a logged run: animate(run, out, fps=) -> out (.mp4 or .gif).

``run`` is a run file (DIR/<mission>.npz, written by Result.save) or a Result.  Each
frame draws the quadrotor (its body cross and four rotor discs, placed by Remark 2's
mixer and turned by the logged attitude R0 = Rz(yaw) Ry(pitch) Rx(roll)), the arm (the
logged ``chain_points``: base, every joint's origin, the end effector -- any number of
joints), the end effector's path so far, the reference path and the waypoints (or the
target), and the simulated time, on 3-D axes of equal scale on x, y, z.

The view (``follow``): by default a camera that follows the vehicle -- each frame's axes
are a cube of one size over the whole run (FOLLOW_MARGIN times the largest extent of the
drawn vehicle and arm about their centre), centred on that frame's vehicle, so the
vehicle fills a steady part of the frame whatever the mission's size; a top-down inset
map shows the whole path and where the vehicle is on it.  ``follow=False``: one cube
holding the whole run, fixed (at 640 x 480 the paper's pick-and-place quadrotor is then
~15 px across).

Frames are sampled at ``fps`` in simulated time, t_k = k / fps for k = 0 .. floor(T fps):
floor(T fps) + 1 frames, each showing the logged step nearest t_k (a 20 s mission at
30 fps: 601 frames).  Speed: with the view fixed, the axes, the reference and the
waypoints never change, so they are rendered once; each frame restores that background
and draws only the moving artists (blitting: ~10x faster than a full 3-D redraw).  A
following view moves the axes every frame: each frame redraws the 3-D axes over a
background of the rest (title, legend, the inset's path), ~5x slower.  Frames are
640 x 480 pixels by default (``size``), streamed to the encoder (docs/visualization.md has
the measured times).

The drawing (the geometry, the view, the Scene) is runtime.export.scene.

Output by suffix: .mp4 (H.264 through imageio-ffmpeg's bundled ffmpeg: the [video]
extra) or .gif (Pillow).  The file is written atomically: a temporary next to ``out``,
renamed onto it when complete; on any error or Ctrl-C the temporary is removed and
``out`` keeps what it held.
"""

from __future__ import annotations

import io
import json
import math
import re
import struct
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from qrm_toolchain.formats import model_file
from qrm_toolchain.formats import outputs as _fs
from qrm_toolchain.formats import validation as V
from qrm_toolchain.formats.files import open_regular
from qrm_toolchain.formats.resources import data_path, shipped
from qrm_toolchain.runtime.export import run_file

# the drawing lives in runtime.export.scene; its names stay reachable here as before
from qrm_toolchain.runtime.export.scene import DISC_POINTS as DISC_POINTS
from qrm_toolchain.runtime.export.scene import Progress as Progress
from qrm_toolchain.runtime.export.scene import Scene as Scene
from qrm_toolchain.runtime.export.scene import body_outline as body_outline
from qrm_toolchain.runtime.export.scene import follow_view as follow_view
from qrm_toolchain.runtime.export.scene import rotation_zyx as rotation_zyx
from qrm_toolchain.runtime.export.scene import rotor_positions as rotor_positions
from qrm_toolchain.runtime.export.scene import vehicle_points as vehicle_points

DEFAULT_FPS = 30
FRAME_SIZE = (640, 480)  # pixels: sharp enough to read, cheap to draw and encode
MAX_SIZE = (7680, 4320)  # 8K UHD: a frame's RGBA buffer at most 133 MB
SUFFIXES = (".mp4", ".gif")
ROTOR_ARM = 0.25  # m: a run whose model file cannot be read (moved, deleted)
GIF_TICK_S = 0.01  # GIF frame delays are whole centiseconds
# At most this many frames (10 minutes of video at the default 30 fps; at the measured
# 6 - 9 ms a frame for .mp4 and 12 ms for .gif, 2 - 4 min of rendering, in the memory of
# one frame: both writers stream): a longer request is refused in one line naming the
# largest fps that fits -- not silently time-lapsed, so that a video always plays in
# simulated time at the fps asked for, and the user chooses the trade.
MAX_FRAMES = 18_000
# A run's layout names its model file; only a shipped model's name is followed from data.
SHIPPED_MODEL = re.compile(r"models/[A-Za-z][A-Za-z0-9_]{0,63}\.toml")


# --------------------------------------------------------------------------- checks
def _suffix(out: Path) -> str:
    suffix = out.suffix.lower()
    if suffix not in SUFFIXES:
        raise ValueError(f"out = {V.show(str(out))}: suffix {suffix or '(none)'!r} is not one of {', '.join(SUFFIXES)}")
    return suffix


def _check_fps(fps) -> float:
    if (
        isinstance(fps, bool)
        or not isinstance(fps, (int, float, np.integer, np.floating))
        or not math.isfinite(fps)
        or fps <= 0
    ):
        raise ValueError(f"fps = {V.show(fps)}: must be a positive number of frames per second")
    return float(fps)


def _check_size(size) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in size)
        ok = (w, h) == tuple(size) and 2 <= w <= MAX_SIZE[0] and 2 <= h <= MAX_SIZE[1] and w % 2 == 0 and h % 2 == 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        # yuv420p (the mp4 pixel format players accept) halves both dimensions
        raise ValueError(
            f"size = {V.show(size)}: must be (width, height) in pixels, even integers >= 2, "
            f"at most {MAX_SIZE[0]} x {MAX_SIZE[1]}"
        )
    return w, h


# --------------------------------------------------------------------------- sampling
def frame_times(duration: float, fps: float) -> np.ndarray:
    """t_k = k / fps, k = 0 .. floor(duration fps) (the tolerance keeps the last frame
    of a duration that is a whole number of frames despite rounding)."""
    return np.arange(int(math.floor(duration * fps + 1e-9)) + 1) / fps


def frame_count(duration: float, fps: float) -> int:
    """floor(duration fps) + 1 (frame_times' length), without making the times."""
    return int(math.floor(duration * fps + 1e-9)) + 1


def check_frame_count(name: str, duration: float, fps: float) -> int:
    """The frame count of a run of duration s at fps, or one ValueError line if it is
    more than MAX_FRAMES (naming the largest fps that fits)."""
    n = frame_count(duration, fps) if duration * fps < 10 * MAX_FRAMES else math.inf
    if n > MAX_FRAMES:
        fit = (MAX_FRAMES - 1) / duration
        fit = math.floor(fit / 10 ** (e := math.floor(math.log10(fit)) - 2)) * 10**e  # 3 digits, down
        raise ValueError(
            f"{name}: {duration:.6g} s at {fps:g} fps is "
            f"{'more than ' + str(10 * MAX_FRAMES) if n == math.inf else n} frames, more than "
            f"MAX_FRAMES = {MAX_FRAMES} (10 min of video at 30 fps): pass fps <= {fit:.3g}"
        )
    return n


def frame_indices(t: np.ndarray, fps: float) -> np.ndarray:
    """The logged step nearest each frame time (t: the logged times, increasing)."""
    ft = frame_times(float(t[-1] - t[0]), fps) + t[0]
    hi = np.clip(np.searchsorted(t, ft), 1, len(t) - 1)
    return np.where(ft - t[hi - 1] <= t[hi] - ft, hi - 1, hi)


# --------------------------------------------------------------------------- the model behind a run
def load_model_file(path) -> model_file.Model:
    """A model file read as every input file is (formats.validation.load_toml: a regular
    file of at most MAX_INPUT_BYTES, a FIFO or a device named by a run refused, never
    read); any failure is one ModelFileError line."""
    return model_file.load(path)


def run_model_reference(a: dict) -> tuple[Path | None, str]:
    """(path, reference) of the model file a run's layout names: followed only when it is
    a shipped model ('models/NAME.toml', resolved in the installed package as a
    ``--model NAME`` is); any other reference -- absolute, with '..', a user's file -- is
    data, not a path the user gave: (None, reference), never opened."""
    try:
        ref = json.loads(str(a["layout"]))["model_file"]
    except Exception:  # noqa: BLE001 -- an older run without one
        return None, ""
    if isinstance(ref, str) and SHIPPED_MODEL.fullmatch(ref):
        return data_path(ref), ref
    return None, ref if isinstance(ref, str) else V.show(ref)


def user_model_file(model) -> Path:
    """The model file behind a model the user gave (a .toml, or a generated directory:
    its model.toml copy, else the shipped model its layout names), or a shipped model's name."""
    path = shipped("model", model, error=model_file.ModelFileError)
    if path.is_dir():
        if (path / "model.toml").is_file():
            return path / "model.toml"
        try:
            with open_regular(path / "layout.json", V.MAX_INPUT_BYTES, "layout") as f:
                ref = run_model_reference({"layout": f.read(V.MAX_INPUT_BYTES + 1).decode("utf-8")})[0]
        except (OSError, ValueError):
            ref = None
        if ref is None:
            raise model_file.ModelFileError(
                f"model = {str(model)!r}: a generated directory without model.toml or a shipped model's layout"
            )
        return ref
    return path


def model_rotor_arm(a: dict, model=None) -> tuple[float, str]:
    """(rotor arm, note): the user's model file's (model: a path the user gave; a bad one
    is a ModelFileError line), else the run's shipped model's, else ROTOR_ARM with a
    one-line note saying why."""
    if model is not None:
        return float(load_model_file(user_model_file(model)).actuators.rotor_arm), ""
    path, ref = run_model_reference(a)
    if path is None:
        why = f"its model file {ref!r} is not a shipped model" if ref else "it names no model file"
        return ROTOR_ARM, (f"rotor arm drawn {ROTOR_ARM:g} m: {why} (pass the model file to draw its rotor arm)")
    try:
        return float(load_model_file(path).actuators.rotor_arm), ""
    except model_file.ModelFileError as e:
        return ROTOR_ARM, f"rotor arm drawn {ROTOR_ARM:g} m: {' '.join(str(e).split())}"


# --------------------------------------------------------------------------- writers
NO_FFMPEG = "animate to .mp4 needs imageio-ffmpeg: pip install 'qrm-toolchain[video]'"  # the CLI's line too


def _write_mp4(path: Path, frames: Iterator[np.ndarray], size, fps: float) -> None:
    try:
        import imageio_ffmpeg
    except ImportError:
        raise ImportError(NO_FFMPEG, name="imageio_ffmpeg") from None  # name: the CLI's exit 2
    w = imageio_ffmpeg.write_frames(
        str(path), size, pix_fmt_in="rgba", fps=fps, macro_block_size=2, quality=6, output_params=["-f", "mp4"]
    )
    w.send(None)  # starts ffmpeg
    try:
        for f in frames:
            w.send(f.tobytes())
    finally:
        w.close()  # waits for ffmpeg (or stops it on an error)


def gif_delays_ms(n: int, fps: float) -> list[int]:
    """Frame delays in whole centiseconds whose running sum follows k / fps (a fixed
    1/30 s would round to 30 ms and play 10 % fast)."""
    ticks = np.round(np.arange(n + 1) / fps / GIF_TICK_S)
    return [int(v) for v in np.diff(ticks) * GIF_TICK_S * 1000]


def _gif_image(data: bytes) -> tuple[bytes, int, bytes, bytes]:
    """(palette, its size code and interlace flag, image descriptor's position and size, LZW data) of the
    one image of a single-frame GIF (Pillow's), for _write_gif to re-emit."""
    packed, pos = data[10], 13
    table, code = b"", packed & 7
    if packed & 0x80:  # the global colour table
        table = data[pos : pos + (3 << (code + 1))]
        pos += len(table)
    while data[pos] == 0x21:  # extensions: skipped (the delays are ours)
        pos += 2
        while data[pos]:
            pos += data[pos] + 1
        pos += 1
    if data[pos] != 0x2C:
        raise ValueError("Pillow wrote a GIF without an image")
    where, ipacked = data[pos + 1 : pos + 9], data[pos + 9]
    pos += 10
    if ipacked & 0x80:  # a local colour table
        code = ipacked & 7
        table = data[pos : pos + (3 << (code + 1))]
        pos += len(table)
    start = pos
    pos += 1  # the LZW minimum code size
    while data[pos]:
        pos += data[pos] + 1
    return table, code | (ipacked & 0x40), where, data[start : pos + 1]  # keeps the interlace flag


def _write_gif(path: Path, frames: Iterator[np.ndarray], size, fps: float) -> None:
    """Frames streamed into the GIF as they are drawn (memory: one frame, whatever the
    count; Pillow's multi-frame save holds every frame until the end): each quantized to
    its own palette, encoded by Pillow as a one-frame GIF, and re-emitted as one image
    of the animation with that palette as its local colour table and its delay."""
    from PIL import Image

    w, h = size
    with _fs.atomic_file(path) as f:
        f.write(
            b"GIF89a"
            + struct.pack("<HHBBB", w, h, 0x70, 0, 0)  # no global colour table
            + b"\x21\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00"
        )  # loop forever
        for k, frame in enumerate(frames):
            img = Image.fromarray(frame[..., :3]).quantize(method=Image.Quantize.FASTOCTREE)
            buf = io.BytesIO()
            img.save(buf, format="GIF", optimize=False, interlace=False)
            table, code, where, lzw = _gif_image(buf.getvalue())
            ticks = round((k + 1) / fps / GIF_TICK_S) - round(k / fps / GIF_TICK_S)  # gif_delays_ms
            f.write(
                b"\x21\xf9\x04\x00"
                + struct.pack("<H", ticks)
                + b"\x00\x00"
                + b"\x2c"
                + where
                + bytes([0x80 | code])
                + table
                + lzw
            )
        f.write(b"\x3b")


WRITERS = {".mp4": _write_mp4, ".gif": _write_gif}


# --------------------------------------------------------------------------- entry point
def animate(
    run,
    out,
    *,
    fps: float = DEFAULT_FPS,
    size=FRAME_SIZE,
    rotor_arm: float | None = None,
    progress: Progress | None = None,
    model=None,
    notice: Callable[[str], None] | None = None,
    follow: bool = True,
) -> Path:
    """Render a logged run (a run .npz or a Result) to out (.mp4 or .gif); returns out.

    fps: frames per simulated second (floor(T fps) + 1 frames, module docstring);
    size: (width, height) in pixels; rotor_arm: the drawn rotor distance [m] (default:
    the run's model file's); progress(frames_done, total) is called after each frame
    (the CLI's progress bar).  model: the run's model file (or generated directory), a
    path the user gives: the run's own reference is followed only when it names a shipped
    model (run_model_reference); otherwise ROTOR_ARM is drawn and notice(line), if given,
    says so.  follow: the view follows the vehicle (default), else one fixed cube holding
    the whole run (module docstring).  At most MAX_FRAMES frames (check_frame_count),
    streamed to the encoder.
    Bad arguments are one ValueError line; a run file that cannot be read, or whose
    arrays fail run_file.check_arrays, is a run_file.RunFileError line."""
    out = Path(out)
    suffix = _suffix(out)
    fps, size = _check_fps(fps), _check_size(size)
    if not isinstance(follow, (bool, np.bool_)):
        raise ValueError(f"follow = {V.show(follow)}: must be True (the view follows the vehicle) or False (fixed)")
    a, name = run_file.run_arrays(run)
    if "chain_points" not in a:
        raise run_file.RunFileError(
            f"run {name!r}: array 'chain_points' is missing (an older run: re-run the mission to animate it)"
        )
    check_frame_count(name, float(a["t"][-1] - a["t"][0]), fps)
    arm, note = model_rotor_arm(a, model) if rotor_arm is None else (float(rotor_arm), "")
    if note and notice is not None:
        notice(f"{name}: {note}")
    scene = Scene(a, name, frame_indices(a["t"], fps), size, arm, follow=bool(follow))
    out.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".gif":  # Pillow writes to a file object: _fs.atomic_file
        WRITERS[suffix](out, scene.frames(progress), size, fps)
    else:
        with _fs.atomic_path(out) as tmp:
            WRITERS[suffix](tmp, scene.frames(progress), size, fps)
    return out
