"""The results database's tables at the newest schema revision (docs/results-database.md has them as a table).

``unit`` (one row per tool serial) has ``run`` rows (one per run: a resumed run keeps its row), each with its
``phase``, ``measurement`` and ``attachment`` rows; ``pending_sync`` (on a station's local database) marks the
runs a central database has not received yet. ``study`` (one row per named Monte-Carlo study: its kind, root
seed and settings) has ``study_trial`` rows (one per finished trial, its figures or its error), written as the
trials arrive (:mod:`tiptrack.studies.study_store`). The migrations (``tiptrack/records/migrations``) build exactly
these tables; the application code reads and writes through them and never creates a table itself.

Times are UTC (``DateTime(timezone=True)``: ``timestamptz`` on PostgreSQL; SQLite stores them as text without a
zone, and :func:`as_utc` puts the zone back on read).
"""

from __future__ import annotations

import datetime as _dt

from sqlalchemy import (
    BigInteger,
    Boolean,
    Column,
    DateTime,
    Float,
    ForeignKey,
    Integer,
    JSON,
    MetaData,
    String,
    Table,
    Text,
)

metadata = MetaData()

unit = Table(
    "unit", metadata,
    Column("serial", String(64), primary_key=True),
    Column("part_number", String(128)),
    Column("revision", String(64)),
    Column("batch", String(128)),
)

run = Table(
    "run", metadata,
    Column("run_id", String(128), primary_key=True),  # the natural key: tool serial @ the record's creation time
    Column("unit_serial", String(64), ForeignKey("unit.serial"), nullable=False, index=True),
    Column("attempt", Integer, nullable=False),  # 1, 2, ... per unit in order of creation, in this database
    Column("first_attempt", Boolean, nullable=False),
    Column("outcome", String(16), nullable=False, index=True),
    Column("reason", Text),
    Column("station_id", String(128), nullable=False, index=True),
    Column("operator", String(128), nullable=False),
    Column("software_version", String(64), nullable=False),
    Column("git_commit", String(64)),
    Column("fixture_id", String(128)),
    Column("slot", String(64)),
    Column("limits_version", String(64), index=True),
    Column("limits_sha256", String(64)),  # of the limits file the run was judged by
    Column("calibration_due", JSON),  # each instrument's {certificate, due} when the run started
    Column("created", DateTime(timezone=True), nullable=False),
    Column("started", DateTime(timezone=True)),
    Column("ended", DateTime(timezone=True)),
    Column("updated", DateTime(timezone=True)),
    Column("processes", Integer, nullable=False),  # the processes that worked on the run (a resumed run: several)
    Column("seed", BigInteger),
    Column("record_path", Text, nullable=False),
    Column("content_sha256", String(64)),  # of the run's content as stored (results_bundle.RunBundle.digest)
    Column("stored_at", DateTime(timezone=True), nullable=False),
)

phase = Table(
    "phase", metadata,
    Column("run_id", String(128), ForeignKey("run.run_id", ondelete="CASCADE"), primary_key=True),
    Column("position", Integer, primary_key=True),
    Column("name", String(64), nullable=False),
    Column("outcome", String(16), nullable=False),
    Column("started", DateTime(timezone=True)),
    Column("ended", DateTime(timezone=True)),
    Column("reason", Text),
    Column("run_time_s", Float),
)

measurement = Table(
    "measurement", metadata,
    Column("run_id", String(128), ForeignKey("run.run_id", ondelete="CASCADE"), primary_key=True),
    Column("position", Integer, primary_key=True),
    Column("phase", String(64), nullable=False),
    Column("name", String(128), nullable=False, index=True),
    Column("value", Float),
    Column("text_value", Text),
    Column("unit", String(32), nullable=False),
    Column("low", Float),
    Column("high", Float),
    Column("marginal", Float),
    Column("uncertainty", Float),
    Column("outcome", String(16), nullable=False),
)

attachment = Table(
    "attachment", metadata,
    Column("run_id", String(128), ForeignKey("run.run_id", ondelete="CASCADE"), primary_key=True),
    Column("kind", String(32), primary_key=True),  # record, calibration, report
    Column("path", Text, nullable=False),
    Column("sha256", String(64), index=True),  # None: the file was not there when the run was stored
    Column("size_bytes", BigInteger),
)

pending_sync = Table(
    "pending_sync", metadata,
    Column("run_id", String(128), ForeignKey("run.run_id", ondelete="CASCADE"), primary_key=True),
    Column("target", String(512), primary_key=True),  # the central database's URL, its password hidden
    Column("since", DateTime(timezone=True), nullable=False),
    Column("tries", Integer, nullable=False),
    Column("last_error", Text),
)

study = Table(
    "study", metadata,
    Column("name", String(128), primary_key=True),  # the study's --study NAME
    Column("kind", String(64), nullable=False),  # what its trials are, e.g. "sim-trial"
    Column("root_seed", BigInteger, nullable=False),
    Column("settings", JSON, nullable=False),  # every trial's settings (the trial's seed aside)
    Column("created", DateTime(timezone=True), nullable=False),
)

study_trial = Table(
    "study_trial", metadata,
    Column("study", String(128), ForeignKey("study.name", ondelete="CASCADE"), primary_key=True),
    Column("trial_index", Integer, primary_key=True),
    Column("seed", BigInteger, nullable=False),  # the trial's integer seed (TrialSeed.value)
    Column("figures", JSON),  # what the trial gave; None when it failed
    Column("error", Text),  # the error's type and message; None when it succeeded
    Column("finished", DateTime(timezone=True), nullable=False),
)

TABLES = ("unit", "run", "phase", "measurement", "attachment", "pending_sync", "study", "study_trial")


def as_utc(value: _dt.datetime | None) -> _dt.datetime | None:
    """A time read back from the database as an aware UTC datetime (SQLite returns it without its zone)."""
    if value is None:
        return None
    if value.tzinfo is None:
        return value.replace(tzinfo=_dt.timezone.utc)
    return value.astimezone(_dt.timezone.utc)
