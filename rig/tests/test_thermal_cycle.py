"""The thermal calibration cycle's pieces without a station: the slice fit (bias, scale and the xy, yz, zx
misalignment from one skew mounting's windows), the model's covariance (its uncertainty against the scatter
of repeated draws), the stop rule (span, both rate signs, uncertainty targets; the reason recorded), and the
emulated IMU's temperature-dependent misalignment (drawn per seed, switchable, zero at the reference)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tiptrack.procedures.imu_calibration_estimation import FREE_PAIRS, Window
from tiptrack.procedures.imu_calibration_model import ImuCalibration
from tiptrack.procedures.imu_calibration_sequence import MOUNT_S, platform_gravity, platform_spin
from tiptrack.procedures.thermal import slice_sequence
from tiptrack.procedures.thermal_cycle import (
    CycleConfig,
    SliceResult,
    StopTargets,
    fit_slice,
    span_covered,
    stop_check,
)
from tiptrack.procedures.thermal_model import ThermalModelConfig, fit_axis

G = 9.80665

pytestmark = pytest.mark.module_cost(40)  # seconds, roughly (the serial-bench cycle): the longest modules start first


def _windows(matrix_g: np.ndarray, matrix_a: np.ndarray, bias_g: np.ndarray, bias_a: np.ndarray,
             rng: np.random.Generator, sigma_g: float, sigma_a: float) -> list[Window]:
    """A slice's windows in the skew mounting: statics at five tilts and +-270 deg/s spins at three tilts."""
    to_imu = MOUNT_S.matrix.T
    out = []
    t_ns = 0
    plan = [(tilt, 0.0) for tilt in (-90.0, 0.0, 90.0, -45.0, 45.0)]
    plan += [(tilt, w) for tilt in (-54.7, 0.0, 54.7) for w in (270.0, -270.0, -270.0, 270.0)]
    for tilt, w in plan:
        rate, force = to_imu @ platform_spin(tilt, w), to_imu @ platform_gravity(tilt, G)
        gyro = matrix_g @ rate + bias_g + rng.normal(0.0, sigma_g, 3)
        accel = matrix_a @ force + bias_a + rng.normal(0.0, sigma_a, 3)
        out.append(Window(label=f"tilt {tilt:+g} {w:+g}", kind="rate" if w else "static", rate=rate, force=force,
                          gyro=gyro, accel=accel, gyro_var=np.full(3, sigma_g**2), accel_var=np.full(3, sigma_a**2),
                          duration_s=5.0, t_start_ns=t_ns, temperature_c=30.0))
        t_ns += 7_000_000_000
    return out


def test_a_slice_recovers_bias_scale_and_the_three_free_misalignment_terms_from_one_skew_mounting() -> None:
    rng = np.random.default_rng(11)
    base = ImuCalibration()
    base.gyro.matrix = np.eye(3) + np.array([[0.0, 1e-3, -2e-3], [5e-4, 0.0, 1e-3], [-1e-3, 2e-3, 0.0]])
    base.accel.matrix = np.eye(3) + np.array([[0.0, -1e-3, 1e-3], [2e-3, 0.0, -5e-4], [1e-3, 1e-3, 0.0]])
    change = {(0, 1): 3e-4, (1, 2): -2e-4, (2, 0): 1.5e-4}  # the slice's misalignment away from the ambient's
    true_g, true_a = base.gyro.matrix.copy(), base.accel.matrix.copy()
    scale = np.array([2e-3, -1e-3, 3e-3])
    true_g, true_a = true_g * (1 + scale)[:, None], true_a * (1 - scale)[:, None]
    for (i, j), value in change.items():
        true_g[i, j] += value
        true_a[i, j] += value
    bias_g, bias_a = np.radians([0.2, -0.1, 0.3]), np.array([0.05, -0.02, 0.08])
    sigma_g, sigma_a = math.radians(0.002), 2e-5  # noise well under the changes: the fit must be exact to it
    piece = fit_slice("s", _windows(true_g, true_a, bias_g, bias_a, rng, sigma_g, sigma_a), base, 0.0, 0.0, 0.0,
                      1.0)
    for triad, truth, bias in (("gyro", true_g, bias_g), ("accel", true_a, bias_a)):
        expected = np.array([truth[i, j] / truth[i, i] for i, j in FREE_PAIRS])
        np.testing.assert_allclose(getattr(piece, f"{triad}_misalignment"), expected, atol=3e-5)
        np.testing.assert_allclose(getattr(piece, f"{triad}_scale"), np.diag(truth) - 1.0, atol=3e-5)
        np.testing.assert_allclose(getattr(piece, f"{triad}_bias"), bias, atol=5 * (sigma_g if triad == "gyro"
                                                                                   else sigma_a))
    # the same windows fitted with the misalignment fixed at the ambient's cannot follow the change
    from tiptrack.procedures.thermal import fit_step

    fixed = fit_step("s", _windows(true_g, true_a, bias_g, bias_a, np.random.default_rng(11), sigma_g, sigma_a),
                     base, 0.0, 0.0, 0.0, 1.0)
    assert np.abs(fixed.gyro_scale - (np.diag(true_g) - 1.0)).max() > 5e-5


def test_a_symmetric_misalignment_change_along_the_tilt_axis_is_unseen_in_one_mounting_and_leaks_to_scale() -> None:
    """Why the cycle's scale factor cannot meet 10 % of its spread on every unit while the misalignment changes
    with temperature (docs/procedures-imu.md, "What one mounting cannot see"): in the skew mounting no input has a
    component along the tilt axis n = (1,1,1)/sqrt(3), so a matrix M and M + v n^T give the same windows; the
    slice fixes yx, zy, xz at the ambient calibration's, and a change e of those terms (the emulator's change is
    symmetric, e_ij = e_ji) comes out, to the noise, as the scale factor's -e_xz, -e_xy, -e_yz on x, y, z."""
    n = MOUNT_S.matrix[0]
    windows = _windows(np.eye(3), np.eye(3), np.zeros(3), np.zeros(3), np.random.default_rng(3), 0.0, 0.0)
    assert max(abs(float(w.rate @ n)) + abs(float(w.force @ n)) for w in windows) < 1e-9
    e = {(0, 1): 2e-4, (1, 2): -1.5e-4, (0, 2): 1e-4}
    change = np.zeros((3, 3))
    for (i, j), value in e.items():
        change[i, j] = change[j, i] = value
    sigma_g, sigma_a = math.radians(0.0005), 5e-6
    piece = fit_slice("s", _windows(np.eye(3) + change, np.eye(3) + change, np.zeros(3), np.zeros(3),
                                    np.random.default_rng(3), sigma_g, sigma_a), ImuCalibration(), 0.0, 0.0, 0.0, 1.0)
    leak = -np.array([e[(0, 2)], e[(0, 1)], e[(1, 2)]])
    for triad in ("gyro", "accel"):
        np.testing.assert_allclose(getattr(piece, f"{triad}_scale"), leak, atol=1e-5)
    # with the change confined to the three free terms nothing leaks
    free = np.zeros((3, 3))
    for (i, j), value in zip(FREE_PAIRS, e.values()):
        free[i, j] = value
    clean = fit_slice("s", _windows(np.eye(3) + free, np.eye(3) + free, np.zeros(3), np.zeros(3),
                                    np.random.default_rng(3), sigma_g, sigma_a), ImuCalibration(), 0.0, 0.0, 0.0, 1.0)
    for triad in ("gyro", "accel"):
        np.testing.assert_allclose(getattr(clean, f"{triad}_scale"), 0.0, atol=1e-5)


def test_an_off_axis_unit_gets_its_accelerometer_from_the_statics_in_the_cycle_and_the_soak() -> None:
    """A slot on the fixture's ring reads the centripetal force w^2 r of its lever arm in every spin (0.12 m at
    270 deg/s: 2.7 m/s^2, along the platform's tilt axis here, which stays normal to the spin axis at any tilt),
    which the windows' reference force does not carry. Fitted from the spins too, the accelerometer's bias and
    scale are off by far more than the noise allows; from the statics alone (``accel_from_spins=False``, the IMU
    calibration's switch) the cycle's slice and the soak's step recover them to five of the statics' sigmas,
    and the gyro is the same either way."""
    from tiptrack.procedures.thermal import SoakConfig, fit_step

    base = ImuCalibration()
    scale = np.array([2e-3, -1e-3, 3e-3])
    true_g, true_a = np.eye(3) * (1 + scale)[:, None], np.eye(3) * (1 - scale)[:, None]
    bias_g, bias_a = np.radians([0.2, -0.1, 0.3]), np.array([0.05, -0.02, 0.08])
    sigma_g, sigma_a = math.radians(0.002), 2e-5
    lever = MOUNT_S.matrix.T @ np.array([1.0, 0.0, 0.0])  # the platform's tilt axis, in IMU axes
    windows = _windows(true_g, true_a, bias_g, bias_a, np.random.default_rng(7), sigma_g, sigma_a)
    for w in windows:
        if w.kind == "rate":
            w.accel = w.accel + float(np.linalg.norm(w.rate)) ** 2 * 0.12 * (true_a @ lever)
    # a sigma of the statics-only estimate: 5 statics for 9 terms per triad, each ~ sigma_a / sqrt(5 / 9)
    tolerance = 5.0 * sigma_a / math.sqrt(5.0 / 9.0)
    for fit in (lambda spins: fit_slice("s", windows, base, 0.0, 0.0, 0.0, 1.0, accel_from_spins=spins),
                lambda spins: fit_step("s", windows, base, 0.0, 0.0, 0.0, 1.0, accel_from_spins=spins)):
        with_spins, statics = fit(True), fit(False)
        assert np.abs(with_spins.accel_bias - bias_a).max() > 100 * tolerance
        np.testing.assert_allclose(statics.accel_bias, bias_a, atol=tolerance)
        np.testing.assert_allclose(statics.accel_scale, np.diag(true_a) - 1.0, atol=tolerance / G)
        np.testing.assert_array_equal(statics.gyro_scale, with_spins.gyro_scale)
    # the switch is the IMU calibration's name, so the batch's off-axis replacement reaches both configurations
    assert not replace(CycleConfig(), accel_from_spins=False).accel_from_spins
    assert not replace(SoakConfig(), accel_from_spins=False).accel_from_spins


def test_an_off_axis_units_spins_serve_its_accelerometer_once_the_lever_arm_and_its_correction_are_modelled(
        ) -> None:
    """The same slot, its spins' reference force now carrying the centripetal force of the nominal lever arm (the
    station file's 0.12 m along the tilt axis) while the unit truly sits 2 mm from it on each axis (a fixture's
    tolerance and the proof mass' place in its case: 44 mg at 270 deg/s). Without the correction the lever
    arm's error lands in the accelerometer's bias, far outside the noise; with it (``lever_arm_free``) the
    slice's and the step's bias and scale are within the statics-only tolerance of the test above, and over 20
    draws the scale's RMS error is below the statics-only fit's (the spins' gravity serves the fit again). The
    base is the ambient calibration, 1e-4 from the slice's matrix, as in production."""
    from tiptrack.procedures.imu_calibration_sequence import platform_centripetal
    from tiptrack.procedures.thermal import fit_step

    scale = np.array([2e-3, -1e-3, 3e-3])
    true_g, true_a = np.eye(3) * (1 + scale)[:, None], np.eye(3) * (1 - scale)[:, None]
    base = ImuCalibration()
    base.accel.matrix = true_a @ np.diag([1 + 1e-4, 1 - 1e-4, 1 + 2e-4])
    bias_g, bias_a = np.radians([0.2, -0.1, 0.3]), np.array([0.05, -0.02, 0.08])
    sigma_g, sigma_a = math.radians(0.002), 2e-5
    nominal = (0.12, 0.0, 0.0)
    true_lever = np.array(nominal) + np.array([2e-3, -2e-3, 2e-3])
    to_imu = MOUNT_S.matrix.T
    tolerance = 5.0 * sigma_a / math.sqrt(5.0 / 9.0)

    def windows(seed: int, free: bool = True) -> list[Window]:
        out = _windows(true_g, true_a, bias_g, bias_a, np.random.default_rng(seed), sigma_g, sigma_a)
        for w in out:
            if w.kind == "rate":
                rate_platform = MOUNT_S.matrix @ w.rate
                w.accel = w.accel + true_a @ (to_imu @ platform_centripetal(rate_platform, tuple(true_lever)))
                w.force = w.force + to_imu @ platform_centripetal(rate_platform, nominal)
                w.lever_arm_free = free
        return out

    for fit in (fit_slice, fit_step):
        uncorrected = fit("s", windows(7, free=False), base, 0.0, 0.0, 0.0, 1.0)
        assert np.abs(uncorrected.accel_bias - bias_a).max() > 100 * tolerance
        errors: dict[bool, list[np.ndarray]] = {True: [], False: []}
        for seed in range(20):
            for spins in (True, False):
                got = fit("s", windows(seed), base, 0.0, 0.0, 0.0, 1.0, accel_from_spins=spins)
                np.testing.assert_allclose(got.accel_bias, bias_a, atol=tolerance)
                np.testing.assert_allclose(got.accel_scale, np.diag(true_a) - 1.0, atol=tolerance / G)
                errors[spins].append(got.accel_scale - (np.diag(true_a) - 1.0))
        rms = {spins: float(np.sqrt(np.mean(np.square(e)))) for spins, e in errors.items()}
        assert rms[True] < rms[False], (fit.__name__, rms)


def test_a_cycles_slices_pool_their_lever_arm_corrections_into_one_and_gain_the_spins_bias_information(
        ) -> None:
    """Twelve slices of one unit sitting 2 mm off its nominal on each axis (the same lever arm at every
    temperature): each slice's own correction has the noise of its twelve spins; pooled (inverse-covariance
    mean) the correction is within four of its sigmas of the truth, and the slices fitted again with it have
    their accelerometer bias closer to the truth (RMS over the slices) than with their own corrections."""
    from tiptrack.procedures.imu_calibration_sequence import platform_centripetal
    from tiptrack.procedures.thermal_cycle import pooled_lever_arm, refit_with_pooled_lever_arm

    scale = np.array([2e-3, -1e-3, 3e-3])
    true_g, true_a = np.eye(3) * (1 + scale)[:, None], np.eye(3) * (1 - scale)[:, None]
    base = ImuCalibration()
    base.accel.matrix = true_a.copy()
    bias_g, bias_a = np.radians([0.2, -0.1, 0.3]), np.array([0.05, -0.02, 0.08])
    sigma_a = 2e-3  # a real unit's window noise: 0.2 mg
    offset_platform = np.array([2e-3, -2e-3, 2e-3])
    to_imu = MOUNT_S.matrix.T
    windows, slices = [], []
    for seed in range(12):
        own = _windows(true_g, true_a, bias_g, bias_a, np.random.default_rng(seed), math.radians(0.002), sigma_a)
        for w in own:
            w.mount = "S"
            if w.kind == "rate":
                w.accel = w.accel + true_a @ (to_imu @ platform_centripetal(MOUNT_S.matrix @ w.rate,
                                                                          tuple(offset_platform)))
                w.lever_arm_free = True
        windows.append(own)
        slices.append(fit_slice(f"s{seed}", own, base, 0.0, 0.0, 0.0, 1.0))
    pooled = pooled_lever_arm(slices)
    assert pooled is not None
    sigma = np.sqrt(np.diag(np.linalg.inv(sum(np.linalg.inv(s.lever_arm_cov) for s in slices))))
    np.testing.assert_array_less(np.abs(pooled - to_imu @ offset_platform), 4 * sigma)
    again = refit_with_pooled_lever_arm(slices, windows, base, 0.0, 0.0)
    rms = {name: float(np.sqrt(np.mean([np.square(s.accel_bias - bias_a) for s in group])))
           for name, group in (("own", slices), ("pooled", again))}
    assert rms["pooled"] < rms["own"], rms
    assert all(np.array_equal(s.lever_arm_m, pooled) for s in again)
    assert pooled_lever_arm([replace(slices[0], lever_arm_m=np.full(3, np.nan))]) is None


def test_the_lever_arm_correction_spans_what_one_spin_direction_can_see() -> None:
    """[w x]^2 annihilates the lever arm's component along w: spins about one direction give the correction two
    columns, about three directions all three (named by axis); statics and on-axis spins give none."""
    from tiptrack.procedures.imu_calibration_estimation import lever_arm_columns

    everything = _windows(np.eye(3), np.eye(3), np.zeros(3), np.zeros(3), np.random.default_rng(1), 1e-5, 1e-5)
    assert lever_arm_columns(everything)[1] == []  # no window is off the axis
    for w in everything:
        w.lever_arm_free, w.mount = True, "S"
    columns, names = lever_arm_columns(everything)
    assert names == ["rSx", "rSy", "rSz"] and columns.shape == (len(everything), 3, 3)
    assert not columns[[w.kind == "static" for w in everything]].any()
    one_tilt = [w for w in everything if w.kind == "static" or w.label.startswith("tilt +0 ")]
    columns, names = lever_arm_columns(one_tilt)
    assert names == ["rS_0", "rS_1"]
    spin = next(w for w in one_tilt if w.kind == "rate")
    along = spin.rate / np.linalg.norm(spin.rate)
    assert np.abs(columns[one_tilt.index(spin)].T @ along).max() < 1e-9  # the columns are normal to the spin axis


def test_the_model_uncertainty_matches_the_scatter_of_repeated_draws() -> None:
    """The covariance is the fit's own (reduced chi^2 scaled): over 200 draws the spread of the model's value at
    the span's end agrees with its reported sigma to the 5 % a 200-draw standard deviation resolves (x 2)."""
    rng = np.random.default_rng(5)
    t = np.concatenate([np.linspace(23, 60, 12), np.linspace(60, -20, 20), np.linspace(-20, 23, 12)])
    rate = np.concatenate([np.full(12, 0.075), np.full(20, -0.05), np.full(12, 0.075)])
    config = ThermalModelConfig(max_order=1)
    values, sigmas = [], []
    for _ in range(200):
        y = 1e-3 + 2e-5 * (t - 25.0) + 0.01 * rate + rng.normal(0.0, 1e-4, t.size)
        model = fit_axis(t, rate, y, None, config, "test")
        values.append(model(np.array([60.0]))[0])
        sigmas.append(model.sigma_at(np.array([60.0]))[0])
    ratio = np.std(values, ddof=1) / np.sqrt(np.mean(np.square(sigmas)))
    assert abs(ratio - 1.0) < 0.10, ratio


def _slices(n_per_leg: int, noise: float, rng: np.random.Generator, legs: tuple[str, ...] = ("heat", "cool", "return")
            ) -> list[SliceResult]:
    """Slices of a synthetic cycle: linear bias and scale over temperature, their per-slice noise ``noise`` (in
    units of the spread: bias spread 0.8 deg/s and 12 mg, scale spread 4000 ppm over -20..60 degC)."""
    ends = {"heat": (23.0, 62.0, 0.075), "cool": (62.0, -22.0, -0.05), "return": (-22.0, 21.0, 0.075)}
    out = []
    for leg in legs:
        a, b, rate = ends[leg]
        for temperature in np.linspace(a, b, n_per_leg):
            d = temperature - 25.0
            gyro_bias = np.radians(0.01 * d) + rng.normal(0.0, noise * math.radians(0.8), 3)
            accel_bias = 0.15e-3 * G * d + rng.normal(0.0, noise * 12e-3 * G, 3)
            scale = 50e-6 * d + rng.normal(0.0, noise * 4000e-6, 3)
            out.append(SliceResult(name=f"{leg} {temperature:.0f}", temperature_c=float(temperature),
                                   temperature_rate_c_s=rate, gyro_bias=gyro_bias, accel_bias=accel_bias,
                                   gyro_scale=scale, accel_scale=scale.copy(), start_s=0.0, end_s=1.0,
                                   gyro_misalignment=rng.normal(0.0, noise * 1e-4, 3),
                                   accel_misalignment=rng.normal(0.0, noise * 1e-4, 3), leg=leg))
    return out


def test_the_stop_rule_waits_for_the_span_and_both_rate_signs_then_for_the_uncertainty_targets() -> None:
    rng = np.random.default_rng(3)
    config = CycleConfig(min_slices=6)
    heat_only = _slices(12, 0.002, rng, legs=("heat",))
    assert not span_covered(np.array([s.temperature_c for s in heat_only]),
                            np.array([s.temperature_rate_c_s for s in heat_only]), -20.0, 60.0, 2.0)
    assert stop_check(heat_only, config).reason == "span not covered"
    # heat then cool covers -22..62 with both signs of dT/dt: precise slices meet every target
    quiet = stop_check(_slices(12, 0.002, rng, legs=("heat", "cool")), config)
    assert quiet.span_covered and quiet.targets_met and quiet.reason == "targets met" and not quiet.over_target
    # the same cycle with slices a hundred times noisier: the terms over their target are named
    noisy = stop_check(_slices(12, 0.2, rng, legs=("heat", "cool")), config)
    assert noisy.span_covered and not noisy.targets_met
    assert "gyro_bias" in noisy.over_target and "accel_scale" in noisy.over_target
    assert noisy.reason == f"{len(noisy.over_target)} terms over target"
    # a tighter target on the misalignment alone stops the quiet cycle on that term only
    strict = stop_check(_slices(12, 0.002, rng, legs=("heat", "cool")),
                        CycleConfig(min_slices=6, targets=StopTargets(gyro_misalignment_deg=1e-7)))
    assert strict.over_target and all(t.startswith("gyro_misalignment.") for t in strict.over_target)


def test_the_stop_rule_wants_both_signs_of_the_temperature_rate() -> None:
    t = np.linspace(-22.0, 62.0, 30)
    assert not span_covered(t, np.full(30, 0.05), -20.0, 60.0, 2.0)
    assert span_covered(t, np.where(np.arange(30) % 2 == 0, 0.05, -0.05), -20.0, 60.0, 2.0)
    assert not span_covered(np.linspace(-15.0, 62.0, 30), np.where(np.arange(30) % 2 == 0, 0.05, -0.05), -20.0,
                            60.0, 2.0)


def test_a_cycle_configuration_with_room_outside_the_span_is_refused() -> None:
    with pytest.raises(ValueError, match="room_c 70"):
        CycleConfig(room_c=70.0)
    with pytest.raises(ValueError, match="targets.bias_fraction"):
        StopTargets(bias_fraction=0.0)


def test_the_emulated_misalignment_changes_with_temperature_per_seed_and_switches_off() -> None:
    from tiptrack.emulators.imu_thermal_misalignment import ThermalMisalignment, ThermalMisalignmentConfig
    from tiptrack.imu_specs import load_spec
    from tiptrack.emulators.imu_physics import ImuErrorConfig, ImuPhysics, ImuPhysicsConfig

    spec = load_spec("3dm-gx1")
    one = ThermalMisalignment(ThermalMisalignmentConfig(), 1, spec, ImuErrorConfig())
    again = ThermalMisalignment(ThermalMisalignmentConfig(), 1, spec, ImuErrorConfig())
    other = ThermalMisalignment(ThermalMisalignmentConfig(), 2, spec, ImuErrorConfig())
    np.testing.assert_array_equal(one.coefficients["gyro"], again.coefficients["gyro"])
    assert not np.allclose(one.coefficients["gyro"], other.coefficients["gyro"])
    k = one.coefficients["accel"]
    np.testing.assert_array_equal(k, k.T)  # an angle change between axes, no rotation of the triad
    assert np.all(np.diag(k) == 0.0)
    np.testing.assert_array_equal(one.matrix_at("gyro", spec.reference_temperature_c), np.zeros((3, 3)))
    # applied: 60 degC away from the reference, a spin about x shows on y and z by k * 35 degC
    h = 0.01
    true = np.tile([math.radians(270.0) * h, 0.0, 0.0], (4, 1))
    dtheta, _ = one.apply(true.copy(), np.zeros((4, 3)), true, np.zeros((4, 3)), np.full(4, 60.0), h)
    lsb = 2.0 * float(spec.gyro.range) / 2.0**int(spec.gyro.resolution_bits) * h
    k_gyro = one.coefficients["gyro"]
    np.testing.assert_allclose(dtheta[:, 1:] - true[:, 1:], np.outer(np.ones(4), k_gyro[1:, 0] * 35.0) * true[0, 0],
                               atol=lsb)
    # the switch, and the model's thermal switch, turn it off; on by default
    assert ImuPhysics(ImuPhysicsConfig()).thermal_misalignment is not None
    off = ThermalMisalignmentConfig(enabled=False)
    assert ImuPhysics(ImuPhysicsConfig(thermal_misalignment=off)).thermal_misalignment is None
    assert ImuPhysics(ImuPhysicsConfig(errors=ImuErrorConfig(thermal=False))).thermal_misalignment is None


@pytest.mark.timeout(300)
def test_a_short_cycle_on_the_serial_bench_heats_cools_returns_and_records_why_it_stopped() -> None:
    """The cycle's loop on the emulated serial bench at a small scale (18..30 degC at 5 degC/min in a quick chamber,
    a short slice of three statics and two spin tilts at 50 Hz): the legs in
    order heat, cool, return, the stop reason recorded, the slices' raw windows and results sunk, the unit back
    near room temperature, and a record judged by the limits file's thermal_cycle limits. Unreachable targets
    make it run its one cycle to the end and say which terms missed."""
    from tiptrack.procedures.thermal_cycle import run_thermal_cycle
    from tiptrack_testing.emulated_bench import EmulatedBench
    from tiptrack_testing.imu_calibration_truth import true_calibration

    written: list[str] = []
    from tiptrack.emulators.chamber_physics import ChamberSpec

    # a quick chamber (the loop's logic does not need the real one's lags: tens of minutes per leg)
    quick = ChamberSpec(natural_period_s=60.0, max_heating_c_per_min=10.0, max_cooling_c_per_min=10.0,
                        case_time_constant_s=30.0)
    with EmulatedBench(seed=4, speed=None, chamber=quick) as bench:
        sequence = replace(slice_sequence(), static_tilts_deg=(-90.0, 0.0, 90.0), static_dwell_s=3.0,
                           spin_tilts_deg={"S": (0.0, 90.0)}, spin_segment_s=3.0, rate_hz=50.0)
        config = CycleConfig(calibration=true_calibration(bench.emulator.bench.imu), low_c=18.0, high_c=30.0,
                             overshoot_c=3.0, end_margin_c=1.0, heat_rate_c_per_min=5.0, cool_rate_c_per_min=5.0,
                             span_margin_c=1.5, return_tolerance_c=2.0,
                             max_cycles=1, min_slices=4, model=ThermalModelConfig(min_span_c=8.0),
                             targets=StopTargets(bias_fraction=1e-6), sequence=sequence)
        result = run_thermal_cycle(bench, config, raw_sink=lambda name, _arrays: written.append(name))
        final_c = float(bench.truth()["imu"]["sensor_temperature_c"])
    assert [leg["leg"] for leg in result.legs] == ["heat 0", "cool 0", "return 0"]
    assert all(leg["slices"] > 0 for leg in result.legs)
    assert result.stop is not None and not result.stop.targets_met
    assert result.stop.reason.startswith("cycles exhausted (1): ") and "gyro_bias" in result.stop.reason
    temps = np.array([s.temperature_c for s in result.steps])
    assert temps.max() >= 30.0 - config.span_margin_c and temps.min() <= 18.0 + config.span_margin_c
    assert abs(final_c - 23.0) <= config.return_tolerance_c + 1.0
    print(f"simulated {result.simulated_s:.0f} s, {len(result.steps)} slices, wall {result.wall_s:.0f} s")
    assert any(name.endswith("/result") for name in written) and len(written) > 10 * len(result.steps)
    record = {m["name"]: m for m in result.to_record()}
    assert record["thermal_cycle.stop_reason"]["value"] == result.stop.reason
    assert record["thermal_cycle.gyro.bias_uncertainty_fraction"]["high"] == 0.10
    assert record["thermal_cycle.accel.misalignment_sigma_max.xy"]["high"] is not None
    assert "misalignment" in result.to_calibration()["thermal"]["cycle"]


def test_a_batch_gives_an_off_axis_units_imu_sequences_its_slots_lever_arm() -> None:
    """The batch's phases for one unit (BatchRunner._registry): for a slot with a lever arm every IMU sequence
    (the IMU calibration's, the cycle's, the soak's, and the ramp job's) comes with that lever arm, so that its spins
    carry the centripetal force and the accelerometer keeps them; for a slot on the axis every one keeps the
    sequence's default (the axis, its correction fitted); the accelerometer is fitted from the spins too either
    way; and the cycle does not stop early
    in a batch (the lead's stop is the first slot's)."""
    from tiptrack.limits import load_limits
    from tiptrack.run.batch import BatchRunner, BatchSettings
    from tiptrack.run.phases import PhaseContext
    from tiptrack.run.registry import default_registry

    runner = BatchRunner(BatchSettings(batch="TT-000001..TT-000002", out=Path("unused")), default_registry(),
                         open_station=None)  # type: ignore[arg-type]
    context = PhaseContext(station=None, seed=1, tool_serial="TT-000001", limits=load_limits(None))
    names = ("imu_calibration", "thermal_cycle", "thermal_soak", "thermal_ramp")
    for lever_arm in ((0.12, 0.0, 0.0), None):
        phases = {p.name: p for p in runner._registry(lever_arm)}
        for name in names:
            made = phases[name].make_config(context)
            made = getattr(made, "config", made)  # the ramp's job carries its configuration
            assert made.sequence.lever_arm_m == (lever_arm or (0.0, 0.0, 0.0)), (name, lever_arm)
            assert made.accel_from_spins is True
        # the cycle runs to its end in a batch, so that every replay follows the lead's tape
        assert phases["thermal_cycle"].make_config(context).stop_early is False
    assert CycleConfig().stop_early is True
