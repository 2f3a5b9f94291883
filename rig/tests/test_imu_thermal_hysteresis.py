"""The emulated IMU's thermal hysteresis loop (imu_thermal_hysteresis.py): heated, the bias sits at +H; cooled, at
-H; after a turn it crosses over within the loop's width, whatever the rate, so that the same temperature reads
2H apart on the two legs; the heights are drawn per unit at the configured sigma from a stream of their own;
with the term off the unit's increments are the model's bit for bit; and the unit on the table carries it."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from tiptrack.emulators.imu_physics import ImuErrorConfig, ImuPhysics, ImuPhysicsConfig
from tiptrack.emulators.imu_thermal_hysteresis import DPS, ThermalHysteresis, ThermalHysteresisConfig

SPEC = SimpleNamespace(gyro=SimpleNamespace(resolution_bits=0, range=100.0),
                       accel=SimpleNamespace(resolution_bits=0, range=100.0))
EXACT = SimpleNamespace(saturation=False, quantization=False)


def _bias(loop: ThermalHysteresis, temperatures: np.ndarray) -> np.ndarray:
    """The gyro x bias the loop adds, sample by sample (one sample a batch), rad/s."""
    out = []
    for t in temperatures:
        dtheta, _ = loop.apply(np.zeros((1, 3)), np.zeros((1, 3)), np.array([t]), 0.01)
        out.append(dtheta[0, 0] / 0.01)
    return np.array(out)


def test_the_loop_is_plus_h_heating_minus_h_cooling_and_crosses_within_its_width() -> None:
    loop = ThermalHysteresis(ThermalHysteresisConfig(), seed=3, spec=SPEC, errors=EXACT)
    h = loop.heights["gyro"][0]
    up = np.linspace(20.0, 60.0, 401)
    down = np.linspace(60.0, 0.0, 601)
    bias = _bias(loop, np.concatenate([up, down]))
    heating, cooling = bias[: up.size], bias[up.size:]
    assert heating[0] == 0.0  # the first temperature is where the play starts
    np.testing.assert_allclose(heating[up >= 22.0], h, rtol=1e-12)  # beyond half the width: saturated
    np.testing.assert_allclose(cooling[down <= 56.0], -h, rtol=1e-12)  # a full width after the turn at 60
    turn = cooling[(down < 60.0) & (down > 56.0)]  # crossing over, monotonically
    assert np.all(np.diff(turn) * np.sign(h) < 0)
    at_40 = heating[np.argmin(abs(up - 40.0))] - cooling[np.argmin(abs(down - 40.0))]
    assert at_40 == pytest.approx(2 * h)


def test_the_heights_are_drawn_per_unit_at_the_configured_sigma() -> None:
    config = ThermalHysteresisConfig()
    draws = np.array([ThermalHysteresis(config, seed, SPEC, EXACT).heights["gyro"] for seed in range(300)]) / DPS
    assert np.std(draws) == pytest.approx(config.gyro_sigma_dps, rel=0.1)  # 900 draws: 2.4 % per sigma
    again = ThermalHysteresis(config, 5, SPEC, EXACT).heights
    assert all(np.array_equal(again[k], ThermalHysteresis(config, 5, SPEC, EXACT).heights[k]) for k in again)
    with pytest.raises(ValueError, match="width_c"):
        ThermalHysteresisConfig(width_c=0.0)


def test_off_the_units_increments_are_the_models_and_on_they_carry_the_loop() -> None:
    """Two units of one seed, still and level at ambient, the quantization off: at the start (the play where the
    temperature is) their increments are equal; a unit whose play state lies 10 degC below its temperature (it
    was heated there) reads +H more on every axis of both triads, the one with the term off does not move."""
    def unit(enabled: bool) -> ImuPhysics:
        return ImuPhysics(ImuPhysicsConfig(seed=4, thermal_hysteresis=ThermalHysteresisConfig(enabled=enabled),
                                           errors=ImuErrorConfig(bias_drift=False, quantization=False)))
    on, off = unit(True), unit(False)
    assert off.thermal_hysteresis is None and on.thermal_hysteresis is not None
    for physics in (on, off):
        physics.step(0, 50_000_000)
    np.testing.assert_array_equal(on.last_batch.dtheta, off.last_batch.dtheta)
    np.testing.assert_array_equal(on.last_batch.dvel, off.last_batch.dvel)
    loop = on.thermal_hysteresis
    loop.state_c = float(on.last_batch.temperature_c[-1]) - 10.0
    for physics in (on, off):
        physics.step(50_000_000, 50_000_000)
    h = on.last_batch.dt_s
    np.testing.assert_allclose((on.last_batch.dtheta - off.last_batch.dtheta) / h,
                               np.broadcast_to(loop.heights["gyro"], off.last_batch.dtheta.shape), atol=1e-12)
    np.testing.assert_allclose((on.last_batch.dvel - off.last_batch.dvel) / h,
                               np.broadcast_to(loop.heights["accel"], off.last_batch.dvel.shape), atol=1e-10)
    assert ImuPhysics(ImuPhysicsConfig(seed=4, errors=ImuErrorConfig(thermal=False))).thermal_hysteresis is None
