"""One run as the results database holds it: the unit, the run's traceability, its phases, measurements and
attachments, built from a record (``record.json``'s dict) or read back from a database.

The traceability fields are taken from what the record has (the first of these it has that is not empty),
and an absent key leaves its column empty, so a record written before a field existed is stored all the same:

| column | from the record |
|---|---|
| unit ``part_number``, ``revision``, ``batch`` | ``unit.KEY``, ``traceability.KEY``, the top-level ``KEY`` |
| run ``slot`` | ``unit.slot``, ``traceability.slot`` |
| run ``station_id`` | ``traceability.station_id``, ``station.id``, ``station.name`` |
| run ``fixture_id`` | ``traceability.fixture_id`` |
| run ``operator`` | ``operator``, ``traceability.operator`` |
| run ``software_version``, ``git_commit`` | ``software.version``, ``traceability.software_version``; ``software.git_commit``, ``traceability.git_commit`` |
| run ``limits_version``, ``limits_sha256`` | ``traceability.limits_version``, ``limits.version``, the top-level ``limits_version``; ``limits.sha256`` |
| run ``calibration_due`` | ``traceability.calibration_due`` (each instrument's certificate and due date) |

The attachments are the files the record names in ``outputs`` (``record``, ``calibration``, ``report``; the
record's own path always), each with its SHA-256 and size as found on disk when the run is stored.

``digest`` is the SHA-256 of the bundle's content (everything but what depends on the database: the attempt
number and when it was stored): two databases hold the same run alike when their digests agree.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import logging
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from tiptrack.errors import InputError

logger = logging.getLogger(__name__)
ATTACHMENT_KINDS = ("record", "calibration", "report")
_CHUNK = 1 << 20


@dataclass(frozen=True)
class UnitInfo:
    serial: str
    part_number: str | None = None
    revision: str | None = None
    batch: str | None = None


@dataclass(frozen=True)
class RunInfo:
    run_id: str
    outcome: str
    reason: str | None
    station_id: str
    operator: str
    software_version: str
    git_commit: str | None
    fixture_id: str | None
    slot: str | None
    limits_version: str | None
    limits_sha256: str | None
    calibration_due: dict[str, Any] | None
    created: _dt.datetime
    started: _dt.datetime | None
    ended: _dt.datetime | None
    updated: _dt.datetime | None
    processes: int
    seed: int | None
    record_path: str


@dataclass(frozen=True)
class PhaseInfo:
    position: int
    name: str
    outcome: str
    started: _dt.datetime | None = None
    ended: _dt.datetime | None = None
    reason: str | None = None
    run_time_s: float | None = None


@dataclass(frozen=True)
class MeasurementInfo:
    position: int
    phase: str
    name: str
    value: float | None
    text_value: str | None
    unit: str
    low: float | None
    high: float | None
    marginal: float | None
    uncertainty: float | None
    outcome: str


@dataclass(frozen=True)
class AttachmentInfo:
    kind: str
    path: str
    sha256: str | None
    size_bytes: int | None


@dataclass(frozen=True)
class RunBundle:
    unit: UnitInfo
    run: RunInfo
    phases: tuple[PhaseInfo, ...] = ()
    measurements: tuple[MeasurementInfo, ...] = ()
    attachments: tuple[AttachmentInfo, ...] = ()
    digest: str = field(default="", compare=False)

    def content(self) -> dict[str, Any]:
        """What the digest covers, as JSON-ready values (times in ISO 8601 UTC)."""
        return _jsonable({"unit": asdict(self.unit), "run": asdict(self.run),
                          "phases": [asdict(p) for p in self.phases],
                          "measurements": [asdict(m) for m in self.measurements],
                          "attachments": [asdict(a) for a in self.attachments]})

    def with_digest(self) -> RunBundle:
        text = json.dumps(self.content(), sort_keys=True, separators=(",", ":"), allow_nan=False)
        return RunBundle(self.unit, self.run, self.phases, self.measurements, self.attachments,
                         hashlib.sha256(text.encode()).hexdigest())


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, _dt.datetime):
        return value.astimezone(_dt.timezone.utc).isoformat(timespec="microseconds")
    return value


def run_id(record: dict[str, Any]) -> str:
    """The run's natural key: the tool serial and the record's creation time (the same for a resumed run)."""
    return f"{record['tool_serial']}@{record['timestamps'].get('created')}"


def parse_time(text: Any, where: str) -> _dt.datetime | None:
    """An ISO 8601 time of the record as an aware UTC datetime; None stays None (an absent time)."""
    if text is None or text == "":
        return None
    if not isinstance(text, str):
        raise InputError("must be an ISO 8601 time", where=where, value=text)
    try:
        moment = _dt.datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise InputError("must be an ISO 8601 time", where=where, value=text) from None
    if moment.tzinfo is None:
        moment = moment.replace(tzinfo=_dt.timezone.utc)
    return moment.astimezone(_dt.timezone.utc)


def lenient_time(text: Any, where: str) -> _dt.datetime | None:
    """A time that is not the run's key: a malformed one is logged (naming the field and the value) and left
    empty, so that it does not cost the run its place in the database."""
    try:
        return parse_time(text, where)
    except InputError as error:
        logger.warning("%s; stored without it", error)
        return None


def file_digest(path: Path) -> tuple[str | None, int | None]:
    """(SHA-256 hex, size) of a file, or (None, None) when it is not there."""
    try:
        digest = hashlib.sha256()
        size = 0
        with path.open("rb") as stream:
            while chunk := stream.read(_CHUNK):
                digest.update(chunk)
                size += len(chunk)
    except OSError:
        return None, None
    return digest.hexdigest(), size


def _section(record: dict[str, Any], key: str) -> dict[str, Any]:
    value = record.get(key)
    return value if isinstance(value, dict) else {}


def _text(value: Any) -> str | None:
    return None if value is None or value == "" else str(value)


def _first(*values: Any) -> str | None:
    """The first value that is not None or empty, as text."""
    return next((str(v) for v in values if v is not None and v != ""), None)


def _number(value: Any) -> float | None:
    if isinstance(value, bool):
        return float(value)
    if isinstance(value, (int, float)) and math.isfinite(float(value)):
        return float(value)
    return None


def _limit(value: Any, where: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError("must be a number or null", where=where, value=value)
    return float(value)


def bundle_from_record(record: dict[str, Any], record_path: str) -> RunBundle:
    """The bundle of a record dict (as :meth:`tiptrack.records.record.RunRecord.to_json` writes it). InputError
    naming the record and the field when a required key (``tool_serial``, ``timestamps.created``, ``outcome``,
    a phase's or measurement's ``name``) is absent, the creation time or a limit is malformed; another
    malformed time is logged and left empty."""
    where = f"record {record_path}"
    serial = record.get("tool_serial")
    if not serial:
        raise InputError("has no tool_serial", where=where)
    timestamps = _section(record, "timestamps")
    created = parse_time(timestamps.get("created"), f"{where}: timestamps.created")
    if created is None:
        raise InputError("has no timestamps.created (the run's key is the serial and its creation time)",
                         where=where)
    if not record.get("outcome"):
        raise InputError("has no outcome", where=where)
    unit_section, station, software = _section(record, "unit"), _section(record, "station"), _section(record, "software")
    trace, limits = _section(record, "traceability"), _section(record, "limits")

    def unit_field(key: str) -> str | None:
        return _first(unit_section.get(key), trace.get(key), record.get(key))

    seed = record.get("seed")
    due = trace.get("calibration_due")
    run = RunInfo(
        run_id=run_id(record), outcome=str(record["outcome"]), reason=_text(record.get("reason")),
        station_id=_first(trace.get("station_id"), station.get("id"), station.get("name")) or "",
        operator=_first(record.get("operator"), trace.get("operator")) or "",
        software_version=_first(software.get("version"), trace.get("software_version")) or "",
        git_commit=_first(software.get("git_commit"), trace.get("git_commit")),
        fixture_id=_first(trace.get("fixture_id")), slot=_first(unit_section.get("slot"), trace.get("slot")),
        limits_version=_first(trace.get("limits_version"), limits.get("version"), record.get("limits_version")),
        limits_sha256=_first(limits.get("sha256")), calibration_due=due if isinstance(due, dict) and due else None,
        created=created, started=lenient_time(timestamps.get("started"), f"{where}: timestamps.started"),
        ended=lenient_time(timestamps.get("ended"), f"{where}: timestamps.ended"),
        updated=lenient_time(timestamps.get("updated"), f"{where}: timestamps.updated"),
        processes=len(record.get("attempts") or []) or 1,
        seed=int(seed) if isinstance(seed, int) and not isinstance(seed, bool) else None, record_path=record_path)
    phases = []
    for position, entry in enumerate(record.get("phases") or []):
        at = f"{where}: phases[{position}]"
        if not isinstance(entry, dict) or not entry.get("name"):
            raise InputError("needs a name", where=at, value=entry)
        seconds = entry.get("run_time_s")
        phases.append(PhaseInfo(position=position, name=str(entry["name"]), outcome=str(entry.get("outcome") or ""),
                                started=lenient_time(entry.get("start"), f"{at}.start"),
                                ended=lenient_time(entry.get("end"), f"{at}.end"), reason=_text(entry.get("reason")),
                                run_time_s=_number(seconds)))
    measurements = []
    for position, m in enumerate(record.get("measurements") or []):
        at = f"{where}: measurements[{position}]"
        if not isinstance(m, dict) or not m.get("name"):
            raise InputError("needs a name", where=at, value=m)
        value = m.get("value")
        numeric = _number(value)
        text = None if numeric is not None or value is None else json.dumps(value)
        measurements.append(MeasurementInfo(
            position=position, phase=str(m.get("phase") or ""), name=str(m["name"]), value=numeric, text_value=text,
            unit=str(m.get("unit") or ""), low=_limit(m.get("low"), f"{at}.low"),
            high=_limit(m.get("high"), f"{at}.high"), marginal=_limit(m.get("marginal"), f"{at}.marginal"),
            uncertainty=_limit(m.get("uncertainty"), f"{at}.uncertainty"), outcome=str(m.get("outcome") or "")))
    outputs = {k: v for k, v in _section(record, "outputs").items() if isinstance(v, str)}
    outputs["record"] = record_path
    attachments = []
    for kind in ATTACHMENT_KINDS:
        if kind in outputs:
            sha, size = file_digest(Path(outputs[kind]))
            attachments.append(AttachmentInfo(kind=kind, path=outputs[kind], sha256=sha, size_bytes=size))
    unit = UnitInfo(serial=str(serial), part_number=unit_field("part_number"), revision=unit_field("revision"),
                    batch=unit_field("batch"))
    return RunBundle(unit, run, tuple(phases), tuple(measurements), tuple(attachments)).with_digest()
