"""Comparison of a calibration with the emulated IMU's truth (tests and the acceptance figures only).

Truth, from the emulator (never from the drivers):
* the matrix, asymmetry and quadratic terms from ``ImuPhysics.parameters`` (converted exactly by
  ``ImuCalibration.from_core_dict``), with the scale factor taken at the test's mean sensor temperature (the
  unit's thermal scale-factor term moves it by 50 ppm/degC per sigma);
* the bias: the model's total additive bias of every sample batch over the test (``ImuSampleBatch``), averaged,
  minus the g-sensitivity's share for the gyro (the emulator's gyro bias includes G f for the sample's specific
  force, which the calibration estimates as G, not as bias).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tiptrack.procedures.imu_calibration_model import ImuCalibration

MG = 9.80665e-3
DPS = math.pi / 180.0


class TruthRecorder:
    """Subscribes to the emulated IMU's batches; ``stop()`` returns the averaged truth."""

    def __init__(self, imu_physics: Any) -> None:
        self.imu_physics = imu_physics
        self.queue = imu_physics.subscribe()
        g = np.asarray(imu_physics.parameters.to_dict()["g_sensitivity"], dtype=float)
        self._g = g
        self.gyro: list[np.ndarray] = []
        self.accel: list[np.ndarray] = []
        self.temperature: list[float] = []
        self.samples: list[int] = []  # per batch: the world's steps differ in length (World, "Longer steps")
        self.end_ns: list[int] = []

    def drain(self) -> None:
        for batch in self.queue.take_until(2**62):
            force = batch.true_dvel[-1] / batch.dt_s
            self.gyro.append(batch.true_gyro_bias - self._g @ force)
            self.accel.append(batch.true_accel_bias.copy())
            self.temperature.append(float(batch.temperature_c.mean()))
            self.samples.append(int(batch.t_ns.shape[0]))
            self.end_ns.append(int(batch.t_ns[-1]))

    def stop(self, span_ns: tuple[int, int] | None = None) -> TruthAverage:
        """The batches' biases (each at the end of its batch) weighted by the time the batch spans; with
        ``span_ns`` (the test's first window start to last window end, ``ImuCalibrationResult.span_ns``) only
        the batches that end inside it."""
        self.drain()
        self.imu_physics.unsubscribe(self.queue)
        w = np.asarray(self.samples, dtype=float)
        if span_ns is not None:
            end = np.asarray(self.end_ns)
            w = np.where((end > span_ns[0]) & (end <= span_ns[1]), w, 0.0)
            if not w.any():
                raise ValueError("no IMU batch of the emulator falls inside the test's span")
        return TruthAverage(gyro_bias=np.average(self.gyro, axis=0, weights=w),
                            accel_bias=np.average(self.accel, axis=0, weights=w),
                            temperature_c=float(np.average(self.temperature, weights=w)),
                            gyro_bias_spread=np.ptp(self.gyro, axis=0), accel_bias_spread=np.ptp(self.accel, axis=0))


@dataclass
class TruthAverage:
    gyro_bias: np.ndarray
    accel_bias: np.ndarray
    temperature_c: float
    gyro_bias_spread: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel_bias_spread: np.ndarray = field(default_factory=lambda: np.zeros(3))


@dataclass
class CalibrationErrors:
    """Estimate - truth: scale factors (ppm), misalignments (deg, off-diagonal of M_ij / M_ii), biases
    (mg, deg/s)."""

    accel_scale_ppm: np.ndarray
    gyro_scale_ppm: np.ndarray
    accel_misalignment_deg: np.ndarray
    gyro_misalignment_deg: np.ndarray
    accel_bias_mg: np.ndarray
    gyro_bias_dps: np.ndarray

    def worst(self) -> dict[str, float]:
        off = ~np.eye(3, dtype=bool)
        return {
            "accel_scale_ppm": float(np.abs(self.accel_scale_ppm).max()),
            "gyro_scale_ppm": float(np.abs(self.gyro_scale_ppm).max()),
            "accel_misalignment_deg": float(np.abs(self.accel_misalignment_deg[off]).max()),
            "gyro_misalignment_deg": float(np.abs(self.gyro_misalignment_deg[off]).max()),
            "accel_bias_mg": float(np.abs(self.accel_bias_mg).max()),
            "gyro_bias_dps": float(np.abs(self.gyro_bias_dps).max()),
        }


def true_calibration(imu_physics: Any) -> ImuCalibration:
    reference = float(imu_physics.spec.reference_temperature_c)
    return ImuCalibration.from_core_dict(imu_physics.parameters.to_dict(), reference)


def compare(estimate: ImuCalibration, imu_physics: Any, truth: TruthAverage) -> CalibrationErrors:
    true = true_calibration(imu_physics)
    t = truth.temperature_c

    def matrix_errors(est_m: np.ndarray, true_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        scale = (np.diag(est_m) - np.diag(true_m)) * 1e6
        mis_e = est_m / np.diag(est_m)[:, None]
        mis_t = true_m / np.diag(true_m)[:, None]
        mis = np.degrees(mis_e - mis_t)
        np.fill_diagonal(mis, 0.0)
        return scale, mis

    a_scale, a_mis = matrix_errors(estimate.accel.matrix_at(estimate.temperature_c), true.accel.matrix_at(t))
    g_scale, g_mis = matrix_errors(estimate.gyro.matrix_at(estimate.temperature_c), true.gyro.matrix_at(t))
    a_bias = estimate.accel.bias_at(np.array([estimate.temperature_c]))[0]
    g_bias = estimate.gyro.bias_at(np.array([estimate.temperature_c]))[0]
    return CalibrationErrors(
        accel_scale_ppm=a_scale, gyro_scale_ppm=g_scale, accel_misalignment_deg=a_mis, gyro_misalignment_deg=g_mis,
        accel_bias_mg=(a_bias - truth.accel_bias) / MG, gyro_bias_dps=(g_bias - truth.gyro_bias) / DPS)


# ------------------------------------------------------------------------------------------------ thermal
def true_thermal_bias(imu_physics: Any, triad: str, temperature_c: np.ndarray) -> np.ndarray:
    """The unit's deterministic bias over temperature (turn-on + thermal polynomial; no wander), N x 3, SI."""
    p = imu_physics.parameters.to_dict()[triad]
    d = np.asarray(temperature_c, dtype=float)[:, None] - float(imu_physics.spec.reference_temperature_c)
    coefficients = np.asarray(p["bias_temperature"], dtype=float)  # 3 x order, column k: dT^(k+1)
    out = np.broadcast_to(np.asarray(p["turn_on_bias"], dtype=float), (d.shape[0], 3)).copy()
    for k in range(coefficients.shape[1]):
        out += coefficients[:, k] * d ** (k + 1)
    return out


def _vector_spread(values: np.ndarray) -> float:
    """max over pairs of |v_i - v_j| (Euclidean over the axes)."""
    diff = values[:, None, :] - values[None, :, :]
    return float(np.sqrt((diff**2).sum(axis=-1)).max())


@dataclass
class ThermalBiasCheck:
    """Over the temperature grid: spread of the true bias (uncompensated) and of true minus the model's bias
    (compensated), per triad (vector spread, the triad's units: mg, deg/s) and per axis."""

    triad: str
    uncompensated: float
    compensated: float
    per_axis_uncompensated: np.ndarray
    per_axis_compensated: np.ndarray

    @property
    def fraction(self) -> float:
        return self.compensated / self.uncompensated


def thermal_bias_check(model: Any, imu_physics: Any, triad: str, low_c: float = -20.0, high_c: float = 60.0
                       ) -> ThermalBiasCheck:
    grid = np.linspace(low_c, high_c, 81)
    unit = MG if triad == "accel" else DPS
    truth = true_thermal_bias(imu_physics, triad, grid) / unit
    predicted = getattr(model, triad).bias_at(grid) / unit
    residual = truth - predicted
    return ThermalBiasCheck(triad=triad, uncompensated=_vector_spread(truth), compensated=_vector_spread(residual),
                            per_axis_uncompensated=np.ptp(truth, axis=0), per_axis_compensated=np.ptp(residual, axis=0))
