"""The analytics' definitions (docs/results-database.md gives them with their formulas).

* First-pass yield: of the units whose first attempt is selected, the fraction whose first attempt is a PASS.
* Final yield: of the units whose last attempt is selected, the fraction whose last attempt is a PASS.
* Cpk from the limits: ``min(USL - mean, mean - LSL) / (3 s)``, ``s`` the sample standard deviation; with one
  limit, that side only. Its confidence interval by Bissell's approximation:
  ``Cpk +- z * sqrt(1 / (9 n) + Cpk^2 / (2 (n - 1)))``, ``z`` the normal quantile of the confidence.
* The individuals chart: centre line the mean, limits ``mean +- 3 sigma`` with ``sigma = MRbar / d2``, the mean
  moving range of successive values over ``d2 = 1.128`` (the moving range of two).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from tiptrack.errors import TipTrackError
from tiptrack.records.results_query import RunFacts

D2_MOVING_RANGE_OF_2 = 1.128


@dataclass(frozen=True)
class YieldRow:
    group: str
    first_units: int
    first_passed: int
    final_units: int
    final_passed: int

    @property
    def first_pass_yield(self) -> float | None:
        return self.first_passed / self.first_units if self.first_units else None

    @property
    def final_yield(self) -> float | None:
        return self.final_passed / self.final_units if self.final_units else None

    def to_json(self) -> dict[str, object]:
        return {"group": self.group, "first_units": self.first_units, "first_passed": self.first_passed,
                "first_pass_yield": self.first_pass_yield, "final_units": self.final_units,
                "final_passed": self.final_passed, "final_yield": self.final_yield}


def yields(runs: Iterable[RunFacts], by: str | None) -> list[YieldRow]:
    """First-pass and final yield per group (runs already filtered; each unit's first and last attempt as
    :func:`tiptrack.records.results_query.load_runs` decided them)."""
    counts: dict[str, list[int]] = {}
    for r in runs:
        c = counts.setdefault(r.group(by), [0, 0, 0, 0])
        if r.first_attempt:
            c[0] += 1
            c[1] += r.outcome == "PASS"
        if r.last_attempt:
            c[2] += 1
            c[3] += r.outcome == "PASS"
    return [YieldRow(group, *c) for group, c in sorted(counts.items())]


@dataclass(frozen=True)
class Capability:
    n: int
    mean: float
    sigma: float
    low: float | None
    high: float | None
    cpk: float
    cp: float | None  # two-sided limits only
    confidence: float
    cpk_low: float
    cpk_high: float

    def to_json(self) -> dict[str, object]:
        return {k: getattr(self, k) for k in ("n", "mean", "sigma", "low", "high", "cpk", "cp", "confidence",
                                               "cpk_low", "cpk_high")}


def capability(values: Sequence[float], low: float | None, high: float | None,
               confidence: float = 0.95) -> Capability:
    """Cpk (and Cp) from the limits with Bissell's confidence interval. TipTrackError without a limit, with
    fewer than two values, or with values that do not vary."""
    if low is None and high is None:
        raise TipTrackError("the measurement has no limits: Cpk needs at least one")
    if not 0 < confidence < 1:
        raise TipTrackError(f"--confidence must be between 0 and 1 (got {confidence!r})")
    x = np.asarray(values, dtype=float)
    n = int(x.size)
    if n < 2:
        raise TipTrackError(f"Cpk needs at least 2 values (got {n})")
    mean, sigma = float(x.mean()), float(x.std(ddof=1))
    if sigma == 0:
        raise TipTrackError(f"all {n} values are {mean!r}: no spread, Cpk is undefined")
    sides = [s for s in ((high - mean) if high is not None else None,
                         (mean - low) if low is not None else None) if s is not None]
    cpk = min(sides) / (3 * sigma)
    cp = (high - low) / (6 * sigma) if low is not None and high is not None else None
    z = NormalDist().inv_cdf(0.5 + confidence / 2)  # the standard normal's quantile (stdlib: no scipy at start-up)
    half = z * math.sqrt(1 / (9 * n) + cpk * cpk / (2 * (n - 1)))
    return Capability(n=n, mean=mean, sigma=sigma, low=low, high=high, cpk=cpk, cp=cp, confidence=confidence,
                      cpk_low=cpk - half, cpk_high=cpk + half)


@dataclass(frozen=True)
class IndividualsLimits:
    mean: float
    moving_range: float  # MRbar
    sigma: float  # MRbar / d2
    ucl: float
    lcl: float
    outside: tuple[int, ...]  # indices of the points beyond a control limit


def individuals_limits(values: Sequence[float]) -> IndividualsLimits:
    x = np.asarray(values, dtype=float)
    if x.size < 2:
        raise TipTrackError(f"an individuals chart needs at least 2 values (got {x.size})")
    mean = float(x.mean())
    mr_bar = float(np.abs(np.diff(x)).mean())
    sigma = mr_bar / D2_MOVING_RANGE_OF_2
    ucl, lcl = mean + 3 * sigma, mean - 3 * sigma
    outside = tuple(int(i) for i in np.flatnonzero((x > ucl) | (x < lcl)))
    return IndividualsLimits(mean, mr_bar, sigma, ucl, lcl, outside)
