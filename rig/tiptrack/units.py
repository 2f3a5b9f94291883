"""Parsing of engineering quantities given on the command line or in YAML ("3h", "60", "24mm", "100Hz").

Everything is converted once, here, to SI (seconds, metres, hertz).
"""

from __future__ import annotations

import re

from tiptrack.errors import InputError

_NUMBER = r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"
_DURATION_UNITS = {"": 1.0, "s": 1.0, "sec": 1.0, "ms": 1e-3, "min": 60.0, "m": 60.0, "h": 3600.0, "hr": 3600.0}
_LENGTH_UNITS = {"": 1.0, "m": 1.0, "mm": 1e-3, "cm": 1e-2, "um": 1e-6}


def _parse(text: str, units: dict[str, float], what: str, where: str) -> float:
    match = re.fullmatch(_NUMBER + r"\s*([a-zA-Z]*)", str(text).strip())
    if not match or match.group(2).lower() not in units:
        accepted = ", ".join(sorted(u for u in units if u))
        raise InputError(f"not a {what}; use a number with one of {accepted}", where=where, value=text)
    return float(match.group(1)) * units[match.group(2).lower()]


def parse_duration(text: str, where: str = "duration") -> float:
    """'3h', '90min', '60', '60s', '250ms' -> seconds (> 0)."""
    seconds = _parse(text, _DURATION_UNITS, "duration", where)
    if seconds <= 0:
        raise InputError("must be positive", where=where, value=text)
    return seconds


def parse_signed_length(text: str, where: str = "length", default_unit: str = "") -> float:
    """'-24mm', '0', '0.15' -> metres, any sign; a bare number takes ``default_unit`` (default metres)."""
    bare = re.fullmatch(_NUMBER, str(text).strip())
    return _parse(f"{text}{default_unit}" if bare else text, _LENGTH_UNITS, "length", where)


def parse_length(text: str, where: str = "length") -> float:
    """'24mm', '0.15', '15cm' -> metres (> 0)."""
    metres = _parse(text, _LENGTH_UNITS, "length", where)
    if metres <= 0:
        raise InputError("must be positive", where=where, value=text)
    return metres
