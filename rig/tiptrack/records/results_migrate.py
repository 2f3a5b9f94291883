"""Opening a results database and bringing it to the newest schema revision with Alembic.

The migration scripts ship inside the package (``tiptrack/records/migrations``), so an installed TipTrack
upgrades a database itself: every run and every sync calls :func:`upgrade` before it writes, and
``tiptrack results upgrade --db URL`` does it on its own. What it does with the database it finds:

* no TipTrack tables: creates the schema (``v1``, then ``v2``, then ``v3``);
* the first schema (``runs`` and ``measurements`` with the columns that version made, no ``alembic_version``):
  upgrades it, carrying its runs over (after a copy of a SQLite file beside it, ``FILE.before-v3``);
* at an older revision (``v2``: the factory schema without the study tables): upgrades it, after the same copy;
* a ``runs`` or ``measurements`` table with other columns, or any of the newest schema's tables (``TABLES``:
  the factory and the study tables) without a revision: refuses,
  naming the table (the database is someone else's: give TipTrack one of its own);
* a revision this TipTrack does not know (made by a newer one): refuses, asking for the newer software;
* at the newest revision: nothing.

The upgrade runs in one transaction under a lock, so that two stations starting on a new central database do
not both create it: on PostgreSQL a transaction-level advisory lock, which an upgrade takes exclusively and each
writer (:func:`writing`) shared, so that writers run side by side and never under an upgrade; on SQLite
``BEGIN IMMEDIATE`` (every SQLite transaction opened through :func:`open_engine` is immediate: a writer waits for
another instead of failing half-way, up to the busy timeout).
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from alembic import command
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import create_engine, event, inspect
from sqlalchemy.engine import URL, Connection, Engine, make_url
from sqlalchemy.exc import ArgumentError
from sqlalchemy.pool import NullPool

from tiptrack.errors import InputError, TipTrackError
from tiptrack.records.results_schema import TABLES

logger = logging.getLogger(__name__)

MIGRATIONS = Path(__file__).resolve().with_name("migrations")
HEAD = "v3"
SQLITE_BUSY_TIMEOUT_S = 30.0
_ADVISORY_LOCK = 0x7469707472_6163  # one key for every TipTrack results database on a server
LEGACY_COLUMNS = {
    "runs": {"run_id", "tool_serial", "outcome", "reason", "station", "operator", "software_version", "git_commit",
             "started", "ended", "attempts", "record_path", "phases"},
    "measurements": {"id", "run_id", "phase", "name", "value", "text_value", "unit", "low", "high", "marginal",
                     "outcome"},
}


def database_url(value: str, where: str) -> str:
    """A database given as a URL, or as a path: a folder means ``FOLDER/results.sqlite`` (a run's ``--out``),
    a file the SQLite file itself. InputError naming ``where`` for a path that is not there."""
    if "://" in value:
        check_url(value, where)
        return value
    path = Path(value).expanduser()
    if path.is_dir():
        path = path / "results.sqlite"
    if not path.is_file():
        raise InputError("no results database there (a folder with results.sqlite, a SQLite file, or a URL)",
                         where=where, value=value)
    return f"sqlite:///{path.resolve()}"


def _parsed(url: str, where: str) -> URL:
    try:
        parsed = make_url(url)
    except ArgumentError as error:
        raise InputError(f"not a database URL ({error})", where=where, value=url) from None
    if parsed.drivername == "postgresql":  # psycopg (3) is the driver TipTrack installs
        parsed = parsed.set(drivername="postgresql+psycopg")
    return parsed


def redact(url: str) -> str:
    """The URL fit for a log, a record or a pending mark: its password hidden."""
    try:
        return _parsed(url, "url").render_as_string(hide_password=True)
    except InputError:
        return url


def open_engine(url: str, where: str = "--db", connect_timeout_s: float = 10.0) -> Engine:
    """An engine without a pool (each command opens and closes its connections). SQLite: immediate
    transactions, foreign keys on, a busy timeout. PostgreSQL: psycopg with a connect timeout."""
    parsed = _parsed(url, where)
    connect_args: dict[str, Any] = {}
    try:  # the driver's name loads the dialect: an unknown one (bogus://) is refused here, not as a traceback
        if parsed.get_backend_name() == "sqlite":
            connect_args["timeout"] = SQLITE_BUSY_TIMEOUT_S
        elif parsed.get_driver_name() == "psycopg":
            connect_args["connect_timeout"] = max(1, round(connect_timeout_s))
        engine = create_engine(parsed, poolclass=NullPool, connect_args=connect_args)
    except (ArgumentError, ImportError) as error:
        raise InputError(f"cannot use this database ({error})", where=where, value=redact(url)) from None
    if engine.dialect.name == "sqlite":
        @event.listens_for(engine, "connect")
        def _connect(dbapi_connection: Any, _record: Any) -> None:
            dbapi_connection.isolation_level = None  # the driver's own BEGIN off: ours below
            dbapi_connection.execute("PRAGMA foreign_keys = ON")

        @event.listens_for(engine, "begin")
        def _begin(connection: Connection) -> None:
            connection.exec_driver_sql("BEGIN IMMEDIATE")
    return engine


def describe(error: BaseException) -> str:
    """A database error in one line for a message: its type and the first line of its text."""
    lines = str(error).strip().splitlines()
    return f"{error.__class__.__name__}: {lines[0] if lines else ''}"


def check_url(url: str, where: str = "--db") -> None:
    """Refuse a malformed URL, or one whose driver is not installed, before a run starts."""
    open_engine(url, where).dispose()


def _config() -> Config:
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    return config


def _lock(connection: Connection, shared: bool = False) -> None:
    """PostgreSQL's transaction-level advisory lock: shared by writers, exclusive for an upgrade."""
    if connection.dialect.name == "postgresql":
        function = "pg_advisory_xact_lock_shared" if shared else "pg_advisory_xact_lock"
        connection.exec_driver_sql(f"SELECT {function}({_ADVISORY_LOCK})")


def revision_of(connection: Connection) -> tuple[str, ...]:
    return tuple(MigrationContext.configure(connection).get_current_heads())


def _refuse_foreign(connection: Connection, url: str) -> bool:
    """For a database without a revision: whether it holds the first schema (True), nothing of TipTrack's
    (False), or tables of the same names that are not TipTrack's (TipTrackError)."""
    inspector = inspect(connection)
    tables = set(inspector.get_table_names())
    legacy = False
    for table, needed in LEGACY_COLUMNS.items():
        if table in tables:
            columns = {c["name"] for c in inspector.get_columns(table)}
            if not needed <= columns:
                raise TipTrackError(
                    f"results database {redact(url)}: its table {table!r} is not a TipTrack results table (it lacks "
                    f"{', '.join(sorted(needed - columns))}); give TipTrack a database of its own")
            legacy = True
    ours = sorted(tables & set(TABLES))
    if ours:
        raise TipTrackError(f"results database {redact(url)}: has the tables {', '.join(ours)} but no schema revision "
                            "(no alembic_version): they were not made by TipTrack's migrations; give TipTrack a "
                            "database of its own")
    return legacy


def _backup_sqlite(connection: Connection) -> None:
    database = connection.engine.url.database
    if not database or database == ":memory:":
        return
    target = Path(f"{database}.before-{HEAD}")
    n = 1
    while target.exists():
        target, n = Path(f"{database}.before-{HEAD}.{n}"), n + 1
    # this connection holds the write lock (BEGIN IMMEDIATE) and has read the file, so the file is whole and
    # nobody else writes it while it is copied
    shutil.copyfile(database, target)
    logger.info("results database %s: copied to %s before upgrading it", database, target)


def upgrade_on(connection: Connection, url: str) -> None:
    """Bring the database behind ``connection`` (in a transaction) to the newest revision; see the module."""
    _lock(connection)
    heads = revision_of(connection)
    if heads == (HEAD,):
        return
    script = ScriptDirectory(str(MIGRATIONS))
    known = {r.revision for r in script.walk_revisions()}
    unknown = [h for h in heads if h not in known]
    if unknown:
        raise TipTrackError(f"results database {redact(url)}: its schema is at revision {unknown[0]!r}, newer than "
                            f"this TipTrack knows (its newest is {HEAD!r}): upgrade TipTrack on this machine")
    had_data = bool(heads) or _refuse_foreign(connection, url)
    if had_data and connection.dialect.name == "sqlite":
        _backup_sqlite(connection)
    logger.info("results database %s: upgrading the schema from %s to %s", redact(url),
                heads[0] if heads else "the first schema (no revision)" if had_data else "nothing", HEAD)
    config = _config()
    config.attributes["connection"] = connection
    command.upgrade(config, "head")


def upgrade(engine: Engine, url: str) -> tuple[str, ...]:
    """Upgrade in a transaction of its own; returns the revision the database was at before. A database at the
    newest revision is only looked at (under the shared lock, beside the writers)."""
    with engine.begin() as connection:
        _lock(connection, shared=True)
        before = revision_of(connection)
    if before != (HEAD,):
        with engine.begin() as connection:
            upgrade_on(connection, url)
    return before


@contextmanager
def writing(engine: Engine, url: str) -> Iterator[Connection]:
    """A write transaction on a database at the newest revision (call :func:`upgrade` first): it holds the
    advisory lock shared, so that writers run side by side and no upgrade runs under them."""
    with engine.begin() as connection:
        _lock(connection, shared=True)
        require_head(connection, url)
        yield connection


def require_head(connection: Connection, url: str) -> None:
    """For readers, which never change a database: TipTrackError unless it is at the newest revision."""
    heads = revision_of(connection)
    if heads != (HEAD,):
        at = heads[0] if heads else "none (an empty or first-schema database)"
        raise TipTrackError(f"results database {redact(url)}: schema revision {at}, not {HEAD!r}; "
                            f"`tiptrack results upgrade --db {redact(url)}` upgrades it (a run or a sync does too)")
