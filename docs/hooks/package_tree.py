"""MkDocs hook (mkdocs.yml `hooks:`): lay the checkout's folders out as the installed package
before the API reference is read.

In the checkout the subpackages are the top-level folders (pyproject's package-dir maps
`qrm_toolchain.runtime` to `runtime/`, ...), which a static reader of the sources cannot follow.
This makes build/docs-src/qrm_toolchain a tree of symbolic links to them (and copies of
qrm_toolchain/*.py), as `make lint` does
for mypy, so mkdocstrings reads the package as a user imports it, without importing it.
"""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path

from mkdocs.plugins import event_priority

ROOT = Path(__file__).resolve().parents[2]
TREE = ROOT / "build" / "docs-src" / "qrm_toolchain"


def package_tree(root: Path = ROOT, tree: Path = TREE) -> Path:
    """The package's sources as symbolic links under tree (rebuilt each time: folders move)."""
    with open(root / "pyproject.toml", "rb") as f:
        dirs = tomllib.load(f)["tool"]["setuptools"]["package-dir"]
    if tree.is_symlink() or tree.is_file():
        tree.unlink()
    elif tree.exists():
        shutil.rmtree(tree)
    tree.mkdir(parents=True)
    # The package's own modules are copied: a reader that resolves a link would look for the
    # subpackages beside qrm_toolchain/__init__.py in the checkout, where they are not.
    for f in (root / "qrm_toolchain").glob("*.py"):
        shutil.copy2(f, tree / f.name)
    for name, folder in dirs.items():
        if name.count(".") == 1:  # a subpackage; deeper entries lie inside one
            (tree / name.split(".", 1)[1]).symlink_to(root / folder, target_is_directory=True)
    return tree


# Before mkdocstrings' on_config, which keeps only the search paths that exist (a fresh clone
# has no build/ yet).
@event_priority(100)
def on_config(config):
    package_tree()
    return config
