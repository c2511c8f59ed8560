"""Code generation: templates/<backend>/*.jinja -> generated/<backend>/ (issue 3).

Backends are small configs (``c99``, ``casadi_backend``): a printer and the
template -> output-file pairs.  The sympy-heavy modules are imported lazily, so that
``qrm derive`` (derive/commands.py) starts without them and reports a missing sympy
or jinja2 as one line.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pathlib import Path


def main(
    model: str | Path | None = None, out: str | Path | None = None, if_stale: bool = False, progress: bool = False
) -> int:
    """``qrm derive generate``: render every backend into ``out`` (default generated/)."""
    from .generate import main as _main

    return _main(model=model, out=out, if_stale=if_stale, progress=progress)
