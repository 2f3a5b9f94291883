"""Tip calibration (rig/tiptrack/procedures/tip_calibration.py, tip_estimation.py) on the emulated station: the
lever arm within 1 mm by the IMU and the tip within 0.2 mm by vision against the emulated tool's truth (read
here, never by the procedure), its truth-free verdict passing; and the estimators on synthetic data with known
answers."""

from __future__ import annotations

import numpy as np
import pytest

from tiptrack.procedures.tip_estimation import fit_pivot_sphere, level_attitude

pytestmark = pytest.mark.timeout(300)


def test_sphere_fit_recovers_a_known_pivot_from_noisy_points() -> None:
    rng = np.random.default_rng(4)
    centre, radius = np.array([0.1, 0.6, -0.24]), 0.12
    directions = rng.normal(size=(500, 3))
    directions[:, 2] = -np.abs(directions[:, 2]) - 2.0  # a cap above the pivot (nav z down)
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    points = centre + radius * directions + rng.normal(0.0, 0.1e-3, size=(500, 3))
    fit = fit_pivot_sphere(points)
    assert np.all(np.abs(fit.pivot_n - centre) < 4 * fit.pivot_sigma_m + 1e-9)
    assert abs(fit.radius_m - radius) < 4 * fit.radius_sigma_m
    assert fit.residual_rms_m == pytest.approx(0.1e-3, rel=0.15)


def test_levelling_inverts_gravity() -> None:
    from tiptrack.frames import euler_zyx_matrix

    c = euler_zyx_matrix(np.array([[0.3, -0.2, 0.0]]))[0]
    f = -c.T @ np.array([0.0, 0.0, 9.80665])
    assert np.allclose(level_attitude(f), c, atol=1e-12)


def test_the_bias_basis_is_a_partition_of_unity_that_follows_a_linear_drift() -> None:
    from tiptrack.procedures.tip_estimation import _hat_basis

    t = np.arange(0.25, 61.0, 0.01)
    basis = _hat_basis(t, 10.0)
    assert basis.shape == (t.size, 8) and np.allclose(basis.sum(axis=1), 1.0) and (basis >= 0).all()
    drift = 0.3e-3 + 2e-5 * t  # a bias walking linearly is represented exactly by its knot values
    knots, *_ = np.linalg.lstsq(basis, drift, rcond=None)
    assert np.allclose(basis @ knots, drift, atol=1e-12)


def test_tip_calibration_on_the_emulated_station_recovers_the_tool_and_passes_without_truth() -> None:
    from tiptrack.procedures.imu_calibration_model import ImuCalibration
    from tiptrack.procedures.tip_calibration import TipCalibrationConfig, run_tip_calibration
    from tiptrack.records.measurements import measurement_from_dict
    from tiptrack.station import load_station, open_station
    from tiptrack_testing.tip_truth import TipTruth

    records = []
    with open_station(load_station("emulated"), seed=3, speed=None) as st:
        calibration = ImuCalibration.from_core(st.emulator.bench.imu.parameters)  # the unit's true model
        st.emulator.backdoor.truth_blocked = True  # the procedure must not read the truth
        result = run_tip_calibration(st, TipCalibrationConfig(duration_s=20.0, imu_calibration=calibration),
                                     lambda fraction, message: None,
                                     raw_sink=lambda name, arrays: records.append((name, arrays)))
        st.emulator.backdoor.truth_blocked = False
        truth = TipTruth.of(st)
    errors = truth.errors(result)
    # the frames came through Aravis from the emulated GigE cameras
    assert result.frame_source == "station cameras" and result.frames > 100, (result.frame_source, result.frames)
    print(f"tip calibration: {result.frames} frame sets; IMU error {errors.imu_m * 1e3:.3f} mm, vision pivot "
          f"{errors.vision_pivot_m * 1e3:.3f} mm, tip-shaft {errors.vision_rho_m * 1e3:.3f} mm, agreement "
          f"{result.agreement_m * 1e3:.3f} mm ({result.agreement_m / result.agreement_sigma_m:.2f} sigma), pivot vs "
          f"surveyed divot {result.pivot_vs_divot_m * 1e3:.3f} mm")
    assert errors.imu_m <= 1e-3
    assert errors.vision_pivot_m is not None and errors.vision_pivot_m <= 0.2e-3
    assert errors.vision_rho_m is not None and errors.vision_rho_m <= 0.2e-3
    assert abs(result.agreement_m) <= 1e-3
    # each axis of the IMU's estimate within 3 of its own sigmas of the truth (the sigma is the estimator's, from
    # the residuals; about 0.3 mm laterally in 20 s of pivoting, so a lateral offset of that size is not asserted)
    error_in_sigma = np.abs(result.imu.tip_offset_b - truth.tip_offset_b) / result.imu.sigma_m
    assert np.all(error_in_sigma <= 3.0), error_in_sigma
    measurements = [measurement_from_dict(m, "tip_calibration") for m in result.to_record()]
    assert not [m.name for m in measurements if m.failed]
    names = {m.name for m in measurements}
    assert {"tip.imu_vs_vision.axial_length", "tip.imu_vs_vision.axial_length_in_sigma",
            "tip.vision.pivot_vs_surveyed_divot", "tip.vision.sphere_residual_rms"} <= names
    assert not [name for name in names if "truth" in name]
    assert {name for name, _ in records} == {"tip/imu", "tip/vision"}
    assert result.to_calibration()["tip"]["offset_b_m"] == pytest.approx(result.imu.tip_offset_b.tolist())
