"""``tiptrack results``: the results database's analytics (yield, cpk, chart, export), its sync to the central
database and its schema upgrade. docs/results-database.md defines every figure."""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table
from sqlalchemy.engine import Connection
from sqlalchemy.exc import SQLAlchemyError

from tiptrack.errors import InputError, TipTrackError
from tiptrack.outputs import prepare_output
from tiptrack.records.results_migrate import database_url, open_engine, redact, require_head, upgrade
from tiptrack.records.results_query import (
    ATTEMPT_CHOICES,
    GROUP_KEYS,
    Selection,
    Value,
    check_group,
    load_runs,
    measurement_values,
    select_runs,
)
from tiptrack.records.results_stats import capability, individuals_limits, yields

logger = logging.getLogger(__name__)

DB_HELP = ("the results database: a URL (postgresql+psycopg://user@host/tiptrack, sqlite:///FILE), a run's --out "
           "folder (its results.sqlite) or a SQLite file; default $TIPTRACK_RESULTS_DB")
ENV_DB = "TIPTRACK_RESULTS_DB"


@contextmanager
def _reading(db: str) -> Iterator[Connection]:
    url = database_url(db, "--db")
    engine = open_engine(url)
    try:
        with engine.begin() as connection:
            require_head(connection, url)
            yield connection
    except SQLAlchemyError as error:
        raise TipTrackError(f"results database {redact(url)}: {error.__class__.__name__}: "
                            f"{str(error).strip().splitlines()[0]}") from None
    finally:
        engine.dispose()


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f} %"


def _grouped(values: list[Value], by: str | None) -> dict[str, list[Value]]:
    groups: dict[str, list[Value]] = {}
    for v in values:
        groups.setdefault(v.run.group(by), []).append(v)
    return dict(sorted(groups.items()))


def _one_limit_set(name: str, group: str, values: list[Value]) -> tuple[float | None, float | None, str]:
    sets: dict[tuple[float | None, float | None], int] = {}
    for v in values:
        sets[(v.low, v.high)] = sets.get((v.low, v.high), 0) + 1
    if len(sets) > 1:
        listed = "; ".join(f"low {lo} high {hi} in {n} values" for (lo, hi), n in sets.items())
        raise TipTrackError(f"measurement {name!r} ({group}) has {len(sets)} sets of limits ({listed}): choose one "
                            "with --limits-version, or compare them with --by limits-version")
    units = {v.unit for v in values}
    if len(units) > 1:
        raise TipTrackError(f"measurement {name!r} ({group}) is recorded in several units: {', '.join(sorted(units))}")
    (low, high), = sets
    return low, high, units.pop()


def _values(connection: Connection, name: str, selection: Selection) -> list[Value]:
    values = measurement_values(connection, name, selection)
    if not values:
        raise TipTrackError(f"no numeric values of measurement {name!r} in the selected runs")
    return values


def register(app: typer.Typer) -> None:
    """Add ``results`` and its sub-commands to the CLI."""
    results = typer.Typer(name="results", no_args_is_help=True, add_completion=False,
                          help="The results database: first-pass and final yield, Cpk, control charts, export, the "
                               "upload of a station's runs to the central database (sync) and the schema upgrade.")
    app.add_typer(results, name="results")

    def db_option() -> str:
        return typer.Option(..., "--db", envvar=ENV_DB, help=DB_HELP)

    def selection(station: Optional[str], batch: Optional[str], revision: Optional[str], part_number: Optional[str],
                  limits_version: Optional[str], attempts: str = "all") -> Selection:
        return Selection(station=station, batch=batch, revision=revision, part_number=part_number,
                         limits_version=limits_version, attempts=attempts)

    station_opt = typer.Option(None, "--station", help="only the runs of this station id")
    batch_opt = typer.Option(None, "--batch", help="only the units of this batch")
    revision_opt = typer.Option(None, "--revision", help="only the units of this revision")
    part_opt = typer.Option(None, "--part-number", help="only the units of this part number")
    limits_opt = typer.Option(None, "--limits-version", help="only the runs judged with this limits version")
    by_opt = typer.Option(None, "--by", help=f"one line per value of: {', '.join(GROUP_KEYS)}")
    attempts_opt = typer.Option("all", "--attempts", help=f"which runs: {', '.join(ATTEMPT_CHOICES)} (first: the units' "
                                                          "first attempts; last: each unit's last attempt)")
    json_opt = typer.Option(False, "--json", help="print JSON instead of a table")

    @results.command("yield", short_help="first-pass yield (first attempts) and final yield (last attempts)")
    def yield_(db: str = db_option(), by: Optional[str] = by_opt, station: Optional[str] = station_opt,
               batch: Optional[str] = batch_opt, revision: Optional[str] = revision_opt,
               part_number: Optional[str] = part_opt, limits_version: Optional[str] = limits_opt,
               as_json: bool = json_opt) -> None:
        """First-pass yield (each unit's first attempt counts, and it passes only if that run is a PASS) and
        final yield (each unit's last attempt). Runs still RUNNING are left out; a resumed run is one attempt.
        With --station the first (last) attempts made at that station count."""
        chosen = selection(station, batch, revision, part_number, limits_version)
        with _reading(db) as connection:
            rows = yields(select_runs(load_runs(connection), chosen), check_group(by))
        if as_json:
            typer.echo(json.dumps([r.to_json() for r in rows], indent=2))
            return
        if not rows:
            raise TipTrackError("no finished runs in the selection")
        table = Table(title="yield", caption="first: units whose first attempt is selected; last: whose last "
                                             "attempt is; first-pass and final: the fraction of them that passed")
        for column in (by or "group", "first", "passed", "first-pass", "last", "passed", "final"):
            table.add_column(column, justify="left" if column in (by, "group") else "right")
        for r in rows:
            table.add_row(r.group, str(r.first_units), str(r.first_passed), _percent(r.first_pass_yield),
                          str(r.final_units), str(r.final_passed), _percent(r.final_yield))
        Console().print(table)

    @results.command("cpk", short_help="Cpk of a measurement from its limits, with its confidence interval and n")
    def cpk(name: str = typer.Argument(..., help="the measurement's name, as in the record"),
            db: str = db_option(), by: Optional[str] = by_opt, station: Optional[str] = station_opt,
            batch: Optional[str] = batch_opt, revision: Optional[str] = revision_opt,
            part_number: Optional[str] = part_opt, limits_version: Optional[str] = limits_opt,
            attempts: str = attempts_opt,
            confidence: float = typer.Option(0.95, "--confidence", help="of the interval (Bissell's approximation)"),
            as_json: bool = json_opt) -> None:
        """Cpk of a measurement from its recorded limits: min(USL - mean, mean - LSL) / (3 s), s the sample
        standard deviation (one-sided with one limit), with its confidence interval by Bissell's approximation
        Cpk +- z sqrt(1/(9n) + Cpk^2/(2(n-1))), and the sample count. Every numeric value of the selected runs
        counts; a selection holding several sets of limits is refused (choose with --limits-version)."""
        chosen = selection(station, batch, revision, part_number, limits_version, attempts)
        with _reading(db) as connection:
            groups = _grouped(_values(connection, name, chosen), check_group(by))
        out = []
        for group, values in groups.items():
            low, high, unit = _one_limit_set(name, group, values)
            result = capability([v.value for v in values], low, high, confidence)
            out.append({"group": group, "name": name, "unit": unit, **result.to_json()})
        if as_json:
            typer.echo(json.dumps(out, indent=2))
            return
        table = Table(title=f"Cpk of {name}")
        for column in (by or "group", "n", "mean", "s", "LSL", "USL", "Cp", "Cpk", f"{confidence:.0%} interval"):
            table.add_column(column, justify="left" if column in (by, "group") else "right")
        for row in out:
            def g(key: str) -> str:
                value = row[key]
                return "-" if value is None else f"{value:.4g}"
            table.add_row(str(row["group"]), str(row["n"]), g("mean"), g("sigma"), g("low"), g("high"), g("cp"),
                          g("cpk"), f"{row['cpk_low']:.3g} .. {row['cpk_high']:.3g}")
        Console().print(table)
        typer.echo(f"unit: {out[0]['unit'] or '(none)'}")

    @results.command("chart", short_help="individuals control chart of a measurement (mean, +-3 sigma from the moving range) as PNG")
    def chart(name: str = typer.Argument(..., help="the measurement's name, as in the record"),
              png: Path = typer.Option(..., "--png", help="the PNG file to write"),
              db: str = db_option(), station: Optional[str] = station_opt, batch: Optional[str] = batch_opt,
              revision: Optional[str] = revision_opt, part_number: Optional[str] = part_opt,
              limits_version: Optional[str] = limits_opt, attempts: str = attempts_opt) -> None:
        """An individuals control chart of a measurement, the runs oldest first: the centre line at the mean,
        the control limits at mean +- 3 sigma with sigma = MRbar / 1.128 (the mean moving range of successive
        values), the specification limits when the selection has one set, the points beyond a control limit
        in red."""
        from tiptrack.records.results_chart import individuals_chart

        target = prepare_output(png, "--png")
        assert target is not None
        chosen = selection(station, batch, revision, part_number, limits_version, attempts)
        with _reading(db) as connection:
            values = _values(connection, name, chosen)
        limits = individuals_limits([v.value for v in values])
        try:
            low, high, unit = _one_limit_set(name, "selection", values)
        except TipTrackError as error:
            logger.warning("%s; the chart shows no specification limits", error)
            low, high, unit = None, None, values[0].unit
        individuals_chart(target, name, unit, [v.value for v in values], [v.run.serial for v in values], limits,
                          low, high)
        typer.echo(f"{target}: {len(values)} values, mean {limits.mean:.4g}, UCL {limits.ucl:.4g}, "
                   f"LCL {limits.lcl:.4g}, {len(limits.outside)} beyond a control limit")

    @results.command("export", short_help="every selected run's measurements as CSV and/or Parquet")
    def export(db: str = db_option(),
               csv_file: Optional[Path] = typer.Option(None, "--csv", help="write a CSV file"),
               parquet_file: Optional[Path] = typer.Option(None, "--parquet", help="write a Parquet file"),
               station: Optional[str] = station_opt, batch: Optional[str] = batch_opt,
               revision: Optional[str] = revision_opt, part_number: Optional[str] = part_opt,
               limits_version: Optional[str] = limits_opt, attempts: str = attempts_opt) -> None:
        """One row per measurement of every selected run with the run's and unit's fields (attempt, first and
        last attempt, outcome, station, operator, software and limits versions, times); a run without
        measurements gives one row. Runs still RUNNING are left out."""
        from tiptrack.records.results_export import export_rows, write_csv, write_parquet

        if csv_file is None and parquet_file is None:
            raise InputError("give --csv FILE and/or --parquet FILE", where="export")
        targets = (prepare_output(csv_file, "--csv"), prepare_output(parquet_file, "--parquet"))
        chosen = selection(station, batch, revision, part_number, limits_version, attempts)
        with _reading(db) as connection:
            rows = export_rows(connection, chosen)
        for target, write in zip(targets, (write_csv, write_parquet)):
            if target is not None:
                write(target, rows)
                typer.echo(f"{target}: {len(rows)} rows")

    @results.command("sync", short_help="upload the local runs the central database lacks (retries, idempotent)")
    def sync(db: str = typer.Option(..., "--db", help="the central database's URL "
                                                      "(postgresql+psycopg://user@host/tiptrack)"),
             source: Path = typer.Option(Path("."), "--from", help="the station's local database: a run's --out "
                                                                   "folder (its results.sqlite) or a SQLite file"),
             retries: int = typer.Option(5, "--retries", help="tries of an unreachable central database"),
             backoff: float = typer.Option(1.0, "--backoff", help="seconds before the second try; doubled for each "
                                                                  "further one, up to 30 s")) -> None:
        """Upload every local run the central database does not have (or holds with other content: a run
        resumed meanwhile), each in one transaction keyed by its run id: a repeated or concurrent sync uploads
        nothing twice. Clears the local pending marks of what is uploaded. Exit 0 when everything is in the
        central database, 2 otherwise (the runs stay pending)."""
        from tiptrack.records.results_sync import RetryPolicy
        from tiptrack.records.results_sync import sync as run_sync

        local = database_url(str(source), "--from")
        report = run_sync(local, database_url(db, "--db"), RetryPolicy(tries=retries, backoff_s=backoff))
        typer.echo(f"{report.target}: {len(report.uploaded)} run(s) uploaded, {report.present} already there, "
                   f"of {report.local_runs} in {report.local}")
        for identifier in report.uploaded:
            typer.echo(f"  uploaded {identifier}")
        if report.failed or report.not_tried:
            for identifier, why in report.failed.items():
                typer.echo(f"  failed {identifier}: {why}", err=True)
            raise TipTrackError(f"{len(report.failed) + len(report.not_tried)} run(s) not uploaded to "
                                f"{report.target}; they stay pending: sync again")

    @results.command("upgrade", short_help="migrate a results database to this TipTrack's schema")
    def upgrade_command(db: str = db_option()) -> None:
        """Bring a results database to this TipTrack's schema with its migrations (a database of the first
        schema is carried over; a SQLite file is copied to FILE.before-v2 first). Runs and syncs do this
        themselves before they write; this is for a central database before the stations use it."""
        from tiptrack.records.results_migrate import HEAD

        url = database_url(db, "--db")
        engine = open_engine(url)
        try:
            before = upgrade(engine, url)
        except SQLAlchemyError as error:
            raise TipTrackError(f"results database {redact(url)}: {error.__class__.__name__}: "
                                f"{str(error).strip().splitlines()[0]}") from None
        finally:
            engine.dispose()
        was = before[0] if before else "no revision"
        typer.echo(f"{redact(url)}: schema {HEAD}" + ("" if before == (HEAD,) else f" (was {was})"))
