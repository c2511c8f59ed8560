"""Data never becomes code (issue 10, class 1): every string from a model file that
reaches generated C or Python is validated (names: formats.model_file's patterns, one
line) AND escaped by the template for its language (derive.codegen.generate's
c_comment, c_string, py_string, py_docstring, py_comment filters).  Each language's
breakout is tried on both defences."""

from __future__ import annotations

import ast
import dataclasses
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from qrm_toolchain.derive.codegen import generate as G
from qrm_toolchain.formats import model_file as MF

ROOT = Path(__file__).resolve().parent.parent
TEXT = MF.DEFAULT_MODEL.read_text()
PWN = 'a"""; import os; os.system("touch pwned"); """b'
HOSTILE = [
    PWN,
    "x */ #error injected /* y",
    "a\0b",
    "line\nbreak",
    "cr\rx",
    "back\\slash\\",
    "tri??/graph",
    "quote\"s and 'single'",
    "uni\u2028code\u00e9",
    "tab\there",
    "*/",
    "/*",
    "\\",
    "'''",
    '"""',
    "%s%n",
    "\x7f\x1b[2J",
]


# --------------------------------------------------------------------------- validation
@pytest.mark.parametrize("name", HOSTILE + ["paper\n", "theta\u03b8", "_x", "9lives", "a" * 65])
def test_a_model_name_that_is_not_an_identifier_is_one_line(name, tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(TEXT.replace('name = "paper"', f"name = {_toml_string(name)}"), encoding="utf-8")
    with pytest.raises(MF.ModelFileError) as e:
        MF.load(path)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{path}: name = ") and "must match" in msg, msg


@pytest.mark.parametrize("name", HOSTILE[:6] + ["theta\u03b8"])
def test_a_joint_name_that_is_not_an_identifier_is_one_line(name, tmp_path):
    path = tmp_path / "m.toml"
    path.write_text(TEXT.replace('name = "theta1"', f"name = {_toml_string(name)}"), encoding="utf-8")
    with pytest.raises(MF.ModelFileError) as e:
        MF.load(path)
    assert "\n" not in str(e.value) and "arm.joints[0].name = " in str(e.value) and "must match" in str(e.value)


def _toml_string(s: str) -> str:
    return '"' + "".join(c if c.isprintable() and c not in '"\\' else f"\\u{ord(c):04x}" for c in s) + '"'


def test_the_issues_exploit_is_refused_and_runs_nothing(tmp_path, monkeypatch):
    """load_model(backend='casadi') on a model named to break out of a docstring: one
    line, and no command ran (no file 'pwned' anywhere it could have been made)."""
    from qrm_toolchain import runtime

    path = tmp_path / "m.toml"
    path.write_text(TEXT.replace('name = "paper"', f"name = {_toml_string(PWN)}"))
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError) as e:
        runtime.load_model(model=str(path), backend="casadi")
    assert "\n" not in str(e.value) and "must match" in str(e.value)
    assert not (tmp_path / "pwned").exists() and not (ROOT / "pwned").exists()


# --------------------------------------------------------------------------- escaping
@pytest.mark.parametrize("text", HOSTILE)
def test_python_escapes_evaluate_to_the_text(text):
    assert ast.literal_eval("'" + G.py_string(text) + "'") == text
    assert ast.literal_eval('"' + G.py_string(text) + '"') == text
    assert ast.literal_eval('"""' + G.py_docstring(text) + '"""') == text
    assert ast.literal_eval("'''" + G.py_string(text) + "'''") == text
    assert "\n" not in G.py_comment(text) and "\r" not in G.py_comment(text)


def test_c_escapes_compile_and_keep_the_text(tmp_path):
    """Every hostile text as a C string literal (printed back byte for byte) and inside a
    block comment (which must not end early: -Werror=comment, and the code after it runs)."""
    cases = "\n".join(
        f'    fputs("{G.c_string(t)}", stdout); fputc(0, stdout);  /* {G.c_comment(t)} */' for t in HOSTILE
    )
    src = tmp_path / "esc.c"
    src.write_text(f"#include <stdio.h>\nint main(void) {{\n{cases}\n    return 0;\n}}\n")
    exe = tmp_path / "esc"
    subprocess.run(
        ["cc", "-std=c99", "-Wall", "-Werror", "-Wcomment", "-Wtrigraphs", str(src), "-o", str(exe)],
        check=True,
        capture_output=True,
    )
    out = subprocess.run([str(exe)], capture_output=True, check=True).stdout.split(b"\0")[:-1]
    # a C string ends at NUL: what precedes it is kept exactly
    assert out == [t.encode().split(b"\0")[0] for t in HOSTILE]


# --------------------------------------------------------------------------- rendering
@pytest.fixture(scope="module")
def hostile_set(tmp_path_factory):
    """The paper's generated set rendered for a model whose name and file path carry
    every breakout, validation bypassed: only the templates' escaping stands."""
    out = tmp_path_factory.mktemp("gen")
    name = PWN + " */ #error c-comment /* \0 \\ ??/ \n\r newline"
    real = MF.load()
    hostile = dataclasses.replace(real, name=name, source=str(out / 'x*/"""\n#error\n.toml'))
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(G, "load", lambda path=None: hostile)
        files = G.render_all()
    for rel, text in files.items():
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_text(text)
    return out, name


def test_generated_python_with_a_hostile_name_imports_as_data(hostile_set):
    out, name = hostile_set
    code = textwrap.dedent(f"""
        import importlib.util, os
        os.chdir({str(out)!r})
        spec = importlib.util.spec_from_file_location("m", "casadi/qrm_casadi.py")
        m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m)
        print(repr(m.__doc__.split("model '", 1)[1].rsplit("'.", 1)[0]))
        print(m.LAYOUT["name"] == {name!r})
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    doc_name, layout_ok = r.stdout.splitlines()
    assert ast.literal_eval(doc_name) == name and layout_ok == "True"
    assert not (out / "pwned").exists() and not (out / "casadi" / "pwned").exists()


def test_generated_c_with_a_hostile_name_compiles_and_keeps_it(hostile_set, tmp_path, monkeypatch):
    """The header and extension compile warning-free (-Werror=comment: no comment ends
    early, no #error runs); the extension's LAYOUT string constant reads back the name."""
    out, name = hostile_set
    subprocess.run(
        ["cc", "-std=c99", "-fsyntax-only", "-Wall", "-Werror", "-x", "c", str(out / "c" / "qrm_model.h")],
        check=True,
        capture_output=True,
    )
    for f in (out / "c").iterdir():  # what the compiler sees outside the comments
        code = re.sub(r'/\*.*?\*/|"(?:\\.|[^"\\\n])*"', " ", f.read_text(), flags=re.S)  # and strings
        assert "#error" not in code and "pwned" not in code and "c-comment" not in code, f.name
    from qrm_toolchain.runtime.model import cache as _cache

    monkeypatch.setenv("QRM_CACHE_DIR", str(tmp_path / "cache"))
    ext = _cache.extension_path(_cache.build(out / "c"))
    code = (
        "import importlib.util, ast, sys; s = importlib.util.spec_from_file_location('qrm_ext', sys.argv[1]); "
        "m = importlib.util.module_from_spec(s); s.loader.exec_module(m); "
        "print(repr(ast.literal_eval(m.LAYOUT)['name']))"
    )
    r = subprocess.run([sys.executable, "-c", code, str(ext)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert ast.literal_eval(r.stdout.strip()) == name


def test_banners_keep_a_hostile_path_inside_their_comments(hostile_set):
    out, _ = hostile_set
    py = (out / "casadi" / "qrm_casadi.py").read_text()
    banner = py.split('"""', 1)[0]
    assert all(ln.startswith("# ") for ln in banner.splitlines() if ln)
    ast.parse(py)  # the whole module is valid Python
    c = (out / "c" / "qrm_model.c").read_text()
    banner = c.split("*/", 1)[0]
    assert c.startswith("/*") and all(ln.startswith((" *", "/*")) for ln in banner.splitlines() if ln.strip())


def test_the_paper_set_is_unchanged_by_escaping():
    """The filters are the identity on the checked-in model's text (generated/ is fresh
    with them: tests/test_generated_fresh.py); spot-check the strings they touch."""
    for t in ("paper", "M(q), eq. (9): the Hessian of the kinetic energy in q'.", "('m0', 'm1')"):
        assert G.c_comment(t) == t and G.py_docstring(t) == t
    assert G.c_string("('m0', 'm1')") == "('m0', 'm1')"
