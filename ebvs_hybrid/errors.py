"""The project's one exception type.

Every error a user can cause (a bad scenario field, a bad argument, a pose estimate that does
not converge) is an :class:`EbvsError`, a :class:`ValueError` subclass whose message is one
line naming the field, the value and what is allowed.

>>> str(ModelError("control.lambda", -1, "a number > 0"))
'control.lambda: got -1; allowed: a number > 0'
"""

from __future__ import annotations

__all__ = ["EbvsError", "ModelError", "VVSError", "printable"]

import unicodedata


class EbvsError(ValueError):
    """Base class of every error the library raises on purpose."""


def printable(text) -> str:
    r"""``text`` safe for a terminal: control characters (the escape that starts a terminal
    sequence included), format characters (the bidi overrides) and lone surrogates become
    Python escapes; everything else is kept.

    >>> print(printable("a\x1b[31mb\u202ec"))
    a\x1b[31mb\u202ec
    """
    out = []
    for ch in str(text):
        if unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Zl", "Zp"):
            out.append(ch.encode("unicode_escape", "backslashreplace").decode("ascii"))
        else:
            out.append(ch)
    return "".join(out)


def one_line(text: str) -> str:
    """``text`` on one line of printable text: line breaks (every separator
    :meth:`str.splitlines` knows) become spaces, other control and format characters and
    lone surrogates become escapes."""
    text = " ".join(str(text).splitlines())
    return printable(text)


def _short(value) -> str:
    try:
        text = repr(value)
    except (ValueError, RecursionError):  # e.g. an int beyond the 4300-digit repr limit
        text = f"<{type(value).__name__} too large to show>"
    text = " ".join(text.split())
    return text if len(text) <= 80 else text[:77] + "..."


def _field(name) -> str:
    """A field name as shown in a message: a dotted name from a file may hold a key with odd
    characters (a line break, a quote); such a name is shown quoted."""
    name = str(name)
    if name.isprintable() and len(name) <= 120:
        return name
    return _short(name)


class ModelError(EbvsError):
    """A model, scenario or argument field holds a value that is not allowed."""

    def __init__(self, field: str, value, allowed: str):
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(one_line(f"{_field(field)}: got {_short(value)}; allowed: {allowed}"))

    def __reduce__(self):
        # Rebuilt from its three parts (the default would call ModelError(message)): a worker
        # process's error reaches the sweep's process as the same one line.
        return (type(self), (self.field, self.value, self.allowed))


class VVSError(EbvsError):
    """Virtual visual servoing did not converge."""
