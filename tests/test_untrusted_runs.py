"""Run files and manifests as a hostile or careless user makes them (issue 20, classes 4, 6, 8).

Paths named inside data are confined (a manifest's members are plain names inside their
directory and regular files; a run's model reference is followed only to a shipped
model; nothing named by data is opened unless it is a regular file -- a FIFO never
blocks); an animation's frames are streamed and their count bounded (MAX_FRAMES); a
loaded run is validated once (run_file.check_arrays) and each failure is one line naming
the file and the array.  Every case runs under an alarm: a hang fails the test.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from qrm_toolchain.cli import main
from qrm_toolchain.formats.resources import data_path
from qrm_toolchain.runtime import simulate
from qrm_toolchain.runtime.export import animation as A
from qrm_toolchain.runtime.export import run_file

PS = "point-stabilization"
HANG_S = 60


@contextlib.contextmanager
def no_hang(seconds: int = HANG_S):
    def boom(*_):
        raise TimeoutError(f"hung for {seconds} s")

    old = signal.signal(signal.SIGALRM, boom)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    simulate(PS, duration=0.3).save(d, figures=False)
    return d


@pytest.fixture(scope="module")
def result():
    return simulate(PS, duration=0.3)


def copy_run(src: Path, dst: Path) -> Path:
    for p in src.iterdir():
        if p.is_file() and not p.name.startswith("."):
            shutil.copy(p, dst / p.name)
    return dst / f"{PS}.npz"


def resave(npz: Path, out: Path, **changes) -> Path:
    with np.load(npz) as f:
        a = {k: f[k] for k in f.files}
    a.update(changes)
    np.savez(out, **a)
    return out


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("qrm: error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


def set_members(manifest: Path, extra: dict) -> None:
    m = json.loads(manifest.read_text())
    m["files"].update(extra)
    manifest.write_text(json.dumps(m))


# --------------------------------------------------------------------------- class 4: manifests
@pytest.mark.parametrize(
    "member", ["/dev/zero", "../../dev/zero", "figures/../../../dev/zero", "a/../b.npz", ".hidden", ""]
)
def test_figures_refuses_a_manifest_member_outside_its_directory(member, run_dir, tmp_path, capsys):
    copy_run(run_dir, tmp_path)
    set_members(tmp_path / f"{PS}.manifest.json", {member: {"size": 1 << 40, "sha256": "0" * 64}})
    with no_hang():
        assert main(["figures", str(tmp_path)]) == 2
    err = one_line_error(capsys)
    assert "not a complete run" in err and "not a plain name" in err, err
    assert not (tmp_path / "figures").exists()


def test_figures_refuses_a_member_that_is_a_fifo(run_dir, tmp_path, capsys):
    copy_run(run_dir, tmp_path)
    js = tmp_path / f"{PS}.json"
    js.unlink()
    os.mkfifo(js)
    with no_hang():
        assert main(["figures", str(tmp_path)]) == 2
    assert f"member '{PS}.json' is not a regular file" in one_line_error(capsys)


def test_figures_refuses_a_member_that_links_to_a_device(run_dir, tmp_path, capsys):
    copy_run(run_dir, tmp_path)
    js = tmp_path / f"{PS}.json"
    js.unlink()
    js.symlink_to("/dev/zero")
    with no_hang():
        assert main(["figures", str(tmp_path)]) == 2
    assert "is not a regular file" in one_line_error(capsys)


def test_figures_refuses_a_manifest_that_is_a_fifo(run_dir, tmp_path, capsys):
    copy_run(run_dir, tmp_path)
    m = tmp_path / f"{PS}.manifest.json"
    m.unlink()
    os.mkfifo(m)
    with no_hang():
        assert main(["figures", str(tmp_path)]) == 2
    assert "not a regular manifest" in one_line_error(capsys)


def test_figures_refuses_a_run_file_that_is_a_fifo(tmp_path, capsys):
    os.mkfifo(tmp_path / "x.npz")
    with no_hang():
        assert main(["figures", str(tmp_path)]) == 2
    err = one_line_error(capsys)
    assert "x.npz: cannot read (a FIFO, not a regular run file)" in err, err


def test_animate_refuses_a_run_file_that_is_a_device(tmp_path, capsys):
    link = tmp_path / "zero.npz"
    link.symlink_to("/dev/zero")
    with no_hang():
        assert main(["animate", str(link), "--out", str(tmp_path / "a.gif")]) == 2
    assert "a device, not a regular run file" in one_line_error(capsys)
    assert not (tmp_path / "a.gif").exists()


def test_a_run_whose_arrays_are_too_large_uncompressed_is_refused_unread(run_dir, tmp_path, monkeypatch):
    monkeypatch.setattr(run_file, "MAX_RUN_BYTES", 1000)
    with pytest.raises(run_file.RunFileError, match="uncompressed, more than 1000"):
        run_file.load_run(run_dir / f"{PS}.npz")


def test_a_single_array_npy_is_not_a_run(tmp_path):
    np.save(tmp_path / "x.npz", np.zeros(3))
    with open(tmp_path / "x.npz.npy", "rb") as f:
        (tmp_path / "y.npz").write_bytes(f.read())
    with pytest.raises(run_file.RunFileError, match="y.npz: not a readable run file"):
        run_file.load_run(tmp_path / "y.npz")


# --------------------------------------------------------------------------- class 4: the model reference
def with_model_file(npz: Path, out: Path, ref) -> Path:
    with np.load(npz) as f:
        layout = json.loads(str(f["layout"]))
    layout["model_file"] = ref
    return resave(npz, out, layout=np.array(json.dumps(layout)))


@pytest.mark.parametrize("kind", ["absolute", "dotdot"])
def test_animate_never_opens_a_model_file_named_by_the_run(kind, run_dir, tmp_path, capsys):
    fifo = tmp_path / "model.toml"
    os.mkfifo(fifo)
    ref = str(fifo) if kind == "absolute" else os.path.relpath(fifo, data_path("models"))
    if kind == "dotdot":
        ref = "models/" + ref
        assert ".." in ref
    npz = with_model_file(run_dir / f"{PS}.npz", tmp_path / "x.npz", ref)
    out = tmp_path / "x.gif"
    with no_hang():
        assert main(["animate", str(npz), "--out", str(out), "--fps", "5", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert out.is_file() and err.count("\n") == 1 and "note: " in err and "is not a shipped model" in err, err


def test_the_rotor_arm_comes_from_a_shipped_model_or_the_users(run_dir, tmp_path):
    with np.load(run_dir / f"{PS}.npz") as f:
        a = {k: f[k] for k in f.files}
    shipped = A.load_model_file(data_path("models/paper.toml")).actuators.rotor_arm
    assert A.model_rotor_arm(a) == (shipped, "")
    other = tmp_path / "wide.toml"
    other.write_text(data_path("models/paper.toml").read_text().replace(f"rotor_arm = {shipped}", "rotor_arm = 0.4"))
    assert "rotor_arm = 0.4" in other.read_text()
    assert A.model_rotor_arm(a, other) == (0.4, "")
    b = {**a, "layout": np.array(json.dumps({**json.loads(str(a["layout"])), "model_file": str(other)}))}
    arm, note = A.model_rotor_arm(b)
    assert arm == A.ROTOR_ARM and str(other) in note  # named by data: not followed
    assert A.model_rotor_arm(b, other) == (0.4, "")  # given by the user: followed


def test_animate_model_argument_that_is_a_fifo_is_one_line(run_dir, tmp_path, capsys):
    fifo = tmp_path / "m.toml"
    os.mkfifo(fifo)
    with no_hang():
        assert (
            main(["animate", str(run_dir / f"{PS}.npz"), "--out", str(tmp_path / "a.gif"), "--model", str(fifo)]) == 2
        )
    assert "m.toml: cannot read model file (a FIFO, not a regular model file)" in one_line_error(capsys)
    assert not (tmp_path / "a.gif").exists()


def test_a_model_file_larger_than_an_input_is_refused(tmp_path):
    big = tmp_path / "big.toml"
    with open(big, "wb") as f:
        f.truncate(A.V.MAX_INPUT_BYTES + 1)
    with pytest.raises(A.model_file.ModelFileError, match="more than"):
        A.load_model_file(big)


# --------------------------------------------------------------------------- class 6: bounded frames
def test_a_run_spanning_3e5_s_is_refused_in_one_line_at_once(run_dir, tmp_path):
    """The issue's 350 kB npz whose t spans 3e5 s: refused before anything is drawn,
    naming the largest fps that fits; in a subprocess, peak memory < 500 MB."""
    with np.load(run_dir / f"{PS}.npz") as f:
        n = len(f["t"])
    npz = resave(run_dir / f"{PS}.npz", tmp_path / "long.npz", t=np.linspace(0.0, 3e5, n))
    code = textwrap.dedent(f"""
        import sys
        from qrm_toolchain.cli import main
        rc = main(["animate", {str(npz)!r}, "--out", {str(tmp_path / "long.gif")!r}, "--no-progress"])
        print(rc, int(next(ln.split()[1] for ln in open('/proc/self/status') if ln.startswith('VmHWM:'))))
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    rc, kb = map(int, r.stdout.split())
    assert rc == 2 and r.stderr.count("\n") == 1, r.stderr
    assert f"MAX_FRAMES = {A.MAX_FRAMES}" in r.stderr and "pass fps <= 0.0599" in r.stderr, r.stderr
    assert kb < 500 * 1024, kb
    assert not (tmp_path / "long.gif").exists()


def test_the_frame_bound_and_the_fps_that_fits():
    assert A.check_frame_count("r", 600.0 - 1 / 30, 30) == A.MAX_FRAMES
    with pytest.raises(ValueError, match=r"r: 600 s at 30 fps is 18001 frames, more than MAX_FRAMES"):
        A.check_frame_count("r", 600.0, 30)
    with pytest.raises(ValueError, match=r"more than 180000 frames"):
        A.check_frame_count("r", 1e300, 1e10)
    with pytest.raises(ValueError) as e:
        A.check_frame_count("r", 3e5, 30)
    fit = float(str(e.value).rsplit("<= ", 1)[1])
    assert A.frame_count(3e5, fit) <= A.MAX_FRAMES


def test_a_long_gif_is_streamed_in_bounded_memory(run_dir, tmp_path):
    """1,201 frames (120 s at 10 fps): every frame rendered and written, peak memory below
    what holding them would take (~0.3 MB each, as the old GIF writer did).  The fixed view:
    the writer's memory is the point, and it draws 6x faster than the following one."""
    with np.load(run_dir / f"{PS}.npz") as f:
        n = len(f["t"])
    npz = resave(run_dir / f"{PS}.npz", tmp_path / "long.npz", t=np.linspace(0.0, 120.0, n))
    out = tmp_path / "long.gif"
    code = textwrap.dedent(f"""
        import resource
        from qrm_toolchain.runtime.export.animation import animate
        animate({str(npz)!r}, {str(out)!r}, fps=10, size=(320, 240), follow=False)
        print(int(next(ln.split()[1] for ln in open('/proc/self/status') if ln.startswith('VmHWM:'))))
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    kb = int(r.stdout.split()[-1])
    assert kb < 400 * 1024, kb
    from PIL import Image

    with Image.open(out) as im:
        assert im.n_frames == 1201 and im.size == (320, 240)
        im.seek(5)
        assert im.info["duration"] == 100


def test_a_gif_plays_in_simulated_time(run_dir, tmp_path):
    from PIL import Image

    out = A.animate(run_dir / f"{PS}.npz", tmp_path / "x.gif", fps=30, size=(64, 48))
    with Image.open(out) as im:
        d = []
        for k in range(im.n_frames):
            im.seek(k)
            d.append(im.info["duration"])
    assert len(d) == 10 and d == A.gif_delays_ms(10, 30)


@pytest.mark.parametrize("size", [(100000, 100000), (7682, 480), (640, 4322)])
def test_a_frame_size_past_8k_is_refused(size, run_dir, tmp_path):
    with pytest.raises(ValueError, match=r"at most 7680 x 4320"):
        A.animate(run_dir / f"{PS}.npz", tmp_path / "x.gif", size=size)
    assert not (tmp_path / "x.gif").exists()


def test_cli_fps_takes_a_fraction(run_dir, tmp_path, capsys):
    out = tmp_path / "slow.gif"
    assert main(["animate", str(run_dir / f"{PS}.npz"), "--out", str(out), "--fps", "6.5", "--no-progress"]) == 0
    from PIL import Image

    with Image.open(out) as im:
        assert im.n_frames == 2  # 0.3 s at 6.5 fps: floor(1.95) + 1
    assert main(["animate", str(run_dir / f"{PS}.npz"), "--out", str(out), "--fps", "nan"]) == 2
    assert "--fps = 'nan'" in one_line_error(capsys)


# --------------------------------------------------------------------------- class 8: one check, one line
def nan_at(npz, key, index, value=np.nan):
    with np.load(npz) as f:
        x = f[key].copy()
    x[index] = value
    return x


def bad_runs(npz: Path):
    """(name, changes, the message's tail after 'x.npz: ')"""
    with np.load(npz) as f:
        t, n = f["t"].copy(), len(f["t"])
    t_dec = t.copy()
    t_dec[41] = t[40] - 0.002
    return [
        ("nan-eta_ee", dict(eta_ee=nan_at(npz, "eta_ee", (3, 1))), "eta_ee: must be finite (eta_ee[3, 1] = nan)"),
        ("nan-t", dict(t=nan_at(npz, "t", 7)), "t: must be finite (t[7] = nan)"),
        (
            "inf-chain",
            dict(chain_points=nan_at(npz, "chain_points", (0, 4), np.inf)),
            "chain_points: must be finite (chain_points[0, 4] = inf)",
        ),
        ("decreasing-t", dict(t=t_dec), f"t: must be increasing (t[41] = {t_dec[41]:.6g} <= t[40] = {t[40]:.6g})"),
        ("constant-t", dict(t=np.zeros(n)), "t: must be increasing (t[1] = 0 <= t[0] = 0)"),
        ("chain-n-0", dict(chain_points=np.zeros((n, 0))), f"array 'chain_points' has shape ({n}, 0)"),
        ("chain-one-point", dict(chain_points=np.zeros((n, 3))), f"array 'chain_points' has shape ({n}, 3)"),
        ("waypoints-1d", dict(waypoints_ee=np.zeros(3)), "array 'waypoints_ee' has shape (3,)"),
        ("nan-waypoint", dict(waypoints_ee=np.array([[0.0, np.nan, 1.0]])), "waypoints_ee: must be finite"),
        (
            "huge-q",
            dict(q=nan_at(npz, "q", (5, 0), 1.7e308)),
            "q: must be finite, at most 1e+100 in magnitude (q[5, 0] = 1.7e+308)",
        ),
        ("inf-gamma", dict(observer_gamma=np.array(np.inf)), "observer_gamma: must be finite (observer_gamma = inf)"),
        ("bad-params", dict(params=np.array('{"g": "x"}')), "array 'params' is not the run's parameters"),
    ]


CASES = [
    "nan-eta_ee",
    "nan-t",
    "inf-chain",
    "decreasing-t",
    "constant-t",
    "chain-n-0",
    "chain-one-point",
    "waypoints-1d",
    "nan-waypoint",
    "huge-q",
    "inf-gamma",
    "bad-params",
]


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("command", ["figures", "animate"])
def test_a_bad_run_is_one_line_naming_the_file_and_the_array(case, command, run_dir, tmp_path, capsys):
    ((changes, tail),) = [(c, t) for name, c, t in bad_runs(run_dir / f"{PS}.npz") if name == case]
    npz = resave(run_dir / f"{PS}.npz", tmp_path / "x.npz", **changes)
    argv = (
        ["figures", str(tmp_path)]
        if command == "figures"
        else ["animate", str(npz), "--out", str(tmp_path / "x.gif"), "--no-progress"]
    )
    with no_hang():
        assert main(argv) == 2
    err = one_line_error(capsys)
    assert f"{npz}: {tail}" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.npz"]  # nothing written


@pytest.mark.parametrize("name", ["a}$\\frac{", "x" * 40, "", "1st"])
def test_a_joint_name_that_is_not_a_model_files_is_one_line(name, run_dir, tmp_path, capsys):
    with np.load(run_dir / f"{PS}.npz") as f:
        layout = json.loads(str(f["layout"]))
    layout["joint_names"] = [name, *layout["joint_names"][1:]]
    resave(run_dir / f"{PS}.npz", tmp_path / "x.npz", layout=np.array(json.dumps(layout)))
    assert main(["figures", str(tmp_path)]) == 2
    assert "x.npz: layout: joint name" in one_line_error(capsys)


def test_a_result_in_memory_is_checked_by_the_same_function(result):
    import dataclasses

    arrays = {**result.arrays, "eta_ee": result.arrays["eta_ee"].copy()}
    arrays["eta_ee"][2, 0] = np.nan
    bad = dataclasses.replace(result, arrays=arrays)
    not_finite = r"run 'point-stabilization': eta_ee: must be finite \(eta_ee\[2, 0\]"
    with pytest.raises(run_file.RunFileError, match=not_finite):
        run_file.run_arrays(bad)
    with pytest.raises(run_file.RunFileError, match="eta_ee: must be finite"):
        bad.plot()
    assert run_file.run_arrays(result)[1] == PS


def test_a_good_run_still_plots_and_animates(run_dir, tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    copy_run(run_dir, d)
    assert main(["figures", str(d)]) == 0
    assert (d / "figures" / f"{PS}-path3d.png").is_file()
    assert main(["animate", str(d / f"{PS}.npz"), "--out", str(tmp_path / "a.gif"), "--no-progress"]) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("member", ["/dev/zero", "../../dev/zero", "fifo", "link", "sub/../../x"])
def test_verify_manifest_reads_only_plain_regular_members(tmp_path, member):
    """formats.outputs.verify_manifest (every manifest reader: runs, units): a member named
    outside its directory, a FIFO or a link is refused in one line, never opened to block."""
    from qrm_toolchain.formats import outputs as _fs

    os.mkfifo(tmp_path / "fifo")
    os.symlink("/dev/zero", tmp_path / "link")
    manifest = tmp_path / "x.manifest.json"
    manifest.write_text(json.dumps({"name": "x", "files": {member: {"size": 10, "sha256": "0" * 64}}}))
    with no_hang(10):
        problem = _fs.verify_manifest(manifest)
    assert problem and "\n" not in problem
    assert ("not a plain name" in problem) or ("not a regular member" in problem) or ("symbolic link" in problem)
