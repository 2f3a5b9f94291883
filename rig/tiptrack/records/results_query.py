"""What the analytics read from a results database: every run with its unit's fields and whether it is the
unit's first and last attempt, and a measurement's values with the same, filtered by station, batch, revision,
part number and limits version.

Runs still ``RUNNING`` are left out (they have no result yet). The first attempt is the unit's attempt 1 in the
database; the last attempt is its highest attempt that is not running. Both are decided over all of the unit's
runs before a filter applies, so ``--station S`` keeps the first attempts that were made at S (not a unit's
first run at S).
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Iterable
from dataclasses import dataclass, fields

from sqlalchemy import select
from sqlalchemy.engine import Connection

from tiptrack.errors import InputError
from tiptrack.records.results_schema import as_utc, measurement, run, unit

GROUP_KEYS = ("station", "batch", "revision", "part-number", "limits-version")
ATTEMPT_CHOICES = ("all", "first", "last")


@dataclass(frozen=True)
class Selection:
    """The runs an analysis looks at: None keeps every value of that field."""

    station: str | None = None
    batch: str | None = None
    revision: str | None = None
    part_number: str | None = None
    limits_version: str | None = None
    attempts: str = "all"  # all, first (first attempts only) or last (each unit's last attempt)

    def __post_init__(self) -> None:
        if self.attempts not in ATTEMPT_CHOICES:
            raise InputError(f"is one of {', '.join(ATTEMPT_CHOICES)}", where="--attempts", value=self.attempts)


@dataclass(frozen=True)
class RunFacts:
    run_id: str
    serial: str
    part_number: str | None
    revision: str | None
    batch: str | None
    attempt: int
    first_attempt: bool
    last_attempt: bool
    outcome: str
    station: str
    operator: str
    software_version: str
    limits_version: str | None
    created: _dt.datetime
    started: _dt.datetime | None
    ended: _dt.datetime | None

    def group(self, key: str | None) -> str:
        """The value of a --by key for this run ("(none)" where the database has none)."""
        if key is None:
            return "all"
        value = {"station": self.station, "batch": self.batch, "revision": self.revision,
                 "part-number": self.part_number, "limits-version": self.limits_version}[key]
        return value if value not in (None, "") else "(none)"

    def selected(self, selection: Selection) -> bool:
        wanted = ((selection.station, self.station), (selection.batch, self.batch),
                  (selection.revision, self.revision), (selection.part_number, self.part_number),
                  (selection.limits_version, self.limits_version))
        if any(want is not None and want != have for want, have in wanted):
            return False
        return (selection.attempts == "all" or (selection.attempts == "first" and self.first_attempt)
                or (selection.attempts == "last" and self.last_attempt))


RUN_FIELDS = tuple(f.name for f in fields(RunFacts))


def check_group(key: str | None) -> str | None:
    if key is not None and key not in GROUP_KEYS:
        raise InputError(f"groups by one of {', '.join(GROUP_KEYS)}", where="--by", value=key)
    return key


def load_runs(connection: Connection) -> list[RunFacts]:
    """Every finished run, oldest first, with first/last attempt decided per unit."""
    rows = connection.execute(
        select(run.c.run_id, run.c.unit_serial, unit.c.part_number, unit.c.revision, unit.c.batch, run.c.attempt,
               run.c.first_attempt, run.c.outcome, run.c.station_id, run.c.operator, run.c.software_version,
               run.c.limits_version, run.c.created, run.c.started, run.c.ended)
        .join(unit, unit.c.serial == run.c.unit_serial)
        .where(run.c.outcome != "RUNNING")
        .order_by(run.c.created, run.c.run_id)).all()
    last: dict[str, int] = {}
    for r in rows:
        last[r.unit_serial] = max(last.get(r.unit_serial, 0), r.attempt)
    return [RunFacts(run_id=r.run_id, serial=r.unit_serial, part_number=r.part_number, revision=r.revision,
                     batch=r.batch, attempt=r.attempt, first_attempt=bool(r.first_attempt),
                     last_attempt=r.attempt == last[r.unit_serial], outcome=r.outcome, station=r.station_id,
                     operator=r.operator, software_version=r.software_version, limits_version=r.limits_version,
                     created=as_utc(r.created) or _dt.datetime.min.replace(tzinfo=_dt.timezone.utc),
                     started=as_utc(r.started), ended=as_utc(r.ended)) for r in rows]


def select_runs(runs: Iterable[RunFacts], selection: Selection) -> list[RunFacts]:
    return [r for r in runs if r.selected(selection)]


@dataclass(frozen=True)
class Value:
    """One numeric value of a measurement, with its run and its limits as recorded."""

    run: RunFacts
    value: float
    unit: str
    low: float | None
    high: float | None


def measurement_values(connection: Connection, name: str, selection: Selection) -> list[Value]:
    """The numeric values of measurement ``name`` in the selected runs, in run order (a run that recorded it
    more than once gives each)."""
    runs = {r.run_id: r for r in select_runs(load_runs(connection), selection)}
    rows = connection.execute(select(measurement.c.run_id, measurement.c.value, measurement.c.unit,
                                     measurement.c.low, measurement.c.high)
                              .where(measurement.c.name == name, measurement.c.value.is_not(None))
                              .order_by(measurement.c.run_id, measurement.c.position)).all()
    values = [Value(runs[r.run_id], float(r.value), r.unit, r.low, r.high) for r in rows if r.run_id in runs]
    values.sort(key=lambda v: (v.run.created, v.run.run_id))
    return values


def measurement_names(connection: Connection) -> list[str]:
    return list(connection.execute(select(measurement.c.name).distinct().order_by(measurement.c.name)).scalars())
