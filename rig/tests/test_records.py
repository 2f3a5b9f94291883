"""The production run's records: measurement outcomes, the signed calibration file and its refusals, the atomic
record, the results database and the report (the raw streams: test_raw_streams.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from tiptrack.errors import InputError
from tiptrack.records.calibration_file import build_document, load_calibration, write_calibration
from tiptrack.records.measurements import judge, measurement_from_dict
from tiptrack.records.record import PhaseEntry, RunRecord, close_stale, load_record
from tiptrack.records.report import render_report
from tiptrack.records.results_db import runs_of, store_run

SERIAL = "TT-000007"


# ------------------------------------------------------------------------------------------ measurements
@pytest.mark.parametrize(("value", "low", "high", "marginal", "expected"), [
    (0.5, None, 1.0, 0.1, "PASS"),
    (0.95, None, 1.0, 0.1, "MARGINAL"),
    (1.01, None, 1.0, 0.1, "FAIL"),
    (-2.0, -1.0, 1.0, None, "FAIL"),
    (-0.95, -1.0, 1.0, 0.1, "MARGINAL"),
    (float("nan"), None, 1.0, None, "FAIL"),
    (None, 0.0, 1.0, None, "FAIL"),
    (3.0, None, None, None, "INFO"),
    (True, None, None, None, "PASS"),
    (False, None, None, None, "FAIL"),
])
def test_measurement_outcome(value, low, high, marginal, expected) -> None:
    assert judge(value, low, high, marginal) == expected


def test_a_measurement_without_a_name_or_with_a_bad_limit_is_refused() -> None:
    with pytest.raises(InputError, match="name"):
        measurement_from_dict({"value": 1.0}, "p")
    with pytest.raises(InputError, match="high"):
        measurement_from_dict({"name": "x", "value": 1.0, "high": "lots"}, "p")
    m = measurement_from_dict({"name": "x", "value": np.float32(2.0), "unit": "mm", "high": 1.0}, "p")
    assert m.outcome == "FAIL" and m.value == 2.0 and m.phase == "p"


# ---------------------------------------------------------------------------------------- calibration file
def _imu_section(seed: int = 7) -> dict:
    from tiptrack import _core
    from tiptrack.imu_specs import load_spec

    return {"spec": "3dm-gx1", **_core.ImuParameters.draw(load_spec("3dm-gx1"), seed).to_dict()}


def _document(**sections) -> dict:
    return build_document(tool_serial=SERIAL, created="2026-12-13T10:00:00Z", software={"version": "0.1.0"},
                          station="emulated", operator="bob", sections=sections,
                          provenance={k: "test" for k in sections})


def test_calibration_file_round_trips_and_is_signed(tmp_path: Path) -> None:
    document = _document(imu=_imu_section(), tip={"offset_b_m": [0.001, -0.002, 0.1503]},
                         thermal={"reference_temperature_c": 25.0, "order": 2}, camera_rig={"preset": "thesis"})
    path = tmp_path / "calibration.yaml"
    write_calibration(path, document)
    loaded = load_calibration(path)
    assert loaded.document == document and loaded.tool_serial == SERIAL
    assert np.allclose(loaded.tip_offset_m, [0.001, -0.002, 0.1503], rtol=0, atol=0)
    assert len(document["checksum"]["value"]) == 64


def test_calibration_loads_back_into_the_core(tmp_path: Path) -> None:
    from tiptrack import _core

    if not hasattr(_core.ImuParameters, "from_dict"):
        pytest.skip("this build of tiptrack._core has no ImuParameters.from_dict (bindings/imu.cpp)")
    section = _imu_section(11)
    path = tmp_path / "calibration.yaml"
    write_calibration(path, _document(imu=section))
    loaded = load_calibration(path)
    parameters = loaded.imu_parameters()
    again = parameters.to_dict()
    for triad in ("gyro", "accel"):
        for key, value in section[triad].items():
            assert np.array_equal(np.asarray(again[triad][key]), np.asarray(value)), (triad, key)
    assert np.array_equal(again["g_sensitivity"], section["g_sensitivity"])
    model = loaded.imu_error_model()
    assert np.array_equal(model.parameters.to_dict()["gyro"]["scale_factor"], section["gyro"]["scale_factor"])


def test_an_edited_calibration_file_is_refused_naming_file_and_checksum(tmp_path: Path) -> None:
    path = tmp_path / "calibration.yaml"
    write_calibration(path, _document(tip={"offset_b_m": [0.0, 0.0, 0.15]}))
    path.write_text(path.read_text().replace("0.15", "0.1501"))
    with pytest.raises(InputError) as error:
        load_calibration(path)
    assert str(path) in str(error.value) and "checksum" in str(error.value)


@pytest.mark.parametrize(("edit", "field"), [
    (lambda d: d["imu"]["gyro"].pop("scale_factor"), "imu.gyro"),
    (lambda d: d["imu"]["accel"].__setitem__("turn_on_bias", [1.0, 2.0]), "imu.accel.turn_on_bias"),
    (lambda d: d.__setitem__("version", 2), "version"),
    (lambda d: d.__setitem__("tool_serial", "SN-1"), "tool_serial"),
    (lambda d: d["tip"].__setitem__("offset_b_m", "here"), "tip.offset_b_m"),
])
def test_a_calibration_file_outside_its_schema_is_refused_naming_the_field(tmp_path: Path, edit, field) -> None:
    document = _document(imu=_imu_section(), tip={"offset_b_m": [0.0, 0.0, 0.15]})
    edit(document)
    path = tmp_path / "calibration.yaml"
    path.write_text(yaml.safe_dump(document))
    with pytest.raises(InputError) as error:
        load_calibration(path)
    assert str(path) in str(error.value) and f"field {field}" in str(error.value)


# ------------------------------------------------------------------------------------ record and database
def _record() -> RunRecord:
    return RunRecord(tool_serial=SERIAL, operator="bob", station={"name": "emulated"},
                     software={"version": "0.1.0", "git_commit": None}, selection=["a", "b"],
                     phases=[PhaseEntry("a", "PASS", "t0", "t1"), PhaseEntry("b", "RUNNING", "t1"),
                             PhaseEntry("c", "SKIPPED")],
                     timestamps={"created": "2026-12-13T10:00:00Z", "started": "2026-12-13T10:00:00Z"},
                     measurements=[{"phase": "a", "name": "m", "value": 1.0, "unit": "mm", "low": None,
                                    "high": 2.0, "marginal": None, "outcome": "PASS"}])


def test_record_saves_atomically_and_a_stale_running_record_closes_as_aborted(tmp_path: Path) -> None:
    record = _record()
    path = tmp_path / "record.json"
    record.save(path)
    assert [p.name for p in tmp_path.iterdir()] == ["record.json"]  # no temporary left behind
    loaded = load_record(path)
    assert loaded.phase("b").outcome == "RUNNING" and loaded.outcome == "RUNNING"
    assert close_stale(loaded, "killed")
    assert loaded.outcome == "ABORTED" and loaded.phase("b").outcome == "ABORTED" and loaded.phase("a").outcome == "PASS"
    assert not close_stale(loaded, "again")


def test_results_database_keeps_one_row_per_run(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'results.sqlite'}"
    record = _record().to_json()
    record["outcome"] = "ABORTED"
    store_run(url, record, "r.json")
    record["outcome"] = "PASS"
    record["attempts"] = [{}, {}]
    store_run(url, record, "r.json")  # the resumed run updates its row
    rows = runs_of(url, SERIAL)
    assert len(rows) == 1 and rows[0]["outcome"] == "PASS" and rows[0]["attempts"] == 2 and rows[0]["measurements"] == 1


# ------------------------------------------------------------------------------------------------ report
def test_report_draws_every_plot_it_has_data_for_and_says_so_for_the_rest() -> None:
    rng = np.random.default_rng(1)
    t = np.linspace(0, 60, 600)
    temperature = np.linspace(-20, 60, 9)
    report = {
        "allan": {"tau_s": [0.01, 0.1, 1, 10], "gyro_adev": rng.random((4, 3)) * 1e-3,
                  "accel_adev": rng.random((4, 3)) * 1e-3},
        "thermal_soak": {"temperature_c": temperature, "gyro_bias": rng.random((9, 3)) * 1e-3,
                         "accel_bias": rng.random((9, 3)) * 1e-3, "gyro_scale": rng.random((9, 3)) * 1e-4,
                         "accel_scale": rng.random((9, 3)) * 1e-4},
        "calibration_residuals": {"accel [mg]": rng.normal(size=50), "gyro [deg/s]": rng.normal(size=50)},
        "trajectory/planar 20 fps": {"t_s": t, "tip_m": rng.random((600, 3)) * 0.01,
                                     "truth_m": rng.random((600, 3)) * 0.01},
        "error/planar 20 fps": {"t_s": t, "tip_error_m": np.abs(rng.normal(size=600)) * 3e-4,
                                "attitude_error_deg": np.abs(rng.normal(size=600)) * 0.2, "alarm": [[30.0, 31.5]],
                                "scored_s": [2.0, 57.0], "coast_from_s": 57.0},  # normal running, then the coast
        "error/broken": {"t_s": t, "tip_error_m": "not numbers"},
    }
    record = _record().to_json()
    page = render_report(record, {"a": {"report": report}})
    assert page.count("data:image/png;base64,") == 6  # allan, soak, residuals, trajectory, error, histogram
    assert "No data" in page and "ramp" in page  # the ramp did not run: its plot says so
    assert "Plot failed" in page  # bad data is reported in place, never a crash
    assert "<script" not in page


def test_the_report_opens_with_the_verdict_and_the_judged_figures_worst_first() -> None:
    """The first screen: the verdict, then every judged measurement against its limit, failed and marginal ones
    first, then by the share of the limit used with U; measurements without a limit only in the folded table."""
    from tiptrack.records.report import key_figures, limit_use

    def m(name: str, value: object, outcome: str, low: float | None = None, high: float | None = None,
          u: float | None = None) -> dict[str, object]:
        return {"phase": "p", "name": name, "value": value, "unit": "mm", "low": low, "high": high,
                "marginal": None, "outcome": outcome, "uncertainty": u}

    rows = [m("info only", 3.0, "INFO"), m("tip rms", 0.4, "PASS", high=1.0, u=0.1),
            m("poses", 18, "PASS", low=12), m("scale", -500.0, "PASS", low=-1000.0, high=1000.0),
            m("near", 0.9, "MARGINAL", high=1.0), m("broken", 1.2, "FAIL", high=1.0), m("coast ok", True, "PASS")]
    assert limit_use(rows[1]) == pytest.approx((0.5, 0.5))  # (0.4 + 0.1) / 1.0 used, 1.0 - 0.4 - 0.1 left
    assert limit_use(rows[2]) == pytest.approx((12 / 18, 6.0))
    assert limit_use(rows[3]) == pytest.approx((0.5, 500.0))  # from the middle of the band
    assert limit_use(rows[6]) == (None, None)
    order = [r["name"] for r in key_figures(rows)]
    assert order == ["broken", "near", "poses", "tip rms", "scale", "coast ok"]
    record = _record().to_json()
    record["measurements"] = rows
    page = render_report(record, {})
    verdict, figures, full = (page.index('class="verdict"'), page.index("Key figures against their limits"),
                              page.index("<h2>All measurements</h2><details>"))
    assert verdict < figures < page.index("<h2>Phases</h2>") < full < page.index("Appendix: configuration")
    assert page.index("broken") < page.index("near") < page.index("tip rms", figures)
    assert "info only" not in page[figures:full] and "info only" in page[full:]
    assert "@media print" in page and "details-content" in page  # printing unfolds the folded sections


def test_the_decision_rule_passes_fails_or_is_inconclusive_by_the_expanded_uncertainty() -> None:
    """ISO 14253-1 with a high limit of 1.0 and U = 0.1: 0.85 conforms (0.95 <= 1), 1.15 does not (1.05 > 1), and
    0.95 and 1.05 cannot be told; an unknown value or uncertainty fails; without U the plain limits apply."""
    from tiptrack.records.measurements import judge, measurement_from_dict

    assert judge(0.85, None, 1.0, None, 0.1) == "PASS"
    assert judge(1.15, None, 1.0, None, 0.1) == "FAIL"
    assert judge(0.95, None, 1.0, None, 0.1) == "INCONCLUSIVE"
    assert judge(1.05, None, 1.0, None, 0.1) == "INCONCLUSIVE"
    assert judge(0.5, 0.4, None, None, 0.2) == "INCONCLUSIVE" and judge(0.1, 0.4, None, None, 0.2) == "FAIL"
    assert judge(float("nan"), None, 1.0, None, 0.1) == "FAIL" and judge(0.5, None, 1.0, None, float("nan")) == "FAIL"
    assert judge(0.95, None, 1.0, None, None) == "PASS"
    m = measurement_from_dict({"name": "tip_rms", "value": 0.97, "high": 1.0, "uncertainty": 0.05}, "trial")
    assert m.outcome == "INCONCLUSIVE" and m.uncertainty == 0.05 and m.to_json()["uncertainty"] == 0.05
