"""A batch's IMU calibration: the table moves once for two units on the emulated fixture, and each unit's
calibration, fitted from its own stream, recovers its own truth (the emulator's drawn parameters), not the other's.

A short plan (the three mountings, four tilts once, spins at 90 and 180 deg/s once, one hold-out of each; about
450 s of table time, 20-30 s of wall time here). Tolerances scale the full plan's measured sigmas
(docs/procedures-imu.md: 28 ppm accel and 16.5 ppm gyro scale factor, from 72 statics and 4 cycles x 3 rates per
mounting) by the square root of how much less data the short plan has (4 statics: x4.2; 1 cycle x 2 rates:
x2.5), and take four of those sigmas; both units sit 0.12 m off the table's axis, so their accelerometers are fitted
from the statics only (the spins carry w^2 r of centripetal force). The units' drawn errors differ by thousands of
ppm: a calibration from the other unit's stream (or the lead's) is far outside.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from tiptrack.procedures.imu_calibration import ImuCalibrationConfig
from tiptrack.procedures.imu_calibration_model import ImuCalibration
from tiptrack.procedures.imu_calibration_sequence import SequenceConfig
from tiptrack.records.calibration_file import load_calibration
from tiptrack.run.batch import BatchSettings, run_batch
from tiptrack.run.registry import default_registry
from tiptrack.station.factory import open_station
from tiptrack_testing.imu_calibration_truth import TruthRecorder, compare

pytestmark = pytest.mark.module_cost(25)

SHORT = SequenceConfig(static_tilts_deg=(-90.0, 15.0, -60.0, 45.0), static_repeats=1,
                       holdout_tilts_deg=(-52.5,), spin_rates_dps=(90.0, 180.0), holdout_rates_dps=(135.0,),
                       spin_cycles=1)
TOLERANCE = {"accel_scale_ppm": 4 * 28.0 * 4.2, "gyro_scale_ppm": 4 * 16.5 * 2.5,
             "accel_misalignment_deg": 0.05, "gyro_misalignment_deg": 0.03}


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    registry = [replace(p, make_config=lambda c: ImuCalibrationConfig(
        sequence=SHORT, raw_sink=c.raw_sink, limits=c.limits.phase("imu_calibration")))
        if p.name == "imu_calibration" else p for p in default_registry()]
    seen: dict[str, Any] = {}

    def on_open(station: Any) -> None:
        seen["units"] = dict(station.emulator.bench.slot_imus)  # truth: tests only
        seen["truth"] = {slot: TruthRecorder(unit) for slot, unit in seen["units"].items()}

    path = tmp_path_factory.mktemp("batch") / "lot.yaml"
    path.write_text("batch: LOT-CAL\nunits:\n  - {serial: TT-000401, slot: '1'}\n  - {serial: TT-000403, slot: '3'}\n")
    outcome = run_batch(BatchSettings(batch=str(path), out=path.parent / "runs", seed=11,
                                      phases=("self_check", "imu_calibration")), registry, open_station,
                        on_open=on_open)
    averages = {slot: recorder.stop() for slot, recorder in seen["truth"].items()}
    return {"outcome": outcome, "units": seen["units"], "averages": averages}


def test_each_units_calibration_recovers_its_own_truth_not_the_others(calibrated: dict[str, Any]) -> None:
    units = calibrated["outcome"].document["units"]
    assert [(u["slot"], u["phases"]["imu_calibration"]) for u in units] == [("1", "PASS"), ("3", "PASS")]
    for unit in units:
        estimate = ImuCalibration.from_dict(load_calibration(Path(unit["calibration"])).sections()["imu"])
        for slot, physics in calibrated["units"].items():
            errors = compare(estimate, physics, calibrated["averages"][slot]).worst()
            if slot == unit["slot"]:
                assert all(errors[k] <= TOLERANCE[k] for k in TOLERANCE), (unit["serial"], errors)
            else:
                assert errors["accel_scale_ppm"] > 10 * TOLERANCE["accel_scale_ppm"] or \
                    errors["gyro_scale_ppm"] > 10 * TOLERANCE["gyro_scale_ppm"], (unit["serial"], slot, errors)


def test_the_table_moved_once_for_the_batch(calibrated: dict[str, Any]) -> None:
    """Station time: the calibration's table time once, each unit's share half of it."""
    document = calibrated["outcome"].document
    shared = document["station_time_s"]["shared"]
    assert 400.0 < shared < 700.0
    assert [u["station_time_s"] for u in document["units"]] == pytest.approx([shared / 2, shared / 2])
