"""The first results schema (runs, measurements).

The first results schema: ``runs`` (one row per run, its phases as JSON) and ``measurements``, as the
results database was created before it had migrations. A database made then has these tables and no
``alembic_version``; :mod:`tiptrack.records.results_migrate` checks their columns and upgrades it from here.

Revision ID: v1
Revises:
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "v1"
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    existing = set(sa.inspect(op.get_bind()).get_table_names())
    if "runs" not in existing:
        op.create_table(
            "runs",
            sa.Column("run_id", sa.String(96), primary_key=True),
            sa.Column("tool_serial", sa.String(32), nullable=False, index=True),
            sa.Column("outcome", sa.String(16), nullable=False, index=True),
            sa.Column("reason", sa.Text),
            sa.Column("station", sa.String(128), nullable=False),
            sa.Column("operator", sa.String(128), nullable=False),
            sa.Column("software_version", sa.String(64), nullable=False),
            sa.Column("git_commit", sa.String(64)),
            sa.Column("started", sa.String(40)),
            sa.Column("ended", sa.String(40)),
            sa.Column("attempts", sa.Integer, nullable=False),
            sa.Column("record_path", sa.Text, nullable=False),
            sa.Column("phases", sa.JSON, nullable=False),
        )
    if "measurements" not in existing:
        op.create_table(
            "measurements",
            sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
            sa.Column("run_id", sa.String(96), sa.ForeignKey("runs.run_id", ondelete="CASCADE"), nullable=False,
                      index=True),
            sa.Column("phase", sa.String(64), nullable=False),
            sa.Column("name", sa.String(128), nullable=False, index=True),
            sa.Column("value", sa.Float),
            sa.Column("text_value", sa.Text),
            sa.Column("unit", sa.String(32), nullable=False),
            sa.Column("low", sa.Float),
            sa.Column("high", sa.Float),
            sa.Column("marginal", sa.Float),
            sa.Column("outcome", sa.String(16), nullable=False),
        )


def downgrade() -> None:
    op.drop_table("measurements")
    op.drop_table("runs")
