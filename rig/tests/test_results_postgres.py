"""The results database on a real PostgreSQL server (a throw-away one: initdb in a temporary folder, a Unix
socket only, run as 'nobody' when the tests run as root): two stations storing runs of the same units at once
into a new central database lose and double nothing and number the attempts in order; with the server stopped a
run is still stored locally with a pending mark, `tiptrack results sync` fails while it is down and uploads it
once it is back, and a second sync uploads nothing. A second writer of a unit waits for the first (the unit's
row lock), so that the attempts are numbered in order."""

from __future__ import annotations

import datetime as _dt
import json
import os
import subprocess
import sys
import threading
import time
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

import pytest
from sqlalchemy import func, select
from typer.testing import CliRunner

from tiptrack.cli import app
from tiptrack.records.results_bundle import RunBundle, bundle_from_record
from tiptrack.records.results_db import store_run, write_bundle
from tiptrack.records.results_migrate import open_engine, upgrade, writing
from tiptrack.records.results_schema import measurement, pending_sync, run
from tiptrack_testing.postgres_server import PostgresServer, start_server, unavailable_reason
from tiptrack_testing.results_records import T0, record

RIG = Path(__file__).resolve().parents[1]
PER_STATION = 12


@pytest.fixture(scope="module")
def server() -> Iterator[PostgresServer]:
    reason = unavailable_reason()
    if reason is not None:
        pytest.skip(reason)
    started = start_server()
    try:
        yield started
    finally:
        started.close()


def _rows(url: str, statement) -> list:
    engine = open_engine(url)
    try:
        with engine.begin() as connection:
            return list(connection.execute(statement).all())
    finally:
        engine.dispose()


def test_two_stations_storing_at_once_lose_and_double_nothing(server: PostgresServer, tmp_path: Path) -> None:
    central = server.url()
    go = tmp_path / "go"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in (str(RIG), os.environ.get("PYTHONPATH")) if p)}
    stations = {}
    for name in ("line1-st1", "line1-st2"):
        (tmp_path / name).mkdir()
        local = f"sqlite:///{tmp_path / name / 'results.sqlite'}"
        command = [sys.executable, "-m", "tiptrack_testing.results_records", "write", local, central, name,
                   str(tmp_path / f"ready-{name}"), str(go), T0.isoformat(), str(PER_STATION)]
        stations[name] = (local, subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                                  text=True))
    deadline = time.monotonic() + 60
    while not all((tmp_path / f"ready-{name}").exists() for name in stations):
        assert time.monotonic() < deadline, "the writers did not start"
        assert all(p.poll() is None for _, p in stations.values()), [p.communicate() for _, p in stations.values()]
        time.sleep(0.02)
    go.touch()  # both at once, on a database that has no schema yet
    for name, (local, process) in stations.items():
        out, err = process.communicate(timeout=120)
        assert process.returncode == 0, err
        assert json.loads(out.strip().splitlines()[-1]) == {"station": name, "stored": PER_STATION, "pending": 0}
        assert len(_rows(local, select(run.c.run_id))) == PER_STATION

    runs = _rows(central, select(run.c.run_id, run.c.unit_serial, run.c.attempt, run.c.first_attempt,
                                 run.c.created, run.c.station_id))
    assert len(runs) == len({r.run_id for r in runs}) == 2 * PER_STATION
    by_unit = defaultdict(list)
    for r in runs:
        by_unit[r.unit_serial].append(r)
    assert len(by_unit) == 4
    for serial, unit_runs in by_unit.items():
        ordered = sorted(unit_runs, key=lambda r: r.created)
        assert [r.attempt for r in ordered] == list(range(1, len(ordered) + 1)), serial
        assert [r.first_attempt for r in ordered] == [True] + [False] * (len(ordered) - 1)
        assert {r.station_id for r in ordered} == {"line1-st1", "line1-st2"}  # the two stations' runs interleave
    assert _rows(central, select(func.count()).select_from(measurement)) == [(2 * PER_STATION,)]


def test_a_second_writer_of_a_unit_waits_for_the_first_and_numbers_after_it(server: PostgresServer) -> None:
    """The unit's row lock: without it the second writer would not see the first's run and both would be
    attempt 2. The records carry no part number, revision or batch, so that only the lock holds the row."""
    url = server.url()
    engine = open_engine(url)
    upgrade(engine, url)

    def bundle(hours: int) -> RunBundle:
        data = record("TT-000500", T0 + _dt.timedelta(hours=hours), {"trial.tip_rms": 0.3}, part_number=None,
                      revision=None, batch=None)
        return bundle_from_record(data, f"{hours}.json")

    with writing(engine, url) as connection:
        write_bundle(connection, bundle(0))
    done = threading.Event()

    def second() -> None:
        with writing(engine, url) as connection:
            write_bundle(connection, bundle(2))
        done.set()

    try:
        with writing(engine, url) as connection:
            write_bundle(connection, bundle(1))
            thread = threading.Thread(target=second)
            thread.start()
            assert not done.wait(1.0), "the second writer did not wait for the first"
        assert done.wait(30)
        thread.join()
        rows = _rows(url, select(run.c.attempt, run.c.record_path).where(run.c.unit_serial == "TT-000500")
                     .order_by(run.c.attempt))
    finally:
        engine.dispose()
    assert [tuple(r) for r in rows] == [(1, "0.json"), (2, "1.json"), (3, "2.json")]


def test_a_stopped_server_leaves_a_pending_mark_that_sync_uploads_when_it_is_back(server: PostgresServer,
                                                                                   tmp_path: Path) -> None:
    central = server.url()
    local = f"sqlite:///{tmp_path / 'results.sqlite'}"
    data = record("TT-000777", T0 + _dt.timedelta(days=1), {"trial.tip_rms": 0.31}, station="line1-st3")
    server.stop()
    try:
        stored = store_run(local, data, "TT-000777/record.json", central_url=central)
        assert not stored.central_stored and stored.central_error is not None
        assert [r.run_id for r in _rows(local, select(pending_sync.c.run_id))] == [stored.run_id]
        down = CliRunner().invoke(app, ["results", "sync", "--db", central, "--from", str(tmp_path), "--retries", "2",
                                        "--backoff", "0.05"])
        assert down.exit_code != 0 and "unreachable after 2 tries" in str(down.exception)
    finally:
        server.start()
    sync = ["results", "sync", "--db", central, "--from", str(tmp_path / "results.sqlite")]
    up = CliRunner().invoke(app, sync, catch_exceptions=False)
    assert up.exit_code == 0 and "1 run(s) uploaded" in up.output and stored.run_id in up.output
    assert _rows(local, select(pending_sync.c.run_id)) == []
    again = CliRunner().invoke(app, sync, catch_exceptions=False)
    assert again.exit_code == 0 and "0 run(s) uploaded, 1 already there" in again.output
    assert [r.station_id for r in _rows(central, select(run.c.station_id).where(run.c.run_id == stored.run_id))] \
        == ["line1-st3"]
