"""What the package's command lines share: help text written from docstrings, without their
reStructuredText markup (issue 39: ``--help`` reads as plain text)."""

from __future__ import annotations

import re

__all__ = ["plain_text"]

_ROLE = re.compile(r":(?:func|class|meth|mod|data|attr|exc):`~?([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")


def plain_text(text: str) -> str:
    """``text`` without Sphinx roles (``:func:`~a.b``` becomes ``a.b``) and double-backquoted
    literals (their contents kept), for an argparse description."""
    return _LITERAL.sub(r"\1", _ROLE.sub(r"\1", text))
