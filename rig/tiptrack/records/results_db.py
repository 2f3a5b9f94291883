"""The results database: one row per run (and one per measurement), through SQLAlchemy, so that one station
writes to SQLite (default ``DIR/results.sqlite``) and a production line can point every station at one
PostgreSQL (``--db postgresql+psycopg://user@host/tiptrack``).

A run that is resumed updates its row (the key is the run's id: tool serial + creation timestamp), it never
adds a second one.
"""

from __future__ import annotations

import json
from typing import Any

from sqlalchemy import JSON, Float, ForeignKey, Integer, String, Text, create_engine, delete, select
from sqlalchemy.exc import ArgumentError, SQLAlchemyError
from sqlalchemy.orm import DeclarativeBase, Mapped, Session, mapped_column

from tiptrack.errors import InputError, TipTrackError


class Base(DeclarativeBase):
    pass


class RunRow(Base):
    __tablename__ = "runs"

    run_id: Mapped[str] = mapped_column(String(96), primary_key=True)
    tool_serial: Mapped[str] = mapped_column(String(32), index=True)
    outcome: Mapped[str] = mapped_column(String(16), index=True)
    reason: Mapped[str | None] = mapped_column(Text, nullable=True)
    station: Mapped[str] = mapped_column(String(128))
    operator: Mapped[str] = mapped_column(String(128))
    software_version: Mapped[str] = mapped_column(String(64))
    git_commit: Mapped[str | None] = mapped_column(String(64), nullable=True)
    started: Mapped[str | None] = mapped_column(String(40), nullable=True)
    ended: Mapped[str | None] = mapped_column(String(40), nullable=True)
    attempts: Mapped[int] = mapped_column(Integer, default=1)
    record_path: Mapped[str] = mapped_column(Text)
    phases: Mapped[Any] = mapped_column(JSON)


class MeasurementRow(Base):
    __tablename__ = "measurements"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    run_id: Mapped[str] = mapped_column(ForeignKey("runs.run_id", ondelete="CASCADE"), index=True)
    phase: Mapped[str] = mapped_column(String(64))
    name: Mapped[str] = mapped_column(String(128), index=True)
    value: Mapped[float | None] = mapped_column(Float, nullable=True)
    text_value: Mapped[str | None] = mapped_column(Text, nullable=True)
    unit: Mapped[str] = mapped_column(String(32))
    low: Mapped[float | None] = mapped_column(Float, nullable=True)
    high: Mapped[float | None] = mapped_column(Float, nullable=True)
    marginal: Mapped[float | None] = mapped_column(Float, nullable=True)
    outcome: Mapped[str] = mapped_column(String(16))


def run_id(record: dict[str, Any]) -> str:
    return f"{record['tool_serial']}@{record['timestamps'].get('created')}"


def check_url(url: str, option: str = "--db") -> None:
    """Refuse a malformed database URL before the run starts."""
    from sqlalchemy.engine import make_url

    try:
        make_url(url)
    except ArgumentError as error:
        raise InputError(f"not a database URL ({error})", where=option, value=url) from None


def store_run(url: str, record: dict[str, Any], record_path: str) -> str:
    """Insert or update this run's row and its measurements; returns the run id. TipTrackError on failure."""
    identifier = run_id(record)
    try:
        engine = create_engine(url)
        try:
            Base.metadata.create_all(engine)
            with Session(engine) as session, session.begin():
                session.execute(delete(MeasurementRow).where(MeasurementRow.run_id == identifier))
                row = session.get(RunRow, identifier) or RunRow(run_id=identifier)
                row.tool_serial = record["tool_serial"]
                row.outcome = record["outcome"]
                row.reason = record.get("reason")
                row.station = str(record["station"].get("name", ""))
                row.operator = record["operator"]
                row.software_version = str(record["software"].get("version"))
                row.git_commit = record["software"].get("git_commit")
                row.started = record["timestamps"].get("started")
                row.ended = record["timestamps"].get("ended")
                row.attempts = len(record.get("attempts", [])) or 1
                row.record_path = record_path
                row.phases = [{k: p.get(k) for k in ("name", "outcome", "start", "end")} for p in record["phases"]]
                session.merge(row)
                for m in record["measurements"]:
                    value = m.get("value")
                    numeric = float(value) if isinstance(value, (int, float)) else None
                    session.add(MeasurementRow(
                        run_id=identifier, phase=m.get("phase", ""), name=m["name"], value=numeric,
                        text_value=None if numeric is not None or value is None else json.dumps(value),
                        unit=m.get("unit", ""), low=m.get("low"), high=m.get("high"), marginal=m.get("marginal"),
                        outcome=m["outcome"]))
        finally:
            engine.dispose()
    except SQLAlchemyError as error:
        raise TipTrackError(f"results database {url}: {error.__class__.__name__}: {error}") from None
    return identifier


def runs_of(url: str, tool_serial: str) -> list[dict[str, Any]]:
    """Rows for one tool (newest last): for tests and scripts."""
    engine = create_engine(url)
    try:
        with Session(engine) as session:
            rows = session.scalars(select(RunRow).where(RunRow.tool_serial == tool_serial)
                                   .order_by(RunRow.started)).all()
            out = []
            for r in rows:
                measurements = session.scalars(select(MeasurementRow).where(MeasurementRow.run_id == r.run_id)).all()
                out.append({"run_id": r.run_id, "outcome": r.outcome, "reason": r.reason, "station": r.station,
                            "operator": r.operator, "attempts": r.attempts, "phases": r.phases,
                            "measurements": len(measurements)})
            return out
    finally:
        engine.dispose()
