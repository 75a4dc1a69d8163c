"""MkDocs hook: LaTeX in the pages becomes MathML at build time (latex2mathml, offline).

Display math is a ``$$ ... $$`` block whose delimiters stand on their own
lines; inline math is ``\\( ... \\)``. Both are left alone inside fenced code
and inline code. The hook swaps each formula for a placeholder before
Markdown runs (so ``_``, ``*`` and ``\\`` in the LaTeX are not read as
Markdown) and puts the MathML in place after it; browsers display MathML
natively, so the site needs no script and no font from the network.

A formula latex2mathml cannot read fails the build with the page and the
formula.
"""

from __future__ import annotations

import re
from typing import Any

from latex2mathml.converter import convert

_FENCE = re.compile(r"^\s*(```|~~~)")
_INLINE = re.compile(r"\\\((.+?)\\\)")
_CODE_SPAN = re.compile(r"(`+)(.+?)\1")
_TOKEN = "mathmlformula{}x"
_PLACEHOLDER = re.compile(r"mathmlformula(\d+)x")

# The MathML of each page's formulas, by page and placeholder index.
_formulas: dict[str, list[str]] = {}


def _mathml(latex: str, display: str, where: str) -> str:
    try:
        mathml = str(convert(latex.strip(), display=display))
    except Exception as exc:  # latex2mathml raises several types
        raise ValueError(f"{where}: cannot typeset {latex.strip()!r}: {exc}") from exc
    if "\\" in mathml:  # a command latex2mathml passed through as text
        raise ValueError(f"{where}: cannot typeset {latex.strip()!r}: {mathml}")
    return mathml


def _stash(latex: str, display: str, where: str) -> str:
    formulas = _formulas[where]
    formulas.append(_mathml(latex, display, where))
    return _TOKEN.format(len(formulas) - 1)


def _inline(line: str, where: str) -> str:
    """``line`` with its inline formulas stashed, code spans left as they are."""
    out, last = [], 0
    for span in _CODE_SPAN.finditer(line):
        out.append(
            _INLINE.sub(lambda m: _stash(m.group(1), "inline", where), line[last : span.start()])
        )
        out.append(span.group(0))
        last = span.end()
    out.append(_INLINE.sub(lambda m: _stash(m.group(1), "inline", where), line[last:]))
    return "".join(out)


def to_placeholders(markdown: str, where: str = "page") -> str:
    """The page's Markdown with each formula replaced by a placeholder (see :func:`to_mathml`)."""
    _formulas[where] = []
    lines, out = markdown.split("\n"), []
    fence: str | None = None
    display: list[str] | None = None
    for line in lines:
        if display is not None:
            if line.strip() == "$$":
                # A paragraph of its own, indented as the $$ (so it may sit in a list item).
                indent = line[: len(line) - len(line.lstrip())]
                out += ["", indent + _stash("\n".join(display), "block", where), ""]
                display = None
            else:
                display.append(line)
            continue
        marker = _FENCE.match(line)
        if marker:
            if fence is None:
                fence = marker.group(1)
            elif marker.group(1) == fence:
                fence = None
            out.append(line)
        elif fence is not None:
            out.append(line)
        elif line.strip() == "$$":
            display = []
        else:
            out.append(_inline(line, where))
    if display is not None:
        raise ValueError(f"{where}: a $$ block is not closed")
    return "\n".join(out)


def to_mathml(html: str, where: str = "page") -> str:
    """The page's HTML with the placeholders of :func:`to_placeholders` replaced by MathML."""
    formulas = _formulas.pop(where, [])
    return _PLACEHOLDER.sub(lambda m: formulas[int(m.group(1))], html)


def on_page_markdown(markdown: str, page: Any, **kwargs: Any) -> str:
    return to_placeholders(markdown, page.file.src_path)


def on_page_content(html: str, page: Any, **kwargs: Any) -> str:
    return to_mathml(html, page.file.src_path)
