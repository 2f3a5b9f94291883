"""A study's trials in the results database as they arrive, so that an interrupted study resumes.

:func:`open_study` opens the study ``name`` in the database ``url`` (upgraded to the newest schema first), creating
it when it is not there; a study of that name whose kind, root seed or settings differ is refused (InputError
naming ``--study``): its trials would not be this study's. :meth:`StudyStore.finished` lists the indices of the
trials that succeeded (a failed trial is stored as failed, and is run again when the study is), and
:meth:`StudyStore.store` writes one outcome in a short transaction of its own (a re-run trial replaces its row).
The settings are compared as JSON (what is stored), and the number of trials is not part of a study: one
extended from 100 to 200 trials keeps its first 100.

Tables ``study`` and ``study_trial`` (:mod:`tiptrack.records.results_schema`, revision v3).
"""

from __future__ import annotations

import datetime as _dt
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

from sqlalchemy import delete, insert, select
from sqlalchemy.engine import Engine, make_url
from sqlalchemy.exc import SQLAlchemyError

from tiptrack.errors import InputError, TipTrackError
from tiptrack.records.results_migrate import check_url, describe, open_engine, redact, upgrade, writing
from tiptrack.records.results_schema import study, study_trial
from tiptrack.studies.engine import TrialOutcome, TrialSeed

log = logging.getLogger(__name__)


def _as_json(value: Any) -> Any:
    """The value as the JSON column gives it back (tuples as lists, keys as strings)."""
    return json.loads(json.dumps(value))


def _differences(stored: dict[str, Any], given: dict[str, Any]) -> list[str]:
    keys = sorted(set(stored) | set(given))
    return [f"{k} {stored.get(k)!r} there, {given.get(k)!r} here" for k in keys if stored.get(k) != given.get(k)]


@dataclass
class StudyStore:
    """One study in one results database; :meth:`close` (or ``with``) disposes of its engine."""

    engine: Engine
    url: str
    name: str
    root_seed: int

    def finished(self) -> set[int]:
        """The indices of the trials stored as succeeded."""
        with self.engine.begin() as connection:
            rows = connection.execute(select(study_trial.c.trial_index).where(
                study_trial.c.study == self.name, study_trial.c.error.is_(None)))
            return {int(i) for (i,) in rows}

    def outcomes(self, indices: Optional[set[int]] = None) -> list[TrialOutcome[Any]]:
        """The stored outcomes (all, or those of ``indices``), in trial order, values as stored (JSON)."""
        with self.engine.begin() as connection:
            rows = connection.execute(select(study_trial).where(study_trial.c.study == self.name)
                                      .order_by(study_trial.c.trial_index)).mappings().all()
        found = []
        for row in rows:
            index = int(row["trial_index"])
            if indices is not None and index not in indices:
                continue
            seed = TrialSeed(index=index, root_seed=self.root_seed)
            if seed.value != row["seed"]:  # the root seed is the study's, so this is a corrupted row
                raise TipTrackError(f"results database {redact(self.url)}: study {self.name!r} trial {index} has the "
                                    f"seed {row['seed']}, not its root seed's {seed.value}")
            found.append(TrialOutcome(index=index, seed=seed, value=row["figures"], error=row["error"]))
        return found

    def store(self, outcome: TrialOutcome[Any]) -> None:
        """Write one outcome (replacing a row of the same trial: a failed trial re-run) in its own transaction."""
        row = {"study": self.name, "trial_index": outcome.index, "seed": outcome.seed.value,
               "figures": _as_json(outcome.value) if outcome.ok else None,
               "error": outcome.error, "finished": _dt.datetime.now(_dt.timezone.utc)}
        try:
            with writing(self.engine, self.url) as connection:
                connection.execute(delete(study_trial).where(study_trial.c.study == self.name,
                                                             study_trial.c.trial_index == outcome.index))
                connection.execute(insert(study_trial).values(**row))
        except SQLAlchemyError as error:
            raise TipTrackError(f"results database {redact(self.url)}: cannot store trial {outcome.index} of study "
                                f"{self.name!r}: {describe(error)}") from None

    def close(self) -> None:
        self.engine.dispose()

    def __enter__(self) -> "StudyStore":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _prepare_sqlite_folder(url: str) -> None:
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite" and parsed.database and parsed.database != ":memory:":
        Path(parsed.database).expanduser().parent.mkdir(parents=True, exist_ok=True)


def open_study(url: str, name: str, kind: str, root_seed: int, settings: dict[str, Any],
               where: str = "--study", db_where: str = "--db") -> StudyStore:
    """The study ``name`` in ``url``, created if absent; InputError naming ``where`` when a study of that name
    has another kind, root seed or settings (see the module)."""
    if not name or len(name) > 128 or name != name.strip():
        raise InputError("must be 1 to 128 characters without leading or trailing spaces", where=where, value=name)
    check_url(url, db_where)
    _prepare_sqlite_folder(url)
    engine = open_engine(url, db_where)
    given = _as_json(settings)
    try:
        upgrade(engine, url)
        with writing(engine, url) as connection:
            row = connection.execute(select(study).where(study.c.name == name)).mappings().one_or_none()
            if row is None:
                connection.execute(insert(study).values(name=name, kind=kind, root_seed=root_seed, settings=given,
                                                        created=_dt.datetime.now(_dt.timezone.utc)))
                log.info("results database %s: new study %r (%s, root seed %d)", redact(url), name, kind, root_seed)
            else:
                problems = []
                if row["kind"] != kind:
                    problems.append(f"its kind is {row['kind']!r}, not {kind!r}")
                if int(row["root_seed"]) != root_seed:
                    problems.append(f"its root seed is {row['root_seed']}, not {root_seed}")
                if row["settings"] != given:
                    problems.append("its settings differ (" + "; ".join(_differences(row["settings"], given)) + ")")
                if problems:
                    raise InputError(f"a study of this name in {redact(url)} is another study: {', '.join(problems)}; "
                                     "give another --study name, or the same settings to resume it",
                                     where=where, value=name)
    except SQLAlchemyError as error:
        engine.dispose()
        raise TipTrackError(f"results database {redact(url)}: cannot open study {name!r}: "
                            f"{describe(error)}") from None
    except BaseException:
        engine.dispose()
        raise
    return StudyStore(engine=engine, url=url, name=name, root_seed=root_seed)
