"""IMU calibration on the two-axis table: the calibrated model against the core's, the
estimator on exact synthetic windows, static detection, and one full run against the emulated IMU's truth.

The full run: the emulated serial bench (rate table, chamber, IMU; rig/tiptrack_testing/emulated_bench.py) at speed
None; the world waits while the procedure computes (the host gate), so the run gives the same numbers every
time, on a loaded machine too (checked on a short plan below). Tolerances are the acceptance limits. The
five-seed run is hil_tests/test_imu_calibration_procedure.py (slow).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from tiptrack import _core
from tiptrack.imu_specs import load_spec
from tiptrack_testing.emulated_bench import EmulatedBench
from tiptrack.procedures.imu_bias_process import BiasProcess
from tiptrack.procedures.imu_calibration import ImuCalibrationConfig, run_imu_calibration
from tiptrack.procedures.imu_calibration_estimation import UnobservableError, Window, fit_imu
from tiptrack.procedures.imu_calibration_model import ImuCalibration
from tiptrack.procedures.imu_calibration_sequence import (MOUNT_X, MOUNT_Y, MOUNT_Z, CalibrationRig, SequenceConfig,
                                                          platform_gravity, platform_spin, run_sequence)
from tiptrack_testing.imu_calibration_truth import TruthRecorder, compare
from tiptrack.procedures.static_detection import StaticDetectionError, require_steady

pytestmark = pytest.mark.module_cost(70)  # seconds, roughly: the longest modules start first

G = 9.80665
LIMITS = {"accel_scale_ppm": 100.0, "gyro_scale_ppm": 100.0, "accel_misalignment_deg": 0.01,
          "gyro_misalignment_deg": 0.01, "accel_bias_mg": 0.1, "gyro_bias_dps": 0.01}


def _unit(seed: int) -> tuple[object, object]:
    spec = load_spec("3dm-gx1")
    return spec, _core.draw_imu_parameters(spec, seed)


def test_calibration_model_inverts_exactly_like_the_core() -> None:
    """from_core_dict maps a drawn unit (mounting rotation, asymmetry, quadratic, thermal, hysteresis,
    g-sensitivity) exactly: apply() equals the core's correct() on the same raw increments."""
    spec, params = _unit(3)
    switches = _core.ErrorSwitches(white_noise=False, bias_drift=False, quantization=False, saturation=False,
                                   bandwidth=False)
    model = _core.ImuErrorModel(spec, params, switches, 0)
    rng = np.random.default_rng(1)
    n, dt = 500, 0.01
    rate = rng.uniform(-4.0, 4.0, (n, 3))
    force = rng.uniform(-30.0, 30.0, (n, 3))
    temperature = rng.uniform(-20.0, 60.0, n)
    temperature_rate = rng.uniform(-0.05, 0.05, n)
    raw_theta, raw_vel = rate * dt, force * dt
    core = model.correct(raw_theta, raw_vel, np.full(n, dt), temperature, temperature_rate)
    calibration = ImuCalibration.from_core(params, spec.reference_temperature_c)
    dtheta, dvel = calibration.apply(raw_theta, raw_vel, dt, temperature, temperature_rate)
    np.testing.assert_allclose(dtheta, core["dtheta"], rtol=0, atol=1e-13)
    np.testing.assert_allclose(dvel, core["dvel"], rtol=0, atol=1e-12)
    # and the representation written for the core (mounting folded into the matrix) round-trips
    again = ImuCalibration.from_core_dict(calibration.to_core_dict(), spec.reference_temperature_c)
    d2 = again.apply(raw_theta, raw_vel, dt, temperature, temperature_rate)
    np.testing.assert_allclose(d2[0], dtheta, atol=1e-14)
    np.testing.assert_allclose(d2[1], dvel, atol=1e-13)
    assert ImuCalibration.from_dict(calibration.to_dict()).to_dict() == calibration.to_dict()


def _ambient_truth(seed: int) -> tuple[object, ImuCalibration]:
    """A drawn unit's calibration model without its thermal terms (the windows are at one temperature)."""
    spec, params = _unit(seed)
    truth = ImuCalibration.from_core(params, spec.reference_temperature_c)
    for triad in (truth.gyro, truth.accel):
        triad.thermal.bias[:] = 0.0
        triad.thermal.scale[:] = 0.0
        triad.thermal.hysteresis[:] = 0.0
    return spec, truth


def _synthetic_windows(truth: ImuCalibration, mounts: tuple, walk_mg_per_s: float = 0.0) -> list[Window]:
    """Exact window means from a known model (no noise), for the static tilts and spins of the sequence."""
    out = []
    t = 0.0
    for mount in mounts:
        to_imu = mount.matrix.T
        plan = [(tilt, 0.0) for tilt in (-90, 15, -60, 45, -30, 75, 0, -75, 30, -45, 60, -15)]
        plan += [(tilt, s * w) for tilt in (0.0, 90.0) for w in (90.0, 270.0) for s in (1, -1)]
        for tilt, w in plan:
            rate = to_imu @ platform_spin(tilt, w)
            force = to_imu @ platform_gravity(tilt, G)
            drift = walk_mg_per_s * 1e-3 * G * math.sin(t / 300.0) * np.ones(3)
            gyro = truth.gyro.forward(rate[None])[0] + truth.g_sensitivity @ force + truth.gyro.bias
            accel = truth.accel.forward(force[None])[0] + truth.accel.bias + drift
            out.append(Window(label=f"{mount.name} {tilt} {w}", kind="rate" if w else "static", rate=rate,
                              force=force, gyro=gyro, accel=accel, gyro_var=np.full(3, 1e-10),
                              accel_var=np.full(3, 1e-8), duration_s=6.0, t_start_ns=int(t * 1e9)))
            t += 9.0
    return out


def test_rls_and_batch_recover_a_known_model_from_exact_windows() -> None:
    spec, truth = _ambient_truth(5)
    windows = _synthetic_windows(truth, (MOUNT_X, MOUNT_Y, MOUNT_Z))
    for walk in (0.0, 1e-6):
        fit = fit_imu(windows, g_sensitivity=True, gyro_bias_walk=walk * 1e-2, accel_bias_walk=walk)
        c = fit.calibration
        np.testing.assert_allclose(c.accel.matrix, truth.accel.matrix, atol=1e-9)
        np.testing.assert_allclose(c.gyro.matrix, truth.gyro.matrix, atol=1e-9)
        np.testing.assert_allclose(c.accel.bias, truth.accel.bias, atol=1e-9)
        np.testing.assert_allclose(c.gyro.bias, truth.gyro.bias, atol=1e-11)
        np.testing.assert_allclose(c.g_sensitivity, truth.g_sensitivity, atol=1e-10)
        np.testing.assert_allclose(c.accel.nonlinearity, truth.accel.nonlinearity, rtol=1e-5, atol=1e-9)
        np.testing.assert_allclose(c.gyro.asymmetry, truth.gyro.asymmetry, atol=1e-8)
        for triad_fit in (fit.accel, fit.gyro):
            assert np.isfinite(triad_fit.condition_number) and triad_fit.condition_number > 1.0
            # the recursion starts from a finite prior (P0 = 1e8 on unit-scaled terms): equal to the batch within it
            np.testing.assert_allclose(triad_fit.theta_rls[:-3], triad_fit.theta_batch[:-3], rtol=1e-5, atol=1e-7)


def test_the_bias_process_fit_is_exact_on_exact_windows_and_its_recursion_equals_its_batch() -> None:
    spec, truth = _ambient_truth(5)
    windows = _synthetic_windows(truth, (MOUNT_X, MOUNT_Y, MOUNT_Z))
    fit = fit_imu(windows, gyro_process=BiasProcess.from_spec(spec.gyro),
                  accel_process=BiasProcess.from_spec(spec.accel))
    c = fit.calibration
    np.testing.assert_allclose(c.accel.matrix, truth.accel.matrix, atol=1e-9)
    np.testing.assert_allclose(c.gyro.matrix, truth.gyro.matrix, atol=1e-9)
    np.testing.assert_allclose(c.accel.bias, truth.accel.bias, atol=1e-9)
    np.testing.assert_allclose(c.gyro.bias, truth.gyro.bias, atol=1e-11)
    assert fit.accel.rls_vs_batch_sigma < 1e-4 and fit.gyro.rls_vs_batch_sigma < 1e-4


def _noisy_draws(truth: ImuCalibration, spec: object, draws: int, seed: int
                 ) -> list[tuple[list[Window], np.ndarray, np.ndarray]]:
    """The synthetic plan's windows with white noise (a 6 s window of the 3DM-GX1: 0.024 deg/s, 0.16 mg) and a
    realisation of the spec's bias process (Gauss-Markov bank + rate random walk, sampled jointly at the window
    mid-times and on a 1 s grid over the span); with each draw the true mean bias over the span."""
    exact = _synthetic_windows(truth, (MOUNT_X, MOUNT_Y, MOUNT_Z))
    t0 = exact[0].t_start_ns * 1e-9
    mids = np.array([w.t_start_ns * 1e-9 + 0.5 * w.duration_s for w in exact]) - t0
    span = max(w.t_start_ns * 1e-9 + w.duration_s for w in exact) - t0
    grid = np.arange(0.5, span, 1.0)
    times = np.concatenate([mids, grid])
    white = {"gyro": (0.024 * math.pi / 180.0) ** 2, "accel": (0.16e-3 * G) ** 2}
    factors = {}
    for triad in ("gyro", "accel"):
        cov = BiasProcess.from_spec(getattr(spec, triad)).covariance(times)
        factors[triad] = np.linalg.cholesky(cov + 1e-18 * np.eye(times.size))
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(draws):
        process = {t: factors[t] @ rng.standard_normal((times.size, 3)) for t in factors}
        windows = []
        for k, w in enumerate(exact):
            noise = {t: process[t][k] + rng.normal(0.0, math.sqrt(white[t]), 3) for t in white}
            windows.append(Window(label=w.label, kind=w.kind, rate=w.rate, force=w.force, gyro=w.gyro + noise["gyro"],
                                  accel=w.accel + noise["accel"], gyro_var=np.full(3, white["gyro"]),
                                  accel_var=np.full(3, white["accel"]), duration_s=w.duration_s,
                                  t_start_ns=w.t_start_ns))
        true_gyro = truth.gyro.bias + process["gyro"][mids.size:].mean(axis=0)
        true_accel = truth.accel.bias + process["accel"][mids.size:].mean(axis=0)
        out.append((windows, true_gyro, true_accel))
    return out


def test_the_bias_process_fit_reports_honest_sigmas_where_a_random_walk_does_not() -> None:
    """Monte Carlo over 40 draws of the spec's own noise: the squared errors of the scale factors and of the
    test-mean biases, over their reported variances, average 1 (the chi-square band of 40 x 6 terms) for the
    fit that carries the bias process, and far more for a random-walk fit of the test-scale rate; so do the
    misalignments' (40 x 12 terms)."""
    spec, truth = _ambient_truth(7)
    draws = _noisy_draws(truth, spec, 40, seed=11)
    gyro_process, accel_process = BiasProcess.from_spec(spec.gyro), BiasProcess.from_spec(spec.accel)

    def normalised(**fit_options: object) -> tuple[np.ndarray, np.ndarray]:
        """Squared normalised errors of every draw's fit: the scale factors and biases, and the matrix'
        off-diagonal terms (the misalignments the record reports with their sigmas)."""
        diagonal, off_diagonal = [], []
        for windows, true_gyro, true_accel in draws:
            fit = fit_imu(windows, **fit_options)
            for triad_fit, estimate, true_matrix, true_bias in (
                (fit.accel, fit.calibration.accel, truth.accel.matrix, true_accel),
                (fit.gyro, fit.calibration.gyro, truth.gyro.matrix, true_gyro),
            ):
                sigma = dict(zip(triad_fit.names, triad_fit.sigma()))
                for i, axis in enumerate("xyz"):
                    diagonal.append(((estimate.matrix[i, i] - true_matrix[i, i]) / sigma[f"M{axis}{axis}"]) ** 2)
                    diagonal.append(((estimate.bias[i] - true_bias[i]) / sigma[f"b{axis}"]) ** 2)
                    for j, other in enumerate("xyz"):
                        if i != j:
                            off_diagonal.append(((estimate.matrix[i, j] - true_matrix[i, j])
                                                 / sigma[f"M{axis}{other}"]) ** 2)
        return np.array(diagonal), np.array(off_diagonal)

    honest, off_diagonal = normalised(gyro_process=gyro_process, accel_process=accel_process)
    # 240 terms, correlated in pairs at most: the mean of chi-square(1) terms is 1 +- 0.13 (1 sigma, with the
    # correlation); the band is +-3.5 of those
    assert 0.55 < honest.mean() < 1.45, honest.mean()
    # the 480 off-diagonal terms, which the bias process hardly touches: 1 +- 0.065 (1 sigma); +-4 of those
    assert off_diagonal.size == 40 * 12
    assert 0.74 < off_diagonal.mean() < 1.26, off_diagonal.mean()
    walk, _ = normalised(gyro_bias_walk=(0.0012 * math.pi / 180.0) ** 2, accel_bias_walk=(0.025e-3 * G) ** 2)
    assert walk.mean() > 1.5 * honest.mean(), (walk.mean(), honest.mean())


def test_one_mounting_leaves_the_matrix_unobservable_and_says_which_terms() -> None:
    spec, params = _unit(5)
    truth = ImuCalibration.from_core(params, spec.reference_temperature_c)
    windows = _synthetic_windows(truth, (MOUNT_X,))
    with pytest.raises(UnobservableError, match=r"accel: the windows do not determine .*M"):
        fit_imu(windows)


def test_static_detection_names_the_position_and_the_statistic() -> None:
    rng = np.random.default_rng(2)
    gyro = rng.normal(0.0, 0.01, (600, 3))
    accel = rng.normal(0.0, 0.04, (600, 3)) + [0.0, 0.0, -G]
    require_steady("A tilt +0", gyro, accel, 100.0)  # still: passes
    moving = gyro.copy()
    moving[:40, 1] += 0.5  # the table still turning at 29 deg/s for the first 0.4 s
    with pytest.raises(StaticDetectionError) as error:
        require_steady("X #3 tilt +45", moving, accel, 100.0)
    message = str(error.value)
    assert "'X #3 tilt +45'" in message and "gyro y" in message and "sigma" in message
    assert error.value.statistic > 50.0


def test_a_plan_that_skips_unsteady_windows_keeps_their_raw_stream_and_leaves_them_out_of_the_fit() -> None:
    """The same disturbed window through the sequence's window builder: with ``unsteady_windows="stop"`` (the IMU
    calibration's) it stops with the detector's error; with ``"skip"`` (the thermal slices') it comes back marked
    with that message, its raw stream whole, and ``steady_windows`` leaves it out while keeping a still one."""
    from types import SimpleNamespace

    from tiptrack.procedures.imu_calibration_sequence import _window, steady_windows
    from tiptrack.procedures.static_detection import StaticDetectorConfig

    rng = np.random.default_rng(2)
    dt = 0.01

    def batch(gyro: np.ndarray) -> SimpleNamespace:
        accel = rng.normal(0.0, 0.04, gyro.shape) + [0.0, 0.0, -G]
        return SimpleNamespace(t_ns=np.arange(gyro.shape[0]) * 10_000_000, dtheta=gyro * dt, dvel=accel * dt)

    still = batch(rng.normal(0.0, 0.01, (600, 3)))
    moving_gyro = rng.normal(0.0, 0.01, (600, 3))
    moving_gyro[:40, 1] += 0.5
    moving = batch(moving_gyro)
    args = (MOUNT_X, moving, np.zeros(3), np.array([0.0, 0.0, -G]), (25.0, 25.0), 6.0, 100.0, StaticDetectorConfig())
    with pytest.raises(StaticDetectionError):
        _window("X #3 tilt +45", "static", *args)
    skipped = _window("X #3 tilt +45", "static", *args, skip_unsteady=True)
    assert "'X #3 tilt +45'" in skipped.unsteady and "gyro y" in skipped.unsteady
    np.testing.assert_array_equal(skipped.raw["dtheta"], moving.dtheta)
    kept = _window("X #4 tilt +0", "static", MOUNT_X, still, *args[2:], skip_unsteady=True)
    assert kept.unsteady == ""
    assert steady_windows([skipped, kept]) == [kept.window]
    with pytest.raises(ValueError, match="unsteady_windows"):
        SequenceConfig(unsteady_windows="ignore")


@pytest.fixture(scope="module")
def emulated_run() -> tuple[dict[str, float], object]:
    seed = 12  # not one of the seeds the sequence was designed on (36-48)
    with EmulatedBench(seed, speed=None) as station:
        imu_physics = station.emulator.bench.imu
        truth = TruthRecorder(imu_physics)
        result = run_imu_calibration(station, ImuCalibrationConfig())
        average = truth.stop(result.span_ns)
    return compare(result.calibration, imu_physics, average), result


@pytest.mark.timeout(300)
def test_calibration_recovers_scale_factors_and_misalignments_of_the_emulated_unit(emulated_run) -> None:
    errors, result = emulated_run
    errors = errors.worst()
    keys = ("accel_scale_ppm", "gyro_scale_ppm", "accel_misalignment_deg", "gyro_misalignment_deg")
    failures = {k: errors[k] for k in keys if errors[k] > LIMITS[k]}
    assert not failures, (failures, errors)
    # the result is usable: hold-out orientations and rates fit within their limits, the record is complete
    assert result.validation.accel_rms_mg < 1.0 and result.validation.gyro_rms_dps < 0.1
    record = result.to_record()
    assert {"name", "value", "unit", "low", "high", "marginal"} <= set(record[0])
    assert any(m["name"] == "imu_cal.simulated_time" for m in record)
    assert result.fit.accel.rls_vs_batch_sigma < 0.01 and result.fit.gyro.rls_vs_batch_sigma < 0.01


@pytest.mark.timeout(300)
def test_calibration_recovers_the_test_averaged_biases_of_the_emulated_unit(emulated_run) -> None:
    """The biases against the emulator's bias averaged over the test (its span: first window start to last
    window end), per axis within 4 of the fit's own sigmas (honest: the fit carries the unit class' bias
    process; one axis in 16 000 would fail by chance), and within the acceptance limits (0.1 mg, 0.01 deg/s,
    3.1 and 3.7 of those sigmas: the five-unit check is hil_tests/test_imu_calibration_procedure.py)."""
    errors, result = emulated_run
    for triad, error, unit in (("accel", errors.accel_bias_mg, 9.80665e-3), ("gyro", errors.gyro_bias_dps, math.pi / 180)):
        fit = getattr(result.fit, triad)
        sigma = np.array([dict(zip(fit.names, fit.sigma()))[f"b{a}"] for a in "xyz"]) / unit
        assert np.all(np.abs(error) <= 4.0 * sigma), (triad, error, sigma)
    worst = errors.worst()
    failures = {k: worst[k] for k in ("accel_bias_mg", "gyro_bias_dps") if worst[k] > LIMITS[k]}
    assert not failures, (failures, worst)


def _short_sequence_windows(seed: int) -> list[tuple[str, int, np.ndarray, np.ndarray]]:
    """A short plan on the emulated bench (one mounting: two statics and one spin set), through the real drivers:
    each window's label, start time and mean readings."""
    config = SequenceConfig(mounts=(MOUNT_Z,), static_tilts_deg=(-90.0, 45.0), static_repeats=1,
                            holdout_tilts_deg=(), spin_rates_dps=(90.0,), holdout_rates_dps=(), spin_cycles=1)
    with EmulatedBench(seed, speed=None) as station:
        recorded = run_sequence(CalibrationRig.from_station(station), config)
        assert station.world.host_lapses == 0
    return [(r.window.label, r.window.t_start_ns, r.window.gyro, r.window.accel) for r in recorded]


@pytest.mark.timeout(300)
def test_the_same_seed_gives_the_same_windows_under_load() -> None:
    """Seeded emulation is deterministic through the drivers and the pseudo-terminals: the world waits while the
    procedure's thread computes (SimulatedClock's host gate), so two runs of one seed, the second with both
    cores kept busy by other processes, start every window at the same simulated time and read the same bits."""
    quiet = _short_sequence_windows(21)
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(os.cpu_count() or 2)]
    try:
        loaded = _short_sequence_windows(21)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    assert [w[:2] for w in loaded] == [w[:2] for w in quiet]
    for a, b in zip(quiet, loaded):
        assert np.array_equal(a[2], b[2]) and np.array_equal(a[3], b[3]), a[0]


def test_window_noise_is_pooled_over_windows_of_one_kind_and_rate_except_a_disturbed_one() -> None:
    """Each window's variance of its mean becomes its group's pooled noise density over its own duration (the
    mean of the group's unbiased estimates); a window three times noisier than its group keeps its own and stays
    out of the pool, and a group too small to pool keeps its windows' own."""
    from tiptrack.procedures.imu_calibration_estimation import pooled_variances

    rng = np.random.default_rng(3)
    own = (1.0 + 0.4 * rng.standard_normal((8, 3))).clip(0.3) * 1e-8  # a handful of degrees of freedom each
    own[5] = 1e-7  # a disturbed window
    durations = np.array([6.0, 6.0, 3.0, 6.0, 6.0, 6.0, 6.0, 6.0])
    own[2] *= 2.0  # half the duration: twice the variance of its mean
    groups = [("static", 0)] * 6 + [("rate", 270)] * 2
    pooled = pooled_variances(own, durations, groups)
    static = [0, 1, 2, 3, 4]
    density = np.mean(own[:5] * durations[:5, None], axis=0)  # the disturbed window is not in the pool
    np.testing.assert_allclose(pooled[static], density / durations[static, None])
    np.testing.assert_allclose(pooled[5], own[5])  # disturbed: its own
    np.testing.assert_allclose(pooled[6:], own[6:])  # two rate windows: too few to pool
    assert np.ptp(pooled[[0, 1, 3, 4]], axis=0).max() == 0.0 and np.ptp(own[[0, 1, 3, 4]], axis=0).max() > 0.0
