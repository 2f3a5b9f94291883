"""The factory schema (unit, run, phase, measurement, attachment, pending_sync).

The factory schema: ``unit``, ``run`` (attempt number per unit, first attempt flagged, the traceability
fields), ``phase``, ``measurement``, ``attachment`` (each file by its SHA-256) and ``pending_sync``. The runs of
the first schema are carried over: a unit per serial, the attempts numbered by creation time, the phases out of
the JSON column, the measurements in their order; the first schema kept no hashes, so a carried-over run's
record attachment has its path only. Then ``runs`` and ``measurements`` are dropped.

Revision ID: v2
Revises: v1
"""

from __future__ import annotations

import datetime as _dt
from collections import defaultdict
from typing import Any

import sqlalchemy as sa
from alembic import op

revision = "v2"
down_revision = "v1"
branch_labels = None
depends_on = None

UTC = _dt.timezone.utc


def _create_tables() -> None:
    op.create_table(
        "unit",
        sa.Column("serial", sa.String(64), primary_key=True),
        sa.Column("part_number", sa.String(128)),
        sa.Column("revision", sa.String(64)),
        sa.Column("batch", sa.String(128)),
    )
    op.create_table(
        "run",
        sa.Column("run_id", sa.String(128), primary_key=True),
        sa.Column("unit_serial", sa.String(64), sa.ForeignKey("unit.serial"), nullable=False, index=True),
        sa.Column("attempt", sa.Integer, nullable=False),
        sa.Column("first_attempt", sa.Boolean, nullable=False),
        sa.Column("outcome", sa.String(16), nullable=False, index=True),
        sa.Column("reason", sa.Text),
        sa.Column("station_id", sa.String(128), nullable=False, index=True),
        sa.Column("operator", sa.String(128), nullable=False),
        sa.Column("software_version", sa.String(64), nullable=False),
        sa.Column("git_commit", sa.String(64)),
        sa.Column("fixture_id", sa.String(128)),
        sa.Column("slot", sa.String(64)),
        sa.Column("limits_version", sa.String(64), index=True),
        sa.Column("limits_sha256", sa.String(64)),
        sa.Column("calibration_due", sa.JSON),
        sa.Column("created", sa.DateTime(timezone=True), nullable=False),
        sa.Column("started", sa.DateTime(timezone=True)),
        sa.Column("ended", sa.DateTime(timezone=True)),
        sa.Column("updated", sa.DateTime(timezone=True)),
        sa.Column("processes", sa.Integer, nullable=False),
        sa.Column("seed", sa.BigInteger),
        sa.Column("record_path", sa.Text, nullable=False),
        sa.Column("content_sha256", sa.String(64)),
        sa.Column("stored_at", sa.DateTime(timezone=True), nullable=False),
    )
    op.create_table(
        "phase",
        sa.Column("run_id", sa.String(128), sa.ForeignKey("run.run_id", ondelete="CASCADE"), primary_key=True),
        sa.Column("position", sa.Integer, primary_key=True),
        sa.Column("name", sa.String(64), nullable=False),
        sa.Column("outcome", sa.String(16), nullable=False),
        sa.Column("started", sa.DateTime(timezone=True)),
        sa.Column("ended", sa.DateTime(timezone=True)),
        sa.Column("reason", sa.Text),
        sa.Column("run_time_s", sa.Float),
    )
    op.create_table(
        "measurement",
        sa.Column("run_id", sa.String(128), sa.ForeignKey("run.run_id", ondelete="CASCADE"), primary_key=True),
        sa.Column("position", sa.Integer, primary_key=True),
        sa.Column("phase", sa.String(64), nullable=False),
        sa.Column("name", sa.String(128), nullable=False, index=True),
        sa.Column("value", sa.Float),
        sa.Column("text_value", sa.Text),
        sa.Column("unit", sa.String(32), nullable=False),
        sa.Column("low", sa.Float),
        sa.Column("high", sa.Float),
        sa.Column("marginal", sa.Float),
        sa.Column("uncertainty", sa.Float),
        sa.Column("outcome", sa.String(16), nullable=False),
    )
    op.create_table(
        "attachment",
        sa.Column("run_id", sa.String(128), sa.ForeignKey("run.run_id", ondelete="CASCADE"), primary_key=True),
        sa.Column("kind", sa.String(32), primary_key=True),
        sa.Column("path", sa.Text, nullable=False),
        sa.Column("sha256", sa.String(64), index=True),
        sa.Column("size_bytes", sa.BigInteger),
    )
    op.create_table(
        "pending_sync",
        sa.Column("run_id", sa.String(128), sa.ForeignKey("run.run_id", ondelete="CASCADE"), primary_key=True),
        sa.Column("target", sa.String(512), primary_key=True),
        sa.Column("since", sa.DateTime(timezone=True), nullable=False),
        sa.Column("tries", sa.Integer, nullable=False),
        sa.Column("last_error", sa.Text),
    )


def _time(text: Any) -> _dt.datetime | None:
    if not isinstance(text, str) or not text:
        return None
    try:
        moment = _dt.datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        return None
    return (moment if moment.tzinfo else moment.replace(tzinfo=UTC)).astimezone(UTC)


def _carry_over() -> None:
    bind = op.get_bind()
    runs = sa.table("runs", *(sa.column(c) for c in (
        "run_id", "tool_serial", "outcome", "reason", "station", "operator", "software_version", "git_commit",
        "started", "ended", "attempts", "record_path")), sa.column("phases", sa.JSON))
    measurements = sa.table("measurements", *(sa.column(c) for c in (
        "id", "run_id", "phase", "name", "value", "text_value", "unit", "low", "high", "marginal", "outcome")))
    now = _dt.datetime.now(UTC)
    old = [dict(r) for r in bind.execute(sa.select(runs)).mappings()]
    for row in old:  # the run id is "serial@created"
        row["created"] = (_time(row["run_id"].partition("@")[2]) or _time(row["started"]) or _time(row["ended"])
                          or now)
    by_unit: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for row in old:
        by_unit[row["tool_serial"]].append(row)
    unit, run, phase, measurement, attachment = (sa.table(name, *(sa.column(c) for c in columns)) for name, columns in (
        ("unit", ("serial",)),
        ("run", ("run_id", "unit_serial", "attempt", "first_attempt", "outcome", "reason", "station_id", "operator",
                 "software_version", "git_commit", "created", "started", "ended", "processes", "record_path",
                 "stored_at")),
        ("phase", ("run_id", "position", "name", "outcome", "started", "ended")),
        ("measurement", ("run_id", "position", "phase", "name", "value", "text_value", "unit", "low", "high",
                         "marginal", "outcome")),
        ("attachment", ("run_id", "kind", "path"))))
    if by_unit:
        bind.execute(unit.insert(), [{"serial": serial} for serial in by_unit])
    for serial, rows in by_unit.items():
        rows.sort(key=lambda r: (r["created"], r["run_id"]))
        bind.execute(run.insert(), [{
            "run_id": r["run_id"], "unit_serial": serial, "attempt": n, "first_attempt": n == 1,
            "outcome": r["outcome"], "reason": r["reason"], "station_id": r["station"] or "",
            "operator": r["operator"] or "", "software_version": r["software_version"] or "",
            "git_commit": r["git_commit"], "created": r["created"], "started": _time(r["started"]),
            "ended": _time(r["ended"]), "processes": r["attempts"] or 1, "record_path": r["record_path"] or "",
            "stored_at": now} for n, r in enumerate(rows, start=1)])
        phases = [{"run_id": r["run_id"], "position": i, "name": str(p.get("name") or ""),
                   "outcome": str(p.get("outcome") or ""), "started": _time(p.get("start")),
                   "ended": _time(p.get("end"))}
                  for r in rows for i, p in enumerate(r["phases"] or []) if isinstance(p, dict)]
        if phases:
            bind.execute(phase.insert(), phases)
        bind.execute(attachment.insert(), [{"run_id": r["run_id"], "kind": "record", "path": r["record_path"] or ""}
                                           for r in rows])
    known = {r["run_id"] for r in old}
    position: dict[str, int] = defaultdict(int)
    batch = []
    for m in bind.execute(sa.select(measurements).order_by(measurements.c.run_id, measurements.c.id)).mappings():
        if m["run_id"] not in known:
            continue
        batch.append({"run_id": m["run_id"], "position": position[m["run_id"]], "phase": m["phase"],
                      "name": m["name"], "value": m["value"], "text_value": m["text_value"], "unit": m["unit"],
                      "low": m["low"], "high": m["high"], "marginal": m["marginal"], "outcome": m["outcome"]})
        position[m["run_id"]] += 1
    if batch:
        bind.execute(measurement.insert(), batch)


def upgrade() -> None:
    _create_tables()
    _carry_over()
    op.drop_table("measurements")
    op.drop_table("runs")


def downgrade() -> None:
    raise RuntimeError("the factory schema is not downgraded (it holds more than the first schema could); restore "
                       "the copy of the SQLite file made before the upgrade (results.sqlite.before-vN, N the "
                       "revision it was upgraded to), or a backup")
