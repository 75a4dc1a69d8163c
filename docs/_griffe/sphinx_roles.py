"""Griffe extension for the API reference: Sphinx roles to Markdown code.

The package's docstrings cross-reference with reST roles
(``:class:`~stsmc_pin.robot.RobotModel```, ``:func:`make_controller```).
mkdocstrings renders Markdown, where those would show as literal
``:class:`` text. This turns each role into inline code: the last component
for a ``~`` target (as Sphinx displays it), the target as written otherwise.
Plain code rather than links, so a reference to something the site does not
document can never break ``mkdocs build --strict``.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|obj|exc|const):`(~?)([^`]+)`")


def _code(match: re.Match[str]) -> str:
    tilde, target = match.group(1), match.group(2)
    return f"`{target.rsplit('.', 1)[-1] if tilde else target}`"


def strip_roles(text: str) -> str:
    """``text`` with every Sphinx role replaced by inline code.

    A reST literal-block marker (a line ending in ``::``) becomes a plain
    colon: the indented block after it is already a Markdown code block.
    """
    text = _ROLE.sub(_code, text)
    text = re.sub(r"(?<=\S)::$", ":", text, flags=re.M)
    return re.sub(r"^\s*::$", "", text, flags=re.M)


class SphinxRoles(griffe.Extension):
    """Rewrite the docstring of every object as it is loaded."""

    def on_instance(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        if obj.docstring is not None:
            obj.docstring.value = strip_roles(obj.docstring.value)
