"""derived_set(model_file): the generated set of a model file, derived on first use into
the user cache and reused by content hash -- what ``load_model("x.toml")`` and
``shared_model("x.toml")`` receive for a file that is not the checked-in set's.  The
composition root (qrm_toolchain) installs it as the runtime's deriver
(runtime.model.sets.set_deriver), so the runtime never imports the derivation.

The derivation runs in a subprocess (``qrm derive generate --model FILE --out DIR``):
sympy is imported only there and only then, and a failed derivation leaves this
process as it was.  A cache entry like the compiled ones (formats.cache.entry: verified
by its manifest before use, rebuilt when it does not verify, built once under a lock).
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from functools import cache
from importlib.resources import files
from pathlib import Path

from qrm_toolchain.formats import cache as store


@cache
def toolchain_digest() -> str:
    """sha256 of what a derivation depends on besides the model file (derive/, formats/,
    templates/): a cached generated set is reused only if both match."""
    h = hashlib.sha256()
    for base in ("derive", "formats", "templates"):
        root = Path(str(files(f"qrm_toolchain.{base}")))
        for f in sorted(root.rglob("*")):
            if f.is_file() and f.suffix in (".py", ".jinja"):
                h.update(f"{base}/{f.relative_to(root).as_posix()}".encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def derived_set(model_file: str | os.PathLike[str]) -> Path:
    """The cache entry models/<key> holding the generated set of model_file (key: the
    file's bytes and toolchain_digest()), derived if missing; ValueError (one line, as
    load_model's messages say it) when the file cannot be read or derived."""
    path = Path(model_file)
    try:
        raw = path.read_bytes()
    except OSError as e:
        raise ValueError(f"load_model: model = {str(model_file)!r}: cannot read ({e.strerror})") from None
    key = hashlib.sha256(raw + b"\0" + toolchain_digest().encode()).hexdigest()[: store.KEY_CHARS]
    # the child runs in tmp: a relative $QRM_CACHE_DIR is passed on as the absolute one
    cache_env = {"QRM_CACHE_DIR": str(store.cache_root())} if os.environ.get("QRM_CACHE_DIR") else {}

    def make(tmp: Path) -> None:
        r = subprocess.run(
            [
                sys.executable,
                "-m",
                "qrm_toolchain.derive",
                "generate",
                "--model",
                str(path.resolve()),
                "--out",
                str(tmp),
            ],
            capture_output=True,
            text=True,
            cwd=tmp,
            env={**os.environ, "QRM_PROGRESS": "0", **cache_env},
        )
        if r.returncode:
            msg = (r.stderr.strip().splitlines() or ["derivation failed"])[-1]
            raise ValueError(f"load_model: model = {str(model_file)!r}: {msg.removeprefix('qrm derive: error: ')}")
        (tmp / "model.toml").write_bytes(raw)  # the parameter checks need it later

    return store.entry(f"models/{key}", make, ("layout.json", "model.toml"))
