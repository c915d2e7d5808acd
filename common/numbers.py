"""Numbers as a user types them: ASCII digits only.

Python's ``int()`` and ``float()`` also take full-width and other Unicode digits ("１２"),
underscores ("1_000") and surrounding spaces; an option, a fault or a link model that
accepted those would record a number the user did not see typed.
"""

from __future__ import annotations

import re

_INT = re.compile(r"[+-]?[0-9]+")
_FLOAT = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?|[+-]?(inf|infinity|nan)", re.IGNORECASE)


def number_text(value) -> str:
    """A number as a spec writes it, and :func:`to_float` reads it back: a whole one without
    a fraction (``30``), any other in Python's shortest repr (``0.1``)."""
    value = float(value)
    return str(int(value)) if value.is_integer() and abs(value) < 1e15 else repr(value)


def to_int(text) -> int:
    """``int(text)`` for ASCII digits only (an optional sign, spaces around); ValueError otherwise."""
    text = str(text).strip()
    if not _INT.fullmatch(text):
        raise ValueError(f"not a whole number of digits 0-9: {text!r}")
    return int(text)


def to_float(text) -> float:
    """``float(text)`` for an ASCII number only (inf and nan spelled out); ValueError otherwise."""
    text = str(text).strip()
    if not _FLOAT.fullmatch(text):
        raise ValueError(f"not a number of digits 0-9: {text!r}")
    return float(text)
