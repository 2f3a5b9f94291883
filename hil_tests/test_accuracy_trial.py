"""The accuracy trial and its reference on the emulated station: the registration phase, then trial runs (the tool
in the stage's wrist, IMU through its driver, cameras at 20 and 5 fps, the ESKF) scored against the stage's
encoders, as on a bench. Here only, the emulator's truth checks the reference itself: its own tip error, the time
offset it recovers, whether its uncertainty covers the difference it makes; and the static-accuracy phase's RMS
against the truth's. Deliberately wrong calibrations fail through the reference.

One station (seed 4) is registered once for the module; the IMU calibration is the unit's true model and the
lever arm its true one unless a test corrupts them, so that the trial's own errors are the tracker's. Twenty
seeds of the reference's checks are a benchmark (tools/bench/bench_reference.py).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pytest

from tiptrack.procedures.accuracy_trial import AccuracyTrialConfig, AccuracyTrialResult, run_accuracy_trial
from tiptrack.procedures.imu_calibration_model import ImuCalibration
from tiptrack.procedures.registration import RegistrationConfig, RegistrationResult, run_registration
from tiptrack.procedures.static_accuracy import StaticAccuracyConfig, run_static_accuracy
from tiptrack.station import load_station, open_station
from tiptrack_testing.reference_truth import ReferenceCheck, StaticCheck

pytestmark = [pytest.mark.timeout(1800), pytest.mark.module_cost(300)]
SEED = 4


@dataclass
class Registered:
    station: Any
    calibration: ImuCalibration
    registration: RegistrationResult

    def config(self, **changes: Any) -> AccuracyTrialConfig:
        base = AccuracyTrialConfig(paths=("planar",), camera_rates_fps=(20.0,), duration_s=10.0,
                                   imu_calibration=self.calibration,
                                   tip_offset_b=tuple(np.asarray(self.station.emulator.tool.geometry.r_b)),
                                   registration=self.registration.fit.registration)
        return replace(base, **changes)

    def trial(self, config: AccuracyTrialConfig) -> AccuracyTrialResult:
        return run_accuracy_trial(self.station, config, lambda fraction, message: None)


@pytest.fixture(scope="module")
def registered() -> Iterator[Registered]:
    with open_station("emulated", seed=SEED) as st:
        calibration = ImuCalibration.from_core(st.emulator.bench.imu.parameters)  # the unit's true model
        registration = run_registration(st, RegistrationConfig(imu_calibration=calibration), lambda f, m: None)
        yield Registered(st, calibration, registration)


def _record(result: Any) -> dict[str, dict[str, Any]]:
    return {m["name"]: m for m in result.to_record()}


def test_the_registration_passes_its_limits_and_finds_the_drawn_placement(registered: Registered) -> None:
    """The emulated stage sits where the station file says only within the file's uncertainty (0.5 mm, 0.05 deg):
    the registration moves the nominal placement onto the true one, to within 3 of its own sigmas at the
    workspace's centre."""
    record = _record(registered.registration)
    over = [name for name, m in record.items() if m.get("high") is not None and m["value"] > m["high"]]
    assert not over, {name: record[name] for name in over}
    truth = registered.station.truth()["stage"]["placement"]
    fit = registered.registration.fit.registration
    centre_stage = np.array([0.15, 0.15, 0.15])
    true_centre = np.asarray(truth["origin_n"]) + np.asarray(truth["r_nav_stage"]) @ centre_stage
    fitted_centre = fit.origin_n + fit.r_nav_stage @ centre_stage
    nominal = registered.station.stage_placement().to_nav(centre_stage[None])[0]
    assert np.linalg.norm(nominal - true_centre) > 0.2e-3  # the placement was drawn away from the nominal
    assert np.linalg.norm(fitted_centre - true_centre) <= 3 * registered.registration.centre_tip_sigma_m + 20e-6


@pytest.fixture(scope="module")
def good_runs(registered: Registered) -> tuple[AccuracyTrialResult, list[ReferenceCheck], float]:
    """A 20 s planar trial of the good tool at 20 and 5 fps, and its reference checked against the truth (read
    at once, while the stage still holds the history of both runs)."""
    result = registered.trial(registered.config(camera_rates_fps=(20.0, 5.0), duration_s=20.0))
    checks = [ReferenceCheck.of(registered.station, run) for run in result.runs]
    latency = float(registered.station.truth()["stage"].get("encoder_latency_s", 0.0))
    return result, checks, latency


def test_the_reference_is_within_50_um_of_the_truth_and_its_uncertainty_covers_the_difference_it_makes(
        good_runs: tuple[AccuracyTrialResult, list[ReferenceCheck], float]) -> None:
    result, checks, latency = good_runs
    for run, check in zip(result.runs, checks):
        print(f"{run.label}: reference vs truth {check.reference_tip_rms_m * 1e3:.4f} mm / "
              f"{check.reference_attitude_rms_deg:.4f} deg; tip RMS {check.tip_rms_against_reference_m * 1e3:.4f} mm "
              f"against the reference, {check.tip_rms_against_truth_m * 1e3:.4f} mm against the truth, U "
              f"{check.expanded_uncertainty_m * 1e3:.4f} mm; time offset {run.time_offset_s * 1e3:.4f} +- "
              f"{run.time_offset_sigma_s * 1e3:.4f} ms (truth {latency * 1e3:.4f} ms)")
        assert check.reference_tip_rms_m <= 0.05e-3
        assert abs(run.time_offset_s - latency) <= 0.2e-3
        assert check.covered


def test_the_stage_streams_every_sync_of_the_trial_and_the_record_counts_what_was_late_or_lost(
        good_runs: tuple[AccuracyTrialResult, list[ReferenceCheck], float]) -> None:
    result, _, _ = good_runs
    record = _record(result)
    rate_hz = 1e3 / load_station("emulated").stage.sync.period_ms  # the station file's SYNC rate
    for run in result.runs:
        assert run.stage_missing == 0 and run.stage_late == 0 and run.setpoints_late == 0
        assert run.stage_syncs >= rate_hz * (result.config.static_s + result.config.duration_s)  # throughout
        for count in ("syncs", "missing_pdos", "late_pdos", "late_setpoints"):
            assert f"trial.{run.label}.stage.{count}" in record


def test_a_good_tool_passes_at_both_camera_rates_with_its_budget_in_the_record_and_the_report(
        good_runs: tuple[AccuracyTrialResult, list[ReferenceCheck], float]) -> None:
    result, _, _ = good_runs
    for run in result.runs:
        assert run.coast_ok, (run.label, run.alarm_s, run.error_1mm_s)
        assert 1.0 < run.mean_nis < 6.0, (run.label, run.mean_nis)  # 3 dof; a short 5 fps run has few fixes
        assert run.calibration_consistent(result.config), run.gravity_error_mg
    assert result.gyro_consistent, result.gyro_scale_pooled()
    assert result.lever_arm_consistent, result.lever_arm_pooled()
    assert result.passed
    record = _record(result)
    for run in result.runs:
        tip = record[f"trial.{run.label}.tip_rms"]
        assert 0.0 < tip["uncertainty"] <= 0.1, tip  # U reported, within its target
        assert f"trial.{run.label}.uncertainty.registration.tip" in record
    report = result.to_report()
    assert {f"budget/{r.label}" for r in result.runs} <= set(report)


def test_a_one_percent_accelerometer_scale_error_fails_the_trial(registered: Registered) -> None:
    corrupted = registered.calibration.to_dict()
    corrupted["accel"]["scale_factor"] = (np.asarray(corrupted["accel"]["scale_factor"]) + 0.01).tolist()
    result = registered.trial(registered.config(imu_calibration=ImuCalibration.from_dict(corrupted)))
    run = result.runs[0]
    assert not result.passed
    assert not result.config.gravity_limit.inside(run.gravity_error_mg)  # 1 % of g is 10 mg; the limit 3 mg


def test_a_lever_arm_1_5_mm_off_fails_through_the_reference_though_the_tip_rms_hardly_moves(
        registered: Registered) -> None:
    good = registered.config(duration_s=15.0)
    wrong = replace(good, tip_offset_b=tuple(np.asarray(good.tip_offset_b) + np.array([1.5e-3, 0.0, 0.0])))
    result = registered.trial(wrong)
    value, sigma = result.lever_arm_pooled()[0]
    assert abs(value + 1.5e-3) <= 3 * sigma + 0.1e-3, (value, sigma)  # true - calibrated: -1.5 mm along x
    assert not result.lever_arm_consistent and not result.passed
    assert result.runs[0].tip_rms_m < 0.5e-3  # the cameras fix the tip: the fused tip alone would pass


def test_static_accuracy_agrees_with_the_truth_within_its_uncertainty(registered: Registered) -> None:
    # four corners of the box that span it in x, y and z (a tetrahedron), the centre added by the config
    grid = ((0.09, 0.09, 0.10), (0.21, 0.21, 0.10), (0.21, 0.09, 0.20), (0.09, 0.21, 0.20))
    config = StaticAccuracyConfig(grid_m=grid, orientations_deg=((15.0, 0.0), (30.0, -12.0)), frames=20,
                                  registration=registered.registration.fit.registration)
    result = run_static_accuracy(registered.station, config, lambda f, m: None)
    check = StaticCheck.of(registered.station, result)
    print(f"static: RMS {check.rms_against_reference_m * 1e3:.4f} mm against the reference, "
          f"{check.rms_against_truth_m * 1e3:.4f} mm against the truth, U {check.expanded_uncertainty_m * 1e3:.4f} mm")
    assert check.covered
    record = _record(result)
    for name in ("bias", "rms", "p95", "max", "repeatability", "orientation_spread"):
        assert np.isfinite(record[f"static.{name}"]["value"]), name
    assert record["static.visits"]["value"] == 2 * (len(grid) + 1) * 2
    assert "static_accuracy" in result.to_report()


@pytest.mark.slow
def test_the_full_trial_two_paths_both_rates_sixty_seconds_passes(registered: Registered) -> None:
    result = registered.trial(registered.config(paths=("planar", "3d"), camera_rates_fps=(20.0, 5.0), duration_s=60.0))
    assert result.passed, [(r.label, r.tip_rms_m, r.attitude_rms_deg, r.coast_ok) for r in result.runs]
    for run in result.runs:
        assert run.stage_missing == 0 and run.stage_late == 0


@pytest.mark.slow
def test_a_one_percent_gyro_scale_error_fails_through_the_reference(registered: Registered) -> None:
    """The gyros' 1 % hardly shows in the tracking errors (the shaft fixes correct the attitude), but against the
    encoders' attitude it is many sigma."""
    corrupted = registered.calibration.to_dict()
    corrupted["gyro"]["scale_factor"] = (np.asarray(corrupted["gyro"]["scale_factor"]) + 0.01).tolist()
    result = registered.trial(registered.config(imu_calibration=ImuCalibration.from_dict(corrupted), duration_s=30.0,
                                                camera_rates_fps=(20.0, 5.0)))
    assert not result.gyro_consistent and not result.passed, result.gyro_scale_pooled()
