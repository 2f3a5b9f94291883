"""The IMU on the rate table inside the chamber, read through the MIP driver (with a short version of the 2-hour
soak benchmark): the table's rotation is the IMU's true rate (Earth rate off), the chamber's temperature reaches
the sensor through both lags, and the stream loses nothing.

The expected readings are computed here from the unit's drawn parameters (``ImuPhysics.parameters``), by the
model's equations (core/include/tiptrack/imu/imu_error_model.hpp), independently of the C++ code that produced
the samples. The bias drift (a random process, not a configured value) is switched off; every other error is on.
Tolerances are 4 sigma of the mean of the white noise over the averaging time.
"""

from __future__ import annotations

import numpy as np
import pytest

from tiptrack.devices.esp300 import Esp300Config, Esp300Table
from tiptrack.devices.imu_mip import MipImu, MipImuConfig
from tiptrack.devices.watlow_f4 import WatlowF4Chamber, WatlowF4Config
from tiptrack.emulators.imu_physics import EARTH_RATE_RAD_S, ImuErrorConfig, ImuPhysics, ImuPhysicsConfig
from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig
from tiptrack.emulators.turntable_physics import TurntablePhysics

pytestmark = pytest.mark.timeout(90)

SEED = 7  # a unit whose errors stand well clear of the noise (0.41 deg/s at 30 deg/s, 0.58 deg/s at 60 degC)
GRAVITY = 9.80665
REFERENCE_C = 25.0


def _expected_gyro(bench: SerialBench, rate_z_rad_s: float, sensor_c: float, sensor_rate_c_s: float = 0.0) -> np.ndarray:
    """Mean gyro output (rad/s) for a true rate about IMU z, IMU level (specific force [0, 0, -g]), at a
    sensor temperature: (1 + k + k_T dT + a) u + n u^2 + b0 + c1 dT + c2 dT^2 + h dT/dt + G f, with u = the true
    rate (the misalignment moves the z rate by its cosine, < 1e-4 relative, left out)."""
    p = bench.imu.parameters.to_dict()
    g = p["gyro"]
    d_t = sensor_c - REFERENCE_C
    u = np.array([0.0, 0.0, rate_z_rad_s])
    gain = 1.0 + g["scale_factor"] + g["scale_factor_temperature"][:, 0] * d_t + np.sign(u) * g["asymmetry"]
    sensed = gain * u + g["nonlinearity"] * u * u
    bias = g["turn_on_bias"] + g["bias_temperature"][:, 0] * d_t + g["bias_temperature"][:, 1] * d_t**2
    bias = bias + g["bias_hysteresis"] * sensor_rate_c_s
    return sensed + bias + np.asarray(p["g_sensitivity"]) @ np.array([0.0, 0.0, -GRAVITY])


def _mean_tolerance(bench: SerialBench, seconds: float) -> float:
    density = bench.imu.noise_densities["gyro"]["white_noise_density"]  # rad/s/sqrt(Hz)
    return 4.0 * density / np.sqrt(seconds)


def _bench(speed: float, step_ns: int) -> SerialBench:
    config = SerialBenchConfig(
        speed=speed, step_ns=step_ns, serve_gx1=False,
        imu=ImuPhysicsConfig(seed=SEED, errors=ImuErrorConfig(bias_drift=False), earth_rate=False),
    )
    return SerialBench(config)


def test_stream_on_the_spinning_table_averages_to_the_rate_plus_the_configured_bias() -> None:
    with _bench(speed=20.0, step_ns=50_000_000) as bench:
        endpoints = bench.endpoints()
        table = Esp300Table(Esp300Config(endpoints["turntable"]), bench.clock)
        imu = MipImu(MipImuConfig(endpoints["imu"]), bench.clock)
        table.open()
        imu.open()
        table.motor_on(1)
        table.spin(1, 30.0)
        bench.clock.sleep(1.5)  # ramp (0.3 s at 100 deg/s^2) and servo settling
        imu.start_stream(100.0)
        batch = imu.read(2000)
        imu.safe()
        table.safe()
        sensor_c = bench.backdoor.truth()["imu"]["sensor_temperature_c"]

        mean_rate = batch.dtheta.mean(axis=0) / 0.01
        expected = _expected_gyro(bench, np.radians(30.0), sensor_c)
        tolerance = _mean_tolerance(bench, 20.0)
        assert abs(mean_rate[2] - expected[2]) < tolerance, (np.degrees(mean_rate), np.degrees(expected))
        # the configured errors are far outside the noise: the test tells 30 deg/s + bias from 30 deg/s
        assert abs(expected[2] - np.radians(30.0)) > 5 * tolerance
        assert imu.statistics.missing_samples == 0 and imu.statistics.rejected_frames == 0


def test_the_60_c_bias_appears_after_the_thermal_lag() -> None:
    with _bench(speed=600.0, step_ns=500_000_000) as bench:
        endpoints = bench.endpoints()
        chamber = WatlowF4Chamber(WatlowF4Config(endpoints["chamber"], poll_s=10.0), bench.clock)
        imu = MipImu(MipImuConfig(endpoints["imu"]), bench.clock)
        chamber.open()
        imu.open()
        cold = _expected_gyro(bench, 0.0, bench.backdoor.truth()["imu"]["sensor_temperature_c"])
        chamber.ramp_to(60.0, rate_c_per_min=5.0)
        chamber.wait_stable(60.0, tolerance_c=0.3, hold_s=60.0, timeout_s=7200.0)
        early = bench.backdoor.truth()["imu"]["sensor_temperature_c"]
        assert early < 55.0  # the air is at 60 degC, the sensor is still on its way (case and die lags)

        bench.clock.sleep(3000.0)  # about 7 case and 20 die time constants after the air settled
        imu.start_stream(100.0)
        # at 600x the host decodes slower than the world makes samples: allow the backlog in simulated time
        batch = imu.read(3000, timeout_s=600.0)
        truth = bench.backdoor.truth()["imu"]
        imu.safe()
        chamber.safe()

        assert truth["sensor_temperature_c"] == pytest.approx(60.0, abs=0.1)
        hot = _expected_gyro(bench, 0.0, truth["sensor_temperature_c"])
        mean_rate = batch.dtheta.mean(axis=0) / 0.01
        tolerance = _mean_tolerance(bench, 30.0)
        np.testing.assert_allclose(mean_rate, hot, atol=tolerance)
        assert np.abs(hot - cold).max() > 5 * tolerance  # the temperature dependence is what was measured


def test_short_soak_at_60_c_loses_no_sample_and_keeps_order() -> None:
    with _bench(speed=150.0, step_ns=100_000_000) as bench:
        endpoints = bench.endpoints()
        chamber = WatlowF4Chamber(WatlowF4Config(endpoints["chamber"]), bench.clock)
        imu = MipImu(MipImuConfig(endpoints["imu"]), bench.clock)
        chamber.open()
        imu.open()
        chamber.set_setpoint_c(60.0)
        imu.start_stream(100.0)
        total = 30_000  # 5 minutes at 100 Hz (the 2-hour run: tools/bench/bench_soak.py)
        stamps = []
        for _ in range(total // 5000):
            stamps.append(imu.read(5000).t_ns)
        imu.safe()
        chamber.safe()
        t_ns = np.concatenate(stamps)
        assert t_ns.shape[0] == total
        assert np.all(np.diff(t_ns) == 10_000_000)
        statistics = imu.statistics
        assert (statistics.missing_samples, statistics.out_of_order, statistics.rejected_frames) == (0, 0, 0)
        assert bench.backdoor.truth()["endpoints"]["imu"]["overrun_bytes"] == 0


def test_kinematics_of_the_gimbal_and_the_earth_rate_option() -> None:
    table = TurntablePhysics()
    for axis in table.axis:
        axis.motor_on = True
    table.axis[0].plan_move(0.0, 90.0, 90.0, 1000.0, 1000.0)  # azimuth to 90 deg
    table.axis[1].plan_move(0.0, 90.0, 90.0, 1000.0, 1000.0)  # tilt to 90 deg
    t = np.array([10.0])
    still = ImuPhysics(ImuPhysicsConfig(earth_rate=False), table)
    omega, force, _ = still.kinematics(t)
    np.testing.assert_allclose(omega[0], 0.0, atol=1e-12)
    np.testing.assert_allclose(force[0], [0.0, -GRAVITY, 0.0], atol=1e-9)  # tilted: gravity now along -y
    earth = ImuPhysics(ImuPhysicsConfig(earth_rate=True, latitude_deg=45.0), table)
    omega, _, _ = earth.kinematics(t)
    # nav [c, 0, -s] * Omega -> outer axes after 90 deg azimuth [0, -c, -s] -> inner after 90 deg tilt [0, -s, c]
    c = s = np.sqrt(0.5) * EARTH_RATE_RAD_S
    np.testing.assert_allclose(omega[0], [0.0, -s, c], atol=1e-15)
    assert np.linalg.norm(omega[0]) == pytest.approx(EARTH_RATE_RAD_S)
