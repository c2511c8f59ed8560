import sys
from pathlib import Path

# The package is imported as installed (editable, `make test`); tests/ holds helpers.
sys.path.insert(0, str(Path(__file__).resolve().parent))


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def d():
    """The paper's derivation (derive/), shared by the codegen and lemma tests."""
    from qrm_toolchain.derive.pipeline import derive_file

    return derive_file()


@pytest.fixture(scope="session")
def lowered(d):
    """The paper's kernels, lowered for printing."""
    from qrm_toolchain.derive.codegen.kernels import build_kernels
    from qrm_toolchain.derive.codegen.lowering import lower

    return [lower(k) for k in build_kernels(d.model)]


def _redirect_mujoco_log(mujoco, log: Path):
    """Point MuJoCo's warning log at ``log``; returns the undo.  MjLogConfig (MuJoCo 4)
    moves the file and keeps the console line; older versions take a warning handler."""
    if hasattr(mujoco, "MjLogConfig"):
        config = mujoco.MjLogConfig.get()
        old, config.logfile = config.logfile, str(log)
        config.set()

        def undo():
            config.logfile = old
            config.set()

        return undo

    def handler(message):
        with log.open("a", encoding="utf-8") as f:
            f.write(f"WARNING: {message}\n")

    mujoco.set_mju_user_warning(handler)
    return lambda: mujoco.set_mju_user_warning(None)


@pytest.fixture(scope="session", autouse=True)
def mujoco_log(tmp_path_factory):
    """MuJoCo writes MUJOCO_LOG.TXT into the working directory on a warning -- the
    repository root under `make test`.  For the session it goes to a temporary file
    instead (this fixture's value: its path; None without mujoco)."""
    try:
        import mujoco
    except ImportError:
        yield None
        return
    log = tmp_path_factory.mktemp("mujoco") / "MUJOCO_LOG.TXT"
    undo = _redirect_mujoco_log(mujoco, log)
    yield log
    undo()


class _Terminal:
    """A stand-in stderr that says it is a terminal and records what is drawn."""

    def __init__(self):
        self.text = ""

    def isatty(self):
        return True

    def write(self, s):
        self.text += s

    def flush(self):
        pass


@pytest.fixture
def terminal_stderr(monkeypatch):
    """Call it in the test (pytest's capture reinstalls sys.stderr after setup): sys.stderr
    becomes a terminal that records what is drawn, with progress drawing allowed."""

    def install() -> _Terminal:
        term = _Terminal()
        monkeypatch.setattr(sys, "stderr", term)
        monkeypatch.delenv("QRM_PROGRESS", raising=False)
        return term

    return install
