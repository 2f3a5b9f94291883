"""``tiptrack results sync``: upload a station's local runs that the central database does not have.

A local run is uploaded when the central database has no run of its id, or holds it with another content
digest (a run resumed while the central database was away). Each upload is one transaction on the central
database through :func:`tiptrack.records.results_db.write_bundle`, keyed by the run id, so a sync that is
interrupted, repeated, or run by two stations at once never doubles a run; a second sync uploads nothing. The
pending marks (``pending_sync``) of what is now in the central database are cleared.

An unreachable central database (a connection refused, timed out, lost; a deadlock or serialization failure) is
tried again after ``backoff_s``, then twice that, up to ``max_backoff_s``, ``tries`` times in all. A run that
the central database refuses for another reason is reported and the others go on.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TypeVar

from sqlalchemy import select
from sqlalchemy.engine import Connection, Engine
from sqlalchemy.exc import DBAPIError, OperationalError, SQLAlchemyError

from tiptrack.errors import InputError, TipTrackError
from tiptrack.records.results_db import clear_pending, read_bundle, write_bundle
from tiptrack.records.results_migrate import describe, open_engine, redact, upgrade, writing
from tiptrack.records.results_schema import pending_sync, run

logger = logging.getLogger(__name__)
T = TypeVar("T")
_CHUNK = 500


@dataclass(frozen=True)
class RetryPolicy:
    tries: int = 5
    backoff_s: float = 1.0
    max_backoff_s: float = 30.0

    def __post_init__(self) -> None:
        if self.tries < 1:
            raise InputError("must be at least 1", where="--retries", value=self.tries)
        if self.backoff_s < 0 or self.max_backoff_s < 0:
            raise InputError("must not be negative", where="--backoff", value=self.backoff_s)

    def waits(self) -> Iterator[float]:
        """The waits between tries (one fewer than the tries)."""
        wait = self.backoff_s
        for _ in range(self.tries - 1):
            yield min(wait, self.max_backoff_s)
            wait *= 2


@dataclass
class SyncReport:
    local: str
    target: str
    local_runs: int = 0
    uploaded: list[str] = field(default_factory=list)
    present: int = 0  # already in the central database, alike
    failed: dict[str, str] = field(default_factory=dict)  # run id: why
    not_tried: list[str] = field(default_factory=list)  # left when the central database went away


def transient(error: BaseException) -> bool:
    """Whether trying again may help: the connection, or a deadlock or serialization failure."""
    return isinstance(error, OperationalError) or (isinstance(error, DBAPIError) and error.connection_invalidated)


def with_retries(action: Callable[[], T], policy: RetryPolicy, what: str,
                 sleep: Callable[[float], None] = time.sleep) -> T:
    """``action()``, tried again after a transient error as the policy says; the last error is raised."""
    waits = policy.waits()
    while True:
        try:
            return action()
        except SQLAlchemyError as error:
            wait = next(waits, None) if transient(error) else None
            if wait is None:
                raise
            logger.warning("%s: %s; trying again in %.1f s", what, describe(error), wait)
            sleep(wait)


def _digests(connection: Connection, ids: list[str]) -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for start in range(0, len(ids), _CHUNK):
        chunk = ids[start:start + _CHUNK]
        out.update(connection.execute(select(run.c.run_id, run.c.content_sha256)
                                      .where(run.c.run_id.in_(chunk))).all())
    return out


def _upload(local: Engine, central: Engine, central_url: str, identifier: str) -> None:
    with local.begin() as connection:
        bundle = read_bundle(connection, identifier)
    if bundle is None:
        return  # removed from the local database since the list was read
    with writing(central, central_url) as connection:
        write_bundle(connection, bundle)


def sync(local_url: str, central_url: str, policy: RetryPolicy | None = None,
         sleep: Callable[[float], None] = time.sleep) -> SyncReport:
    """Upload what ``central_url`` lacks of ``local_url``'s runs (see the module). TipTrackError when the local
    database cannot be read or the central one cannot be reached at all."""
    policy = policy or RetryPolicy()
    target = redact(central_url)
    report = SyncReport(local=redact(local_url), target=target)
    if local_url == central_url:
        raise InputError("is the local database itself", where="--db", value=target)
    local, central = open_engine(local_url, "--from"), open_engine(central_url, "--db")
    try:
        try:
            upgrade(local, local_url)
            with local.begin() as connection:
                mine = dict(connection.execute(select(run.c.run_id, run.c.content_sha256)
                                               .order_by(run.c.created, run.c.run_id)).all())
        except SQLAlchemyError as error:
            raise TipTrackError(f"local results database {report.local}: {describe(error)}") from None
        report.local_runs = len(mine)

        def theirs() -> dict[str, str | None]:
            upgrade(central, central_url)
            with central.begin() as connection:
                return _digests(connection, list(mine))

        try:
            present = with_retries(theirs, policy, f"central results database {target}", sleep)
        except SQLAlchemyError as error:
            raise TipTrackError(f"central results database {target}: unreachable after {policy.tries} tries "
                                f"({describe(error)}); the local runs stay pending: sync again later") from None
        todo = [i for i, digest in mine.items()
                if i not in present or (digest is not None and digest != present[i])]
        report.present = len(mine) - len(todo)
        for position, identifier in enumerate(todo):
            try:
                with_retries(lambda: _upload(local, central, central_url, identifier), policy,  # noqa: B023
                             f"uploading {identifier} to {target}", sleep)
            except SQLAlchemyError as error:
                report.failed[identifier] = describe(error)
                logger.warning("run %s not uploaded to %s: %s", identifier, target, describe(error))
                if transient(error):
                    report.not_tried = todo[position + 1:]
                    break
                continue
            report.uploaded.append(identifier)
            logger.info("run %s uploaded to %s", identifier, target)
        done = [i for i in mine if i not in report.failed and i not in report.not_tried]
        with local.begin() as connection:
            marked = set(connection.execute(select(pending_sync.c.run_id)
                                            .where(pending_sync.c.target == target)).scalars())
            for identifier in done:
                if identifier in marked:
                    clear_pending(connection, identifier, target)
    finally:
        local.dispose()
        central.dispose()
    return report
