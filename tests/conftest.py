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
    from qrm_toolchain.derive.codegen.kernels import build_kernels, lower
    return [lower(k) for k in build_kernels(d.model)]
