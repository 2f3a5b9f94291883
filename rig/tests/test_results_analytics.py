"""tiptrack results yield / cpk / chart / export on a database of a synthetic line (20 units, 27 runs with
retests and two scrapped units, a resumed run, a run still in progress, a few runs judged by another limits
file): yield and Cpk against an independent computation from the CSV export (each unit's earliest and latest
run by creation time, numpy for the statistics), the filters and groups, the chart, the Parquet export, the
refusals, and each command's --help."""

from __future__ import annotations

import csv
import datetime as _dt
import json
import math
import re
from collections import defaultdict
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from tiptrack.cli import app
from tiptrack.records.results_db import store_run
from tiptrack_testing.results_records import T0, production_line, record

TIP = "trial.tip_rms"
Z95 = 1.959963984540054  # the normal distribution's 97.5 % quantile


@pytest.fixture(scope="module")
def line(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    folder = tmp_path_factory.mktemp("line")
    url = f"sqlite:///{folder / 'results.sqlite'}"
    runs = production_line(20)
    for run in runs:
        store_run(url, run.record, f"{run.serial}/record.json")
    late = T0 + _dt.timedelta(days=30)
    resumed = record("TT-000021", late, {TIP: 0.41}, outcome="ABORTED", station="line1-st1")
    store_run(url, resumed, "TT-000021/record.json")
    store_run(url, record("TT-000021", late, {TIP: 0.42}, station="line1-st1", processes=2), "TT-000021/record.json")
    store_run(url, record("TT-000022", late, {TIP: 0.3}, outcome="RUNNING"), "TT-000022/record.json")
    for n, tip in enumerate((0.30, 0.33, 0.36)):  # judged by a tighter limits file
        tighter = record(f"TT-00003{n}", late + _dt.timedelta(hours=n + 1), {TIP: tip}, limits_version="2026.2")
        tighter["measurements"][0]["high"] = 0.45
        store_run(url, tighter, f"TT-00003{n}/record.json")
    return {"folder": folder, "url": url, "generated": runs}


def cli(*arguments: str) -> str:
    result = CliRunner().invoke(app, ["results", *arguments], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


def _export(line: dict[str, Any], *options: str) -> list[dict[str, str]]:
    path = line["folder"] / f"export{'_'.join(options)}.csv"
    cli("export", "--db", line["url"], "--csv", str(path), *options)
    with path.open(newline="") as stream:
        return list(csv.DictReader(stream))


def _runs_from_csv(rows: list[dict[str, str]]) -> dict[str, dict[str, str]]:
    return {r["run_id"]: r for r in rows}


def _independent_yield(rows: list[dict[str, str]], station: str | None = None) -> tuple[float, float]:
    """From the export alone: each unit's earliest run (by creation time) and its latest."""
    by_unit: dict[str, list[dict[str, str]]] = defaultdict(list)
    for run in _runs_from_csv(rows).values():
        by_unit[run["serial"]].append(run)
    firsts = [min(runs, key=lambda r: r["created"]) for runs in by_unit.values()]
    lasts = [max(runs, key=lambda r: r["created"]) for runs in by_unit.values()]
    if station is not None:
        firsts = [r for r in firsts if r["station"] == station]
        lasts = [r for r in lasts if r["station"] == station]
    return (float(np.mean([r["run_outcome"] == "PASS" for r in firsts])),
            float(np.mean([r["run_outcome"] == "PASS" for r in lasts])))


def test_yield_matches_the_export_and_the_line_that_was_generated(line: dict[str, Any]) -> None:
    rows = _export(line)
    runs = _runs_from_csv(rows)
    assert len(line["generated"]) == 27 and len(runs) == 27 + 1 + 3  # the resumed run once, the running one not
    assert "TT-000022" not in {r["serial"] for r in runs.values()}
    (result,) = json.loads(cli("yield", "--db", line["url"], "--json"))
    fpy, final = _independent_yield(rows)
    assert result["first_units"] == result["final_units"] == 24
    assert result["first_pass_yield"] == pytest.approx(fpy) and result["final_yield"] == pytest.approx(final)
    # the generated line: units 1, 3, 5, 7, 9, 13, 17 (0-based) fail their first attempt; 7 and 17 are scrapped
    assert (result["first_passed"], result["final_passed"]) == (24 - 7, 24 - 2)
    # grouped by station and filtered to one: the first (last) attempts made at that station
    groups = {g["group"]: g for g in json.loads(cli("yield", "--db", line["url"], "--by", "station", "--json"))}
    assert sum(g["first_units"] for g in groups.values()) == 24
    for station in ("line1-st1", "line1-st2"):
        (only,) = json.loads(cli("yield", "--db", line["url"], "--station", station, "--json"))
        fpy, final = _independent_yield(rows, station)
        assert only["first_pass_yield"] == pytest.approx(fpy) == groups[station]["first_pass_yield"]
        assert only["final_yield"] == pytest.approx(final) == groups[station]["final_yield"]
    lot = {g["group"]: g for g in json.loads(cli("yield", "--db", line["url"], "--by", "batch", "--json"))}
    assert lot["LOT-1"]["first_units"] == 10 + 4 and lot["LOT-2"]["first_units"] == 10  # the late ones: LOT-1
    table = cli("yield", "--db", line["url"])
    assert "first-pass" in table and f"{100 * (24 - 7) / 24:.1f} %" in table and f"{100 * 22 / 24:.1f} %" in table


def test_cpk_matches_numpy_on_the_export_and_refuses_mixed_limits(line: dict[str, Any]) -> None:
    rows = [r for r in _export(line, "--limits-version", "2026.1") if r["name"] == TIP]
    x = np.array([float(r["value"]) for r in rows])
    high = {float(r["high"]) for r in rows}
    assert high == {0.5} and {r["low"] for r in rows} == {""}
    mean, s = x.mean(), x.std(ddof=1)
    cpk = (0.5 - mean) / (3 * s)
    half = Z95 * math.sqrt(1 / (9 * x.size) + cpk ** 2 / (2 * (x.size - 1)))
    (result,) = json.loads(cli("cpk", TIP, "--db", line["url"], "--limits-version", "2026.1", "--json"))
    assert result["n"] == x.size == 28 and result["unit"] == "mm" and result["cp"] is None
    assert result["cpk"] == pytest.approx(cpk) and result["sigma"] == pytest.approx(s)
    assert (result["cpk_low"], result["cpk_high"]) == pytest.approx((cpk - half, cpk + half))
    # the first attempts only, and grouped by revision
    firsts = [r for r in rows if r["first_attempt"] == "true"]
    (first,) = json.loads(cli("cpk", TIP, "--db", line["url"], "--limits-version", "2026.1", "--attempts", "first",
                              "--json"))
    assert first["n"] == len(firsts) == 21
    revisions = json.loads(cli("cpk", TIP, "--db", line["url"], "--limits-version", "2026.1", "--by", "revision",
                               "--json"))
    assert [g["group"] for g in revisions] == ["B", "C"] and sum(g["n"] for g in revisions) == 28
    two_sided = json.loads(cli("cpk", "imu.gyro_bias_x", "--db", line["url"], "--json"))[0]
    g = np.array([float(r["value"]) for r in _export(line) if r["name"] == "imu.gyro_bias_x"])
    assert two_sided["cp"] == pytest.approx(20 / (6 * g.std(ddof=1)))
    assert two_sided["cpk"] == pytest.approx(min(10 - g.mean(), g.mean() + 10) / (3 * g.std(ddof=1)))
    mixed = CliRunner().invoke(app, ["results", "cpk", TIP, "--db", line["url"]])
    assert mixed.exit_code != 0 and "2 sets of limits" in str(mixed.exception)
    assert "--limits-version" in str(mixed.exception)


def test_the_individuals_chart_and_the_parquet_export(line: dict[str, Any]) -> None:
    png = line["folder"] / "charts" / "tip.png"
    out = cli("chart", TIP, "--db", line["url"], "--limits-version", "2026.1", "--png", str(png))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    rows = sorted((r for r in _export(line, "--limits-version", "2026.1") if r["name"] == TIP),
                  key=lambda r: (r["created"], r["run_id"]))
    x = np.array([float(r["value"]) for r in rows])
    sigma = np.abs(np.diff(x)).mean() / 1.128
    assert f"mean {x.mean():.4g}, UCL {x.mean() + 3 * sigma:.4g}, LCL {x.mean() - 3 * sigma:.4g}" in out
    parquet = line["folder"] / "all.parquet"
    cli("export", "--db", line["url"], "--parquet", str(parquet))
    table = pq.read_table(parquet)
    csv_rows = _export(line)
    assert table.num_rows == len(csv_rows)
    assert str(table.schema.field("created").type) == "timestamp[us, tz=UTC]"
    values = [v for v in table.column("value").to_pylist() if v is not None]
    assert values == [float(r["value"]) for r in csv_rows if r["value"]]


def test_each_command_explains_itself() -> None:
    expected = {"yield": "first attempt", "cpk": "Bissell", "chart": "MRbar", "export": "CSV", "sync": "pending",
                "upgrade": "migrations"}
    def text(*arguments: str) -> str:  # the help without the boxes' lines and the wrapping
        return " ".join(re.sub("[│╭╮╰╯─]", " ", cli(*arguments)).split())

    listing = text("--help")
    for command, phrase in expected.items():
        assert command in listing
        assert phrase in text(command, "--help")
