"""The study tables (study, study_trial).

``study``: one row per named Monte-Carlo study (its name, kind, root seed, settings as JSON, creation time);
``study_trial``: one row per finished trial of a study (its index, integer seed, figures as JSON or the error,
finished time), primary key (study, trial_index). Written as the trials arrive, so that an interrupted study
resumes (tiptrack.studies.study_store). A factory-schema (v2) database keeps its rows unchanged.

Revision ID: v3
Revises: v2
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "v3"
down_revision = "v2"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "study",
        sa.Column("name", sa.String(128), primary_key=True),
        sa.Column("kind", sa.String(64), nullable=False),
        sa.Column("root_seed", sa.BigInteger, nullable=False),
        sa.Column("settings", sa.JSON, nullable=False),
        sa.Column("created", sa.DateTime(timezone=True), nullable=False),
    )
    op.create_table(
        "study_trial",
        sa.Column("study", sa.String(128), sa.ForeignKey("study.name", ondelete="CASCADE"), primary_key=True),
        sa.Column("trial_index", sa.Integer, primary_key=True),
        sa.Column("seed", sa.BigInteger, nullable=False),
        sa.Column("figures", sa.JSON),
        sa.Column("error", sa.Text),
        sa.Column("finished", sa.DateTime(timezone=True), nullable=False),
    )


def downgrade() -> None:
    op.drop_table("study_trial")
    op.drop_table("study")
