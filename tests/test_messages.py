"""Defaults and messages (issue 22, item 5): a sweep's default worker count is the CPUs the
process may use; one refusal is worded one way whatever command refuses it; an option is
named once in its refusal; a missing extra is bad input naming the extra; the summary
line prints what the mission measures; a status line leaves nothing on the terminal."""

from __future__ import annotations

import errno
import fcntl
import os
import pty
import re
import struct
import subprocess
import sys
import termios
from pathlib import Path

import pytest

from qrm_toolchain.cli import main
from qrm_toolchain.formats import outputs as _fs
from qrm_toolchain.formats import terminal as _terminal
from qrm_toolchain.formats.resources import data_dir
from qrm_toolchain.runtime.sweep import executors

QRM = [sys.executable, "-m", "qrm_toolchain"]
ENV = {**os.environ, "QRM_PROGRESS": "0"}


def _qrm(*argv, env=ENV, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([*QRM, *map(str, argv)], capture_output=True, text=True, timeout=600, env=env, **kw)


# --------------------------------------------------------------------------- workers
def test_the_default_worker_count_is_the_cpu_affinity(monkeypatch):
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 3, 5}, raising=False)
    assert executors.default_workers() == 3
    monkeypatch.delattr(os, "sched_getaffinity", raising=False)  # macOS, Windows
    monkeypatch.setattr(os, "cpu_count", lambda: 7)
    assert executors.default_workers() == 7
    monkeypatch.setattr(os, "cpu_count", lambda: None)  # "cannot be determined"
    assert executors.default_workers() == 1


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity on this system")
def test_a_sweep_runs_on_the_cpus_it_may_use_unless_told(tmp_path):
    """`qrm sweep` started on one CPU (taskset -c 0) uses one worker; --workers overrides."""
    one_cpu = {min(os.sched_getaffinity(0))}
    p = _qrm("sweep", "smoke", "--out", tmp_path / "a", preexec_fn=lambda: os.sched_setaffinity(0, one_cpu))
    assert p.returncode == 0, p.stderr
    assert p.stdout.splitlines()[0].endswith("(processes, 1 worker), 0 crashed"), p.stdout
    p = _qrm("sweep", "smoke", "--out", tmp_path / "b", "--workers", "2", "--executor", "threads")
    assert p.returncode == 0, p.stderr
    assert "(threads, 2 workers)" in p.stdout.splitlines()[0]


# --------------------------------------------------------------------------- --out
OUT_DIR_COMMANDS = {
    "simulate": ["simulate", "point-stabilization", "--duration", "0.01", "--no-figures", "--out"],
    "sweep": ["sweep", "smoke", "--out"],
    "export-controller": ["export-controller", "--out"],
    "plan": ["plan", "point-stabilization", "--out"],
    "derive check": ["derive", "check", "--out"],
    "derive generate": ["derive", "generate", "--out"],
}


@pytest.mark.parametrize("where", ["file", "under-a-file"])
@pytest.mark.parametrize("command", list(OUT_DIR_COMMANDS))
def test_an_out_directory_is_refused_in_one_wording(command, where, tmp_path, capsys):
    """The same --out refused by any command: the same line after the program's name,
    exit 2, and nothing written (the file in the way keeps its bytes)."""
    if command.startswith("derive"):
        pytest.importorskip("sympy")
    blocker = tmp_path / "taken"
    blocker.write_bytes(b"a file, not a directory")
    out = blocker if where == "file" else blocker / "sub"
    assert main([*OUT_DIR_COMMANDS[command], str(out)]) == 2
    err = capsys.readouterr().err
    why = "it is a file" if where == "file" else f"{str(blocker)!r} is a file"
    prog = "qrm derive" if command.startswith("derive") else "qrm"
    assert err == f"{prog}: error: --out = {str(out)!r}: output directory is not writable ({why})\n"
    assert [p.name for p in tmp_path.iterdir()] == ["taken"] and blocker.read_bytes() == b"a file, not a directory"


@pytest.mark.parametrize("command", ["export-mjcf", "animate"])
def test_a_file_under_a_file_is_refused_in_the_same_wording(command, tmp_path, capsys, short_run):
    """A file --out whose directory cannot be made (a file is in the way): bad input in the
    --out wording naming the file (it was 'cannot complete (File exists)', exit 1)."""
    blocker = tmp_path / "taken"
    blocker.write_bytes(b"")
    out = blocker / "sub" / ("arm.xml" if command == "export-mjcf" else "run.gif")
    argv = (
        ["export-mjcf", "--out", str(out)]
        if command == "export-mjcf"
        else ["animate", str(short_run), "--out", str(out)]
    )
    assert main(argv) == 2
    assert capsys.readouterr().err == (
        f"qrm: error: --out = {str(out)!r}: output directory is not writable ({str(blocker)!r} is a file)\n"
    )
    assert [p.name for p in tmp_path.iterdir()] == ["taken"]


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["export-mjcf", "--out", "{tmp}/arm.txt"], "must be a file path ending in .xml"),
        (["animate", "{run}", "--out", "{tmp}/run.avi"], "suffix '.avi' is not one of .mp4, .gif"),
    ],
)
def test_a_library_refusal_names_the_commands_option(argv, needle, tmp_path, capsys, short_run):
    """write_mjcf's and animate's parameter is ``out``; at the command line it is --out."""
    argv = [a.replace("{tmp}", str(tmp_path)).replace("{run}", str(short_run)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"qrm: error: --out = {argv[argv.index('--out') + 1]!r}: {needle}"), err


def test_export_controller_names_its_options(tmp_path, capsys):
    assert main(["export-controller", "--out", str(tmp_path / "c"), "--mission", "no-such-mission"]) == 2
    assert capsys.readouterr().err.startswith("qrm: error: --mission = 'no-such-mission': unknown mission")
    assert main(["export-controller", "--out", str(tmp_path / "c"), "--model", "no_such_model"]) == 2
    assert capsys.readouterr().err.startswith("qrm: error: --model = 'no_such_model': unknown model")


def test_a_dask_sweep_is_quiet_when_another_cluster_holds_the_port(tmp_path):
    """dask's scheduler binds port 8787 even without its dashboard, and warns when it is
    taken: the sweep's stderr stays empty (one line per failure, nothing on success)."""
    pytest.importorskip("dask.distributed")
    import socket

    with socket.socket() as s:
        try:
            s.bind(("", 8787))
        except OSError:
            pass  # held already: the case itself
        else:
            s.listen()
        p = _qrm("sweep", "smoke", "--executor", "dask", "--workers", "1", "--out", tmp_path)
    assert p.returncode == 0 and p.stderr == "", p.stderr


def test_an_out_directory_the_system_refuses_says_why(tmp_path, monkeypatch):
    """A directory that cannot be made (permissions, a read-only file system): the system's
    reason, in the same wording; checking without creating finds it too."""

    def refuse(self, *a, **k):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(self))

    monkeypatch.setattr(Path, "mkdir", refuse)
    with pytest.raises(_fs.OutputError) as e:
        _fs.check_output_dir(tmp_path / "o")
    assert str(e.value) == f"--out = {str(tmp_path / 'o')!r}: output directory is not writable (Permission denied)"
    monkeypatch.undo()
    monkeypatch.setattr(os, "access", lambda path, mode: False)
    with pytest.raises(_fs.OutputError, match=r"output directory is not writable \(Permission denied\)$"):
        _fs.check_output_dir(tmp_path / "o" / "p", create=False)
    assert list(tmp_path.iterdir()) == []


def test_checking_an_out_directory_without_creating_it_writes_nothing(tmp_path):
    assert _fs.check_output_dir(tmp_path / "a" / "b", create=False) == tmp_path / "a" / "b"
    assert list(tmp_path.iterdir()) == []
    assert _fs.check_output_dir(tmp_path / "a" / "b").is_dir()
    assert list((tmp_path / "a" / "b").iterdir()) == []  # the probe is gone


# --------------------------------------------------------------------------- the option once
@pytest.mark.parametrize(
    "argv, option",
    [
        (["sweep", "smoke", "--workers", "0"], "--workers"),
        (["sweep", "smoke", "--workers", "two"], "--workers"),
        (["simulate", "point-stabilization", "--out", "o", "--duration", "-1"], "--duration"),
        (["simulate", "point-stabilization", "--out", "o", "--dt", "nan"], "--dt"),
        (["animate", "run.npz", "--out", "a.gif", "--fps", "0"], "--fps"),
        (["simulate", "point-stabilization", "--out", ""], "--out"),
    ],
)
def test_a_refused_option_is_named_once(argv, option, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    value = argv[argv.index(option) + 1]
    assert err.startswith(f"qrm: error: {option} = {value!r}: must be "), err
    assert err.count(option) == 1, err


def test_a_count_is_refused_in_one_wording_whatever_is_wrong(capsys):
    rules = set()
    for value in ("0", "x", "4097", "-3", "1.5"):
        assert main(["sweep", "smoke", "--workers", value]) == 2
        rules.add(capsys.readouterr().err.split(": ", 3)[-1])
    assert rules == {"must be an integer in [1, 4096]\n"}


def test_argparse_own_errors_keep_naming_the_argument(capsys):
    """A refusal the argument type did not word (a choice) keeps argparse's prefix: the
    option is still named, once."""
    assert main(["sweep", "smoke", "--executor", "mpi"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("qrm: error: argument --executor: invalid choice: 'mpi'") and err.count("--executor") == 1


# --------------------------------------------------------------------------- the [video] extra
BLOCK_FFMPEG = (
    "import sys; sys.modules['imageio_ffmpeg'] = None; from qrm_toolchain.cli import main; sys.exit(main(sys.argv[1:]))"
)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    p = _qrm("simulate", "point-stabilization", "--duration", "0.2", "--no-figures", "--out", d)
    assert p.returncode == 0, p.stderr
    return d / "point-stabilization.npz"


def test_an_mp4_without_the_video_extra_is_bad_input_naming_it(short_run, tmp_path):
    out = tmp_path / "new" / "run.mp4"
    p = subprocess.run(
        [sys.executable, "-c", BLOCK_FFMPEG, "animate", str(short_run), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        env=ENV,
    )
    assert p.returncode == 2, p.stderr
    assert p.stderr == "qrm: error: animate to .mp4 needs imageio-ffmpeg: pip install 'qrm-toolchain[video]'\n"
    assert p.stdout == "" and list(tmp_path.iterdir()) == []  # refused before anything is made
    gif = tmp_path / "run.gif"  # a GIF needs nothing more
    p = subprocess.run(
        [sys.executable, "-c", BLOCK_FFMPEG, "animate", str(short_run), "--out", str(gif), "--fps", "5"],
        capture_output=True,
        text=True,
        timeout=300,
        env=ENV,
    )
    assert p.returncode == 0 and gif.is_file(), p.stderr


def test_the_writer_refusal_is_bad_input_even_past_the_check(short_run, tmp_path, monkeypatch, capsys):
    """The extra found by the command's check but not importable by the writer (removed in
    between, broken): the same line, exit 2, no half-written file."""
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: object() if name == "imageio_ffmpeg" else real(name, *a)
    )
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    assert main(["animate", str(short_run), "--out", str(tmp_path / "run.mp4"), "--no-progress"]) == 2
    assert capsys.readouterr().err == (
        "qrm: error: animate to .mp4 needs imageio-ffmpeg: pip install 'qrm-toolchain[video]'\n"
    )
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- the summary line
def test_the_summary_line_prints_what_the_mission_measures(tmp_path):
    """Point stabilization holds the CoM at Algorithm 1's fixed target: CoM and EE errors.
    Pick-and-place follows EE waypoints: the EE error only (its CoM reference is the
    image of the moving EE reference, not a target)."""
    lines = {}
    for mission in ("point-stabilization", "pick-and-place"):
        p = _qrm("simulate", mission, "--duration", "0.3", "--no-figures", "--out", tmp_path)
        assert p.returncode == 0, p.stderr
        lines[mission] = p.stdout.splitlines()[0]
    number = r"\d+\.\d{4} m"
    assert re.match(
        rf"point-stabilization: completed, final CoM error {number}, EE error {number}, wall ",
        lines["point-stabilization"],
    )
    assert re.match(rf"pick-and-place: completed, final EE error {number}, wall ", lines["pick-and-place"])
    assert "CoM" not in lines["pick-and-place"]


# --------------------------------------------------------------------------- the status line
def test_a_status_line_is_cleared_when_its_step_ends(terminal_stderr):
    """activity's line, once drawn, is erased by its end: the last thing written is a
    carriage return after blanks, so the result line starts on a clean line."""
    import time

    term = terminal_stderr()
    with _terminal.activity("deriving", delay=0.2):
        time.sleep(1.2)
    assert "deriving 00:01" in term.text
    drawn, blank = term.text.rsplit("\r", 2)[-2:]
    assert blank == "" and drawn.strip() == "", repr(term.text[-80:])


def _on_a_terminal(argv, cwd) -> str:
    """What argv writes on a 100-column pseudo-terminal (stdout and stderr both)."""
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    env = {k: v for k, v in os.environ.items() if k != "QRM_PROGRESS"}
    p = subprocess.Popen(argv, stdin=follower, stdout=follower, stderr=follower, cwd=cwd, env=env)
    os.close(follower)
    out = b""
    while True:
        try:
            chunk = os.read(leader, 4096)
        except OSError:  # EIO: the child closed the terminal
            break
        if not chunk:
            break
        out += chunk
    os.close(leader)
    assert p.wait(timeout=600) == 0, out
    return out.decode()


def test_derive_generate_on_a_terminal_leaves_only_its_result_line(tmp_path):
    """`qrm derive generate` draws its status line while it works (a few seconds) and
    erases it: what stays on the screen is the result line."""
    pytest.importorskip("sympy")
    model = data_dir("models") / "one_joint.toml"
    text = _on_a_terminal([*QRM, "derive", "generate", "--model", str(model), "--out", "g"], tmp_path)
    assert "generate: deriving" in text  # it was drawn
    screen = text.replace("\r\n", "\n").split("\n")
    last = [line for line in screen if line][-1]
    assert last.rsplit("\r", 1)[-1].startswith("wrote "), repr(last[-200:])
    assert last.rsplit("\r", 2)[-2].strip() == "", repr(last[-200:])  # blanks over the status line
