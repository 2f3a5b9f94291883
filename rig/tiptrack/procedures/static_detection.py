"""Is a window of IMU samples still (or spinning at a steady rate)? A test with a diagnostic that names the
position and the statistic when it fails.

Statistic: the window is cut into blocks (``block_s``); each block's mean is compared with the window's median
block mean, in units of the standard deviation of one block mean under white noise. That standard deviation
is estimated from the window itself, from first differences of the samples (sigma^2 = var(diff) / 2, which a
slow bias wander or a constant rate does not inflate), times an allowance for the sensor's band-limiting
(correlated neighbouring samples make a block mean noisier than sigma / sqrt(n)): the ratio of the variance of
block means to sigma^2 / n measured on white noise through the model's low-pass is below 2.5 for the 3DM-GX1
filters, so the default threshold of 10 block sigmas corresponds to more than 6 true sigmas. A table still in
motion (a servo that has not settled, a move that has not ended) shows deviations of hundreds.
The accelerometer is tested too: it catches a tilt move that the gyro of a spinning table would hide.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class StaticDetectionError(RuntimeError):
    """A window that should be still (or steady) is not; the message names the position and the statistic."""

    def __init__(self, position: str, sensor: str, axis: str, statistic: float, limit: float, at_s: float) -> None:
        self.position = position
        self.sensor = sensor
        self.axis = axis
        self.statistic = statistic
        self.limit = limit
        self.at_s = at_s
        super().__init__(
            f"position {position!r}: not steady: {sensor} {axis} block-mean deviation {statistic:.1f} sigma "
            f"(limit {limit:g}) at {at_s:.2f} s into the window; the table may not have settled, or the IMU "
            f"moved on its fixture")


@dataclass(frozen=True)
class StaticDetectorConfig:
    block_s: float = 0.5
    threshold_sigma: float = 10.0
    min_blocks: int = 4


@dataclass(frozen=True)
class SteadinessReport:
    statistic: float  # worst block deviation, sigma
    sensor: str
    axis: str
    at_s: float

    def ok(self, limit: float) -> bool:
        return self.statistic <= limit


def steadiness(gyro: np.ndarray, accel: np.ndarray, rate_hz: float,
               config: StaticDetectorConfig = StaticDetectorConfig()) -> SteadinessReport:
    """The worst block-mean deviation over both triads and all axes."""
    block = max(2, int(round(config.block_s * rate_hz)))
    n = gyro.shape[0]
    blocks = n // block
    if blocks < config.min_blocks:
        raise ValueError(f"window of {n} samples is shorter than {config.min_blocks} blocks of {block}")
    worst = SteadinessReport(0.0, "gyro", "x", 0.0)
    for sensor, data in (("gyro", gyro), ("accel", accel)):
        x = data[: blocks * block].reshape(blocks, block, 3)
        means = x.mean(axis=1)
        sigma = np.sqrt(np.var(np.diff(data, axis=0), axis=0) / 2.0) / np.sqrt(block)
        sigma = np.where(sigma > 0, sigma, np.finfo(float).tiny)
        deviation = np.abs(means - np.median(means, axis=0)) / sigma
        k, axis = np.unravel_index(int(np.argmax(deviation)), deviation.shape)
        if deviation[k, axis] > worst.statistic:
            worst = SteadinessReport(float(deviation[k, axis]), sensor, "xyz"[axis], (k + 0.5) * block / rate_hz)
    return worst


def require_steady(position: str, gyro: np.ndarray, accel: np.ndarray, rate_hz: float,
                   config: StaticDetectorConfig = StaticDetectorConfig()) -> SteadinessReport:
    report = steadiness(gyro, accel, rate_hz, config)
    if not report.ok(config.threshold_sigma):
        raise StaticDetectionError(position, report.sensor, report.axis, report.statistic,
                                   config.threshold_sigma, report.at_s)
    return report


def static_intervals(gyro: np.ndarray, rate_hz: float, threshold_rad_s: float = np.radians(1.0),
                     min_s: float = 2.0, block_s: float = 0.25) -> list[tuple[int, int]]:
    """Sample ranges [start, end) of a recording in which the gyro's block means stay within
    ``threshold_rad_s`` of zero rate change (the table at rest or at a constant rate), at least ``min_s``
    long: for segmenting a recording whose plan is not known."""
    block = max(2, int(round(block_s * rate_hz)))
    blocks = gyro.shape[0] // block
    if blocks < 2:
        return []
    means = gyro[: blocks * block].reshape(blocks, block, 3).mean(axis=1)
    steady = np.r_[False, np.all(np.abs(np.diff(means, axis=0)) < threshold_rad_s, axis=1)]
    out = []
    start = None
    for k, s in enumerate(np.r_[steady, False]):
        if s and start is None:
            start = k - 1
        elif not s and start is not None:
            if (k - start) * block >= min_s * rate_hz:
                out.append((start * block, k * block))
            start = None
    return out
