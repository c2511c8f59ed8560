"""The documentation a user reaches: the site builds strictly from docs/ (MkDocs; skipped where
the [docs] extra is missing), every internal link and anchor in docs/ and the README resolves
(checked here without MkDocs, with GitHub's heading anchors, which mkdocs.yml uses too), every
`docs/X.md, "Section"` that the code or a document cites names an existing heading, and `qrm
--help`, the package metadata and the sdist point to or carry the documentation."""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
import tarfile
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.rglob("*.md"))


def _load_hook(name: str):
    spec = importlib.util.spec_from_file_location(name, DOCS / "hooks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _without_code(text: str) -> str:
    """text without fenced code blocks, whose '#' lines are comments, not headings."""
    return re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading (pymdownx.slugs.slugify(case='lower'), mkdocs.yml's toc)."""
    text = re.sub(r"<[^>]+>", "", heading).strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def headings(page: Path) -> list[str]:
    return [m.group(1).strip() for m in re.finditer(r"^#{1,6}\s+(.+?)\s*#*$", _without_code(page.read_text()), re.M)]


def anchors(page: Path) -> set[str]:
    return {slug(h) for h in headings(page)}


def links(page: Path) -> list[str]:
    text = re.sub(r"`[^`\n]*`", "", _without_code(page.read_text()))
    return [m.group(1) for m in re.finditer(r"\]\(([^)\s]+)\)", text)]


def _internal_links() -> list[tuple[str, str]]:
    return [
        (p.relative_to(ROOT).as_posix(), target)
        for p in (*PAGES, ROOT / "README.md", ROOT / "CHANGELOG.md")
        for target in links(p)
        if not re.match(r"[a-z]+:", target)
    ]


def test_the_slug_is_githubs():
    assert (
        slug("7. Underactuation: `tau_L = u_ct` only once aligned") == "7-underactuation-tau_l--u_ct-only-once-aligned"
    )
    assert slug("Sweep specs (`sweeps/*.toml`)") == "sweep-specs-sweepstoml"


def test_the_link_checker_finds_links():
    assert len(_internal_links()) > 40
    assert ("docs/index.md", "getting-started.md") in _internal_links()


@pytest.mark.parametrize("page, target", _internal_links())
def test_every_internal_link_resolves(page, target):
    path, _, anchor = target.partition("#")
    source = ROOT / page
    dest = (source.parent / path).resolve() if path else source
    assert dest.is_file(), f"{page}: link to {target}: {dest} does not exist"
    if anchor:
        assert dest.suffix == ".md", f"{page}: an anchor into a non-page {target}"
        assert anchor in anchors(dest), f"{page}: {target}: no heading of {path or page} makes #{anchor}"


# A citation of a section, as the code and the documents write one: docs/X.md, "Section" (or
# 'Section', or docs/X.md's "Section"), possibly across a line break.
CITATION = re.compile(r"(docs/[\w-]+\.md)(?:'s)?,?\s+[\"'“]([A-Z][^\"'”\n]*(?:\n[^\"'”\n]*)?)[\"'”]")


def _sources() -> list[Path]:
    folders = ("formats", "derive", "runtime", "qrm_toolchain", "templates", "tests", "bench")
    files = [p for d in folders for p in (ROOT / d).rglob("*") if p.suffix in (".py", ".jinja", ".toml")]
    return sorted({*files, ROOT / "README.md", ROOT / "CHANGELOG.md", *PAGES} - {Path(__file__).resolve()})


def citations() -> list[tuple[str, str, str]]:
    found = []
    for f in _sources():
        text = f.read_text(encoding="utf-8")
        # a comment continued on the next line: its leading '#' is not part of the section's name
        text = re.sub(r"\n[ \t]*#[ \t]*", "\n", text)
        for m in CITATION.finditer(text):
            found.append((f.relative_to(ROOT).as_posix(), m.group(1), " ".join(m.group(2).split())))
    return found


def cites(section: str, heading: str) -> bool:
    """A citation names a heading by its words, or by its first words ("Failure classes" for
    "Failure classes and the mechanism for each"); code spans' backticks do not count."""
    heading = " ".join(heading.replace("`", "").split())
    return heading == section or re.match(re.escape(section) + r"[\s,:(]", heading) is not None


def test_citations_are_found():
    assert ("runtime/commands/__init__.py", "docs/robustness.md", "Failure classes") in citations()
    assert cites("Failure classes", "Failure classes and the mechanism for each")
    assert not cites("Failure class", "Failure classes and the mechanism for each")
    assert not cites("From a robot description", "From a URDF")


@pytest.mark.parametrize("source, doc, section", citations())
def test_every_cited_section_exists(source, doc, section):
    page = ROOT / doc
    assert page.is_file(), f"{source} cites {doc}, which does not exist"
    assert any(cites(section, h) for h in headings(page)), f"{source} cites {doc}, {section!r}: no such heading"


def test_every_cited_page_exists():
    missing = {
        (f.relative_to(ROOT).as_posix(), m.group(0))
        for f in _sources()
        for m in re.finditer(r"docs/[\w/-]+\.md", f.read_text(encoding="utf-8"))
        if not (ROOT / m.group(0)).is_file()
    }
    assert not missing


def test_every_page_is_in_the_navigation():
    nav = (ROOT / "mkdocs.yml").read_text()
    listed = set(re.findall(r":\s+([\w/-]+\.md)\s*$", nav, re.M))
    assert listed == {p.relative_to(DOCS).as_posix() for p in PAGES}


def test_docstring_tags_stay_text():
    escape = _load_hook("plain_docstrings").escape_tags
    assert escape("DIR/<mission>.npz and q.<joint>") == "DIR/&lt;mission>.npz and q.&lt;joint>"
    assert escape("`<mission>` and ``x<y``, 1 < 2") == "`<mission>` and ``x<y``, 1 < 2"
    assert escape("text:\n\n    <code> block\n    <more>") == "text:\n\n    <code> block\n    <more>"
    assert escape("text\n    <indented> continuation") == "text\n    &lt;indented> continuation"


def test_the_package_tree_holds_the_subpackages(tmp_path):
    pytest.importorskip("mkdocs")
    tree = _load_hook("package_tree").package_tree(ROOT, tmp_path / "qrm_toolchain")
    assert (tree / "__init__.py").is_file() and not (tree / "__init__.py").is_symlink()
    for sub in ("runtime/model/qrm_model.py", "derive/codegen/generate.py", "formats/model_file.py"):
        assert (tree / sub).is_file(), sub
    _load_hook("package_tree").package_tree(ROOT, tree)  # rebuilt over itself


def test_the_site_builds_strictly(tmp_path):
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings_handlers.python")
    shutil.rmtree(ROOT / "build" / "docs-src", ignore_errors=True)  # as in a fresh clone: the hook lays it out
    r = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env={"NO_MKDOCS_2_WARNING": "1", "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)},
    )
    assert r.returncode == 0, r.stderr
    reference = (tmp_path / "site" / "api" / "runtime" / "index.html").read_text()
    assert "load_model" in reference and "backend" in reference  # the docstrings were read
    assert "Keep a Changelog" in (tmp_path / "site" / "changelog" / "index.html").read_text()


def test_help_and_metadata_point_to_the_documentation(capsys):
    from qrm_toolchain.cli import DOCS_URL, main

    urls = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["urls"]
    assert urls["Documentation"] == DOCS_URL
    assert {"Documentation", "Changelog", "Source"} <= set(urls)
    assert urls["Changelog"].startswith(DOCS_URL)
    assert main(["--help"]) == 0
    assert DOCS_URL in capsys.readouterr().out  # on one line: not broken at its hyphens


def test_the_sdist_carries_the_docs(tmp_path):
    pytest.importorskip("build")
    r = subprocess.run(
        [sys.executable, "-m", "build", "--sdist", "-o", str(tmp_path), str(ROOT)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    (sdist,) = tmp_path.glob("*.tar.gz")
    with tarfile.open(sdist) as tar:
        names = {n.split("/", 1)[1] for n in tar.getnames() if "/" in n}
    expected = {p.relative_to(ROOT).as_posix() for p in (*PAGES, DOCS / "hooks" / "package_tree.py")}
    assert expected | {"mkdocs.yml", "CHANGELOG.md", "docs/figures/pick-and-place-path3d.png"} <= names
