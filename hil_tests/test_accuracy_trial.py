"""The end-to-end accuracy trial on the station (rig/tiptrack/procedures/accuracy_trial.py): the tool on the stage, IMU
through the MIP driver, cameras at 20 and 5 fps, ESKF against the stage truth; the coast test; and the
deliberately corrupted calibration (issue 6, acceptance 4). The full 2 paths x 2 rates x 60 s trial is slow."""

from __future__ import annotations

import numpy as np
import pytest

from tiptrack.procedures.accuracy_trial import AccuracyTrialConfig, run_accuracy_trial
from tiptrack.procedures.imu_calibration_model import ImuCalibration
from tiptrack.station import load_station, open_station

pytestmark = pytest.mark.timeout(900)
SEED = 3


def _trial(duration_s: float, paths: tuple[str, ...], rates: tuple[float, ...], corrupt: str | None = None):
    with open_station(load_station("emulated"), seed=SEED, speed=None) as st:
        tool = st.emulator.tool  # the emulated tool's truth: its lever arm, for a trial of a perfect calibration
        d = ImuCalibration.from_core(st.emulator.bench.imu.parameters).to_dict()  # the unit's true model
        if corrupt is not None:  # a 1 % scale error written into the calibration
            d[corrupt]["scale_factor"] = (np.asarray(d[corrupt]["scale_factor"]) + 0.01).tolist()
        config = AccuracyTrialConfig(paths=paths, camera_rates_fps=rates, duration_s=duration_s,
                                     imu_calibration=ImuCalibration.from_dict(d),
                                     tip_offset_b=tuple(tool.geometry.r_b))
        return run_accuracy_trial(st, config, lambda fraction, message: None)


def _assert_passes(result) -> None:  # noqa: ANN001
    for run in result.runs:
        assert run.tip_rms_m <= 1e-3, run.label
        assert run.attitude_rms_deg <= 1.0, run.label
        assert run.coast_ok, (run.label, run.alarm_s, run.error_1mm_s)
        # neither lost nor wildly over-confident (3 dof; a short 5 fps run has ~40 fixes, so the band is wide)
        assert 1.0 < run.mean_nis < 6.0, (run.label, run.mean_nis)
        assert run.calibration_consistent(result.config), run.gravity_error_mg
    assert result.gyro_consistent, result.gyro_scale_pooled()
    assert result.passed
    names = {r["name"] for r in result.to_record()}
    assert {f"trial.{r.label}.tip_rms" for r in result.runs} <= names
    report = result.to_report()
    assert {f"error/{r.label}" for r in result.runs} <= set(report)


def test_short_planar_trial_passes_at_both_camera_rates() -> None:
    _assert_passes(_trial(8.0, ("planar",), (20.0, 5.0)))


def test_a_one_percent_accelerometer_scale_error_in_the_calibration_fails_the_trial() -> None:
    result = _trial(8.0, ("planar",), (20.0,), corrupt="accel")
    run = result.runs[0]
    assert not result.passed
    # whatever the filter did, the static gravity check fails: 1 % of g is 10 mg, the limit 3 mg
    assert abs(run.gravity_error_mg) > result.config.gravity_limit_mg
    record = {r["name"]: r for r in result.to_record()}
    gravity = record[f"trial.{run.label}.static_gravity_error"]
    assert not gravity["low"] <= gravity["value"] <= gravity["high"]


@pytest.mark.slow
def test_full_trial_two_paths_both_rates_sixty_seconds() -> None:
    _assert_passes(_trial(60.0, ("planar", "3d"), (20.0, 5.0)))


@pytest.mark.slow
def test_a_one_percent_gyro_scale_error_fails_the_full_trial() -> None:
    """The gyros' 1 % is invisible in the tracking errors (the shaft fixes correct the attitude), but the
    angles the gyros sweep disagree with the cameras' by 1 %: the pooled check fails the trial."""
    result = _trial(60.0, ("planar", "3d"), (20.0, 5.0), corrupt="gyro")
    value, sigma = result.gyro_scale_pooled()
    assert not result.passed and not result.gyro_consistent, (value, sigma)
