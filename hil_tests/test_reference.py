"""The accuracy reference against the emulated world's truth (read here, never by the procedures): after the
registration phase, a trial run scored against the stage's encoders; the reference's own tip error against the
truth, the time offset it recovers, and whether its expanded uncertainty covers the difference it makes to the
tip RMS. And tools that are known to be bad fail through the reference.

The station is the emulated one in process; the IMU calibration is the unit's true model (so that the trial's
own errors are the tracker's, not a calibration's). Twenty seeds of the same check are a benchmark
(tools/bench/bench_reference.py); here one seed, at both camera rates.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tiptrack.procedures.accuracy_trial import AccuracyTrialConfig, run_accuracy_trial
from tiptrack.procedures.imu_calibration_model import ImuCalibration
from tiptrack.procedures.registration import RegistrationConfig, run_registration
from tiptrack.station import open_station
from tiptrack_testing.reference_truth import ReferenceCheck

pytestmark = pytest.mark.timeout(1500)
SEED = 4


def _reference_trial(duration_s: float, rates: tuple[float, ...], tip_error_m: float = 0.0):
    with open_station("emulated", seed=SEED) as st:
        calibration = ImuCalibration.from_core(st.emulator.bench.imu.parameters)  # the unit's true model
        registration = run_registration(st, RegistrationConfig(imu_calibration=calibration), lambda f, m: None)
        tip = np.asarray(st.emulator.tool.geometry.r_b) + np.array([tip_error_m, 0.0, 0.0])
        config = AccuracyTrialConfig(paths=("planar",), camera_rates_fps=rates, duration_s=duration_s,
                                     imu_calibration=calibration, tip_offset_b=tuple(tip),
                                     registration=registration.fit.registration)
        checks = []
        runs = []
        for rate in rates:  # one run at a time, so that the truth is read while the stage still holds it
            result = run_accuracy_trial(st, replace(config, camera_rates_fps=(rate,)), lambda f, m: None)
            run = result.runs[0]
            runs.append((result, run))
            checks.append(ReferenceCheck.of(st, run))
        latency = st.truth()["stage"].get("encoder_latency_s", 0.0)
    return registration, runs, checks, latency


def test_the_reference_is_within_50_um_of_the_truth_and_its_uncertainty_covers_the_difference_it_makes() -> None:
    registration, runs, checks, latency = _reference_trial(20.0, (20.0, 5.0))
    assert not [m["name"] for m in registration.to_record() if m.get("high") is not None
                and m["value"] > m["high"]], registration.to_record()
    for (result, run), check in zip(runs, checks):
        print(f"{run.label}: reference vs truth {check.reference_tip_rms_m * 1e3:.4f} mm / "
              f"{check.reference_attitude_rms_deg:.4f} deg; tip RMS {check.tip_rms_against_reference_m * 1e3:.4f} mm "
              f"against the reference, {check.tip_rms_against_truth_m * 1e3:.4f} mm against the truth, U "
              f"{check.expanded_uncertainty_m * 1e3:.4f} mm; time offset {run.time_offset_s * 1e3:.4f} +- "
              f"{run.time_offset_sigma_s * 1e3:.4f} ms (truth {latency * 1e3:.4f} ms); SYNCs {run.stage_syncs}, "
              f"missing {run.stage_missing}, late {run.stage_late}")
        assert check.reference_tip_rms_m <= 0.05e-3
        assert abs(run.time_offset_s - latency) <= 0.2e-3
        assert check.covered
        assert run.stage_missing == 0 and run.setpoints_late == 0
        assert result.passed


def test_a_tool_whose_tip_offset_is_off_by_1_5_mm_fails_through_the_reference() -> None:
    _, runs, _, _ = _reference_trial(20.0, (20.0,), tip_error_m=1.5e-3)
    result, run = runs[0]
    record = {m["name"]: m for m in result.to_record()}
    tip = record[f"trial.{run.label}.tip_rms"]
    assert tip["value"] - tip["uncertainty"] > tip["high"], tip  # non-conformance proven, not inconclusive
    assert not result.passed
