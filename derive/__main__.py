"""python -m derive {check,generate} [--model FILE]

check     prove the paper's lemmas (derive.lemmas), print one line each, write
          generated/lemmas.json, exit 1 if any fails.
generate  render templates/ into generated/ (derive.codegen).
"""
from __future__ import annotations

import argparse
import sys

from formats.model_file import ModelFileError


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m derive", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("check", "generate"):
        sp = sub.add_parser(name)
        sp.add_argument("--model", default=None, help="model file (default models/paper.toml)")
        sp.add_argument("--out", default=None, help="output directory (default generated/)")
        if name == "check":
            sp.add_argument("--technique", choices=("exact", "randomised"), default=None,
                            help="exact normal form or the randomised identity test "
                                 "(default: exact up to 2 joints)")
        if name == "generate":
            sp.add_argument("--if-stale", action="store_true",
                            help="only rewrite when generated/ differs from a fresh render")
    args = ap.parse_args(argv)
    try:
        if args.cmd == "check":
            from .lemmas import main as check
            return check(model=args.model, out=args.out, technique=args.technique)
        from .codegen import main as generate
        return generate(model=args.model, out=args.out, if_stale=args.if_stale)
    except ModelFileError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
