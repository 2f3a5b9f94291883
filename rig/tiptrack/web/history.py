"""The dashboard's figures from the station's results database (``DIR/results.sqlite``,
docs/results-database.md): the recent runs, newest first, and today's (UTC) first-pass and final yield, by the
same definitions as ``tiptrack results yield``."""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy.exc import SQLAlchemyError

from tiptrack.errors import TipTrackError
from tiptrack.records.results_migrate import open_engine, require_head
from tiptrack.records.results_query import RunFacts, load_runs
from tiptrack.records.results_stats import YieldRow, yields


@dataclass(frozen=True)
class Dashboard:
    runs: list[RunFacts]  # newest first
    today: YieldRow | None  # None: no finished run today
    day: str
    error: str | None = None  # the database could not be read


def dashboard(out: Path, limit: int = 50, today: _dt.date | None = None) -> Dashboard:
    day = today or _dt.datetime.now(_dt.timezone.utc).date()
    path = out / "results.sqlite"
    if not path.is_file():
        return Dashboard([], None, day.isoformat())
    url = f"sqlite:///{path.resolve()}"
    try:
        engine = open_engine(url)
        try:
            with engine.begin() as connection:
                require_head(connection, url)
                runs = load_runs(connection)
        finally:
            engine.dispose()
    except (SQLAlchemyError, TipTrackError) as error:
        return Dashboard([], None, day.isoformat(), error=f"{type(error).__name__}: {error}")
    todays = [r for r in runs if r.created.date() == day]
    rows = yields(todays, None)
    return Dashboard(list(reversed(runs))[:limit], rows[0] if rows else None, day.isoformat())
