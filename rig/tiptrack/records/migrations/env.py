"""Alembic's environment for the results database. TipTrack runs the migrations itself
(:func:`tiptrack.records.results_migrate.upgrade`, ``tiptrack results upgrade``), on a connection it has opened
and locked, which it hands over in ``config.attributes["connection"]``; there is no offline (SQL script) mode."""

from __future__ import annotations

from alembic import context

connection = context.config.attributes.get("connection")
if connection is None or context.is_offline_mode():
    raise RuntimeError("the results database is migrated by `tiptrack results upgrade --db URL` (or by any run or "
                       "sync that writes to it), not by the alembic command")
context.configure(connection=connection, target_metadata=None)
with context.begin_transaction():
    context.run_migrations()
