"""User-facing errors: each one says what was wrong (file, field, value) and what to do about it.

The CLI turns a :class:`TipTrackError` into a one-line message and exit code 2, never a traceback.
"""

from __future__ import annotations


class TipTrackError(Exception):
    """An error caused by the user's input or environment, with a message fit to print as it is."""


class InputError(TipTrackError):
    """A bad argument, file or field. ``where`` names the file (and field), ``value`` the offending value."""

    def __init__(self, message: str, *, where: str | None = None, value: object | None = None) -> None:
        parts = []
        if where:
            parts.append(f"{where}:")
        parts.append(message)
        if value is not None:
            parts.append(f"(got {value!r})")
        super().__init__(" ".join(parts))
