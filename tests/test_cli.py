"""The `qrm` command: one grammar, help for every option, plain lines on a pipe, a quiet
exit when the pipe closes, and the inspection commands (missions, model)."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from qrm_toolchain import __version__
from qrm_toolchain.cli import main, parser
from qrm_toolchain.formats import model_file as MF
from qrm_toolchain.formats import terminal as _progress
from qrm_toolchain.formats.resources import data_dir

QRM = [sys.executable, "-m", "qrm_toolchain"]
SCRIPT = Path(sys.executable).with_name("qrm")  # the console script of the install
SUBCOMMANDS = {
    "derive",
    "simulate",
    "figures",
    "sweep",
    "missions",
    "models",
    "sweeps",
    "model",
    "export-mjcf",
    "animate",
    "export-controller",
    "plan",
}


def _subparsers(p: argparse.ArgumentParser):
    for action in p._actions:
        if isinstance(action, argparse._SubParsersAction):
            yield from action.choices.items()


def _walk(p, path=("qrm",)):
    yield path, p
    for name, sp in _subparsers(p):
        yield from _walk(sp, (*path, name))


def test_the_console_script_is_installed_and_answers():
    r = subprocess.run([str(SCRIPT), "--version"], capture_output=True, text=True, check=True)
    assert r.stdout == f"qrm {__version__}\n"


def test_every_subcommand_and_option_has_help():
    p = parser()
    assert {name for name, _ in _subparsers(p)} == SUBCOMMANDS
    derive = {name for name, _ in _subparsers(dict(_subparsers(p))["derive"])}
    assert derive == {"check", "generate", "from-urdf", "from-mjcf"}
    missing = []
    for path, sp in _walk(p):
        assert sp.description or path == ("qrm",), f"{' '.join(path)}: no description"
        for action in sp._actions:
            if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            if not action.help:
                missing.append(f"{' '.join(path)} {action.dest}")
        for sub in (a for a in sp._actions if isinstance(a, argparse._SubParsersAction)):
            missing += [f"{' '.join(path)} {c.dest}" for c in sub._choices_actions if not c.help]
    assert not missing, f"options without help: {missing}"


@pytest.mark.parametrize(
    "argv",
    [
        ["--help"],
        ["derive", "--help"],
        ["derive", "check", "--help"],
        ["simulate", "--help"],
        ["animate", "--help"],
        ["export-mjcf", "--help"],
    ],
)
def test_help_exits_zero(argv, capsys):
    assert main(argv) == 0
    assert "usage: qrm" in capsys.readouterr().out


def test_a_bad_command_is_one_line_and_status_2(capsys):
    assert main(["fly"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("qrm: error: ") and "'fly'" in err and err.count("\n") == 1


def test_missions_lists_every_shipped_mission_in_one_line_each(capsys):
    assert main(["missions"]) == 0
    lines = capsys.readouterr().out.splitlines()
    shipped = sorted(p.stem for p in data_dir("missions").glob("*.toml"))
    assert [ln.split()[0] for ln in lines] == shipped
    for ln in lines:
        data = tomllib.loads((data_dir("missions") / f"{ln.split()[0]}.toml").read_text())
        assert data["description"] in ln and f"{float(data['duration']):.1f} s" in ln


@pytest.mark.parametrize("name", ["paper", "three_joint", "six_joint"])
def test_model_summary_has_bodies_joints_parameters_mass_and_hover_thrust(name, capsys):
    path = data_dir("models") / f"{name}.toml"
    assert main(["model", str(path)]) == 0
    out = capsys.readouterr().out
    m = MF.load(path)
    total = m.mass + sum(b.mass for b in m.links)
    assert f"joints ({len(m.joints)})" in out and all(f"    {j} " in out for j in m.joint_names)
    assert f"bodies ({1 + len(m.links)})" in out
    assert f"parameters ({len(m.param_names)}): {', '.join(m.param_names)}" in out
    assert f"total mass: {total:g} kg; hover thrust m g = {total * m.gravity:.4g} N" in out


def test_model_summary_prints_each_joints_limits(tmp_path, capsys):
    text = (data_dir("models") / "paper.toml").read_text()
    path = tmp_path / "limited.toml"
    path.write_text(
        text.replace(
            "axis = [0.0, 1.0, 0.0]",
            "axis = [0.0, 1.0, 0.0]\n[arm.joints.limits]\nlower = -1.5708\nupper = 2.3562\nvelocity = 3.15",
            1,
        )
    )
    assert main(["model", str(path)]) == 0
    lines = capsys.readouterr().out.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.lstrip().startswith("theta2 "))
    assert lines[i + 1].split() == [
        "limits:",
        "position",
        "[-1.5708,",
        "2.3562]",
        "rad,",
        "effort",
        "10",
        "N",
        "m",
        "([actuators]",
        "max_joint_torque),",
        "velocity",
        "3.15",
        "rad/s",
    ]
    assert sum("limits:" in ln for ln in lines) == 1  # theta1 has none: no line for it


def test_model_of_a_bad_file_is_one_line_status_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text((data_dir("models") / "paper.toml").read_text().replace("mass = 5.0", "mass = -5.0"))
    assert main(["model", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("qrm: error: ") and "-5.0" in err and err.count("\n") == 1


@pytest.mark.parametrize("argv", [["missions"], ["model"], ["derive", "check", "--out", "{tmp}"]])
def test_a_closed_pipe_exits_quietly(argv, tmp_path):
    """`qrm ... | head` with head gone: no traceback, no message, status 141 (128 + SIGPIPE)."""
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    r, w = os.pipe()
    os.close(r)  # the reader has gone before anything is written
    try:
        p = subprocess.run([*QRM, *argv], stdout=w, stderr=subprocess.PIPE, text=True, timeout=300)
    finally:
        os.close(w)
    assert p.stderr == "" and p.returncode == 141


def test_piped_output_is_plain_lines(tmp_path):
    """No progress bar and no carriage return when stdout and stderr are pipes."""
    p = subprocess.run(
        [*QRM, "simulate", "point-stabilization", "--duration", "0.5", "--no-figures", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
    assert "\r" not in p.stdout + p.stderr and p.stderr == ""
    assert p.stdout.startswith("point-stabilization: completed")


def test_a_bar_is_drawn_on_a_terminal_only(monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    monkeypatch.delenv("QRM_PROGRESS", raising=False)
    assert _progress.wanted(True) and not _progress.wanted(False)
    assert not _progress.bar(10, "x").disable
    monkeypatch.setenv("QRM_PROGRESS", "0")
    assert not _progress.wanted(True) and _progress.bar(10, "x").disable
    monkeypatch.delenv("QRM_PROGRESS")
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    assert not _progress.wanted(True) and _progress.bar(10, "x").disable


def test_export_mjcf_writes_a_model_mujoco_compiles(tmp_path, capsys):
    mujoco = pytest.importorskip("mujoco")
    out = tmp_path / "viz" / "arm.xml"
    assert main(["export-mjcf", str(data_dir("models") / "three_joint.toml"), "--out", str(out)]) == 0
    assert f"python -m mujoco.viewer --mjcf {out}" in capsys.readouterr().out
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.nv == MF.load(data_dir("models") / "three_joint.toml").nq


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["export-mjcf", "--out", "{tmp}/arm.txt"], ".xml"),
        (["animate", "{tmp}/none.npz", "--out", "{tmp}/a.gif"], "none.npz"),
        (["animate", "{run}", "--out", "{tmp}/a.avi"], ".avi"),
        (["animate", "{run}", "--out", "{tmp}/a.gif", "--fps", "0"], "--fps"),
    ],
)
def test_visual_commands_refuse_bad_input_in_one_line(argv, needle, tmp_path, capsys, short_run):
    argv = [a.replace("{tmp}", str(tmp_path)).replace("{run}", str(short_run)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("qrm: error: ") and needle in err and err.count("\n") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing written


def test_animate_renders_a_logged_run(tmp_path, capsys, short_run):
    from PIL import Image

    out = tmp_path / "run.gif"
    assert main(["animate", str(short_run), "--out", str(out), "--fps", "10"]) == 0
    assert capsys.readouterr().out == f"  wrote {out}\n"
    with Image.open(out) as im:
        assert im.n_frames == 6  # 0.5 s at 10 fps: floor(5) + 1


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    from qrm_toolchain import runtime

    d = tmp_path_factory.mktemp("run")
    runtime.simulate("point-stabilization", duration=0.5).save(d)
    return d / "point-stabilization.npz"


def test_a_long_step_shows_its_elapsed_time_and_a_short_one_nothing(terminal_stderr):
    import time

    term = terminal_stderr()
    with _progress.activity("compiling", delay=0.2):
        pass  # a cached step: under the delay
    assert term.text == ""
    with _progress.activity("compiling", delay=0.2):
        time.sleep(1.2)
    assert "compiling 00:01" in term.text


def test_the_method_choices_are_the_integrators():
    """`--method` lists its choices as a literal (importing the integrators would load
    CasADi for every `qrm --help`); they must be the integrators' one list."""
    from qrm_toolchain.runtime.simulation.integrators import METHODS

    simulate = dict(_subparsers(parser()))["simulate"]
    (method,) = [a for a in simulate._actions if a.dest == "method"]
    assert tuple(method.choices) == METHODS
