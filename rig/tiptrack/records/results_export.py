"""``tiptrack results export``: one row per measurement of every selected run, with its run's and unit's
fields (a run without measurements gives one row with the measurement columns empty), as CSV or Parquet.

Columns: ``run_id, serial, part_number, revision, batch, attempt, first_attempt, last_attempt, run_outcome,
station, operator, software_version, limits_version, created, started, ended, phase, name, value, text_value,
unit, low, high, marginal, uncertainty, outcome``. CSV: times ISO 8601 UTC, booleans ``true``/``false``, empty
for none. Parquet: times as UTC timestamps (microseconds), numbers as float64, attempt as int64.
"""

from __future__ import annotations

import csv
import datetime as _dt
from dataclasses import asdict
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from sqlalchemy import select
from sqlalchemy.engine import Connection

from tiptrack.errors import InputError
from tiptrack.records.results_query import RunFacts, Selection, load_runs, select_runs
from tiptrack.records.results_schema import measurement

RUN_COLUMNS = ("run_id", "serial", "part_number", "revision", "batch", "attempt", "first_attempt", "last_attempt",
               "run_outcome", "station", "operator", "software_version", "limits_version", "created", "started",
               "ended")
MEASUREMENT_COLUMNS = ("phase", "name", "value", "text_value", "unit", "low", "high", "marginal", "uncertainty",
                       "outcome")
COLUMNS = RUN_COLUMNS + MEASUREMENT_COLUMNS
_TYPES: dict[str, pa.DataType] = {
    **{c: pa.string() for c in COLUMNS},
    "attempt": pa.int64(), "first_attempt": pa.bool_(), "last_attempt": pa.bool_(),
    **{c: pa.timestamp("us", tz="UTC") for c in ("created", "started", "ended")},
    **{c: pa.float64() for c in ("value", "low", "high", "marginal", "uncertainty")},
}


def _run_part(r: RunFacts) -> dict[str, Any]:
    facts = asdict(r)
    facts["run_outcome"] = facts.pop("outcome")
    return {c: facts[c] for c in RUN_COLUMNS}


def export_rows(connection: Connection, selection: Selection) -> list[dict[str, Any]]:
    runs = select_runs(load_runs(connection), selection)
    wanted = {r.run_id for r in runs}
    by_run: dict[str, list[dict[str, Any]]] = {}
    for m in connection.execute(select(measurement).order_by(measurement.c.run_id, measurement.c.position)).mappings():
        if m["run_id"] in wanted:
            by_run.setdefault(m["run_id"], []).append({c: m[c] for c in MEASUREMENT_COLUMNS})
    empty = dict.fromkeys(MEASUREMENT_COLUMNS)
    return [{**_run_part(r), **m} for r in runs for m in by_run.get(r.run_id, [empty])]


def _csv_cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, _dt.datetime):
        return value.astimezone(_dt.timezone.utc).isoformat()
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    try:
        with path.open("w", newline="", encoding="utf-8") as stream:
            writer = csv.writer(stream)
            writer.writerow(COLUMNS)
            for row in rows:
                writer.writerow([_csv_cell(row[c]) for c in COLUMNS])
    except OSError as error:
        raise InputError(f"cannot write the CSV file ({error.strerror})", where="--csv", value=str(path)) from None


def write_parquet(path: Path, rows: list[dict[str, Any]]) -> None:
    table = pa.table({c: pa.array([row[c] for row in rows], type=_TYPES[c]) for c in COLUMNS})
    try:
        pq.write_table(table, path)
    except OSError as error:
        raise InputError(f"cannot write the Parquet file ({error})", where="--parquet", value=str(path)) from None
