"""The emulated table's geometric errors (turntable_geometry.py): with none, the general kinematics are the exact
table's; the platform's rate and its derivative are those of its attitude (C' = -[w x] C, w' = dw/dt); a level
error tilts gravity on a still table by its angle and a non-orthogonal tilt axis puts the azimuth rate partly
along it; the IMU reads all of it; a station draws its own table from its seed, deterministically, at the
configured sigmas, and the station file's switch gives the exact one."""

from __future__ import annotations

import numpy as np
import pytest

from tiptrack.emulators.imu_physics import ImuPhysics, ImuPhysicsConfig
from tiptrack.emulators.turntable_geometry import ARCSEC, TableGeometry, TableGeometryConfig
from tiptrack.emulators.turntable_physics import TurntablePhysics
from tiptrack.station import load_station
from tiptrack.station.factory import emulator_spec

GRAVITY = 9.80665


def _motion(n: int = 801) -> tuple[np.ndarray, ...]:
    t = np.linspace(0.0, 2.0, n)
    th1, w1, a1 = 3.0 * t + 0.5 * t**2, 3.0 + t, np.ones_like(t)
    th2, w2, a2 = 0.7 * np.sin(2 * t), 1.4 * np.cos(2 * t), -2.8 * np.sin(2 * t)
    return t, th1, w1, a1, th2, w2, a2


def test_with_no_error_the_kinematics_are_the_exact_tables() -> None:
    _, th1, w1, a1, th2, w2, a2 = _motion(50)
    platform_from_nav, omega, omega_dot = TableGeometry().platform(th1, w1, a1, th2, w2, a2)
    s2, c2 = np.sin(th2), np.cos(th2)
    np.testing.assert_allclose(omega, np.stack([w2, s2 * w1, c2 * w1], axis=1), atol=1e-15)
    np.testing.assert_allclose(omega_dot, np.stack([a2, c2 * w2 * w1 + s2 * a1, -s2 * w2 * w1 + c2 * a1], axis=1),
                               atol=1e-14)
    gravity = platform_from_nav @ np.array([0.0, 0.0, -GRAVITY])
    np.testing.assert_allclose(gravity, -GRAVITY * np.stack([0 * s2, s2, c2], axis=1), atol=1e-12)


def test_the_rate_and_its_derivative_are_those_of_the_attitude() -> None:
    """Through a drawn table with errors 100 times the default (so that they show): C' = -[w x] C and w' = dw/dt,
    by central differences (their own error is O(dt^2), ~1e-5 here)."""
    t, *motion = _motion()
    big = TableGeometry.drawn(TableGeometryConfig(level_sigma_arcsec=500.0, orthogonality_sigma_arcsec=500.0), 3)
    c, omega, omega_dot = big.platform(*motion)
    dc = np.gradient(c, t, axis=0)
    wx = np.zeros_like(c)
    wx[:, 0, 1], wx[:, 0, 2], wx[:, 1, 2] = -omega[:, 2], omega[:, 1], -omega[:, 0]
    wx -= np.swapaxes(wx, 1, 2)
    np.testing.assert_allclose((dc + wx @ c)[2:-2], 0.0, atol=2e-4)
    np.testing.assert_allclose(np.gradient(omega, t, axis=0)[2:-2], omega_dot[2:-2], atol=2e-4)
    np.testing.assert_allclose(c @ np.swapaxes(c, 1, 2), np.broadcast_to(np.eye(3), c.shape), atol=1e-14)


def test_a_level_error_tilts_gravity_and_a_skew_tilt_axis_carries_azimuth_rate() -> None:
    """A still, level table whose azimuth axis leans 10 arc-seconds about nav x: the IMU reads gravity 10" off the
    platform's z, towards its -y. A tilt axis d = 10" out of orthogonal, tilted to 90 deg: the azimuth axis seen
    from the platform is (sin d cos d, cos d, sin^2 d) instead of (0, 1, 0), so an azimuth spin of 100 deg/s puts
    sin(2d)/2 of it along the platform's x, and gravity likewise."""
    lean, skew = 10 * ARCSEC, 10 * ARCSEC
    leaning = TurntablePhysics(geometry=TableGeometry(level_rad=(lean, 0.0)))
    omega, force, _ = ImuPhysics(ImuPhysicsConfig(earth_rate=False), leaning).kinematics(np.array([5.0]))
    np.testing.assert_allclose(force[0], GRAVITY * np.array([0.0, -np.sin(lean), -np.cos(lean)]), atol=1e-12)
    np.testing.assert_allclose(omega[0], 0.0, atol=1e-15)

    skewed = TurntablePhysics(geometry=TableGeometry(non_orthogonality_rad=skew))
    for axis in skewed.axis:
        axis.motor_on = True
    skewed.axis[1].plan_move(0.0, 90.0, 90.0, 1000.0, 1000.0)  # tilt to 90 deg, settled by t = 10 s
    skewed.axis[0].plan_velocity(10.0, 100.0, 1000.0)
    azimuth = np.array([np.sin(skew) * np.cos(skew), np.cos(skew), np.sin(skew) ** 2])
    omega, force, _ = ImuPhysics(ImuPhysicsConfig(earth_rate=False), skewed).kinematics(np.array([20.0]))
    np.testing.assert_allclose(omega[0], np.radians(100.0) * azimuth, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(force[0], -GRAVITY * azimuth, rtol=1e-9, atol=1e-12)


def test_a_station_draws_its_own_table_and_the_switch_makes_it_exact() -> None:
    draws = np.array([[*g.level_rad, g.non_orthogonality_rad]
                      for g in (TableGeometry.drawn(TableGeometryConfig(), seed) for seed in range(400))]) / ARCSEC
    assert np.std(draws, axis=0) == pytest.approx([5.0, 5.0, 5.0], rel=0.15)  # 400 draws: 3.5 % per sigma
    assert TableGeometry.drawn(TableGeometryConfig(), 9) == TableGeometry.drawn(TableGeometryConfig(), 9)
    assert TableGeometry.drawn(TableGeometryConfig(enabled=False), 9).exact
    config = load_station("emulated")
    assert emulator_spec(config, seed=9).bench.table_geometry == TableGeometry.drawn(TableGeometryConfig(), 9)
    exact = config.model_copy(update={"emulator": config.emulator.model_copy(update={"table_geometry": False})})
    assert emulator_spec(exact, seed=9).bench.table_geometry.exact
