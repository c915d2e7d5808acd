"""The project's own errors: bad input that the user can fix.

The command line prints an :class:`InputError` as one line naming the problem and the
fix, and exits with status 2. Anything else that escapes is a bug: a traceback, exit 1.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input (a file, an option, a manifest): the message names it and the fix.

    A ``ValueError`` too, so library callers that catch ``ValueError`` keep working."""


class SchemaError(InputError):
    """A JSON document (a manifest, a result) has a missing, unknown or mistyped key."""


class OutputError(InputError):
    """An output path that must not be written or replaced (the message says why)."""
