"""A trial run scored against the stage's encoders: the reference at the tracker's epochs, the time offset between
the two clocks, the errors, and the reference's uncertainty for the decision rule.

1. The reference pose at every SYNC from the encoders (reference_model.reference_pose, with the registration).
2. The offset between the stage's clock and the tracker's, from this run's gyros against the reference's body
   rate (time_alignment.estimate_time_offset), with its sigma.
3. The reference at the tracker's epochs: the SYNC times moved onto the tracker's clock, the tip by a cubic
   spline and the attitude by a spherical linear interpolation between SYNCs (4 ms apart: at 17 Hz tremor of
   0.2 mm the spline's error is below a micrometre).
4. The tip and attitude errors of the fused solution against it, and the budget (reference_budget) over the
   scored epochs: the run's tip RMS and attitude RMS each with its expanded uncertainty U (k = 2).
5. The tool's gyro calibration against the reference: each calibrated gyro increment against the reference's
   body rate integrated over the same interval (``gyro_scale_against_reference``): per body axis the slope
   through the origin (with an intercept for the bias left), and its sigma from the scatter of six blocks of
   time. The encoders' attitude is good to micro-radians, so a 1 % scale error stands out by tens of sigma where
   the cameras' shaft directions could only just resolve it. An axis the stage does not turn the tool about
   (the tool's own axis: the wrist has roll and pitch) is reported as not excited.
6. The tool's lever arm (IMU -> tip, the tip calibration's) against the reference
   (``lever_arm_against_reference``): the accelerometers measure the specific force at the IMU, whose velocity
   is the reference tip's less C (w x l). Each calibrated velocity increment is predicted from the reference,
   C_mid^T (dv_imu - g dt), with the lever arm as calibrated, through the accelerometers' bandwidth filter; the
   residuals are regressed on what a lever-arm error dl would add, -C_mid^T d[C (w x dl)] (the wrist's tremor
   makes it large: tens of rad/s^2), with a bias. The cameras fix the tip itself, so a wrong lever arm hardly
   moves the fused tip while the cameras see it; it shows when they do not (an outage, the coast) and here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline, PPoly
from scipy.spatial.transform import Rotation, Slerp

from tiptrack.devices.interfaces import StageRecord
from tiptrack.frames import attitude_error_deg
from tiptrack.procedures.reference_budget import ReferenceBudget, reference_budget
from tiptrack.procedures.reference_model import Registration, reference_pose
from tiptrack.procedures.time_alignment import TimeOffset, body_rate, estimate_time_offset
from tiptrack.stage_kinematics import StageKinematics


@dataclass(frozen=True)
class ReferenceTrack:
    """The reference at the tracker's epochs ``t_s`` (tracker clock): tip (n, 3), C_nb (n, 3, 3), the encoder
    positions (axis -> (n,)), the tip's velocity (n, 3) and the body rate (n, 3)."""

    t_s: np.ndarray
    tip_n: np.ndarray
    c_nb: np.ndarray
    positions: dict[str, np.ndarray]
    tip_velocity_n: np.ndarray
    body_rate_b: np.ndarray
    offset: TimeOffset
    body_rate: PPoly | None = None  # the reference's body rate on the tracker's clock (rad/s)
    gyro_increments: np.ndarray | None = None  # (m, 3): what ideal gyros would give at the IMU's epochs (rad)
    tip_spline: CubicSpline | None = None  # the reference tip on the tracker's clock (nav, m)
    attitude_interpolator: Slerp | None = None  # the reference C_nb on the tracker's clock


def reference_track(kinematics: StageKinematics, record: StageRecord, registration: Registration, epochs_s: np.ndarray,
                    imu_t_s: np.ndarray, dtheta: np.ndarray, dt_s: float, gyro_delay_s: float,
                    sensor_filter: Callable[[np.ndarray], np.ndarray] | None = None) -> ReferenceTrack:
    """The reference at ``epochs_s`` (tracker clock) from a streaming record, its clock aligned by the gyros
    (``sensor_filter``: their bandwidth filter, else the single ``gyro_delay_s``)."""
    sync_s = record.sync_t_ns.astype(float) * 1e-9
    complete = np.all([np.isfinite(record.positions[a]) for a in record.axes], axis=0)
    sync_s = sync_s[complete]
    positions = {a: record.positions[a][complete] for a in record.axes}
    at_sync = reference_pose(kinematics, positions, registration)
    offset = estimate_time_offset(sync_s, at_sync.c_nb, imu_t_s, dtheta, dt_s, gyro_delay_s=gyro_delay_s,
                                  sensor_filter=sensor_filter)
    on_tracker = sync_s - offset.offset_s  # the tracker's instant of each SYNC's encoder sample
    t = np.clip(np.asarray(epochs_s, dtype=float), on_tracker[0], on_tracker[-1])
    tip = CubicSpline(on_tracker, at_sync.tip_n, axis=0)
    attitude = Slerp(on_tracker, Rotation.from_matrix(at_sync.c_nb))
    axes = {a: CubicSpline(on_tracker, v)(t) for a, v in positions.items()}
    rate = body_rate(on_tracker, at_sync.c_nb)
    # ideal gyros on the same clock: the rate integrated over each IMU interval, through the gyros' filter
    integral = rate.antiderivative()
    end = np.clip(np.asarray(imu_t_s, dtype=float) - (0.0 if sensor_filter is not None else gyro_delay_s),
                  rate.x[0] + dt_s, rate.x[-1])
    increments = integral(end) - integral(end - dt_s)
    if sensor_filter is not None:
        increments = sensor_filter(increments)
    return ReferenceTrack(t, tip(t), attitude(t).as_matrix(), axes, tip.derivative()(t),
                          rate(np.clip(t, on_tracker[1], on_tracker[-2])), offset, rate, increments, tip, attitude)


@dataclass(frozen=True)
class GyroScaleCheck:
    """Per body axis: the scale error of the calibrated gyros against the reference (%), its sigma, and whether
    the stage turned the tool about that axis enough to tell (``excited``)."""

    error_pct: np.ndarray
    sigma_pct: np.ndarray
    excited: np.ndarray

    def worst(self) -> tuple[float, float]:
        """The excited axis with the largest |error| (its error and sigma); NaN when none is excited."""
        if not self.excited.any():
            return float("nan"), float("nan")
        i = int(np.flatnonzero(self.excited)[np.argmax(np.abs(self.error_pct[self.excited]))])
        return float(self.error_pct[i]), float(self.sigma_pct[i])


def gyro_scale_against_reference(track: ReferenceTrack, dtheta: np.ndarray, dt_s: float, select: np.ndarray,
                                 min_rate_rms_deg_s: float = 2.0, blocks: int = 6) -> GyroScaleCheck:
    """The check of the module's text: ``dtheta`` the calibrated increments (those ``track`` was built from),
    ``select`` the increments to use (the moving part of the run)."""
    if track.gyro_increments is None:
        raise ValueError("the reference track has no gyro increments")
    use = np.asarray(select, dtype=bool)
    reference = track.gyro_increments[use]
    measured = np.asarray(dtheta, dtype=float)[use]
    error, sigma, excited = np.full(3, np.nan), np.full(3, np.nan), np.zeros(3, dtype=bool)
    if reference.shape[0] < 10 * blocks:
        return GyroScaleCheck(error, sigma, excited)

    def slope(r: np.ndarray, m: np.ndarray) -> float:
        design = np.stack([r, np.ones_like(r)], axis=1)
        return float(np.linalg.lstsq(design, m, rcond=None)[0][0])

    for i in range(3):
        r, m = reference[:, i], measured[:, i]
        excited[i] = math.degrees(float(np.sqrt(np.mean(r**2)))) / dt_s >= min_rate_rms_deg_s
        if not excited[i]:
            continue
        error[i] = 100.0 * (slope(r, m) - 1.0)
        parts = np.array_split(np.arange(r.size), blocks)
        slopes = np.array([slope(r[b], m[b]) for b in parts])
        sigma[i] = 100.0 * float(np.std(slopes, ddof=1) / math.sqrt(blocks))
    return GyroScaleCheck(error, sigma, excited)


@dataclass(frozen=True)
class ScoredErrors:
    tip_error_m: np.ndarray  # (n,) |fused - reference|
    attitude_error_deg: np.ndarray
    budget: ReferenceBudget

    def rms(self, mask: np.ndarray) -> tuple[float, float]:
        return (float(np.sqrt(np.mean(self.tip_error_m[mask] ** 2))),
                float(np.sqrt(np.mean(self.attitude_error_deg[mask] ** 2))))


def score(kinematics: StageKinematics, track: ReferenceTrack, registration: Registration, fused_tip_n: np.ndarray,
          fused_q: np.ndarray, scored: np.ndarray, encoder_step: dict[str, float]) -> ScoredErrors:
    """The fused solution's errors against the reference, and the reference's budget over the scored epochs."""
    tip_error = np.linalg.norm(np.asarray(fused_tip_n) - track.tip_n, axis=1)
    attitude_error = attitude_error_deg(np.asarray(fused_q), track.c_nb)
    positions = {a: v[scored] for a, v in track.positions.items()}
    rate_n = np.einsum("nij,nj->ni", track.c_nb, track.body_rate_b)
    budget = reference_budget(kinematics, positions, registration, encoder_step, track.offset.sigma_s,
                              track.tip_velocity_n[scored], rate_n[scored])
    return ScoredErrors(tip_error, attitude_error, budget)


def decision_margin(value: float, uncertainty: float, limit: float) -> float:
    """How far inside (positive) or outside (negative) the limit the interval value +- U lies."""
    return limit - value - uncertainty if math.isfinite(value) else -math.inf


@dataclass(frozen=True)
class LeverArmCheck:
    """The lever arm's error against the reference: true - calibrated, body axes (m), and its sigma."""

    error_b: np.ndarray
    sigma_b: np.ndarray

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.error_b))


def _jackknife_sigma(solve: Callable[[np.ndarray], np.ndarray], count: int, blocks: int) -> np.ndarray:
    replicates = []
    for part in np.array_split(np.arange(count), blocks):
        keep = np.ones(count, dtype=bool)
        keep[part] = False
        replicates.append(solve(keep))
    r = np.asarray(replicates)
    return np.sqrt((blocks - 1) / blocks * np.sum((r - r.mean(axis=0)) ** 2, axis=0))


def lever_arm_against_reference(track: ReferenceTrack, imu_t_s: np.ndarray, dvel: np.ndarray, dt_s: float,
                                lever_b: np.ndarray, gravity_m_s2: float, select: np.ndarray,
                                accel_filter: Callable[[np.ndarray], np.ndarray] | None = None,
                                blocks: int = 6) -> LeverArmCheck:
    """The check of the module's text: ``dvel`` the calibrated velocity increments ending at ``imu_t_s``
    (tracker clock, one per sample from the stream's start), ``lever_b`` the lever arm the tool is calibrated
    with, ``select`` the increments to use."""
    if track.tip_spline is None or track.attitude_interpolator is None or track.body_rate is None:
        raise ValueError("the reference track has no tip spline, attitude or body rate")
    lo = max(float(track.tip_spline.x[0]), float(track.body_rate.x[0]))
    hi = min(float(track.tip_spline.x[-1]), float(track.body_rate.x[-1]))
    end = np.clip(np.asarray(imu_t_s, dtype=float), lo + dt_s, hi)
    start = end - dt_s
    velocity = track.tip_spline.derivative()
    c_end = track.attitude_interpolator(end).as_matrix()
    c_start = track.attitude_interpolator(start).as_matrix()
    c_mid = track.attitude_interpolator(end - 0.5 * dt_s).as_matrix()
    w_end, w_start = track.body_rate(end), track.body_rate(start)

    def lever_velocity(c: np.ndarray, w: np.ndarray, lever: np.ndarray) -> np.ndarray:  # C (w x l), nav
        return np.einsum("nij,nj->ni", c, np.cross(w, lever))

    def to_body(v_n: np.ndarray) -> np.ndarray:
        return np.einsum("nji,nj->ni", c_mid, v_n)

    def filtered(x: np.ndarray) -> np.ndarray:
        return accel_filter(x) if accel_filter is not None else x

    lever = np.asarray(lever_b, dtype=float)
    gravity = np.array([0.0, 0.0, gravity_m_s2]) * dt_s
    dv_imu = (velocity(end) - velocity(start)) - (lever_velocity(c_end, w_end, lever)
                                                  - lever_velocity(c_start, w_start, lever))
    predicted = filtered(to_body(dv_imu - gravity))
    columns = [filtered(-to_body(lever_velocity(c_end, w_end, e) - lever_velocity(c_start, w_start, e)))
               for e in np.eye(3)]
    use = np.flatnonzero(np.asarray(select, dtype=bool))
    residual = (np.asarray(dvel, dtype=float) - predicted)[use]
    design_l = np.stack([c[use] for c in columns], axis=-1)  # (m, 3 components, 3 lever axes)
    m = use.size
    design = np.zeros((3 * m, 6))
    design[:, :3] = design_l.reshape(3 * m, 3)
    design[:, 3:] = np.tile(np.eye(3) * dt_s, (m, 1))  # the accelerometers' bias left

    def solve(keep: np.ndarray) -> np.ndarray:
        rows = np.repeat(keep, 3)
        return np.linalg.lstsq(design[rows], residual.reshape(-1)[rows], rcond=None)[0][:3]

    estimate = solve(np.ones(m, dtype=bool))
    fitted = design @ np.linalg.lstsq(design, residual.reshape(-1), rcond=None)[0]
    noise = float(np.mean((residual.reshape(-1) - fitted) ** 2))
    ls_sigma = np.sqrt(np.diag(np.linalg.pinv(design.T @ design))[:3] * noise)
    sigma = np.maximum(ls_sigma, _jackknife_sigma(solve, m, blocks)) if blocks >= 3 else ls_sigma
    return LeverArmCheck(estimate, sigma)
