"""The offset between the stage's clock (the host-side times of its SYNCs) and the tracker's (the IMU's device
time, on which the filter runs), from a trial's own data.

The stage's encoders give the tool's attitude at every SYNC, hence its body rate ``w_ref(t)``; the gyros measure
the same rate on the tracker's clock. With the offset ``d`` (the reference's instant of a sample the tracker
stamps ``t`` is ``t + d``):

    dtheta_k / h = w_ref(t_k - h/2 - tau_g + d) + b + noise

for the increment ``dtheta_k`` over (t_k - h, t_k] (its midpoint), ``tau_g`` the gyro's bandwidth filter delay
(the IMU model's, tip_estimation.sensor_delays_s) and ``b`` the residual gyro bias. Gauss-Newton on (d, b), the
reference rate interpolated by a cubic spline of the attitude; linearized, each sample contributes
``w_ref'(t) d``: the hand-like tremor (up to 17 Hz, rates of ten degrees a second) makes the rate's derivative
large, so the offset is fixed to microseconds by a minute of data. Its sigma is the larger of the
least-squares one and a delete-a-block jackknife's over ``blocks`` stretches of time (the residual's slow
parts: bias wander, the reference's own errors).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation


@dataclass(frozen=True)
class TimeOffset:
    offset_s: float  # the reference's time of a tracker instant t is t + offset_s
    sigma_s: float
    gyro_bias_rad_s: np.ndarray
    residual_rms_rad_s: float
    samples: int


def body_rate(t_s: np.ndarray, c_nb: np.ndarray) -> CubicSpline:
    """The body rate w_b(t) from attitudes C_nb (n, 3, 3) at times t_s: at each inner sample the central
    difference log(C_{k-1}^T C_{k+1}) / (t_{k+1} - t_{k-1}), through a cubic spline (its ``derivative()`` is the
    rate's)."""
    step = Rotation.from_matrix(np.einsum("nji,njk->nik", c_nb[:-2], c_nb[2:])).as_rotvec()
    return CubicSpline(t_s[1:-1], step / (t_s[2:] - t_s[:-2])[:, None], axis=0)


def estimate_time_offset(reference_t_s: np.ndarray, reference_c_nb: np.ndarray, imu_t_s: np.ndarray,
                         dtheta: np.ndarray, dt_s: float, gyro_delay_s: float = 0.0, blocks: int = 6,
                         iterations: int = 8) -> TimeOffset:
    """The offset of the stage's clock from the tracker's (see the module text). ``reference_*``: the reference
    attitude at the SYNCs' host times; ``imu_t_s``/``dtheta``: the calibrated gyro increments and their end
    times on the tracker's clock."""
    rate = body_rate(np.asarray(reference_t_s, dtype=float), np.asarray(reference_c_nb, dtype=float))
    rate_dot = rate.derivative()
    measured = np.asarray(dtheta, dtype=float) / dt_s
    mid = np.asarray(imu_t_s, dtype=float) - 0.5 * dt_s - gyro_delay_s
    inside = (mid > reference_t_s[0] + 0.05) & (mid < reference_t_s[-1] - 0.05)

    def solve(select: np.ndarray, offset: float) -> tuple[float, np.ndarray, np.ndarray]:
        for _ in range(iterations):
            t = mid[select] + offset
            predicted, slope = rate(t), rate_dot(t)
            n = predicted.shape[0]
            a = np.zeros((3 * n, 4))
            a[:, 0] = slope.reshape(-1)
            a[:, 1:] = np.tile(np.eye(3), (n, 1))
            r = (measured[select] - predicted).reshape(-1)
            x, *_ = np.linalg.lstsq(a, r, rcond=None)
            offset += float(x[0])
            if abs(x[0]) < 1e-9:
                break
        t = mid[select] + offset
        residual = measured[select] - rate(t)
        bias = residual.mean(axis=0)
        return offset, bias, residual - bias

    indices = np.flatnonzero(inside)
    if indices.size < 50:
        raise ValueError(f"too few gyro samples overlap the stage's record ({indices.size})")
    offset, bias, residual = solve(inside, 0.0)
    t = mid[inside] + offset
    slope = rate_dot(t)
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
