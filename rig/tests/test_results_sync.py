"""Sync of a station's local results database to a central one (SQLite files here; PostgreSQL in
test_results_postgres.py): what the central database lacks is uploaded once, a second sync uploads nothing, a
run resumed meanwhile is updated and not doubled, pending marks are cleared, and an unreachable database is
tried again with a growing wait."""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

import pytest
from sqlalchemy.exc import OperationalError, ProgrammingError

from tiptrack.errors import TipTrackError
from tiptrack.records.results_db import runs_of, store_run
from tiptrack.records.results_migrate import open_engine
from tiptrack.records.results_sync import RetryPolicy, sync, with_retries
from tiptrack_testing.results_records import T0, record


def _pending(url: str) -> list[tuple[str, int]]:
    engine = open_engine(url)
    try:
        with engine.begin() as connection:
            return [tuple(r) for r in connection.exec_driver_sql("SELECT run_id, tries FROM pending_sync").all()]
    finally:
        engine.dispose()


def test_sync_uploads_what_the_central_database_lacks_once_and_updates_a_resumed_run(tmp_path: Path) -> None:
    local = f"sqlite:///{tmp_path / 'station' / 'results.sqlite'}"
    (tmp_path / "station").mkdir()
    away = f"sqlite:///{tmp_path / 'not-mounted' / 'central.sqlite'}"  # its folder is not there: unreachable
    central = f"sqlite:///{tmp_path / 'central.sqlite'}"
    store_run(local, record("TT-000001", T0, {"trial.tip_rms": 0.3}), "a.json")  # before the line had --db
    first = store_run(local, record("TT-000002", T0, {"trial.tip_rms": 0.6}), "b.json", central_url=away)
    again = store_run(local, record("TT-000002", T0 + _dt.timedelta(hours=1), {"trial.tip_rms": 0.4}), "c.json",
                      central_url=away)
    assert first.central_error is not None and "unable to open database file" in first.central_error
    assert sorted(_pending(local)) == [(first.run_id, 1), (again.run_id, 1)]

    report = sync(local, central, RetryPolicy(tries=1))
    assert len(report.uploaded) == 3 and report.present == 0 and not report.failed
    assert [r["attempt"] for r in runs_of(central, "TT-000002")] == [1, 2]
    assert sync(local, central).uploaded == []  # nothing twice
    assert _pending(local) == [(first.run_id, 1), (again.run_id, 1)]  # the marks were for the away database

    resumed = record("TT-000001", T0, {"trial.tip_rms": 0.35}, processes=2)  # the same run, resumed
    store_run(local, resumed, "a.json")
    report = sync(local, central)
    assert report.uploaded == ["TT-000001@2026-03-02T08:00:00.000Z"] and report.present == 2
    (row,) = runs_of(central, "TT-000001")
    assert row["attempts"] == 2


def test_the_pending_marks_are_cleared_by_the_sync_that_uploads_to_their_database(tmp_path: Path) -> None:
    local = f"sqlite:///{tmp_path / 'results.sqlite'}"
    central_file = tmp_path / "later" / "central.sqlite"
    central = f"sqlite:///{central_file}"
    result = store_run(local, record("TT-000003", T0, {"trial.tip_rms": 0.3}), "r.json", central_url=central)
    assert result.central_error is not None and _pending(local) == [(result.run_id, 1)]
    with pytest.raises(TipTrackError, match=r"unreachable after 2 tries .*stay pending"):
        sync(local, central, RetryPolicy(tries=2, backoff_s=0.0))
    central_file.parent.mkdir()  # the central database comes back
    assert sync(local, central).uploaded == [result.run_id]
    assert _pending(local) == []


def _operational() -> OperationalError:
    return OperationalError("SELECT 1", {}, Exception("server closed the connection unexpectedly"))


def test_retries_wait_longer_each_time_and_a_non_transient_error_is_not_retried() -> None:
    waits: list[float] = []
    calls = {"n": 0}

    def flaky() -> str:
        calls["n"] += 1
        if calls["n"] < 4:
            raise _operational()
        return "done"

    assert with_retries(flaky, RetryPolicy(tries=5, backoff_s=1.0, max_backoff_s=3.0), "test", waits.append) == "done"
    assert waits == [1.0, 2.0, 3.0]
    waits.clear()
    with pytest.raises(OperationalError):
        with_retries(lambda: (_ for _ in ()).throw(_operational()), RetryPolicy(tries=3, backoff_s=0.5), "test",
                     waits.append)
    assert waits == [0.5, 1.0]
    waits.clear()

    def refused() -> None:
        raise ProgrammingError("INSERT", {}, Exception("permission denied for table run"))

    with pytest.raises(ProgrammingError):
        with_retries(refused, RetryPolicy(), "test", waits.append)
    assert waits == []
