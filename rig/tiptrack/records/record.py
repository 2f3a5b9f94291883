"""The test record (``record.json``): every phase, the ones that never ran included, every measurement with
its limits and outcome, the station, the software, the operator and the timestamps.

The record is rewritten atomically (:func:`tiptrack.records.atomic.write_atomic`) whenever a phase starts or
ends, so a reader always sees a whole record; a phase in progress has outcome ``RUNNING`` (and so has the run).
A run process that dies without closing its record (kill -9, power loss) leaves ``RUNNING`` behind; the run's
sentinel (:mod:`tiptrack.run.sentinel`) or the next ``--resume`` marks it ``ABORTED`` (see
:func:`close_stale`).

Keys scripts rely on: ``outcome`` (PASS, FAIL, ERROR, ABORTED; RUNNING while in progress), ``phases``
[{name, outcome, start, end}], ``measurements`` [{name, value, unit, low, high, marginal, outcome}],
``station``, ``software``, ``tool_serial``, ``limits`` ({version, sha256, path} of the limits file the run was
judged by) and ``traceability`` ({part_number, revision, batch, slot, station_id, fixture_id, operator,
software_version, git_commit, limits_version, calibration_due: {instrument: {certificate, due}}}), with the tool
under test also as ``unit`` ({serial, part_number, revision, batch, slot}) and the station's id as ``station.id``.
A record written before these existed has them empty.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import socket
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from tiptrack.errors import InputError
from tiptrack.records.atomic import write_atomic
from tiptrack.records.measurements import Measurement

RECORD_FORMAT = "tiptrack-record"
RECORD_VERSION = 1
RUN_OUTCOMES = ("PASS", "FAIL", "ERROR", "ABORTED")
PHASE_OUTCOMES = ("PASS", "FAIL", "ERROR", "ABORTED", "RUNNING", "NOT_RUN", "SKIPPED")
COMPLETED_PHASE_OUTCOMES = ("PASS", "FAIL")  # kept on --resume; everything else is run again


def utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


@dataclass
class PhaseEntry:
    name: str
    outcome: str = "NOT_RUN"
    start: str | None = None
    end: str | None = None
    reason: str | None = None
    resumable: bool = False
    attempts: int = 0
    resumed_from_checkpoint: bool = False
    run_time_s: float | None = None  # station-clock (simulated on the emulated station) duration


@dataclass
class Attempt:
    """One process that worked on this run (a resumed run has several)."""

    pid: int
    host: str
    start: str
    end: str | None = None
    outcome: str = "RUNNING"
    resumed: bool = False


@dataclass
class RunRecord:
    tool_serial: str
    operator: str
    station: dict[str, Any]
    software: dict[str, Any]
    phases: list[PhaseEntry]
    selection: list[str]
    seed: int | None = None
    outcome: str = "RUNNING"
    reason: str | None = None
    measurements: list[dict[str, Any]] = field(default_factory=list)
    timestamps: dict[str, str | None] = field(default_factory=dict)
    attempts: list[Attempt] = field(default_factory=list)
    outputs: dict[str, str] = field(default_factory=dict)
    calibration_input: str | None = None
    operator_kind: str = ""  # who answers the prompts: terminal, emulated, emulated:SOCKET
    prompts: list[dict[str, Any]] = field(default_factory=list)  # every operator prompt and its answer, in order
    limits: dict[str, Any] = field(default_factory=dict)  # the limits file: {version, sha256, path}
    traceability: dict[str, Any] = field(default_factory=dict)  # part, batch, station, instruments' certificates
    unit: dict[str, Any] = field(default_factory=dict)  # the tool under test: serial, part number, revision, ...

    def log_prompt(self, phase: str | None, entry: dict[str, Any]) -> None:
        """A prompt as asked (a new entry) or as answered (the last entry for it, updated)."""
        entry = {"phase": phase, **entry}
        if self.prompts and entry["outcome"] != "asked" and self.prompts[-1]["outcome"] == "asked" \
                and self.prompts[-1]["action"] == entry["action"]:
            self.prompts[-1] = entry
        else:
            self.prompts.append(entry)

    # ---------------------------------------------------------------------------------------------- access
    def phase(self, name: str) -> PhaseEntry:
        for entry in self.phases:
            if entry.name == name:
                return entry
        raise KeyError(name)

    def running_phase(self) -> PhaseEntry | None:
        return next((p for p in self.phases if p.outcome == "RUNNING"), None)

    def set_measurements(self, phase: str, measurements: list[Measurement]) -> None:
        self.measurements = [m for m in self.measurements if m.get("phase") != phase]
        self.measurements.extend(m.to_json() for m in measurements)

    # --------------------------------------------------------------------------------------------- on disk
    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        return {"format": RECORD_FORMAT, "version": RECORD_VERSION, **out}

    def save(self, path: Path) -> None:
        self.timestamps["updated"] = utc_now()
        write_atomic(path, json.dumps(self.to_json(), indent=2, allow_nan=False) + "\n")

    @classmethod
    def from_json(cls, data: dict[str, Any], where: str) -> RunRecord:
        if data.get("format") != RECORD_FORMAT or data.get("version") != RECORD_VERSION:
            raise InputError(f"not a version-{RECORD_VERSION} TipTrack record", where=where,
                             value=(data.get("format"), data.get("version")))
        try:
            fields = {k: v for k, v in data.items() if k not in ("format", "version")}
            fields["phases"] = [PhaseEntry(**p) for p in fields["phases"]]
            fields["attempts"] = [Attempt(**a) for a in fields.get("attempts", [])]
            return cls(**fields)
        except (KeyError, TypeError) as error:
            raise InputError(f"malformed record ({error})", where=where) from None


def load_record(path: Path) -> RunRecord:
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise InputError(f"cannot read the record ({error})", where=str(path)) from None
    return RunRecord.from_json(data, str(path))


def process_alive(pid: int, host: str) -> bool:
    """Whether the process that wrote an attempt is still running (only decidable on the same host)."""
    if host != socket.gethostname():
        return True  # cannot tell: assume alive, refuse to take over
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def close_stale(record: RunRecord, reason: str) -> bool:
    """Mark a record left RUNNING by a dead process as ABORTED (the running phase too). True if changed."""
    if record.outcome != "RUNNING":
        return False
    now = utc_now()
    for phase in record.phases:
        if phase.outcome == "RUNNING":
            phase.outcome = "ABORTED"
            phase.end = now
            phase.reason = reason
    for attempt in record.attempts:
        if attempt.outcome == "RUNNING":
            attempt.outcome = "ABORTED"
            attempt.end = now
    record.outcome = "ABORTED"
    record.reason = reason
    record.timestamps["ended"] = now
    return True
