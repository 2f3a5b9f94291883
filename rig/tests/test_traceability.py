"""Traceability: every record names the tool's part number, revision, batch and slot, the station's and fixture's
ids, the operator, the software, the limits file's version and each instrument's calibration certificate; a
station whose instrument is out of calibration (or has no certificate) refuses the run before anything moves."""

from __future__ import annotations

import dataclasses
import datetime as dt
import json
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest
import yaml

from tiptrack.errors import InputError, TipTrackError
from tiptrack.limits import load_limits
from tiptrack.run.phases import Phase
from tiptrack.run.runner import RunSettings, run_production
from tiptrack.run.traceability import Product, check_calibration, traceability
from tiptrack.station.config import STATIONS_DIR, load_station
from tiptrack_testing.stand_in_station import stand_in_opener

SERIAL = "TT-000271"
TODAY = dt.date(2026, 12, 23)


def station_file(path: Path, edit: Any = None) -> Path:
    """The built-in emulated station's file, edited."""
    document = yaml.safe_load((STATIONS_DIR / "emulated.yaml").read_text())
    if edit is not None:
        edit(document)
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def lapse_stage(document: dict[str, Any]) -> None:
    document["calibration"]["stage"] = {"certificate": "CAL-STAGE-0042", "due": dt.date(2026, 1, 31)}


# ------------------------------------------------------------------------------------------ calibration due
def test_a_lapsed_certificate_is_refused_naming_the_instrument_its_certificate_and_the_date(tmp_path: Path) -> None:
    config = load_station(station_file(tmp_path / "station.yaml", lapse_stage))
    with pytest.raises(InputError) as refused:
        check_calibration(config, TODAY)
    message = str(refused.value)
    assert message.startswith(f"{config.source}: calibration.stage.due: the reference stage's calibration "
                              "(certificate CAL-STAGE-0042) was due on 2026-01-31"), message
    assert "(got '2026-01-31')" in message


def test_a_certificate_is_valid_through_its_due_date_and_each_instrument_needs_one(tmp_path: Path) -> None:
    def due_today(document: dict[str, Any]) -> None:
        document["calibration"]["chamber"]["due"] = TODAY

    due = check_calibration(load_station(station_file(tmp_path / "today.yaml", due_today)), TODAY)
    assert due["chamber"] == {"certificate": "EMU-CAL-CHAMBER", "due": "2026-12-23"}
    assert list(due) == ["stage", "turntable", "chamber", "cameras"]

    def no_table_certificate(document: dict[str, Any]) -> None:
        del document["calibration"]["turntable"]

    with pytest.raises(InputError, match=r"calibration.turntable: the rate table has no calibration certificate"):
        check_calibration(load_station(station_file(tmp_path / "none.yaml", no_table_certificate)), TODAY)

    def no_table(document: dict[str, Any]) -> None:
        del document["calibration"]["turntable"], document["turntable"]

    assert "turntable" not in check_calibration(load_station(station_file(tmp_path / "no.yaml", no_table)), TODAY)


def test_the_part_number_comes_from_the_options_or_the_station_file(tmp_path: Path) -> None:
    limits = load_limits()
    software = {"version": "0.1.0", "git_commit": "abc"}
    config = load_station("emulated")
    trace = traceability(config, Product(batch=" B-12 "), operator="dora", software=software, limits=limits,
                         today=TODAY)
    assert (trace.part_number, trace.revision, trace.batch, trace.slot) == ("TT-100", "A", "B-12", "")
    assert (trace.station_id, trace.fixture_id) == ("EMU-STATION-1", "EMU-FIXTURE-1")
    given = traceability(config, Product("TT-200", "C", slot="3"), operator="dora", software=software,
                         limits=limits, today=TODAY)
    assert (given.part_number, given.revision, given.slot) == ("TT-200", "C", "3")

    bare = load_station(station_file(tmp_path / "bare.yaml", lambda d: d.pop("product")))
    with pytest.raises(InputError, match=r"--part-number: the run needs the tool's part number"):
        traceability(bare, Product(), operator="dora", software=software, limits=limits, today=TODAY)
    with pytest.raises(InputError, match=r"--revision"):
        traceability(bare, Product("TT-200", " "), operator="dora", software=software, limits=limits, today=TODAY)


# ---------------------------------------------------------------------------------------------- the record
def _phase(fail: bool = False) -> Phase:
    def run(station: Any, config: Any, progress: Any) -> Any:
        if fail:
            raise TipTrackError("the stand-in phase broke")
        return SimpleNamespace(to_record=lambda: [{"name": "a check", "value": True}])

    return Phase("self_check", "a stand-in phase", entry=run)


def _run(tmp_path: Path, fail: bool = False, **settings: Any) -> dict[str, Any]:
    base = {"tool_serial": SERIAL, "out": tmp_path / "out", "operator_name": "erin"}
    outcome = run_production(RunSettings(**{**base, **settings}), [_phase(fail)], stand_in_opener())
    return json.loads((outcome.folder / "record.json").read_text())


def test_every_record_carries_the_traceability_fields(tmp_path: Path) -> None:
    record = _run(tmp_path, product=Product("TT-200", "B", "LOT-7", "2"))
    assert record["outcome"] == "PASS", record["reason"]
    trace = record["traceability"]
    limits = load_limits()
    assert {k: v for k, v in trace.items() if k not in ("software_version", "git_commit", "calibration_due")} == {
        "part_number": "TT-200", "revision": "B", "batch": "LOT-7", "slot": "2", "station_id": "EMU-STATION-1",
        "fixture_id": "EMU-FIXTURE-1", "operator": "erin", "limits_version": limits.version}
    assert trace["software_version"] == record["software"]["version"]
    assert trace["git_commit"] == record["software"]["git_commit"]
    assert trace["calibration_due"]["stage"] == {"certificate": "EMU-CAL-STAGE", "due": "2099-12-31"}
    assert record["limits"] == limits.provenance()
    # the tool and the station as the results database reads them
    assert record["unit"] == {"serial": SERIAL, "part_number": "TT-200", "revision": "B", "batch": "LOT-7", "slot": "2"}
    assert record["station"]["id"] == "EMU-STATION-1"


def test_a_resumed_run_keeps_its_part_and_its_limits_file(tmp_path: Path) -> None:
    first = _run(tmp_path, product=Product(batch="LOT-1"), fail=True)
    assert first["outcome"] == "ERROR"
    with pytest.raises(InputError, match=r"--batch: the run was started with --batch 'LOT-1'"):
        _run(tmp_path, resume=True, product=Product(batch="LOT-2"))
    other = tmp_path / "limits.yaml"
    shipped = load_limits()
    version = shipped.version  # the shipped file's, whatever it is now
    text = shipped.path.read_text()
    assert f'version: "{version}"' in text
    other.write_text(text.replace(f'version: "{version}"', f'version: "{version}-other"', 1))
    with pytest.raises(InputError, match=rf"--limits: the run was judged by the limits file .*\(version "
                                         rf"{re.escape(version)}, sha256"):
        _run(tmp_path, resume=True, limits=other)
    resumed = _run(tmp_path, resume=True)
    assert resumed["outcome"] == "PASS" and resumed["traceability"]["batch"] == "LOT-1"


# ------------------------------------------------------------------------------------------ the command line
def test_tiptrack_run_on_a_station_out_of_calibration_is_refused_before_anything_moves(tmp_path: Path) -> None:
    station = station_file(tmp_path / "lapsed.yaml", lapse_stage)
    out = tmp_path / "runs"
    result = subprocess.run([sys.executable, "-m", "tiptrack.cli", "run", "--tool-serial", SERIAL, "--out", str(out),
                             "--station", str(station), "--phases", "self_check"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert "reference stage" in result.stderr and "CAL-STAGE-0042" in result.stderr, result.stderr
    assert "2026-01-31" in result.stderr and str(station.resolve()) in result.stderr
    assert "Traceback" not in result.stderr
    assert not out.exists()  # no run folder, no database: nothing ran


def test_an_emulated_station_s_certificates_are_far_in_the_future() -> None:
    config = load_station("emulated")
    assert config.instruments() == ("stage", "turntable", "chamber", "cameras")
    for instrument in config.instruments():
        assert getattr(config.calibration, instrument).due >= dt.date(2090, 1, 1), instrument
    dataclasses.asdict(traceability(config, Product(), operator="x", software={}, limits=load_limits(),
                                    today=dt.date(2089, 12, 31)))
