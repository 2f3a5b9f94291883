"""Measurements with units, limits and a marginal band (after OpenHTF), and their outcome.

A procedure reports each figure as ``{name, value, unit, low, high, marginal}``: ``low``/``high`` are the limits
(either may be None for a one-sided limit; both None records the figure without judging it), ``marginal`` is
None or a band width in the measurement's unit inside each limit. The outcome:

* ``PASS``: inside the limits and farther than ``marginal`` from each;
* ``MARGINAL``: inside the limits but within ``marginal`` of one (still a pass for the run);
* ``FAIL``: outside a limit, or not measured (value None or NaN);
* ``INFO``: recorded without limits.

A boolean value without limits is a check: True passes, False fails. ``abort: True`` on a measurement means its
failure must stop the run (the remaining phases are not run).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from tiptrack.errors import InputError

MEASUREMENT_OUTCOMES = ("PASS", "MARGINAL", "FAIL", "INFO")


@dataclass(frozen=True)
class Measurement:
    name: str
    value: float | bool | str | None
    unit: str = ""
    low: float | None = None
    high: float | None = None
    marginal: float | None = None
    outcome: str = "INFO"
    abort: bool = False
    phase: str = ""

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        if isinstance(self.value, float) and not math.isfinite(self.value):
            out["value"] = None
        return out

    @property
    def failed(self) -> bool:
        return self.outcome == "FAIL"


def _number(value: Any, where: str) -> float | None:
    if value is None:
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        raise InputError("must be a number or null", where=where, value=value) from None


def judge(value: float | bool | str | None, low: float | None, high: float | None,
          marginal: float | None) -> str:
    """The outcome of one measurement (see the module docstring)."""
    if isinstance(value, bool):
        if low is None and high is None:
            return "PASS" if value else "FAIL"
        value = float(value)
    if low is None and high is None:
        return "INFO"
    if value is None or isinstance(value, str):
        return "FAIL"
    number = float(value)
    if not math.isfinite(number):
        return "FAIL"
    if (low is not None and number < low) or (high is not None and number > high):
        return "FAIL"
    band = abs(marginal) if marginal else 0.0
    if band and ((low is not None and number < low + band) or (high is not None and number > high - band)):
        return "MARGINAL"
    return "PASS"


def measurement_from_dict(raw: dict[str, Any], phase: str) -> Measurement:
    """Validate a procedure's measurement dict and judge it."""
    where = f"phase {phase!r} measurement"
    if not isinstance(raw, dict) or not raw.get("name"):
        raise InputError("needs a 'name'", where=where, value=raw)
    name = str(raw["name"])
    value = raw.get("value")
    if hasattr(value, "item"):  # numpy scalar
        value = value.item()
    if value is not None and not isinstance(value, (bool, int, float, str)):
        raise InputError("value must be a number, bool, string or null", where=f"{where} {name!r}", value=value)
    if isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    low = _number(raw.get("low"), f"{where} {name!r}.low")
    high = _number(raw.get("high"), f"{where} {name!r}.high")
    marginal = _number(raw.get("marginal"), f"{where} {name!r}.marginal")
    return Measurement(name=name, value=value, unit=str(raw.get("unit") or ""), low=low, high=high,
                       marginal=marginal, outcome=judge(value, low, high, marginal),
                       abort=bool(raw.get("abort", False)), phase=phase)
