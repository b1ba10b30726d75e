"""The project's one exception type.

Every error a user can cause (a bad scenario field, a bad argument, a pose estimate that does
not converge) is an :class:`EbvsError`, a :class:`ValueError` subclass whose message is one
line naming the field, the value and what is allowed.

>>> str(ModelError("control.lambda", -1, "a number > 0"))
"control.lambda: got -1; allowed: a number > 0"
"""

from __future__ import annotations

__all__ = ["EbvsError", "ModelError", "VVSError"]


class EbvsError(ValueError):
    """Base class of every error the library raises on purpose."""


def _short(value) -> str:
    text = repr(value)
    text = " ".join(text.split())
    return text if len(text) <= 80 else text[:77] + "..."


class ModelError(EbvsError):
    """A model, scenario or argument field holds a value that is not allowed."""

    def __init__(self, field: str, value, allowed: str):
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field}: got {_short(value)}; allowed: {allowed}")


class VVSError(EbvsError):
    """Virtual visual servoing did not converge."""
