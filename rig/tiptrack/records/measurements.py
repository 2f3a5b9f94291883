"""Measurements with units, limits and a marginal band (after OpenHTF), and their outcome.

A procedure reports each figure as ``{name, value, unit, low, high, marginal}``: ``low``/``high`` are the limits
(either may be None for a one-sided limit; both None records the figure without judging it), ``marginal`` is
None or a band width in the measurement's unit inside each limit. The outcome:

* ``PASS``: inside the limits and farther than ``marginal`` from each;
* ``MARGINAL``: inside the limits but within ``marginal`` of one (still a pass for the run);
* ``FAIL``: outside a limit, or not measured (value None or NaN);
* ``INFO``: recorded without limits.

A measurement of an instrument with a known uncertainty carries ``uncertainty``, its expanded uncertainty U
(k = 2, in the measurement's unit), and is judged by the decision rule of ISO 14253-1 instead (conformance is
proven, or non-conformance is, or neither):

* ``PASS``: the whole interval value +- U inside the limits;
* ``FAIL``: the whole interval outside a limit (value - U above the high limit, or value + U below the low);
* ``INCONCLUSIVE``: the interval straddles a limit: the station cannot tell; the tool is retested.

A boolean value without limits is a check: True passes, False fails. ``abort: True`` on a measurement means its
failure must stop the run (the remaining phases are not run).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from tiptrack.errors import InputError

MEASUREMENT_OUTCOMES = ("PASS", "MARGINAL", "FAIL", "INCONCLUSIVE", "INFO")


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
    uncertainty: float | None = None  # expanded (k = 2): the decision rule of ISO 14253-1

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
          marginal: float | None, uncertainty: float | None = None) -> str:
    """The outcome of one measurement (see the module docstring)."""
    if uncertainty is not None and not isinstance(value, (bool, str)) and (low is not None or high is not None):
        return decide(value, low, high, uncertainty)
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


def decide(value: float | None, low: float | None, high: float | None, uncertainty: float) -> str:
    """ISO 14253-1: PASS when value +- U lies inside the limits, FAIL when it lies wholly outside one, otherwise
    INCONCLUSIVE. An unmeasured value (None, NaN) or an unknown uncertainty fails."""
    if value is None or not math.isfinite(float(value)) or not math.isfinite(uncertainty) or uncertainty < 0:
        return "FAIL"
    v, u = float(value), float(uncertainty)
    if (high is not None and v - u > high) or (low is not None and v + u < low):
        return "FAIL"
    if (high is None or v + u <= high) and (low is None or v - u >= low):
        return "PASS"
    return "INCONCLUSIVE"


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
    uncertainty = _number(raw.get("uncertainty"), f"{where} {name!r}.uncertainty")
    return Measurement(name=name, value=value, unit=str(raw.get("unit") or ""), low=low, high=high,
                       marginal=marginal, outcome=judge(value, low, high, marginal, uncertainty),
                       abort=bool(raw.get("abort", False)), phase=phase, uncertainty=uncertainty)
