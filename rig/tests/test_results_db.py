"""The results database on SQLite: a run's unit, phases, measurements, attachments and traceability as stored;
a resumed run replaces its rows; attempts are numbered per unit by creation time whatever order runs arrive
in; a database of the first schema (no migrations) is upgraded with its runs carried over; foreign or newer
databases are refused with what to do; the run's own database step stores the record whose hash is the file's."""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import re
import sqlite3
from pathlib import Path
from types import SimpleNamespace

import pytest
from sqlalchemy import select

from tiptrack.errors import TipTrackError
from tiptrack.records.record import PhaseEntry, RunRecord
from tiptrack.records.results_bundle import bundle_from_record
from tiptrack.records.results_db import read_bundle, runs_of, store_run
from tiptrack.records.results_migrate import HEAD, open_engine, upgrade
from tiptrack.records.results_schema import TABLES, attachment, run, unit
from tiptrack_testing.results_records import T0, record

SERIAL = "TT-000042"


def _url(path: Path) -> str:
    return f"sqlite:///{path}"


def test_a_run_is_stored_with_its_unit_traceability_phases_measurements_and_attachments(tmp_path: Path) -> None:
    url = _url(tmp_path / "results.sqlite")
    data = record(SERIAL, T0, {"trial.tip_rms": 0.47, "imu.gyro_bias_x": 12.0}, folder=tmp_path / SERIAL)
    store_run(url, data, data["outputs"]["record"])
    engine = open_engine(url)
    try:
        with engine.begin() as connection:
            u = connection.execute(select(unit)).mappings().one()
            r = connection.execute(select(run)).mappings().one()
            files = connection.execute(select(attachment)).mappings().all()
            bundle = read_bundle(connection, r["run_id"])
    finally:
        engine.dispose()
    assert (u["serial"], u["part_number"], u["revision"], u["batch"]) == (SERIAL, "TT-TOOL-A", "B", "LOT-1")
    assert r["run_id"] == f"{SERIAL}@2026-03-02T08:00:00.000Z" and r["attempt"] == 1 and r["first_attempt"]
    assert (r["outcome"], r["station_id"], r["fixture_id"], r["operator"], r["software_version"], r["limits_version"]) \
        == ("FAIL", "line1-st1", "line1-st1-fx", "alice", "0.1.0", "2026.1")
    assert r["calibration_due"] == {"stage": {"certificate": "CAL-1", "due": "2099-12-31"}}
    assert [(f["kind"], f["sha256"]) for f in files] == [
        ("record", hashlib.sha256((tmp_path / SERIAL / "record.json").read_bytes()).hexdigest())]
    assert bundle is not None
    marginal = next(m for m in bundle.measurements if m.name == "trial.tip_rms")
    assert (marginal.value, marginal.high, marginal.marginal, marginal.outcome) == (0.47, 0.5, 0.05, "MARGINAL")
    assert [m.outcome for m in bundle.measurements] == ["MARGINAL", "FAIL"]
    assert [p.name for p in bundle.phases] == ["accuracy_trial", "imu_calibration"]
    # what is read back is what was stored: the same content, the same digest
    assert bundle.with_digest().digest == bundle.digest == bundle_from_record(data, data["outputs"]["record"]).digest


def test_a_record_without_the_traceability_sections_is_stored_with_those_columns_empty(tmp_path: Path) -> None:
    url = _url(tmp_path / "results.sqlite")
    old = RunRecord(tool_serial=SERIAL, operator="bob", station={"name": "emulated"},
                    software={"version": "0.1.0", "git_commit": None}, selection=["a"],
                    phases=[PhaseEntry("a", "PASS", "2026-12-13T10:00:00Z", "2026-12-13T10:01:00Z")],
                    timestamps={"created": "2026-12-13T10:00:00Z"}, outcome="PASS").to_json()
    for key in ("limits", "traceability", "unit"):
        old.pop(key, None)
    store_run(url, old, "r.json")
    (row,) = runs_of(url, SERIAL)
    assert row["station"] == "emulated" and row["outcome"] == "PASS" and row["measurements"] == 0
    engine = open_engine(url)
    with engine.begin() as connection:
        r = connection.execute(select(run.c.limits_version, run.c.fixture_id)).one()
        u = connection.execute(select(unit.c.part_number, unit.c.batch)).one()
    engine.dispose()
    assert tuple(r) == (None, None) and tuple(u) == (None, None)


def test_a_resumed_run_replaces_its_rows_and_retests_are_numbered_by_creation_time(tmp_path: Path) -> None:
    url = _url(tmp_path / "results.sqlite")
    later = T0 + _dt.timedelta(hours=3)
    second = record(SERIAL, later, {"trial.tip_rms": 0.45}, outcome="ABORTED")
    store_run(url, second, "b.json")
    store_run(url, record(SERIAL, later, {"trial.tip_rms": 0.41}, processes=2), "b.json")  # resumed: same run id
    store_run(url, record(SERIAL, T0, {"trial.tip_rms": 0.9}), "a.json")  # an older run arrives last
    store_run(url, record("TT-000043", T0, {"trial.tip_rms": 0.2}), "c.json")
    rows = runs_of(url, SERIAL)
    assert [(r["attempt"], r["first_attempt"], r["outcome"], r["attempts"], r["measurements"]) for r in rows] == [
        (1, True, "FAIL", 1, 1), (2, False, "PASS", 2, 1)]
    assert [r["attempt"] for r in runs_of(url, "TT-000043")] == [1]


def _first_schema(path: Path) -> None:
    """A results database as the code before migrations made it (its create_all DDL), with one run."""
    with sqlite3.connect(path) as connection:
        connection.executescript("""
            CREATE TABLE runs (run_id VARCHAR(96) NOT NULL, tool_serial VARCHAR(32) NOT NULL,
                outcome VARCHAR(16) NOT NULL, reason TEXT, station VARCHAR(128) NOT NULL, operator VARCHAR(128) NOT NULL,
                software_version VARCHAR(64) NOT NULL, git_commit VARCHAR(64), started VARCHAR(40), ended VARCHAR(40),
                attempts INTEGER NOT NULL, record_path TEXT NOT NULL, phases JSON NOT NULL, PRIMARY KEY (run_id));
            CREATE INDEX ix_runs_tool_serial ON runs (tool_serial);
            CREATE INDEX ix_runs_outcome ON runs (outcome);
            CREATE TABLE measurements (id INTEGER NOT NULL, run_id VARCHAR(96) NOT NULL, phase VARCHAR(64) NOT NULL,
                name VARCHAR(128) NOT NULL, value FLOAT, text_value TEXT, unit VARCHAR(32) NOT NULL, low FLOAT,
                high FLOAT, marginal FLOAT, outcome VARCHAR(16) NOT NULL, PRIMARY KEY (id),
                FOREIGN KEY(run_id) REFERENCES runs (run_id) ON DELETE CASCADE);
            CREATE INDEX ix_measurements_run_id ON measurements (run_id);
            CREATE INDEX ix_measurements_name ON measurements (name);
        """)
        connection.execute("INSERT INTO runs VALUES (?, ?, 'FAIL', 'limit', 'bench-1', 'bob', '0.1.0', NULL, ?, ?, 2, "
                           "'old/record.json', ?)",
                           (f"{SERIAL}@2026-01-05T09:00:00.000Z", SERIAL, "2026-01-05T09:00:01.000Z",
                            "2026-01-05T09:30:00.000Z", json.dumps([{"name": "a", "outcome": "FAIL",
                                                                     "start": "2026-01-05T09:00:01.000Z",
                                                                     "end": "2026-01-05T09:30:00.000Z"}])))
        connection.executemany("INSERT INTO measurements (run_id, phase, name, value, text_value, unit, low, high, "
                               "marginal, outcome) VALUES (?, 'a', ?, ?, ?, 'mm', NULL, 0.5, NULL, ?)",
                               [(f"{SERIAL}@2026-01-05T09:00:00.000Z", "trial.tip_rms", 0.7, None, "FAIL"),
                                (f"{SERIAL}@2026-01-05T09:00:00.000Z", "note", None, '"text"', "INFO")])


def test_a_first_schema_database_is_upgraded_with_its_runs_carried_over(tmp_path: Path) -> None:
    path = tmp_path / "results.sqlite"
    _first_schema(path)
    store_run(_url(path), record(SERIAL, T0, {"trial.tip_rms": 0.3}), "new.json")
    old, new = runs_of(_url(path), SERIAL)
    assert (old["attempt"], old["outcome"], old["station"], old["attempts"], old["measurements"]) == (1, "FAIL",
                                                                                                     "bench-1", 2, 2)
    assert old["phases"] == [{"name": "a", "outcome": "FAIL", "start": "2026-01-05T09:00:01+00:00",
                              "end": "2026-01-05T09:30:00+00:00"}]
    assert (new["attempt"], new["first_attempt"], new["outcome"]) == (2, False, "PASS")
    backup = tmp_path / f"results.sqlite.before-{HEAD}"
    with sqlite3.connect(backup) as connection:  # the copy taken before the upgrade is the first schema
        assert connection.execute("SELECT count(*) FROM runs").fetchone() == (1,)
    with sqlite3.connect(path) as connection:
        tables = {name for (name,) in connection.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        assert connection.execute("SELECT version_num FROM alembic_version").fetchall() == [(HEAD,)]
    assert "runs" not in tables and {"unit", "run", "phase", "measurement", "attachment", "pending_sync"} <= tables


def test_a_factory_schema_v2_database_is_upgraded_to_v3_keeping_its_runs(tmp_path: Path) -> None:
    from alembic import command

    from tiptrack.records.results_db import write_bundle
    from tiptrack.records.results_migrate import _config

    path = tmp_path / "results.sqlite"
    engine = open_engine(_url(path))
    with engine.begin() as connection:  # the database as the TipTrack before the study tables left it
        config = _config()
        config.attributes["connection"] = connection
        command.upgrade(config, "v2")
        write_bundle(connection, bundle_from_record(record(SERIAL, T0, {"trial.tip_rms": 0.3}), "v2.json"))
    engine.dispose()
    with sqlite3.connect(path) as connection:
        assert connection.execute("SELECT version_num FROM alembic_version").fetchall() == [("v2",)]
        assert "study" not in {n for (n,) in connection.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    engine = open_engine(_url(path))
    assert upgrade(engine, _url(path)) == ("v2",)
    engine.dispose()
    (row,) = runs_of(_url(path), SERIAL)
    assert (row["attempt"], row["outcome"], row["measurements"]) == (1, "PASS", 1)
    with sqlite3.connect(path) as connection:
        tables = {n for (n,) in connection.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        assert connection.execute("SELECT version_num FROM alembic_version").fetchall() == [(HEAD,)] == [("v3",)]
        columns = {c[1] for c in connection.execute("PRAGMA table_info(study_trial)")}
    assert set(TABLES) <= tables
    assert columns == {"study", "trial_index", "seed", "figures", "error", "finished"}
    with sqlite3.connect(tmp_path / "results.sqlite.before-v3") as connection:  # the copy is the v2 database
        assert connection.execute("SELECT version_num FROM alembic_version").fetchall() == [("v2",)]


def _foreign_database(tmp_path: Path, table_sql: str) -> Path:
    """A SQLite file that is not TipTrack's: one table of its own (``table_sql``), no schema revision."""
    foreign = tmp_path / "foreign.sqlite"
    with sqlite3.connect(foreign) as connection:
        connection.execute(table_sql)
    return foreign


def test_study_tables_without_a_revision_are_refused_as_foreign(tmp_path: Path) -> None:
    foreign = _foreign_database(tmp_path, "CREATE TABLE study (id INTEGER PRIMARY KEY, title TEXT)")
    with pytest.raises(TipTrackError, match=r"has the tables study but no schema revision"):
        store_run(_url(foreign), record(SERIAL, T0, {"trial.tip_rms": 0.3}), "r.json")


def test_a_foreign_or_newer_database_is_refused_with_what_to_do(tmp_path: Path) -> None:
    foreign = _foreign_database(tmp_path, "CREATE TABLE runs (id INTEGER PRIMARY KEY, name TEXT)")
    with pytest.raises(TipTrackError, match=r"its table 'runs' is not a TipTrack results table .*database of its own"):
        store_run(_url(foreign), record(SERIAL, T0, {"trial.tip_rms": 0.3}), "r.json")
    newer = tmp_path / "newer.sqlite"
    engine = open_engine(_url(newer))
    upgrade(engine, _url(newer))
    engine.dispose()
    with sqlite3.connect(newer) as connection:
        connection.execute("UPDATE alembic_version SET version_num = 'v99'")
    with pytest.raises(TipTrackError, match=r"revision 'v99', newer than this TipTrack knows .*upgrade TipTrack"):
        store_run(_url(newer), record(SERIAL, T0, {"trial.tip_rms": 0.3}), "r.json")


def test_the_runs_database_step_stores_the_record_as_saved_and_leaves_it_unchanged(tmp_path: Path) -> None:
    from tiptrack.run.runner import Runner, RunSettings

    out = tmp_path / "out"
    runner = Runner(RunSettings(tool_serial=SERIAL, out=out, db_url=_url(tmp_path / "missing" / "central.sqlite")),
                    [], open_station=lambda *a, **k: None)
    runner.folder.mkdir(parents=True)
    rec = RunRecord(tool_serial=SERIAL, operator="bob", station={"name": "bench-1"}, software={"version": "0.1.0"},
                    selection=["a"], phases=[PhaseEntry("a", "PASS", "2026-12-13T10:00:00Z", "2026-12-13T10:01:00Z")],
                    timestamps={"created": "2026-12-13T10:00:00Z", "ended": "2026-12-13T10:01:00Z"}, outcome="PASS")
    outputs = runner._write_outputs(rec, {}, {}, SimpleNamespace(name="bench-1"))
    assert rec.outcome == "PASS", rec.reason  # the central database was not there: the run still passes
    assert outputs["database"] == runner.local_db_url and "central.sqlite" in outputs["central_database"]
    assert rec.to_json() == runner._stored  # so the run's last save is skipped: record.json stays as hashed
    engine = open_engine(runner.local_db_url)
    with engine.begin() as connection:
        stored = dict(connection.execute(select(attachment.c.kind, attachment.c.sha256)).all())
        pending = connection.exec_driver_sql("SELECT target, tries FROM pending_sync").all()
    engine.dispose()
    assert stored["record"] == hashlib.sha256(runner.record_path.read_bytes()).hexdigest()
    assert stored["report"] == hashlib.sha256((runner.folder / "report.html").read_bytes()).hexdigest()
    assert len(pending) == 1 and pending[0][0].endswith("central.sqlite") and pending[0][1] == 1


@pytest.mark.parametrize("url", ["bogus://x", "postgresql+nodriver://u@h/db"])
def test_a_url_of_an_unknown_database_or_driver_is_refused_naming_the_option(url: str) -> None:
    from tiptrack.errors import InputError
    from tiptrack.records.results_migrate import check_url

    with pytest.raises(InputError, match=r"--db: cannot use this database .*got '" + re.escape(url)):
        check_url(url, "--db")
