"""`qrm export-mjcf`: runtime/export/mjcf.py's MJCF file of a model (docs/mjcf.md).

* The written file, compiled by MuJoCo, has the generated model's dynamics
  (runtime.load_model: M, C q' + G, forward dynamics) at random states, for every
  example model: worst relative error (max|a - b| / max|b| per state) <= 1e-9.
* The picture is there (hub, four rotor discs at the rotor arm in the mixer's plus
  layout, one capsule per link to the next joint or the end effector, the end-effector
  site) and is massless: the bodies' masses and inertias are the model's, and the same
  file with MuJoCo deriving inertia from the geoms is not.
* Names are escaped; a wrong --out suffix is a one-line error; a failed write leaves
  the previous file and no temporary.
* A MuJoCo warning in the test suite writes no MUJOCO_LOG.TXT into the repository.
* A tracking camera and a light on the quadrotor follow it: rendered headless (EGL) from
  that camera with the vehicle flown away from the origin, the vehicle and its arm fill a
  good part of the frame, while MuJoCo's default free camera shows only the floor.
"""

from __future__ import annotations

import dataclasses
import errno
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pytest
from mujoco_plant import MujocoQRM
from test_examples_mujoco import rel, sample_states

from qrm_toolchain.formats.model_file import DEFAULT_MODEL, load
from qrm_toolchain.runtime import load_model
from qrm_toolchain.runtime.export.mjcf import ROTORS, mjcf_xml, write_mjcf
from qrm_toolchain.runtime.model.sets import GENERATED

ROOT = Path(__file__).resolve().parent.parent
MODEL_FILES = sorted((ROOT / "models").glob("*.toml"))
EXAMPLES = [p.stem for p in MODEL_FILES]
TOL = 1e-9
N_STATES = 1000


def compiled(path: Path) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(path))


def geoms(mm: mujoco.MjModel, prefix: str) -> list[int]:
    return [i for i in range(mm.ngeom) if (mujoco.mj_id2name(mm, mujoco.mjtObj.mjOBJ_GEOM, i) or "").startswith(prefix)]


def body_id(mm, name: str) -> int:
    return mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_BODY, name)


# --- dynamics ------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", EXAMPLES)
def test_exported_file_has_the_generated_dynamics(name, tmp_path):
    path = ROOT / "models" / f"{name}.toml"
    out = write_mjcf(path, tmp_path / f"{name}.xml")
    plant = MujocoQRM(load(path))
    assert plant.mjcf == out.read_text(encoding="utf-8")  # the plant runs the exported file
    rt = load_model(path)
    q, qd, tau = sample_states(np.random.default_rng(7 + EXAMPLES.index(name)), N_STATES, rt.nq)
    M, bias, qdd = (np.asarray(a) for a in (rt.mass_matrix(q), rt.bias(q, qd), rt.forward_dynamics(q, qd, tau)))
    worst = dict.fromkeys(("M", "C qd + G", "qdd"), 0.0)
    for i in range(N_STATES):
        worst["M"] = max(worst["M"], rel(plant.mj_mass_matrix(q[i]), M[i]))
        worst["C qd + G"] = max(worst["C qd + G"], rel(plant.mj_bias(q[i], qd[i]), bias[i]))
        worst["qdd"] = max(worst["qdd"], rel(plant.mj_forward_dynamics(q[i], qd[i], tau[i]), qdd[i]))
    print(
        f"\n{name}: exported MJCF vs generated model, worst relative error over {N_STATES} "
        "states: " + ", ".join(f"{k} {v:.1e}" for k, v in worst.items())
    )
    assert max(worst.values()) <= TOL, worst


def test_visual_mass_would_change_the_dynamics(tmp_path):
    """The geoms have volume: were MuJoCo to take inertia from them (inertiafromgeom
    true), the bodies' masses would not be the model's -- the compiler flag is what
    keeps the picture out of the dynamics."""
    m = load()
    text = mjcf_xml(m)
    assert 'inertiafromgeom="false"' in text
    mm = mujoco.MjModel.from_xml_string(text.replace('inertiafromgeom="false"', 'inertiafromgeom="true"'))
    assert abs(mm.body_mass[body_id(mm, "quadrotor")] - m.mass) > 1e-3


# --- the picture ---------------------------------------------------------------------------------


@pytest.mark.parametrize("name", EXAMPLES)
def test_visual_geometry_is_present_and_massless(name, tmp_path):
    m = load(ROOT / "models" / f"{name}.toml")
    mm = compiled(write_mjcf(m, tmp_path / "robot.xml"))
    quad, arm = body_id(mm, "quadrotor"), m.actuators.rotor_arm
    rotors = geoms(mm, "rotor")
    assert len(rotors) == 4
    assert all(mm.geom_type[i] == mujoco.mjtGeom.mjGEOM_CYLINDER and mm.geom_bodyid[i] == quad for i in rotors)
    assert np.allclose([mm.geom_pos[i][:2] for i in rotors], np.multiply(ROTORS, arm), rtol=0, atol=1e-15)
    assert len(geoms(mm, "hub")) == 1
    links = geoms(mm, "link")
    assert len(links) == len(m.links)
    origins = [j.origin for j in m.joints]
    for k, (i, g) in enumerate(zip(links, (g for g, j in enumerate(m.joints) if j.link)), start=1):
        assert mm.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE and mm.geom_bodyid[i] == body_id(mm, f"link{k}")
        tip = m.end_effector if g + 1 == len(m.joints) else origins[g + 1]
        assert 2 * mm.geom_size[i][1] == pytest.approx(np.linalg.norm(tip), rel=1e-12)  # half-length
    assert mm.nsite == 1 and np.allclose(mm.site_pos[0], m.end_effector, rtol=0, atol=0)
    # massless picture: nothing collides, the bodies are the model's bodies
    assert not mm.geom_contype.any() and not mm.geom_conaffinity.any()
    assert np.allclose(mm.body_mass[1:], [m.mass, *(b.mass for b in m.links)], rtol=1e-15, atol=0)
    moments = [np.linalg.eigvalsh(J) for J in (m.inertia, *(b.inertia for b in m.links))]
    assert np.allclose(np.sort(mm.body_inertia[1:], axis=1), moments, rtol=1e-12, atol=0)


def test_names_are_escaped():
    m = load()
    hostile = "a\"<b>&'c"
    joints = tuple(dataclasses.replace(j, name=f"{j.name}{hostile}") for j in m.joints)
    text = mjcf_xml(dataclasses.replace(m, name=hostile, joints=joints))
    assert hostile not in text  # never raw in the text
    root = ET.fromstring(text)  # well-formed
    assert root.get("model") == hostile
    assert [j.get("name") for j in root.find("worldbody").iter("joint")][6:] == [j.name for j in joints]
    mm = mujoco.MjModel.from_xml_string(text)
    assert mujoco.mj_id2name(mm, mujoco.mjtObj.mjOBJ_JOINT, 7) == joints[1].name


# --- what the model argument may be --------------------------------------------------------------


def test_model_forms_agree():
    """None, the paper's file and the checked-in generated directory: the same text; a
    derived directory gives its model file's text."""
    assert mjcf_xml() == mjcf_xml(DEFAULT_MODEL) == mjcf_xml(GENERATED) == mjcf_xml(str(GENERATED))
    three = ROOT / "models" / "three_joint.toml"
    derived = load_model(three).directory
    assert derived.resolve() != GENERATED.resolve()
    assert mjcf_xml(derived) == mjcf_xml(three) != mjcf_xml()
    with pytest.raises(TypeError, match=r"^model = 3: must be None, a model file"):
        mjcf_xml(3)


# --- writing -------------------------------------------------------------------------------------


@pytest.mark.parametrize("out", ["robot.txt", "robot", "robot.xml.bak", "robot.XML"])
def test_a_wrong_suffix_is_a_one_line_error(tmp_path, out):
    target = tmp_path / "sub" / out
    with pytest.raises(ValueError) as e:
        write_mjcf(None, target)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"out = {str(target)!r}: ") and ".xml" in msg
    assert not (tmp_path / "sub").exists()
    with pytest.raises(ValueError, match=r"^out = None: .*\.xml"):
        write_mjcf()


def test_write_makes_the_directory_and_returns_the_path(tmp_path):
    out = tmp_path / "a" / "b" / "paper.xml"
    assert write_mjcf(None, out) == out
    assert out.read_text(encoding="utf-8") == mjcf_xml()
    assert sorted(p.name for p in out.parent.iterdir()) == ["paper.xml"]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    """The disk fills at the fsync: the previous export stays, whole; nothing else is left."""
    out = tmp_path / "robot.xml"
    out.write_text("previous export\n")

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError, match="No space left"):
        write_mjcf(None, out)
    assert out.read_text() == "previous export\n"
    assert [p.name for p in tmp_path.iterdir()] == ["robot.xml"]


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes into a read-only directory")
def test_a_read_only_directory_leaves_no_file(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(PermissionError):
            write_mjcf(None, ro / "robot.xml")
        assert list(ro.iterdir()) == []
    finally:
        ro.chmod(0o755)


# --- MuJoCo's log ---------------------------------------------------------------------------------


def _stat(path: Path):
    try:
        s = path.stat()
    except FileNotFoundError:
        return None
    return s.st_size, s.st_mtime_ns


def test_a_mujoco_warning_writes_no_log_into_the_repository(mujoco_log, monkeypatch):
    """A NaN velocity makes mj_step warn; run from the repository root (where MuJoCo's
    default log would land), the warning reaches the session's log and the root has no
    new MUJOCO_LOG.TXT."""
    root_log = ROOT / "MUJOCO_LOG.TXT"
    before = _stat(root_log)
    monkeypatch.chdir(ROOT)
    plant = MujocoQRM()
    plant.data.qvel[0] = np.nan
    mujoco.mj_step(plant.model, plant.data)
    assert plant.data.warning[mujoco.mjtWarning.mjWARN_BADQVEL].number >= 1
    assert "Nan, Inf or huge value in QVEL" in mujoco_log.read_text(encoding="utf-8")
    assert _stat(root_log) == before, f"{root_log} was written"


# --- viewing -------------------------------------------------------------------------------------


# Rendered in a child process: MuJoCo picks its GL backend from MUJOCO_GL once, at import, and a
# backend without a display aborts the process rather than raising.
RENDER = """
import sys, mujoco, numpy as np
mm = mujoco.MjModel.from_xml_path(sys.argv[1])
d = mujoco.MjData(mm)
d.qpos[:3] = (2.0, 1.0, 3.0)
mujoco.mj_forward(mm, d)
r = mujoco.Renderer(mm, 240, 320)
r.enable_segmentation_rendering()
out = []
for camera in ("track", -1):
    r.update_scene(d, camera=camera)
    seg = r.render()
    out.append(np.where(seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 0], -1))
np.save(sys.argv[2], np.stack(out))
"""


def _segmentations(path: Path, tmp_path: Path) -> tuple[np.ndarray, np.ndarray]:
    """The geom id drawn at each pixel (-1: none) from the tracking camera and from MuJoCo's
    default free camera, the vehicle flown to (2, 1, 3); skipped where MuJoCo cannot render
    offscreen (no EGL)."""
    import subprocess
    import sys

    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), PYOPENGL_PLATFORM="egl")
    done = subprocess.run(
        [sys.executable, "-c", RENDER, str(path), str(tmp_path / "seg.npy")], env=env, capture_output=True, timeout=120
    )
    if done.returncode != 0:
        pytest.skip(f"MuJoCo cannot render offscreen here: {done.stderr.decode(errors='replace').strip()[-200:]}")
    track, free = np.load(tmp_path / "seg.npy")
    return track, free


@pytest.mark.parametrize("name", ["paper", "three_joint", "six_joint"])
def test_the_tracking_camera_frames_the_vehicle(name, tmp_path):
    path = write_mjcf(ROOT / "models" / f"{name}.toml", tmp_path / "robot.xml")
    mm = compiled(path)
    quad = body_id(mm, "quadrotor")
    cam = mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_CAMERA, "track")
    light = mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_LIGHT, "key")
    trackcom = mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    assert cam >= 0 and mm.cam_bodyid[cam] == quad and mm.cam_mode[cam] == trackcom
    assert light >= 0 and mm.light_bodyid[light] == quad and mm.light_mode[light] == trackcom
    track, free = _segmentations(path, tmp_path)
    ground = mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_GEOM, "ground")
    vehicle = np.isin(track, [ground, -1], invert=True)
    assert vehicle.mean() > 0.03  # hub, rotors and arm: a good part of the pixels
    rows, cols = np.nonzero(vehicle)
    assert np.ptp(rows) > 0.3 * vehicle.shape[0]  # spanning a third of the frame's height at least
    assert 0.3 < cols.mean() / vehicle.shape[1] < 0.7  # near the middle
    assert np.isin(free, [ground, -1]).all()  # the default view: only the floor (what the camera fixes)
