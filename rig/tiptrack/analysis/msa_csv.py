"""The readings of one measurement from a CSV file, in either of two shapes:

* tidy: columns ``unit, station, repeat, measurement, value`` (the unit is the part, the station the appraiser,
  the repeat the trial);
* the export of ``tiptrack results export --csv``: ``serial`` is the part, ``station`` the appraiser, ``name``
  the measurement, and the repeat is the run's rank among that serial's runs at that station (oldest ``started``
  first, then ``run_id``). Its ``unit`` column is the physical unit, not the part.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from tiptrack.analysis.msa import Observation
from tiptrack.errors import InputError

TIDY_COLUMNS = ("unit", "station", "repeat", "measurement", "value")
EXPORT_COLUMNS = ("run_id", "serial", "station", "started", "name", "value")


def _number(text: str, where: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError("the value is not a number", where=where, value=text) from None
    if not math.isfinite(value):
        raise InputError("the value is not a finite number", where=where, value=text)
    return value


def read_observations(path: Path, measurement: str) -> list[Observation]:
    """The readings of ``measurement``; InputError naming the file, line and column of a bad cell, the missing
    columns, or the measurements the file does have."""
    try:
        with path.open(newline="", encoding="utf-8") as stream:
            reader = csv.DictReader(stream)
            header = tuple(reader.fieldnames or ())
            rows = [(number, row) for number, row in enumerate(reader, start=2)]
    except OSError as error:
        raise InputError(f"cannot read the CSV file ({error.strerror})", where="--csv", value=str(path)) from None
    except (csv.Error, UnicodeDecodeError) as error:
        raise InputError(f"not a readable CSV file ({error})", where=str(path)) from None
    export = all(c in header for c in EXPORT_COLUMNS)
    name_column = "name" if export else "measurement"
    if not export and not all(c in header for c in TIDY_COLUMNS):
        missing = [c for c in TIDY_COLUMNS if c not in header]
        raise InputError(f"missing columns {', '.join(missing)}: give {', '.join(TIDY_COLUMNS)} or the output of "
                         "`tiptrack results export --csv`", where=str(path), value=",".join(header))
    chosen = [(number, row) for number, row in rows if row[name_column] == measurement]
    if not chosen:
        names = sorted({row[name_column] for _, row in rows if row[name_column]})
        raise InputError(f"no readings of this measurement; the file has: {', '.join(names) or 'none'}",
                         where=f"{path}: --measurement", value=measurement)
    if not export:
        return [Observation(row["unit"], row["station"], row["repeat"],
                            _number(row["value"], f"{path}: line {number}, column value")) for number, row in chosen]
    runs: dict[tuple[str, str], list[tuple[str, str, int, dict[str, str]]]] = {}
    for number, row in chosen:
        runs.setdefault((row["serial"], row["station"]), []).append((row["started"], row["run_id"], number, row))
    observations = []
    for (serial, station), readings in runs.items():
        for rank, (_, _, number, row) in enumerate(sorted(readings, key=lambda r: (r[0], r[1])), start=1):
            observations.append(Observation(serial, station, str(rank),
                                            _number(row["value"], f"{path}: line {number}, column value")))
    return observations
