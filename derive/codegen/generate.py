"""Render templates/ into generated/: deterministic, atomic, compare-or-update."""

from __future__ import annotations

import difflib
import json
import sys
import time
from pathlib import Path

import jinja2

from qrm_toolchain.formats import files
from qrm_toolchain.formats.model_file import DEFAULT_MODEL, load
from qrm_toolchain.formats.resources import data_dir, relative_data_path, shipped_set_target

from . import c99, casadi_backend, verify
from .kernels import Layout, build_kernels
from .lowering import lower

TEMPLATES = data_dir("templates")
GENERATED = data_dir("generated")
BACKENDS = (c99, casadi_backend)
# Sub-directories of generated/ the generator renders into (the freshness diff reads them);
# what it removes is only what its manifest (formats.files.MANIFEST) lists.
OWNED = ("c", "casadi")
LAYOUT = "layout.json"
TOOL = "qrm derive generate"
IGNORED = ("__pycache__",)


# Escaping for each language a string from the data (a model's name, its file's path,
# a kernel's doc) lands in -- defence beside the name patterns (formats.model_file):
# whatever a string holds, it stays text of the context it is rendered into.
def c_comment(text) -> str:
    """Text inside a C /* ... */ comment: no comment close or open, no trigraph;
    printable ASCII and newlines (a block comment spans lines), anything else as
    \\xNN / \\uNNNN."""
    t = "\n".join(_printable(ln) for ln in str(text).split("\n"))
    while "*/" in t or "/*" in t or "??" in t:  # "??/" is a trigraph (-std=c99), even here
        t = t.replace("*/", "* /").replace("/*", "/ *").replace("??", "? ?")
    return t


def c_string(text) -> str:
    """The inside of a C string literal: backslash, quote, '?' (trigraphs, -std=c99) and
    every non-printable or non-ASCII byte escaped (octal: fixed width, never greedy)."""
    out = []
    for b in str(text).encode("utf-8"):
        c = chr(b)
        if c in '\\"?':
            out.append("\\" + c)
        elif 0x20 <= b < 0x7F:
            out.append(c)
        else:
            out.append(f"\\{b:03o}")
    return "".join(out)


def py_string(text, quotes="\"'") -> str:
    """The inside of a Python string literal (any quotes, docstrings too): backslash and
    the quotes escaped, every non-printable character as an escape; the literal
    evaluates to the original text."""
    out = []
    for c in str(text):
        if c == "\\" or c in quotes:
            out.append("\\" + c)
        elif c.isprintable():
            out.append(c)
        else:
            o = ord(c)
            out.append(f"\\x{o:02x}" if o < 0x100 else f"\\u{o:04x}" if o < 0x10000 else f"\\U{o:08x}")
    return "".join(out)


def py_docstring(text) -> str:
    """The inside of a triple-quoted docstring: py_string, but newlines kept as they are."""
    return "\n".join(py_string(ln, quotes='"') for ln in str(text).split("\n"))


def py_comment(text) -> str:
    """Text after '#': one line, non-printable characters as escapes."""
    return _printable(str(text))


def _printable(t: str) -> str:
    return "".join(
        c if (c.isprintable() and ord(c) < 0x7F) else (f"\\x{ord(c):02x}" if ord(c) < 0x100 else f"\\u{ord(c):04x}")
        for c in t
    )


FILTERS = {
    "c_comment": c_comment,
    "c_string": c_string,
    "py_string": py_string,
    "py_docstring": py_docstring,
    "py_comment": py_comment,
}


def environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(str(TEMPLATES)),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        autoescape=False,
    )
    env.filters.update(FILTERS)
    return env


def _display_path(path: str) -> str:
    """The model file as written in banners: 'models/NAME.toml' for a shipped model."""
    return relative_data_path(Path(path)) or Path(path).resolve().as_posix()


def banner(template: str, model, comment) -> str:
    """The preamble of every generated file: template, model file and its sha256; no timestamp."""
    first, mid, last = comment
    escape = py_comment if first == "#" else (lambda t: c_comment(py_comment(t)))  # one line each
    lines = [
        f"GENERATED FILE -- DO NOT EDIT. Rendered from templates/{template}",
        "by `qrm derive generate` (regenerate: `make derive`).",
        f"Model file: {escape(_display_path(model.source))}",
        f"Model sha256: {escape(model.digest)}",
    ]
    if first == "#":
        return "\n".join("# " + ln for ln in lines) + "\n"
    return "\n".join([first + " " + lines[0]] + [mid + ln for ln in lines[1:]] + [last]) + "\n"


def render_all(model_path=None) -> dict[str, str]:
    """Every generated file as {path relative to generated/: text}; the kernels are
    checked against the derivation (verify.py) before anything is rendered."""
    model = load(model_path)
    layout = Layout.of(model)
    kernels = [lower(k) for k in build_kernels(model)]
    verify.check(model, kernels)
    by_name = {k.kernel.name: k for k in kernels}
    values = model.parameters
    sigs = signatures(kernels, layout)
    ctx = dict(
        kernels=kernels,
        ext_functions=[_ExtFn(n, [_ExtArg(a, s) for a, s in ins], _offsets(outs)) for n, ins, outs in sigs],
        signatures_repr=repr(sigs),
        param_names_repr=repr(tuple(layout.params)),
        geometry_repr=repr(model.geometry),
        layout_repr=repr(layout.as_dict()),
        k=by_name,
        nq=layout.nq,
        ns=len(layout.angles),
        params=list(layout.params),
        defaults=[repr(float(values[n])) for n in layout.params],
        pidx={n: i for i, n in enumerate(layout.params)},
        angles=list(layout.angles),
        masses=list(layout.masses),
        coordinates=list(layout.coordinate_names),
        model_name=model.name,
    )
    env = environment()
    rendered = {}
    for backend in BACKENDS:
        env.filters["code"] = backend.PRINTER
        for template, out in backend.TEMPLATES.items():
            text = env.get_template(template).render(**ctx)
            rendered[out] = banner(template, model, backend.COMMENT) + text
    rendered[LAYOUT] = (
        json.dumps(
            {
                "generated": "by `qrm derive generate`, do not edit",
                "model_file": _display_path(model.source),
                "model_sha256": model.digest,
                **layout.as_dict(),
                "geometry": model.geometry,
            },
            indent=2,
        )
        + "\n"
    )
    return rendered


class _ExtArg(tuple):
    name = property(lambda self: self[0])
    size = property(lambda self: self[1])

    def __new__(cls, name, size):
        return super().__new__(cls, (name, size))


class _ExtFn(tuple):
    name = property(lambda self: self[0])
    args = property(lambda self: self[1])
    out_offsets = property(lambda self: self[2])  # where each output starts in a row of `out`
    out_size = property(lambda self: self[3])  # all outputs of one row, concatenated

    def __new__(cls, name, args, offsets):
        *starts, total = offsets
        return super().__new__(cls, (name, args, tuple(starts), total))


def _offsets(outs):
    """(start of each output, total size): a function with several outputs (mass_matrix_and_bias:
    M, h) writes them one after the other into one row of the extension's `out` buffer."""
    starts = [0]
    for _, rows, cols in outs:
        starts.append(starts[-1] + rows * cols)
    return tuple(starts)


def signatures(kernels, layout):
    """(name, ((input, size), ...), ((output, rows, cols), ...)) of every public function."""
    nq = layout.nq
    sigs = [
        (
            k.kernel.name,
            tuple((a.name, a.size) for a in k.kernel.args),
            tuple((o.name, o.rows, o.cols) for o in k.kernel.outputs),
        )
        for k in kernels
        if k.kernel.public
    ]
    sigs.append(
        ("forward_dynamics", (("q", nq), ("qd", nq), ("tau", nq), ("p", len(layout.params))), (("qdd", nq, 1),))
    )
    return tuple(sigs)


def existing_files(out: Path) -> dict[str, str]:
    """The files currently under the owned sub-directories of ``out`` (and the layout and
    the manifest)."""
    found = {}
    for top in (LAYOUT, files.MANIFEST):
        if (out / top).is_file():
            found[top] = (out / top).read_text(encoding="utf-8")
    for sub in OWNED:
        base = out / sub
        if not base.is_dir():
            continue
        for f in sorted(base.rglob("*")):
            if f.is_file() and not any(part in IGNORED for part in f.relative_to(out).parts):
                found[f.relative_to(out).as_posix()] = f.read_text(encoding="utf-8")
    return found


def diff(expected: dict[str, str], actual: dict[str, str]) -> str:
    """A unified diff from ``actual`` (on disk) to ``expected`` (fresh render); '' when equal."""
    chunks = []
    for name in sorted(set(expected) | set(actual)):
        a, b = actual.get(name), expected.get(name)
        if a == b:
            continue
        if a is None:
            chunks.append(f"missing file: {name}\n")
        elif b is None:
            chunks.append(f"extra file (not generated): {name}\n")
        else:
            chunks.append(
                "".join(difflib.unified_diff(a.splitlines(True), b.splitlines(True), f"a/{name}", f"b/{name}", n=2))
            )
    return "".join(chunks)


def target(out, model) -> Path:
    """Where ``generate`` writes: --out, else the package's generated/ when that is allowed
    (a checkout, and the model the set belongs to: resources.shipped_set_target)."""
    if out:
        return Path(out)
    mdl = load(model) if model else None
    return shipped_set_target("generate", GENERATED, mdl and mdl.source, mdl and mdl.digest)


def main(model=None, out=None, if_stale=False, progress=False) -> int:
    """Render the model's generated set into ``out`` (default: the package's generated/) as
    one unit (formats.files.write_tree: staged beside it, swapped in whole; files the
    generator did not write are kept); on a terminal, if asked, a line with the elapsed
    time while it derives, verifies and renders."""
    from qrm_toolchain.formats.terminal import activity

    t0 = time.perf_counter()
    out = target(out, model)
    with activity("generate: deriving, verifying every kernel, rendering", progress):
        rendered = render_all(model or DEFAULT_MODEL)
    current = existing_files(out)
    owned = files.read_manifest(out)
    changed = [n for n, text in rendered.items() if current.get(n) != text]
    extra = [n for n in owned if n not in rendered and (out / n).is_file()]
    manifest_fresh = (out / files.MANIFEST).is_file() and (out / files.MANIFEST).read_text(
        encoding="utf-8"
    ) == files.manifest_text({n: t.encode("utf-8") for n, t in rendered.items()}, TOOL)
    if if_stale and not changed and not extra and manifest_fresh:
        print(f"generated/ is fresh ({len(rendered)} files, {time.perf_counter() - t0:.1f} s)")
        return 0
    keep = [n for n in rendered if n not in changed] if if_stale else []
    res = files.write_tree(out, rendered, TOOL, keep=keep)
    status = f"{len(changed)} changed"
    if res["removed"]:
        status += f", {len(res['removed'])} stale removed"
    if res["kept"]:
        status += f", {len(res['kept'])} stale kept (edited since written: {', '.join(res['kept'])})"
    print(f"wrote {len(rendered)} files to {out} ({status}) in {time.perf_counter() - t0:.1f} s", file=sys.stdout)
    return 0
