"""The results database: each run as a unit, a run, its phases, measurements and attachments
(:mod:`tiptrack.records.results_schema`), through SQLAlchemy, in the station's local SQLite
(``DIR/results.sqlite``) and, when the run names one with ``--db``, in the line's central database
(PostgreSQL: ``--db postgresql+psycopg://user@host/tiptrack``).

A run is committed locally first. Then the central database is tried; when it cannot be reached the run still
succeeds and the local database keeps a pending mark for it (``pending_sync``), which ``tiptrack results sync``
clears by uploading (:mod:`tiptrack.records.results_sync`).

Writing one run (:func:`write_bundle`) is one transaction keyed by the run id (tool serial @ the record's
creation time): a resumed run replaces its rows, it never adds a second run. The unit's row is locked
(``SELECT ... FOR UPDATE`` on PostgreSQL; SQLite's transactions are immediate) while the unit's attempt numbers
are renumbered by creation time, so that stations writing the same unit at once neither lose nor double a run
and a run uploaded late still takes its place in the unit's order.
"""

from __future__ import annotations

import datetime as _dt
import logging
from dataclasses import dataclass
from typing import Any

from sqlalchemy import delete, func, insert, select, update
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.engine import Connection
from sqlalchemy.exc import SQLAlchemyError

from tiptrack.errors import TipTrackError
from tiptrack.records.results_bundle import (
    AttachmentInfo,
    MeasurementInfo,
    PhaseInfo,
    RunBundle,
    RunInfo,
    UnitInfo,
    bundle_from_record,
    run_id,
)
from tiptrack.records.results_migrate import check_url, describe, open_engine, redact, upgrade, writing
from tiptrack.records.results_schema import as_utc, attachment, measurement, pending_sync, phase, run, unit

logger = logging.getLogger(__name__)

__all__ = ["StoreResult", "check_url", "read_bundle", "run_id", "runs_of", "store_run", "write_bundle"]


@dataclass(frozen=True)
class StoreResult:
    run_id: str
    local: str  # the local database's URL
    central: str | None = None  # the central database's URL (password hidden), if the run named one
    central_stored: bool = False
    central_error: str | None = None  # why the central database did not take the run (it is marked pending)


def _now() -> _dt.datetime:
    return _dt.datetime.now(_dt.timezone.utc)


def _ensure_unit(connection: Connection, info: UnitInfo) -> None:
    """Insert the unit if it is new (a concurrent insert of the same serial waits, then does nothing), lock its
    row, and fill in what this run knows of it."""
    values = {"serial": info.serial, "part_number": info.part_number, "revision": info.revision,
              "batch": info.batch}
    dialect = connection.dialect.name
    if dialect == "postgresql":
        connection.execute(postgresql.insert(unit).values(values).on_conflict_do_nothing(index_elements=["serial"]))
    elif dialect == "sqlite":
        connection.execute(sqlite.insert(unit).values(values).on_conflict_do_nothing(index_elements=["serial"]))
    elif connection.execute(select(unit.c.serial).where(unit.c.serial == info.serial)).first() is None:
        connection.execute(insert(unit).values(values))
    connection.execute(select(unit.c.serial).where(unit.c.serial == info.serial).with_for_update())
    known = {k: v for k, v in values.items() if k != "serial" and v is not None}
    if known:
        connection.execute(update(unit).where(unit.c.serial == info.serial).values(known))


def _renumber(connection: Connection, serial: str) -> None:
    rows = connection.execute(select(run.c.run_id, run.c.attempt, run.c.first_attempt)
                              .where(run.c.unit_serial == serial).order_by(run.c.created, run.c.run_id)).all()
    for number, (identifier, attempt, first) in enumerate(rows, start=1):
        if attempt != number or bool(first) != (number == 1):
            connection.execute(update(run).where(run.c.run_id == identifier)
                               .values(attempt=number, first_attempt=number == 1))


def write_bundle(connection: Connection, bundle: RunBundle) -> None:
    """Insert or replace one run (in the caller's transaction, on a database at the newest revision)."""
    r = bundle.run
    _ensure_unit(connection, bundle.unit)
    for table in (phase, measurement, attachment):
        connection.execute(delete(table).where(table.c.run_id == r.run_id))
    values = {"unit_serial": bundle.unit.serial, "outcome": r.outcome, "reason": r.reason,
              "station_id": r.station_id, "operator": r.operator, "software_version": r.software_version,
              "git_commit": r.git_commit, "fixture_id": r.fixture_id, "slot": r.slot,
              "limits_version": r.limits_version, "limits_sha256": r.limits_sha256,
              "calibration_due": r.calibration_due, "created": r.created,
              "started": r.started, "ended": r.ended, "updated": r.updated, "processes": r.processes, "seed": r.seed,
              "record_path": r.record_path, "content_sha256": bundle.digest or None, "stored_at": _now()}
    exists = connection.execute(select(run.c.run_id).where(run.c.run_id == r.run_id)).first() is not None
    if exists:
        connection.execute(update(run).where(run.c.run_id == r.run_id).values(values))
    else:
        connection.execute(insert(run).values(run_id=r.run_id, attempt=0, first_attempt=False, **values))
    if bundle.phases:
        connection.execute(insert(phase), [{"run_id": r.run_id, **vars(p)} for p in bundle.phases])
    if bundle.measurements:
        connection.execute(insert(measurement), [{"run_id": r.run_id, **vars(m)} for m in bundle.measurements])
    if bundle.attachments:
        connection.execute(insert(attachment), [{"run_id": r.run_id, **vars(a)} for a in bundle.attachments])
    _renumber(connection, bundle.unit.serial)


def read_bundle(connection: Connection, identifier: str) -> RunBundle | None:
    """One run as stored (its digest as stored), or None."""
    row = connection.execute(select(run).where(run.c.run_id == identifier)).mappings().first()
    if row is None:
        return None
    u = connection.execute(select(unit).where(unit.c.serial == row["unit_serial"])).mappings().one()
    info = RunInfo(run_id=row["run_id"], outcome=row["outcome"], reason=row["reason"], station_id=row["station_id"],
                   operator=row["operator"], software_version=row["software_version"], git_commit=row["git_commit"],
                   fixture_id=row["fixture_id"], slot=row["slot"], limits_version=row["limits_version"],
                   limits_sha256=row["limits_sha256"], calibration_due=row["calibration_due"],
                   created=as_utc(row["created"]) or _now(),
                   started=as_utc(row["started"]), ended=as_utc(row["ended"]), updated=as_utc(row["updated"]),
                   processes=row["processes"], seed=row["seed"], record_path=row["record_path"])
    phases = tuple(PhaseInfo(position=p["position"], name=p["name"], outcome=p["outcome"],
                             started=as_utc(p["started"]), ended=as_utc(p["ended"]), reason=p["reason"],
                             run_time_s=p["run_time_s"])
                   for p in connection.execute(select(phase).where(phase.c.run_id == identifier)
                                               .order_by(phase.c.position)).mappings())
    columns = [c.name for c in measurement.columns if c.name != "run_id"]
    measurements = tuple(MeasurementInfo(**{c: m[c] for c in columns})
                         for m in connection.execute(select(measurement).where(measurement.c.run_id == identifier)
                                                     .order_by(measurement.c.position)).mappings())
    attachments = tuple(AttachmentInfo(kind=a["kind"], path=a["path"], sha256=a["sha256"], size_bytes=a["size_bytes"])
                        for a in connection.execute(select(attachment).where(attachment.c.run_id == identifier)
                                                    .order_by(attachment.c.kind)).mappings())
    return RunBundle(UnitInfo(u["serial"], u["part_number"], u["revision"], u["batch"]), info, phases, measurements,
                     attachments, row["content_sha256"] or "")


def mark_pending(connection: Connection, identifier: str, target: str, error: str) -> None:
    """Note (on the local database) that ``target`` has not received this run yet."""
    key = (pending_sync.c.run_id == identifier) & (pending_sync.c.target == target)
    tries = connection.execute(select(pending_sync.c.tries).where(key)).scalar()
    if tries is None:
        connection.execute(insert(pending_sync).values(run_id=identifier, target=target, since=_now(), tries=1,
                                                       last_error=error))
    else:
        connection.execute(update(pending_sync).where(key).values(tries=tries + 1, last_error=error))


def clear_pending(connection: Connection, identifier: str, target: str) -> None:
    connection.execute(delete(pending_sync).where((pending_sync.c.run_id == identifier)
                                                  & (pending_sync.c.target == target)))


def _store(url: str, bundle: RunBundle) -> None:
    engine = open_engine(url)
    try:
        upgrade(engine, url)
        with writing(engine, url) as connection:
            write_bundle(connection, bundle)
    finally:
        engine.dispose()


def store_run(url: str, record: dict[str, Any], record_path: str, central_url: str | None = None) -> StoreResult:
    """Commit the run to the local database ``url`` (upgraded to the newest schema first), then try the
    central database ``central_url``; when that fails, mark the run pending locally and return the reason in
    ``central_error``. TipTrackError when the local database cannot take it."""
    bundle = bundle_from_record(record, record_path)
    identifier = bundle.run.run_id
    try:
        _store(url, bundle)
    except SQLAlchemyError as error:
        raise TipTrackError(f"results database {redact(url)}: {describe(error)}") from None
    if not central_url or central_url == url:
        return StoreResult(identifier, url)
    target = redact(central_url)
    try:
        _store(central_url, bundle)
        return StoreResult(identifier, url, target, central_stored=True)
    except (SQLAlchemyError, TipTrackError, OSError) as error:
        reason = describe(error)
    logger.warning("central results database %s did not take run %s (%s): marked pending in %s; "
                   "`tiptrack results sync --db URL` uploads it", target, identifier, reason, redact(url))
    engine = open_engine(url)
    try:
        with engine.begin() as connection:
            mark_pending(connection, identifier, target, reason)
    except SQLAlchemyError as error:
        raise TipTrackError(f"results database {redact(url)}: cannot mark run {identifier} pending for {target}: "
                            f"{describe(error)}") from None
    finally:
        engine.dispose()
    return StoreResult(identifier, url, target, central_stored=False, central_error=reason)


def _iso(moment: _dt.datetime | None) -> str | None:
    value = as_utc(moment)
    return value.isoformat() if value is not None else None


def runs_of(url: str, tool_serial: str) -> list[dict[str, Any]]:
    """One unit's runs, oldest first (for tests and scripts): ``attempt`` and ``first_attempt`` number the
    unit's runs; ``attempts`` counts the processes that worked on one run (a resumed run has several)."""
    engine = open_engine(url)
    try:
        with engine.begin() as connection:
            count = (select(func.count()).select_from(measurement).where(measurement.c.run_id == run.c.run_id)
                     .scalar_subquery())
            rows = connection.execute(select(run, count.label("n")).where(run.c.unit_serial == tool_serial)
                                      .order_by(run.c.attempt)).mappings().all()
            out = []
            for r in rows:
                phases = connection.execute(select(phase.c.name, phase.c.outcome, phase.c.started, phase.c.ended)
                                            .where(phase.c.run_id == r["run_id"]).order_by(phase.c.position)).all()
                out.append({"run_id": r["run_id"], "attempt": r["attempt"], "first_attempt": bool(r["first_attempt"]),
                            "outcome": r["outcome"], "reason": r["reason"], "station": r["station_id"],
                            "operator": r["operator"], "attempts": r["processes"], "measurements": r["n"],
                            "phases": [{"name": p.name, "outcome": p.outcome, "start": _iso(p.started),
                                        "end": _iso(p.ended)} for p in phases]})
            return out
    finally:
        engine.dispose()
