"""The offset between the stage's clock (the host-side times of its SYNCs) and the tracker's (the IMU's device
time, on which the filter runs), from a trial's own data.

The stage's encoders give the tool's attitude at every SYNC, hence its body rate ``w_ref(t)``; the gyros measure
the same rate on the tracker's clock. With the offset ``d`` (the reference's instant of a sample the tracker
stamps ``t`` is ``t + d``):

    dtheta_k / h = w_ref(t_k - h/2 - tau_g + d) + b + noise

for the increment ``dtheta_k`` over (t_k - h, t_k] (its midpoint), ``tau_g`` the gyro's bandwidth filter delay
(the IMU model's, tip_estimation.sensor_delays_s) and ``b`` the residual gyro bias. A single delay is the
filter's near DC only; at the tremor's frequencies a 30 Hz filter of high order lags by more (half a
millisecond more, which is the whole budget of the alignment), so when the filter is known (``sensor_filter``:
the data sheet's, tip_estimation.gyro_bandwidth_filter) the reference's increments are passed through it
instead, and the model is ``dtheta_k = F[h w_ref(. + d)]_k + h b``. Gauss-Newton on (d, b), the
reference rate the derivative of a cubic spline of the attitude's integral (body_rate); linearized, each sample contributes
``w_ref'(t) d``: the hand-like tremor (up to 17 Hz, rates of ten degrees a second) makes the rate's derivative
large, so the offset is fixed to microseconds by a minute of data. Its sigma is the larger of the
least-squares one and a delete-a-block jackknife's over ``blocks`` stretches of time (the residual's slow
parts: bias wander, the reference's own errors).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline, PPoly
from scipy.spatial.transform import Rotation


@dataclass(frozen=True)
class TimeOffset:
    offset_s: float  # the reference's time of a tracker instant t is t + offset_s
    sigma_s: float
    gyro_bias_rad_s: np.ndarray
    residual_rms_rad_s: float
    samples: int


def body_rate(t_s: np.ndarray, c_nb: np.ndarray) -> PPoly:
    """The body rate w_b(t) from attitudes C_nb (n, 3, 3) at times t_s, as the derivative of a cubic spline of its
    integral: the integral at each sample is the sum of the steps' rotation vectors log(C_k^T C_{k+1}) (what
    gyros integrate, to second order in a step), so the spline's ``antiderivative()`` is the integral itself and
    the rate is not flattened as a finite difference flattens it (a central difference over two 4 ms steps reads
    a 17 Hz tremor 3 % low)."""
    step = Rotation.from_matrix(np.einsum("nji,njk->nik", c_nb[:-1], c_nb[1:])).as_rotvec()
    integral = np.concatenate([np.zeros((1, 3)), np.cumsum(step, axis=0)])
    return CubicSpline(t_s, integral, axis=0).derivative()


def estimate_time_offset(reference_t_s: np.ndarray, reference_c_nb: np.ndarray, imu_t_s: np.ndarray,
                         dtheta: np.ndarray, dt_s: float, gyro_delay_s: float = 0.0, blocks: int = 6,
                         iterations: int = 8, sensor_filter: Callable[[np.ndarray], np.ndarray] | None = None
                         ) -> TimeOffset:
    """The offset of the stage's clock from the tracker's (see the module text). ``reference_*``: the reference
    attitude at the SYNCs' host times; ``imu_t_s``/``dtheta``: the calibrated gyro increments and their end
    times on the tracker's clock, one per sample from the stream's start; ``sensor_filter``: the gyros'
    bandwidth filter (then ``gyro_delay_s`` is not used)."""
    reference_t_s = np.asarray(reference_t_s, dtype=float)
    rate = body_rate(reference_t_s, np.asarray(reference_c_nb, dtype=float))
    rate_dot = rate.derivative()
    measured = np.asarray(dtheta, dtype=float) / dt_s
    mid = np.asarray(imu_t_s, dtype=float) - 0.5 * dt_s - (0.0 if sensor_filter is not None else gyro_delay_s)
    settle = 0.5 if sensor_filter is not None else 0.05  # the filter's start from rest, where the record begins
    inside = (mid > reference_t_s[0] + settle) & (mid < reference_t_s[-1] - 0.05)
    lo, hi = float(rate.x[0]), float(rate.x[-1])

    def model(offset: float, select: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if sensor_filter is None:
            t = mid[select] + offset
            return rate(t), rate_dot(t)
        t = np.clip(mid + offset, lo, hi)  # the whole stream, so that the filter runs over it in order
        return (sensor_filter(rate(t) * dt_s)[select] / dt_s, sensor_filter(rate_dot(t) * dt_s)[select] / dt_s)

    def solve(select: np.ndarray, offset: float) -> tuple[float, np.ndarray, np.ndarray]:
        for _ in range(iterations):
            predicted, slope = model(offset, select)
            n = predicted.shape[0]
            a = np.zeros((3 * n, 4))
            a[:, 0] = slope.reshape(-1)
            a[:, 1:] = np.tile(np.eye(3), (n, 1))
            r = (measured[select] - predicted).reshape(-1)
            x, *_ = np.linalg.lstsq(a, r, rcond=None)
            offset += float(x[0])
            if abs(x[0]) < 1e-9:
                break
        residual = measured[select] - model(offset, select)[0]
        bias = residual.mean(axis=0)
        return offset, bias, residual - bias

    indices = np.flatnonzero(inside)
    if indices.size < 50:
        raise ValueError(f"too few gyro samples overlap the stage's record ({indices.size})")
    offset, bias, residual = solve(inside, 0.0)
    slope = model(offset, inside)[1]
    sigma2 = float(np.mean(residual**2))
    sigma_ls = float(np.sqrt(sigma2 / max(np.sum(slope**2), 1e-30)))
    sigma = sigma_ls
    if blocks >= 3:
        replicates = []
        for part in np.array_split(indices, blocks):
            keep = inside.copy()
            keep[part] = False
            replicates.append(solve(keep, offset)[0])
        r = np.asarray(replicates)
        sigma = max(sigma_ls, float(np.sqrt((blocks - 1) / blocks * np.sum((r - r.mean()) ** 2))))
    return TimeOffset(offset, sigma, bias, float(np.sqrt(sigma2)), int(indices.size))
