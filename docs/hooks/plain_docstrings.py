"""Griffe extension (mkdocs.yml, mkdocstrings' `extensions`): a docstring's `<name>` stays text.

The docstrings are plain prose written for `help()`: `DIR/<mission>.npz`, `q.<joint>`.
mkdocstrings renders them as Markdown, where `<mission>` is an HTML tag and vanishes from the
page.  This escapes a `<` that would open a tag, outside code spans and indented code blocks.
"""

from __future__ import annotations

import re

import griffe

_CODE_SPAN = re.compile(r"(`+)(?:.+?)\1")
_TAG_OPEN = re.compile(r"<(?=[A-Za-z/!?])")


def escape_tags(text: str) -> str:
    """text with every `<` that opens an HTML tag written as `&lt;`, code left as it is."""
    lines: list[str] = []
    in_code = False
    for line in text.split("\n"):
        # an indented code block (after a blank line, or continuing one) is shown literally already
        in_code = line.startswith("    ") and (in_code or not lines or not lines[-1].strip())
        if in_code:
            lines.append(line)
            continue
        out, last = [], 0
        for m in _CODE_SPAN.finditer(line):
            out += [_TAG_OPEN.sub("&lt;", line[last : m.start()]), m.group(0)]
            last = m.end()
        out.append(_TAG_OPEN.sub("&lt;", line[last:]))
        lines.append("".join(out))
    return "\n".join(lines)


class PlainDocstrings(griffe.Extension):
    def on_instance(self, *, obj: griffe.Object, **kwargs: object) -> None:
        if obj.docstring is not None:
            obj.docstring.value = escape_tags(obj.docstring.value)
