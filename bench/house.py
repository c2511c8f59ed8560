"""The house in numbers (issue 21's yardsticks): lines per module, the longest functions,
parameters per public function, the annotated share of parameters, and the folder-level
import graph of the package.  ``python bench/house.py [ROOT]`` (default: this checkout).

Counted from the source with ``ast``: a function's length is its lines from the ``def`` to
its end, without its docstring (decorators excluded); a public function is a module-level function or a method
whose name does not start with ``_``; ``self``/``cls`` are not parameters; a parameter is
annotated if it carries an annotation (``*args``/``**kwargs`` count as parameters)."""

from __future__ import annotations

import ast
import sys
from collections import defaultdict
from pathlib import Path

PACKAGES = ("formats", "derive", "runtime", "qrm_toolchain")
PACKAGE = "qrm_toolchain"


def modules(root: Path):
    for pkg in PACKAGES:
        yield from sorted((root / pkg).rglob("*.py"))


def folder(root: Path, path: Path) -> str:
    """formats, derive, derive/codegen, runtime, runtime/model, ... (the module's folder)."""
    return path.parent.relative_to(root).as_posix()


def _params(fn: ast.FunctionDef | ast.AsyncFunctionDef, method: bool) -> list[ast.arg]:
    a = fn.args
    every = [*a.posonlyargs, *a.args, *a.kwonlyargs]
    if method and every and every[0].arg in ("self", "cls"):
        every = every[1:]
    return every + [x for x in (a.vararg, a.kwarg) if x is not None]


def _docstring_lines(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    first = fn.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) and isinstance(first.value.value, str):
        return first.end_lineno - first.lineno + 1
    return 0


def functions(tree: ast.Module):
    """(qualified name, node, is_method) for every function and method of a module."""
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            yield node.name, node, False
        elif isinstance(node, ast.ClassDef):
            for sub in node.body:
                if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    yield f"{node.name}.{sub.name}", sub, True


def imports(tree: ast.Module, root: Path, path: Path) -> set[str]:
    """The package folders a module imports (absolute qrm_toolchain.X.Y or relative)."""
    here = path.parent.relative_to(root).parts
    here = here[1:] if here[:1] == (PACKAGE,) else here  # the command package is the root
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = list(here[: len(here) - node.level + 1])
                names = [".".join([PACKAGE, *base, *(node.module.split(".") if node.module else [])])]
            else:
                names = [node.module or ""]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] != PACKAGE or len(parts) < 2:
                continue
            parts = parts[1:]
            if (root / PACKAGE / f"{parts[0]}.py").is_file() or (root / PACKAGE / parts[0]).is_dir():
                out.add(PACKAGE)  # the command package's own modules
                continue
            target = root.joinpath(*parts)
            while parts and not target.is_dir():  # a module: its folder
                parts, target = parts[:-1], target.parent
            if parts:
                out.add("/".join(parts))
    return out


def report(root: Path) -> None:
    lines, longest, wide, annotated, total, graph = {}, [], [], 0, 0, defaultdict(set)
    for path in modules(root):
        rel = path.relative_to(root).as_posix()
        text = path.read_text(encoding="utf-8")
        tree = ast.parse(text)
        lines[rel] = len(text.splitlines())
        for name, fn, method in functions(tree):
            length = fn.end_lineno - fn.lineno + 1 - _docstring_lines(fn)
            longest.append((length, f"{rel}:{name}"))
            params = _params(fn, method)
            total += len(params)
            annotated += sum(p.annotation is not None for p in params)
            if not fn.name.startswith("_"):
                wide.append((len(params), f"{rel}:{name}"))
        src = folder(root, path)
        graph[src] |= {d for d in imports(tree, root, path) if d != src}
    sizes = sorted(lines.values())
    print(
        f"modules: {len(lines)}, lines: {sum(sizes)}, median {sizes[len(sizes) // 2]}, "
        f"over 500: {sum(s > 500 for s in sizes)}"
    )
    for rel, n in sorted(lines.items(), key=lambda kv: -kv[1])[:12]:
        print(f"  {n:5d}  {rel}")
    print("longest functions:")
    for n, where in sorted(longest, reverse=True)[:10]:
        print(f"  {n:5d}  {where}")
    print(f"public functions with more than 8 parameters: {sum(n > 8 for n, _ in wide)}")
    for n, where in sorted(wide, reverse=True)[:10]:
        print(f"  {n:5d}  {where}")
    print(f"annotated parameters: {annotated}/{total} = {annotated / max(total, 1):.0%}")
    per = defaultdict(lambda: [0, 0])
    for path in modules(root):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        top = path.relative_to(root).parts[0]
        for _, fn, method in functions(tree):
            ps = _params(fn, method)
            per[top][0] += sum(p.annotation is not None for p in ps)
            per[top][1] += len(ps)
    print("  " + ", ".join(f"{k} {a / max(t, 1):.0%}" for k, (a, t) in sorted(per.items())))
    print("folder-level imports (folder -> folders it imports):")
    for src in sorted(graph):
        print(f"  {src:22s} -> {', '.join(sorted(graph[src])) or '-'}")


if __name__ == "__main__":
    report(Path(sys.argv[1]).resolve() if len(sys.argv) > 1 else Path(__file__).resolve().parent.parent)
