"""Animations of a logged run (runtime.export.animation), Result.to_dataframe and Result.plot,
for the paper's arm and a 3-joint arm."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from qrm_toolchain.formats.resources import data_path
from qrm_toolchain.runtime import simulate
from qrm_toolchain.runtime.export import animation as A
from qrm_toolchain.runtime.model.shared import shared_model

FPS = 10  # 1 s runs: 11 frames
W, H = A.FRAME_SIZE


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    r = simulate("point-stabilization", duration=1.0)
    d = tmp_path_factory.mktemp("paper-run")
    r.save(d)
    return r, d / "point-stabilization.npz"


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    return simulate("three-joint-point-stabilization", duration=1.0)


def system_of(r):
    """The QRMModel of a run's model (its layout names the model file)."""
    return shared_model(data_path(r.layout["model_file"]))


def gif_frames(path) -> list[np.ndarray]:
    im = Image.open(path)
    out = []
    for k in range(im.n_frames):
        im.seek(k)
        out.append(np.asarray(im.convert("RGB"), dtype=np.int16))
    return out


def mp4_frames(path):
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    return meta, [np.frombuffer(f, np.uint8).reshape(h, w, 3).astype(np.int16) for f in reader]


# The regions of a frame: the time stamp (top left), the title (top centre), the 3-D scene.
STAMP = (slice(0, int(0.07 * H)), slice(0, int(0.25 * W)))
TITLE = (slice(0, int(0.07 * H)), slice(int(0.35 * W), int(0.65 * W)))
SCENE = (slice(int(0.1 * H), H), slice(0, W))


def changed(a, b, region) -> float:
    """The fraction of pixels of region that differ by more than compression noise."""
    return float((np.abs(a[region] - b[region]).max(axis=-1) > 40).mean())


# --------------------------------------------------------------------------- frames
def test_frame_count_is_floor_duration_times_fps_plus_one():
    t = np.arange(10001) * 0.002  # the paper's 20 s mission at dt = 2 ms
    idx = A.frame_indices(t, 30)
    assert len(idx) == 601
    assert np.abs(t[idx] - np.arange(601) / 30).max() <= 0.001 + 1e-12  # nearest step
    assert len(A.frame_indices(np.arange(11) * 0.1, 4)) == 5  # 1 s at 4 fps


def test_gif_delays_keep_simulated_time():
    d = A.gif_delays_ms(601, 30)
    assert sum(d) == 20030 and set(d) == {30, 40}  # 601 frames of 1/30 s, not 601 x 30 ms


def test_gif_frames_size_motion_and_time_stamp(paper, tmp_path):
    _, npz = paper
    calls = []
    out = A.animate(npz, tmp_path / "run.gif", fps=FPS, progress=lambda i, n: calls.append((i, n)))
    assert out == tmp_path / "run.gif"
    frames = gif_frames(out)
    assert len(frames) == 11 and frames[0].shape == (H, W, 3)
    assert calls == [(i, 11) for i in range(1, 12)]
    for a, b in zip(frames, frames[1:]):
        assert changed(a, b, STAMP) > 0.002  # the time stamp moves on every frame (a digit)
        assert changed(a, b, TITLE) == 0  # ... while the static parts do not
    assert changed(frames[0], frames[-1], SCENE) > 0.001  # the robot moved
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.gif"]  # no temporary left


def test_mp4_frames_size_and_motion(paper, tmp_path):
    r, _ = paper
    out = A.animate(r, tmp_path / "run.mp4", fps=FPS)  # a Result, not only a file
    meta, frames = mp4_frames(out)
    assert meta["codec"] == "h264" and meta["fps"] == FPS and tuple(meta["size"]) == (W, H)
    assert len(frames) == 11
    for a, b in zip(frames, frames[1:]):
        assert changed(a, b, STAMP) > 0.002
    assert changed(frames[0], frames[-1], SCENE) > 0.001


# --------------------------------------------------------------------------- errors
@pytest.mark.parametrize("name", ["run.avi", "run", "run.MP4.txt"])
def test_a_bad_suffix_is_one_line(paper, tmp_path, name):
    _, npz = paper
    with pytest.raises(ValueError) as e:
        A.animate(npz, tmp_path / name, fps=FPS)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("out = ") and name in msg and ".mp4, .gif" in msg
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", [0, -1, float("nan"), True, "30"])
def test_a_bad_fps_is_one_line(paper, tmp_path, value):
    with pytest.raises(ValueError, match=r"^fps = .*: must be a positive number of frames per second$"):
        A.animate(paper[1], tmp_path / "x.gif", fps=value)


@pytest.mark.parametrize("suffix", A.SUFFIXES)
def test_a_failure_mid_render_leaves_no_file(paper, tmp_path, suffix):
    out = tmp_path / f"run{suffix}"

    def fail(i, n):
        if i == 3:
            raise KeyboardInterrupt  # Ctrl-C in the middle of the frames

    with pytest.raises(KeyboardInterrupt):
        A.animate(paper[1], out, fps=FPS, progress=fail)
    assert list(tmp_path.iterdir()) == []
    out.write_bytes(b"the previous animation")
    with pytest.raises(KeyboardInterrupt):
        A.animate(paper[1], out, fps=FPS, progress=fail)
    assert out.read_bytes() == b"the previous animation"
    assert [p.name for p in tmp_path.iterdir()] == [out.name]


def test_mp4_without_the_video_extra_is_one_line(paper, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    with pytest.raises(
        ImportError,
        match=r"^animate to \.mp4 needs imageio-ffmpeg: "
        r"pip install 'qrm-toolchain\[video\]'$",
    ):
        A.animate(paper[1], tmp_path / "run.mp4", fps=FPS)
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- the drawing
@pytest.mark.parametrize("run", ["paper", "three"])
def test_the_drawn_robot_is_the_logged_one(request, run):
    """The arm through every chain point (n + 2 of them), the quadrotor centred on the
    logged base with its rotor plane normal to R0 e3 (the generated attitude)."""
    r = request.getfixturevalue(run)
    r = r[0] if isinstance(r, tuple) else r
    from qrm_toolchain.runtime.export.run_file import run_arrays

    a, name = run_arrays(r)
    idx = A.frame_indices(a["t"], FPS)
    scene = A.Scene(a, name, idx, A.FRAME_SIZE, 0.25)
    model = system_of(r)
    for k in (0, len(idx) - 1):
        scene.update(k)
        chain = r["chain_points"][idx[k]].reshape(-1, 3)
        assert chain.shape == (model.n_joints + 2, 3)
        np.testing.assert_allclose(np.array(scene.arm.get_data_3d()).T, chain)
        np.testing.assert_allclose(np.array(scene.trail.get_data_3d())[:, -1], chain[-1])
        rotors = np.array(scene.rotors.get_data_3d()).T
        rotors = rotors[~np.isnan(rotors).any(axis=1)].reshape(4, A.DISC_POINTS, 3)[:, 1:]  # closed: once each
        R = np.asarray(model.functions["attitude"](np.r_[r["q"][idx[k], 3:6], np.zeros(model.n_joints)]))
        np.testing.assert_allclose(rotors.reshape(-1, 3).mean(axis=0), chain[0], atol=1e-12)
        np.testing.assert_allclose((rotors - chain[0]) @ R[:, 2], 0, atol=1e-12)
        np.testing.assert_allclose(A.rotation_zyx(r["q"][idx[k], 3:6][None])[0], R, atol=1e-14)


def test_a_three_joint_run_animates(three, tmp_path):
    out = A.animate(three, tmp_path / "three.gif", fps=5)
    frames = gif_frames(out)
    assert len(frames) == 6 and frames[0].shape == (H, W, 3)
    assert changed(frames[0], frames[-1], SCENE) > 0.001


def test_equal_scale_fixed_over_the_run(paper):
    from qrm_toolchain.runtime.export.run_file import run_arrays

    a, name = run_arrays(paper[0])
    scene = A.Scene(a, name, A.frame_indices(a["t"], FPS), A.FRAME_SIZE, 0.25, follow=False)
    lims = np.array([scene.ax.get_xlim(), scene.ax.get_ylim(), scene.ax.get_zlim()])
    side = np.diff(lims, axis=1).ravel()
    np.testing.assert_allclose(side, side[0])
    pts = a["chain_points"].reshape(-1, 3)
    assert np.all(pts.min(axis=0) >= lims[:, 0]) and np.all(pts.max(axis=0) <= lims[:, 1])
    scene.frame(len(scene) - 1)
    np.testing.assert_array_equal(lims, [scene.ax.get_xlim(), scene.ax.get_ylim(), scene.ax.get_zlim()])


# --------------------------------------------------------------------------- the view
def flown(r, metres: float = 8.0) -> dict:
    """The run's arrays with the vehicle carried metres along x over the run (a mission
    the size of the paper's pick-and-place), every drawn point moved alike."""
    from qrm_toolchain.runtime.export.run_file import run_arrays

    a, _ = run_arrays(r)
    a = dict(a)
    shift = np.zeros((len(a["t"]), 3))
    shift[:, 0] = metres * (a["t"] - a["t"][0]) / (a["t"][-1] - a["t"][0])
    n = a["chain_points"].shape[1] // 3
    a["chain_points"] = a["chain_points"] + np.tile(shift, n)
    a["eta_ee_ref"] = a["eta_ee_ref"] + shift
    return a


def vehicle_box(scene: A.Scene, k: int) -> tuple[float, float, float, float]:
    """Frame k drawn; the drawn vehicle's (body, rotors, arm) bounding box in pixels:
    (width, height, centre x, centre y), projected by the axes' own camera."""
    from mpl_toolkits.mplot3d import proj3d

    scene.frame(k)
    P = np.vstack([np.array(line.get_data_3d()).T for line in (scene.body, scene.rotors, scene.arm)])
    P = P[~np.isnan(P).any(axis=1)]
    x, y, _ = proj3d.proj_transform(*P.T, scene.ax.get_proj())
    px = scene.ax.transData.transform(np.column_stack([x, y]))
    (x0, y0), (x1, y1) = px.min(axis=0), px.max(axis=0)
    return x1 - x0, y1 - y0, (x0 + x1) / 2, (y0 + y1) / 2


def test_the_following_view_frames_the_vehicle(paper):
    """Carried 8 m, the vehicle is a few per cent of a fixed view's frame, and spans a
    steady fifth or more of a following view's height on every frame, near its middle
    (the inset map keeps the right edge)."""
    a = flown(paper[0])
    idx = A.frame_indices(a["t"], FPS)
    fixed = A.Scene(a, "flown", idx, A.FRAME_SIZE, 0.25, follow=False)
    follow = A.Scene(a, "flown", idx, A.FRAME_SIZE, 0.25, follow=True)
    small = max(vehicle_box(fixed, k)[1] for k in range(len(idx))) / H
    boxes = np.array([vehicle_box(follow, k) for k in range(len(idx))])
    assert small < 0.12  # the issue: ~15 px in the paper's pick-and-place cube
    assert boxes[:, 1].min() / H > 0.25 and boxes[:, 0].min() / W > 0.2
    assert boxes[:, 1].max() / boxes[:, 1].min() < 1.5  # one scale over the run: no zoom pumping
    assert np.all(np.abs(boxes[:, 2] / W - 0.43) < 0.15) and np.all(np.abs(boxes[:, 3] / H - 0.5) < 0.2)
    for k in (0, len(idx) - 1):  # every drawn point of the vehicle inside that frame's cube
        follow.update(k)
        lims = np.array([follow.ax.get_xlim(), follow.ax.get_ylim(), follow.ax.get_zlim()])
        pts = A.vehicle_points(follow.chain[k : k + 1], 0.25)[0]
        assert np.all(pts >= lims[:, 0]) and np.all(pts <= lims[:, 1])
        np.testing.assert_allclose(np.diff(lims, axis=1).ravel(), 2 * follow.half)


def test_the_following_view_draws_what_a_full_redraw_draws(paper):
    """Blitting the 3-D axes over a background without them draws the same frame as a
    full redraw of the figure (no stale axes, nothing missing)."""
    a = flown(paper[0])
    scene = A.Scene(a, "flown", A.frame_indices(a["t"], FPS), A.FRAME_SIZE, 0.25, follow=True)
    fast = scene.frame(5).astype(np.int16)
    for artist in (*scene.artists, *scene.inset_artists, scene.stamp):
        artist.set_animated(False)
    scene.canvas.draw()
    full = np.asarray(scene.canvas.buffer_rgba()).astype(np.int16)
    assert (np.abs(fast - full).max(axis=-1) > 40).mean() < 0.002


@pytest.mark.parametrize("size", [(320, 240), (1280, 720)])
def test_size_and_a_fixed_view_from_the_command_line(paper, tmp_path, size):
    from qrm_toolchain.runtime.commands import main

    out = tmp_path / "run.gif"
    args = ["animate", str(paper[1]), "--out", str(out), "--fps", "2", "--size", "x".join(map(str, size))]
    assert main([*args, "--fixed", "--no-progress"]) == 0
    fixed = gif_frames(out)
    assert fixed[0].shape == (size[1], size[0], 3)
    assert main([*args, "--no-progress"]) == 0  # following: the default
    assert not np.array_equal(gif_frames(out)[-1], fixed[-1])


@pytest.mark.parametrize("argv", [["--size", "640"], ["--size", "640x"], ["--size", "axb"], ["--fixed", "--follow"]])
def test_bad_view_options_are_usage_errors(paper, tmp_path, argv, capsys):
    from qrm_toolchain.runtime.commands import main

    assert main(["animate", str(paper[1]), "--out", str(tmp_path / "x.gif"), *argv]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1 and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", ["yes", 1, None])
def test_a_bad_follow_is_one_line(paper, tmp_path, value):
    with pytest.raises(ValueError, match=r"^follow = .*: must be True .* or False \(fixed\)$"):
        A.animate(paper[1], tmp_path / "x.gif", fps=FPS, follow=value)
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- Result
@pytest.mark.parametrize("run", ["paper", "three"])
def test_to_dataframe_one_row_per_step_named_by_the_model(request, run):
    r = request.getfixturevalue(run)
    r = r[0] if isinstance(r, tuple) else r
    df = r.to_dataframe()
    model = system_of(r)
    assert len(df) == len(r["t"]) and df.columns[0] == "t"
    np.testing.assert_array_equal(df["t"], r["t"])
    for i, c in enumerate(model.coordinate_names):
        np.testing.assert_array_equal(df[f"q.{c}"], r["q"][:, i])
        np.testing.assert_array_equal(df[f"qd.{c}"], r["qd"][:, i])
    for i, j in enumerate(model.joint_names):
        np.testing.assert_array_equal(df[f"q.{j}"], r["q"][:, 6 + i])
        np.testing.assert_array_equal(df[f"zeta_ref.{j}"], r["zeta_ref"][:, 3 + i])
        np.testing.assert_array_equal(df[f"chain_points.{j}.z"], r["chain_points"][:, 3 * (i + 1) + 2])
    np.testing.assert_array_equal(df["thrust"], r["thrust"])
    np.testing.assert_array_equal(df[["eta_ee.x", "eta_ee.y", "eta_ee.z"]], r["eta_ee"])
    np.testing.assert_array_equal(df[[f"rotor_speed.{i}" for i in range(1, 5)]], r["rotor_speed"])
    np.testing.assert_allclose(df["chain_points.ee.x"], r["eta_ee"][:, 0], rtol=0, atol=1e-12)
    # every per-step value is a column, once
    per_step = sum(np.asarray(v)[0].size for k, v in r.arrays.items() if np.ndim(v) and len(v) == len(r["t"]))
    assert df.shape[1] == per_step and df.columns.is_unique
    assert df.attrs["mission"] == r.mission


def test_to_dataframe_without_pandas_is_one_line(paper, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(ImportError) as e:
        paper[0].to_dataframe()
    assert str(e.value) == "Result.to_dataframe needs pandas: pip install 'qrm-toolchain[dataframe]'"


@pytest.mark.parametrize("run", ["paper", "three"])
def test_plot_is_a_figure_with_one_panel_per_joint(request, run, tmp_path, monkeypatch):
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    r = request.getfixturevalue(run)
    r = r[0] if isinstance(r, tuple) else r
    monkeypatch.chdir(tmp_path)
    open_before = plt.get_fignums()
    fig = r.plot()
    assert isinstance(fig, Figure) and plt.get_fignums() == open_before  # not kept by pyplot
    labels = [ax.get_label() for ax in fig.axes if ax.get_visible()]
    joints = system_of(r).joint_names
    assert [x for x in labels if x.startswith("joint:")] == [f"joint:{j}" for j in joints]
    assert {"position:x", "position:z", "attitude:yaw", "error", "thrust", "joint-torque"} <= set(labels)
    panel = next(ax for ax in fig.axes if ax.get_label() == f"joint:{joints[-1]}")
    np.testing.assert_array_equal(panel.lines[0].get_ydata(), r["q"][:, -1])
    fig.savefig(tmp_path / "x.png")  # it draws headless
    assert [p.name for p in tmp_path.iterdir()] == ["x.png"]


def test_the_docs_example_runs_as_written(tmp_path, monkeypatch):
    text = (Path(__file__).resolve().parent.parent / "docs" / "visualization.md").read_text()
    code = text.split("## Example", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "docs/visualization.md", "exec"), {})
    assert Image.open("point-stabilization.gif").n_frames == 21
    assert Path("point-stabilization-overview.png").stat().st_size > 10_000


def test_the_docs_quote_the_suffix_error(tmp_path, monkeypatch, paper):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError) as e:
        A.animate(paper[1], "ps.avi")
    text = (Path(__file__).resolve().parent.parent / "docs" / "visualization.md").read_text()
    assert f"ValueError: {e.value}" in text
