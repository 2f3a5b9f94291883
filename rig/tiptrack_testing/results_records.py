"""Synthetic run records for the results-database tests: dicts shaped as the runner writes ``record.json``
(``RunRecord.to_json``: phases, judged measurements, station, software, timestamps, attempts, outputs, limits,
traceability, unit), and a small production line of them with retests. No station runs.

``python -m tiptrack_testing.results_records write LOCAL_URL CENTRAL_URL STATION READY GO START N`` is one station
writing ``N`` runs (local first, then central) as soon as the file ``GO`` exists, after creating ``READY``: two of
them at once are two stations writing to one central database.
"""

from __future__ import annotations

import datetime as _dt
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tiptrack.records.measurements import judge

UTC = _dt.timezone.utc
T0 = _dt.datetime(2026, 3, 2, 8, 0, tzinfo=UTC)
# name: (phase, unit, low, high, marginal)
LIMITS: dict[str, tuple[str, str, float | None, float | None, float | None]] = {
    "trial.tip_rms": ("accuracy_trial", "mm", None, 0.5, 0.05),
    "imu.gyro_bias_x": ("imu_calibration", "deg/h", -10.0, 10.0, 1.0),
}


def iso(moment: _dt.datetime) -> str:
    return moment.astimezone(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def measurement(name: str, value: float) -> dict[str, Any]:
    phase, unit, low, high, marginal = LIMITS[name]
    return {"name": name, "value": value, "unit": unit, "low": low, "high": high, "marginal": marginal,
            "outcome": judge(value, low, high, marginal), "abort": False, "phase": phase, "uncertainty": None}


def record(serial: str, created: _dt.datetime, values: dict[str, float], *, station: str = "line1-st1",
           part_number: str | None = "TT-TOOL-A", revision: str | None = "B", batch: str | None = "LOT-1",
           limits_version: str | None = "2026.1", outcome: str | None = None, folder: Path | None = None,
           processes: int = 1) -> dict[str, Any]:
    """A finished run's record; its outcome is FAIL when a measurement fails, else PASS (unless given). With
    ``folder``, the record is written there as record.json (and named in ``outputs``)."""
    measurements = [measurement(name, value) for name, value in values.items()]
    if outcome is None:
        outcome = "FAIL" if any(m["outcome"] == "FAIL" for m in measurements) else "PASS"
    phases = sorted({m["phase"] for m in measurements})
    start = created + _dt.timedelta(seconds=5)
    end = start + _dt.timedelta(minutes=40)
    trace = {"part_number": part_number, "revision": revision, "batch": batch or "", "slot": "", "station_id": station,
             "fixture_id": f"{station}-fx", "operator": "alice", "software_version": "0.1.0", "git_commit": "abc123",
             "limits_version": limits_version,
             "calibration_due": {"stage": {"certificate": "CAL-1", "due": "2099-12-31"}}}
    data: dict[str, Any] = {
        "format": "tiptrack-record", "version": 1, "tool_serial": serial, "operator": "alice",
        "station": {"name": station, "id": station, "emulated": False},
        "software": {"version": "0.1.0", "git_commit": "abc123", "git_dirty": False, "python": "3.11"},
        "phases": [{"name": p, "outcome": "FAIL" if any(m["phase"] == p and m["outcome"] == "FAIL"
                                                         for m in measurements) else "PASS",
                    "start": iso(start), "end": iso(end), "reason": None, "resumable": False, "attempts": 1,
                    "resumed_from_checkpoint": False, "run_time_s": 2400.0} for p in phases],
        "selection": phases, "seed": None, "outcome": outcome, "reason": None, "measurements": measurements,
        "timestamps": {"created": iso(created), "started": iso(start), "ended": iso(end), "updated": iso(end)},
        "attempts": [{"pid": 1000 + i, "host": "bench", "start": iso(start), "end": iso(end), "outcome": outcome,
                      "resumed": i > 0} for i in range(processes)],
        "outputs": {}, "calibration_input": None, "operator_kind": "terminal", "prompts": [],
        "limits": {"version": limits_version, "sha256": "0" * 64, "path": "limits.yaml"} if limits_version else {},
        "traceability": trace,
        "unit": {"serial": serial, "part_number": part_number, "revision": revision, "batch": batch or "", "slot": ""},
    }
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / "record.json"
        data["outputs"] = {"record": str(path)}
        path.write_text(json.dumps(data, indent=2) + "\n")
    return data


@dataclass(frozen=True)
class LineRun:
    serial: str
    record: dict[str, Any]


def production_line(units: int, seed: int = 7) -> list[LineRun]:
    """A line's runs, oldest first: each unit is tested at one of two stations (the first half of the units in
    batch LOT-1, revision B, the rest LOT-2, C). Every fourth unit (n = 1, 5, 9, ...) fails its first attempt and
    every tenth (n = 3, 13, ...) its first two; a unit that fails is retested at the other station, but for
    n = 7, 17, ..., which fail once and are scrapped. The tip RMS
    of a passing attempt is drawn about 0.40 mm, of a failing one above its 0.5 mm limit."""
    rng = np.random.default_rng(seed)
    runs: list[LineRun] = []
    moment = T0
    for n in range(units):
        serial = f"TT-{n + 1:06d}"
        station = ("line1-st1", "line1-st2")[n % 2]
        batch, revision = ("LOT-1", "B") if n < units // 2 else ("LOT-2", "C")
        failures = 2 if n % 10 == 3 else 1 if n % 4 == 1 or n % 10 == 7 else 0
        scrapped = n % 10 == 7  # not retested after its failure
        for attempt in range(failures + (0 if scrapped else 1)):
            moment += _dt.timedelta(minutes=int(rng.integers(30, 90)))
            tip = 0.5 + abs(float(rng.normal(0.05, 0.03))) + 1e-3 if attempt < failures else \
                min(float(rng.normal(0.40, 0.04)), 0.49)
            values = {"trial.tip_rms": tip, "imu.gyro_bias_x": float(rng.normal(0.5, 2.5))}
            runs.append(LineRun(serial, record(serial, moment, values, station=station, batch=batch,
                                               revision=revision)))
            station = "line1-st2" if station == "line1-st1" else "line1-st1"
    return runs


def _write(local: str, central: str, station: str, ready: str, go: str, start: str, count: str) -> None:
    from tiptrack.records.results_db import store_run

    Path(ready).touch()
    deadline = time.monotonic() + 60
    while not Path(go).exists():
        if time.monotonic() > deadline:
            raise SystemExit("no go signal within 60 s")
        time.sleep(0.01)
    first = _dt.datetime.fromisoformat(start)
    offset = 0 if station.endswith("1") else 1  # the stations' runs interleave in time, a second apart
    pending = 0
    for i in range(int(count)):
        serial = f"TT-{900 + i % 4:06d}"  # both stations test the same four units
        created = first + _dt.timedelta(seconds=2 * i + offset)
        result = store_run(local, record(serial, created, {"trial.tip_rms": 0.3 + 0.01 * i}, station=station),
                           f"{station}/{serial}/record.json", central_url=central)
        pending += result.central_error is not None
    sys.stdout.write(json.dumps({"station": station, "stored": int(count), "pending": pending}) + "\n")


if __name__ == "__main__":
    if len(sys.argv) != 9 or sys.argv[1] != "write":
        raise SystemExit(__doc__)
    _write(*sys.argv[2:])
