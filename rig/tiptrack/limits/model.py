"""A loaded limits file as the phases use it: one :class:`Limit` per declared measurement, grouped per phase.

A phase builds each judged measurement through its :class:`PhaseLimits`::

    limits.measure("tip.imu.sigma_{axis}", sigma_mm, "mm", axis="x")
    # {"name": "tip.imu.sigma_x", "value": ..., "unit": "mm", "low": None, "high": 0.5, "marginal": 0.1}

A name the file does not declare, or a unit other than the declared one, raises :class:`UndeclaredLimit`: a
phase cannot judge a measurement by a limit that is not in the file.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from tiptrack.errors import TipTrackError

_PLACEHOLDER = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)\}")


class UndeclaredLimit(TipTrackError):
    """A phase asked for a limit its limits file does not declare (or in another unit)."""


def name_pattern(name: str) -> re.Pattern[str]:
    """The measurement names a declared name (with placeholders) stands for."""
    parts, last = [], 0
    for match in _PLACEHOLDER.finditer(name):
        parts.append(re.escape(name[last:match.start()]))
        parts.append(".+?")
        last = match.end()
    parts.append(re.escape(name[last:]))
    return re.compile("".join(parts) + r"\Z")


@dataclass(frozen=True)
class Limit:
    """One declared measurement: its name (with placeholders), unit, limits and marginal band (None: none)."""

    name: str
    unit: str
    low: float | None = None
    high: float | None = None
    marginal: float | None = None
    description: str = ""

    @property
    def judged(self) -> bool:
        return self.low is not None or self.high is not None

    def matches(self, name: str) -> bool:
        return name_pattern(self.name).match(name) is not None

    def required(self, side: str) -> float:
        """``low`` or ``high``, which the phase's code uses itself (the catalog's ``bounds`` make the file give it)."""
        value = getattr(self, side)
        if value is None:
            raise UndeclaredLimit(f"the limit {self.name!r} has no {side} limit, which its phase needs")
        return float(value)

    def inside(self, value: float) -> bool:
        """Whether ``value`` lies within the limits (NaN does not)."""
        return (self.low is None or value >= self.low) and (self.high is None or value <= self.high) \
            and not math.isnan(value)

    def widened_to(self, bound: float) -> Limit:
        """These limits and band scaled so that the wider limit is ``bound`` away from zero, if that is wider
        (a check whose estimate cannot resolve the file's limit widens it to the estimate's own 3 sigma)."""
        reach = max((abs(x) for x in (self.low, self.high) if x is not None), default=0.0)
        if reach <= 0.0 or bound <= reach:
            return self
        factor = bound / reach if math.isfinite(bound) else math.inf

        def scaled(x: float | None) -> float | None:
            return None if x is None else x * factor

        return replace(self, low=scaled(self.low), high=scaled(self.high), marginal=scaled(self.marginal))

    def measurement(self, name: str, value: Any, *, uncertainty: float | None = None,
                    abort: bool = False) -> dict[str, Any]:
        out: dict[str, Any] = {"name": name, "value": value, "unit": self.unit, "low": self.low, "high": self.high,
                               "marginal": self.marginal}
        if uncertainty is not None:
            out["uncertainty"] = uncertainty
        if abort:
            out["abort"] = True
        return out

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "unit": self.unit, "low": self.low, "high": self.high, "marginal": self.marginal,
                "description": self.description}


@dataclass(frozen=True)
class PhaseLimits:
    """The limits of one phase, from the file ``source``."""

    phase: str
    limits: tuple[Limit, ...] = ()
    source: str = ""

    def __getitem__(self, name: str) -> Limit:
        for limit in self.limits:
            if limit.name == name:
                return limit
        raise UndeclaredLimit(f"{self.source}: phase {self.phase!r} judges {name!r}, which the limits file does not "
                              f"declare; it declares: {', '.join(l.name for l in self.limits) or 'nothing'}")

    def measure(self, name: str, value: Any, unit: str, *, uncertainty: float | None = None, abort: bool = False,
                limit: Limit | None = None, **parts: str) -> dict[str, Any]:
        """The measurement dict of the declared ``name`` (its placeholders filled from ``parts``), with the file's
        limits (or ``limit``, the declared one widened); ``unit`` is the one the phase computed it in."""
        declared = limit or self[name]
        if unit != declared.unit:
            raise UndeclaredLimit(f"{self.source}: phase {self.phase!r} measures {name!r} in {unit!r}, the limits "
                                  f"file declares {declared.unit!r}")
        return declared.measurement(name.format(**parts) if parts else name, value, uncertainty=uncertainty,
                                    abort=abort)

    def declaring(self, measurement_name: str) -> Limit | None:
        """The declaration a concrete measurement name falls under, or None."""
        return next((limit for limit in self.limits if limit.matches(measurement_name)), None)


@dataclass(frozen=True)
class LimitsFile:
    """A validated limits file: its ``version``, the SHA-256 of its bytes, and every phase's limits."""

    path: Path
    version: str
    sha256: str
    phases: tuple[PhaseLimits, ...]
    description: str = ""

    def phase(self, name: str) -> PhaseLimits:
        """A phase's limits (a phase that judges nothing against a limit has none)."""
        return next((p for p in self.phases if p.phase == name), PhaseLimits(name, (), str(self.path)))

    def provenance(self) -> dict[str, str]:
        """What a record keeps of the file: ``{version, sha256, path}``."""
        return {"version": self.version, "sha256": self.sha256, "path": str(self.path)}
