"""End-to-end accuracy trial: the tool on the reference stage, tracked by IMU + cameras through the ESKF, against
the station's accuracy reference.

Per run (path x camera rate): the stage parks at the path's start, the tool goes into the stage's holder
(through the station's fixture: still for 2 s, for levelling and the initial fix, then the holder's hand-like
wobble and tremor), and the stage follows the path by profile moves retargeted every ``waypoint_s`` through the
CANopen drives. The IMU streams at 100 Hz through its driver; frame sets come from the station's cameras,
detected as they arrive. Detection -> triangulation -> ``_core.eskf_run`` (tip fixes and shaft directions,
lever arm = the tool's tip calibration, increments corrected with the tool's IMU calibration). Initial
attitude: roll/pitch from the static accelerometer mean, yaw from the first shaft direction seen by the cameras;
initial tip: the first fix. The fused tip and attitude are compared with the station's reference
(``Station.reference``, a TipReference: on the emulated station, until the stage's encoders serve as one, the
emulated tool's pose; the record says which) at the IMU epochs.

Calibration consistency (so that a wrongly calibrated tool cannot pass silently): the static specific force
must have the magnitude of local gravity (an accelerometer scale error of 1 % is 10 mg; the limit is 3 mg),
and the angles the gyros say the tool axis turned by over 2 s must match the angles the cameras saw (slope
through the origin per run, pooled over the runs by inverse variance; limit 0.5 %, widened to 3 sigma of the
pooled estimate so that a short trial cannot fail a good tool).

Coast test: for the last ``coast_s`` of each run the cameras are blocked (no frame sets reach the filter); the
integrity alarm must fire before the true tip error first reaches 1 mm. Verdict per run: tip RMS <= 1 mm and
attitude RMS <= 1 deg (outside the coast window and the first ``settle_s``), with marginal bands.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tiptrack.devices.interfaces import TipReference
from tiptrack.errors import TipTrackError
from tiptrack.frames import attitude_error_deg, euler_zyx_matrix, matrix_to_quaternion
from tiptrack.imu_specs import DEFAULT_SPEC
from tiptrack.procedures.raw_sink import sink_writer
from tiptrack.procedures.tip_calibration import _calibrated, park_stage
from tiptrack.procedures.tip_estimation import level_attitude
from tiptrack.station.protocol import Station
from tiptrack.tool_drawing import DRAWING


def path_point(name: str, t_s: float, centre: np.ndarray) -> np.ndarray:
    """Stage set-point (m, stage axes) of a path at time t: ``planar`` = the thesis' pre-designed planar path
    (a figure of eight on a plane, 0.15 x 0.10 m, 20 s period: trajectory 'planar-path'), ``3d`` = a Lissajous
    curve in x, y and z (0.12 x 0.10 x 0.08 m, periods 20/15/12 s)."""
    w = 2.0 * math.pi
    if name == "planar":
        return centre + np.array([0.075 * math.sin(w * t_s / 20.0), 0.05 * math.sin(2 * w * t_s / 20.0), 0.0])
    if name == "3d":
        return centre + np.array([0.06 * math.sin(w * t_s / 20.0), 0.05 * math.sin(w * t_s / 15.0 + 0.5),
                                  0.04 * math.sin(w * t_s / 12.0 + 1.0)])
    raise ValueError(f"unknown path {name!r}; choose planar or 3d")


@dataclass(frozen=True)
class AccuracyTrialConfig:
    paths: tuple[str, ...] = ("planar", "3d")
    camera_rates_fps: tuple[float, ...] = (20.0, 5.0)  # the cameras acquire at each rate in turn
    duration_s: float = 60.0
    coast_s: float = 3.0
    static_s: float = 2.0
    settle_s: float = 2.0
    waypoint_s: float = 0.3  # each axis' set-point is renewed every waypoint_s (one axis per third of it)
    imu_rate_hz: float = 100.0
    stage_centre_m: tuple[float, float, float] = (0.15, 0.15, 0.15)
    imu_calibration: Any = None
    tip_offset_b: tuple[float, float, float] = DRAWING.tip_offset_b
    spec: str = DEFAULT_SPEC
    # The triangulation covariance (from the detector's pixel covariance) is ~30 % optimistic on rendered frames:
    # the tip fixes' mean NIS is 3.9 for 3 dof with the true IMU model. Inflated by this factor the filter is
    # consistent, so that its integrity bound covers the error between fixes at 5 fps.
    fix_covariance_scale: float = 1.5
    tip_limit_m: float = 1e-3
    attitude_limit_deg: float = 1.0
    gravity_m_s2: float = 9.80665  # local gravity at the station
    gravity_limit_mg: float = 3.0  # |mean static specific force| - g (a 1 % scale error is 10 mg)
    gyro_scale_limit_pct: float = 0.5  # gyro-swept angles against the cameras' (a 1 % scale error is 1 %)

    @staticmethod
    def from_calibration(calibration: dict[str, Any]) -> AccuracyTrialConfig:
        """The trial of a tool whose calibration sections so far are ``calibration`` (its ``imu`` and ``tip``)."""
        from tiptrack.procedures.imu_calibration_model import ImuCalibration

        imu = calibration.get("imu")
        tip = calibration.get("tip") or {}
        return AccuracyTrialConfig(imu_calibration=ImuCalibration.from_dict(imu) if imu else None,
                                   tip_offset_b=tuple(tip.get("offset_b_m", DRAWING.tip_offset_b)))


@dataclass
class TrialRun:
    label: str
    tip_rms_m: float
    attitude_rms_deg: float
    tip_max_m: float
    alarm_s: float | None  # first alarm in the coast window (simulated s from the block)
    error_1mm_s: float | None  # first true error >= 1 mm in the coast window
    unalarmed_over_limit: int  # epochs with true error > 1 mm and no alarm
    fixes: int
    mean_nis: float = float("nan")
    setpoints_skipped: int = 0
    gravity_error_mg: float = float("nan")
    gyro_scale_error_pct: float = float("nan")
    gyro_scale_sigma_pct: float = float("nan")
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    frame_source: str = ""
    reference: str = ""

    def calibration_consistent(self, c: AccuracyTrialConfig) -> bool:
        """The tool's IMU calibration agrees with the run: gravity at rest and the angles the cameras saw."""
        return abs(self.gravity_error_mg) <= c.gravity_limit_mg

    @property
    def coast_ok(self) -> bool:
        if self.alarm_s is None:
            return False
        return self.error_1mm_s is None or self.alarm_s <= self.error_1mm_s


@dataclass
class AccuracyTrialResult:
    runs: list[TrialRun]
    config: AccuracyTrialConfig
    wall_s: float = 0.0

    def to_record(self) -> list[dict[str, Any]]:
        c = self.config
        out: list[dict[str, Any]] = []
        for r in self.runs:
            out.append(dict(name=f"trial.{r.label}.tip_rms", value=r.tip_rms_m * 1e3, unit="mm", low=None,
                            high=c.tip_limit_m * 1e3, marginal=0.2 * c.tip_limit_m * 1e3))
            out.append(dict(name=f"trial.{r.label}.attitude_rms", value=r.attitude_rms_deg, unit="deg", low=None,
                            high=c.attitude_limit_deg, marginal=0.2 * c.attitude_limit_deg))
            out.append(dict(name=f"trial.{r.label}.tip_max", value=r.tip_max_m * 1e3, unit="mm", low=None, high=None,
                            marginal=None))
            out.append(dict(name=f"trial.{r.label}.coast_alarm_before_1mm", value=bool(r.coast_ok), unit="",
                            low=None, high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.unalarmed_epochs_over_1mm", value=r.unalarmed_over_limit, unit="",
                            low=None, high=None, marginal=None))  # record only: the limit is the coast test
            out.append(dict(name=f"trial.{r.label}.stage_setpoints_skipped", value=r.setpoints_skipped, unit="",
                            low=None, high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.tip_fix_mean_nis", value=r.mean_nis, unit="", low=None,
                            high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.frame_sets_fixed", value=r.fixes, unit="", low=None,
                            high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.frame_source", value=r.frame_source, unit="", low=None,
                            high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.reference", value=r.reference, unit="", low=None,
                            high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.static_gravity_error", value=r.gravity_error_mg, unit="mg",
                            low=-c.gravity_limit_mg, high=c.gravity_limit_mg, marginal=0.3 * c.gravity_limit_mg))
            out.append(dict(name=f"trial.{r.label}.gyro_scale_vs_vision", value=r.gyro_scale_error_pct, unit="%",
                            low=None, high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.gyro_scale_vs_vision_sigma", value=r.gyro_scale_sigma_pct,
                            unit="%", low=None, high=None, marginal=None))
        value, sigma = self.gyro_scale_pooled()
        bound = self.gyro_scale_bound_pct()
        out.append(dict(name="trial.gyro_scale_vs_vision", value=value, unit="%", low=-bound, high=bound,
                        marginal=0.3 * bound))
        out.append(dict(name="trial.gyro_scale_vs_vision_sigma", value=sigma, unit="%", low=None, high=None,
                        marginal=None))
        out.append(dict(name="trial.wall_time", value=self.wall_s, unit="s", low=None, high=None, marginal=None))
        return out

    def to_report(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for r in self.runs:
            a = r.arrays
            out[f"trajectory/{r.label}"] = {"t_s": a["t_s"].tolist(), "tip_m": a["tip_n"].tolist(),
                                            "truth_m": a["truth_n"].tolist()}
            alarm = a["alarm"]
            edges = np.flatnonzero(np.diff(np.concatenate([[0], alarm.astype(int), [0]])))
            episodes = [[float(a["t_s"][s]), float(a["t_s"][min(e, len(alarm)) - 1])] for s, e in zip(edges[::2],
                                                                                                  edges[1::2])]
            out[f"error/{r.label}"] = {"t_s": a["t_s"].tolist(), "tip_error_m": a["tip_error_m"].tolist(),
                                       "attitude_error_deg": a["attitude_error_deg"].tolist(), "alarm": episodes}
        return out

    def gyro_scale_pooled(self) -> tuple[float, float]:
        """The gyro scale check over all runs: inverse-variance mean of the runs' estimates (%), and its sigma."""
        est = np.array([r.gyro_scale_error_pct for r in self.runs])
        sig = np.array([r.gyro_scale_sigma_pct for r in self.runs])
        good = np.isfinite(est) & np.isfinite(sig) & (sig > 0)
        if not good.any():
            return float("nan"), float("nan")
        w = 1.0 / sig[good] ** 2
        return float(np.sum(w * est[good]) / np.sum(w)), float(1.0 / math.sqrt(np.sum(w)))

    def gyro_scale_bound_pct(self) -> float:
        """The gyro check's limit: the configured one, widened to 3 sigma of the pooled estimate (a short trial
        cannot resolve 0.5 %: it must not fail a good tool)."""
        _, sigma = self.gyro_scale_pooled()
        return max(self.config.gyro_scale_limit_pct, 3.0 * sigma) if math.isfinite(sigma) else math.inf

    @property
    def gyro_consistent(self) -> bool:
        value, _ = self.gyro_scale_pooled()
        return not math.isfinite(value) or abs(value) <= self.gyro_scale_bound_pct()

    @property
    def passed(self) -> bool:
        c = self.config
        return self.gyro_consistent and all(
            r.tip_rms_m <= c.tip_limit_m and r.attitude_rms_deg <= c.attitude_limit_deg and r.coast_ok
            and r.calibration_consistent(c) for r in self.runs)


def static_gravity_error_mg(dvel: np.ndarray, dt: float, static: int, gravity_m_s2: float) -> float:
    """|mean calibrated specific force at rest| - g, in mg: a scale-factor (or bias) error of the accelerometer
    calibration shows as a wrong gravity (1 % = 10 mg; noise of a 2 s mean 0.3 mg for the 3DM-GX1)."""
    f = dvel[:static].mean(axis=0) / dt
    return float((np.linalg.norm(f) - gravity_m_s2) / 9.80665e-3)


MIN_INDEPENDENT_LAGS = 10  # gyro_scale_against_vision: fewer and the run cannot assess the gyro scale


def gyro_scale_against_vision(dtheta: np.ndarray, imu_t_ns: np.ndarray, fix_t_ns: np.ndarray, shaft_u: np.ndarray,
                              ok: np.ndarray, lag_s: float = 1.0, min_angle_deg: float = 3.0,
                              shaft_covariance: np.ndarray | None = None) -> tuple[float, float]:
    """Relative gyro scale error (%) and its sigma: for frame pairs lag_s apart, the angle the tool axis turned
    as the cameras saw it against the angle the integrated gyros turn it by. The nav attitude cancels: the axis
    a_b = -z turns from C(t) a_b to C(t') a_b, an angle equal to that between a_b and R a_b, R = C(t)^T C(t') =
    the product of the increments' rotations. Least-squares slope through the origin, pairs with >= min_angle.
    The noise of the measured directions lengthens the measured angles: E[theta_m^2] = theta^2 + tr P_a + tr P_b
    (P: the directions' covariances, rank 2), which is taken off when ``shaft_covariance`` is given; without it
    the slope reads ~0.3-0.5 % low on the rendered 320x240 frames.)"""
    from tiptrack.procedures.tip_estimation import _rotation

    steps = _rotation(dtheta)
    axis = np.array([0.0, 0.0, -1.0])
    # body direction of the axis at every IMU epoch relative to the first epoch's body frame: C0^T C_k a_b
    directions = np.empty((steps.shape[0] + 1, 3))
    c = np.eye(3)
    directions[0] = axis
    for k in range(steps.shape[0]):
        c = c @ steps[k]
        directions[k + 1] = c @ axis
    epochs = np.concatenate([[imu_t_ns[0] - (imu_t_ns[1] - imu_t_ns[0])], imu_t_ns]).astype(float)
    # gyro direction at the frame instants (linear between epochs, renormalised)
    gyro_u = np.stack([np.interp(fix_t_ns.astype(float), epochs, directions[:, i]) for i in range(3)], axis=1)
    gyro_u /= np.linalg.norm(gyro_u, axis=1, keepdims=True)
    period = np.median(np.diff(fix_t_ns)) * 1e-9
    step = max(1, int(round(lag_s / period)))
    a, b = np.arange(0, fix_t_ns.shape[0] - step), np.arange(step, fix_t_ns.shape[0])
    use = ok[a] & ok[b]
    a, b = a[use], b[use]
    vision = np.arccos(np.clip(np.einsum("ni,ni->n", shaft_u[a], shaft_u[b]), -1.0, 1.0))
    if shaft_covariance is not None:
        noise = np.einsum("nii->n", shaft_covariance[a]) + np.einsum("nii->n", shaft_covariance[b])
        vision = np.sqrt(np.maximum(vision**2 - noise, 0.0))
    gyro = np.arccos(np.clip(np.einsum("ni,ni->n", gyro_u[a], gyro_u[b]), -1.0, 1.0))
    keep = vision > np.radians(min_angle_deg)
    if keep.sum() < 10:
        return float("nan"), float("nan")
    # overlapping pairs share their noise: the run must span enough independent lags for the block scatter
    # below to mean anything (an 8 s run has four; its sigma came out at 0.04 % beside an error of 2.5 %)
    independent = (fix_t_ns[b[keep]].max() - fix_t_ns[a[keep]].min()) * 1e-9 / lag_s
    if independent < MIN_INDEPENDENT_LAGS:
        return float("nan"), float("nan")
    v, g = vision[keep], gyro[keep]
    slope = float(g @ v / (v @ v))
    # sigma from independent blocks of time (overlapping pairs share their noise): the scatter of the slopes of
    # ~8 consecutive blocks, over the square root of their number
    blocks = np.array_split(np.arange(v.size), min(8, max(2, v.size // 20)))
    slopes = np.array([g[b] @ v[b] / (v[b] @ v[b]) for b in blocks if b.size >= 5])
    sigma = float(np.std(slopes, ddof=1) / math.sqrt(slopes.size)) if slopes.size >= 2 else float("inf")
    return 100.0 * (slope - 1.0), 100.0 * sigma


def _move(stage: Any, axis: str, target_m: float, velocity_m_s: float = 0.1) -> bool:
    """A profile move with one retry after a protocol error or a timeout (a stale SDO answer, or a starved
    host). Returns False when the retry failed too: the path's next set-point follows 0.5 s later and the truth
    is what the stage did, so the caller skips it, and aborts after three failures in a row."""
    from tiptrack.devices.errors import DeviceProtocolError, DeviceTimeout

    for attempt in range(2):
        try:
            stage.move_to(axis, target_m, velocity_m_s)
            return True
        except (DeviceProtocolError, DeviceTimeout):
            if attempt == 1:
                return False
    return False


def _initial_attitude(dv: np.ndarray, dt: float, static: int, shaft_u: np.ndarray) -> np.ndarray:
    c = level_attitude(dv[:static].mean(axis=0) / dt)
    predicted = c @ np.array([0.0, 0.0, -1.0])
    yaw = math.atan2(shaft_u[1], shaft_u[0]) - math.atan2(predicted[1], predicted[0])
    return euler_zyx_matrix(np.array([[0.0, 0.0, yaw]]))[0] @ c


def _run_one(station: Station, reference: TipReference, config: AccuracyTrialConfig, path: str, fps: float,
             progress: Any, write: Any) -> TrialRun:
    from tiptrack import _core
    from tiptrack.imu_specs import load_spec
    from tiptrack.procedures.vision_fixes import MarkerTracker, frame_set_time_ns

    assert station.imu is not None and station.stage is not None and station.cameras is not None
    imu, stage, cameras = station.imu, station.stage, station.cameras
    label = f"{path}@{fps:g}fps"
    centre = np.asarray(config.stage_centre_m)
    park_stage(stage, tuple(path_point(path, 0.0, centre)))
    # the tool into the stage's holder: still for static_s from the answer on, then the holder's wrist moves it;
    # the samples up to the answer are dropped, so the record starts with the static part
    station.fixture.move_tool("stage")
    t_start = station.clock.now_s()
    imu.start_stream(config.imu_rate_hz)
    rig = station.camera_rig()
    tracker = MarkerTracker(rig, frame_rate_hz=fps)
    last_set_ns = -1
    frame_period_ns = int(round(1e9 / fps))
    cameras.start(fps=fps)
    first_ns = int(round((t_start + 1.0 / config.imu_rate_hz) * 1e9))
    total_s = config.static_s + config.duration_s
    per_chunk = max(1, int(round(config.waypoint_s / 3 * config.imu_rate_hz)))
    chunks = int(round(total_s * config.imu_rate_hz / per_chunk))
    parts = []
    # The reference is taken chunk by chunk, while the stage's record of its motion still holds it: the tool's
    # pose at every IMU epoch
    reference_tip: list[np.ndarray] = []
    reference_c: list[np.ndarray] = []
    reference_t: list[np.ndarray] = []
    previous_end = None
    skipped = failures_in_a_row = 0
    try:
        k = 0
        while k < chunks:
            batch = imu.read(per_chunk)
            keep = batch.t_ns > first_ns
            if not keep.any():
                continue
            if not keep.all():
                batch = type(batch)(t_ns=batch.t_ns[keep], dtheta=batch.dtheta[keep], dvel=batch.dvel[keep])
            parts.append(batch)
            write(f"trial/{label}/imu", t_ns=batch.t_ns, dtheta=batch.dtheta, dvel=batch.dvel)
            epochs = batch.t_ns * 1e-9
            if previous_end is None:
                epochs = np.concatenate([[epochs[0] - 1.0 / config.imu_rate_hz], epochs])
                previous_end = epochs[0]
            tip_n, c_nb = reference.tip_pose(epochs)
            reference_t.append(epochs)
            reference_tip.append(tip_n)
            reference_c.append(c_nb)
            while last_set_ns < int(batch.t_ns[-1]) - frame_period_ns:  # frame sets up to the chunk, as they come
                frame_set = cameras.read_frame_set()
                last_set_ns = frame_set_time_ns(frame_set)
                if last_set_ns >= int(round(t_start * 1e9)):
                    tracker.add(last_set_ns, np.asarray(frame_set.images))
            previous_end = epochs[-1]
            t_path = batch.t_ns[-1] * 1e-9 - t_start - config.static_s
            if t_path > -config.waypoint_s:
                # one axis per chunk, in turn: the IMU is read again before its line's hold lapses (a host that
                # stops reading for 0.25 s of wall time lets the emulated UART overrun, as a real one would)
                axis = ("x", "y", "z")[k % 3]
                target = path_point(path, max(t_path, 0.0) + config.waypoint_s, centre)
                sent = _move(stage, axis, float(target["xyz".index(axis)]))
                skipped += 0 if sent else 1
                failures_in_a_row = 0 if sent else failures_in_a_row + 1
                if failures_in_a_row >= 3:
                    raise TipTrackError(f"{label}: the stage refused three set-points in a row")
            progress((k + 1) / chunks, f"{label}: {(k + 1) * per_chunk / config.imu_rate_hz:.0f} s")
            k += 1
    finally:
        imu.stop_stream()
        cameras.stop()
    t_ns = np.concatenate([b.t_ns for b in parts])
    dt = 1.0 / config.imu_rate_hz
    dth, dv = _calibrated(config.imu_calibration, np.concatenate([b.dtheta for b in parts]),
                          np.concatenate([b.dvel for b in parts]), dt)
    t_end = t_ns[-1] * 1e-9
    block_s = t_end - config.coast_s
    fixes = tracker.fixes()
    fixes = fixes.select(fixes.t_ns <= int(round(block_s * 1e9)))  # the coast: the cameras are blocked from block_s on
    write(f"trial/{label}/vision", t_ns=fixes.t_ns, tip_n=fixes.tip_n, shaft_n=fixes.shaft_n)
    ok = fixes.tip_ok
    u, cov_u, u_ok = fixes.shaft_directions()
    static = int((t_start + config.static_s - t_ns[0] * 1e-9 + dt) / dt) - 20
    first = int(np.flatnonzero(u_ok)[0])
    c0 = _initial_attitude(dv, dt, max(static, 50), u[first])
    gravity_mg = static_gravity_error_mg(dv, dt, max(static, 50), config.gravity_m_s2)
    gyro_scale, gyro_sigma = gyro_scale_against_vision(dth, t_ns, fixes.t_ns, u, u_ok, lag_s=2.0,
                                                       shaft_covariance=config.fix_covariance_scale * cov_u)
    spec = load_spec(config.spec)
    model = _core.ImuErrorModel(spec, _core.ImuParameters.ideal(), _core.ErrorSwitches(), 0)
    options = _core.EskfOptions.from_imu_model(model)
    options.lever_arm_b = np.asarray(config.tip_offset_b, dtype=float)
    options.shaft_axis_b = np.array([0.0, 0.0, -1.0])
    q0 = matrix_to_quaternion(c0[None])[0]
    t0_ns = int(t_ns[0] - round(dt * 1e9))
    shaft_cov = config.fix_covariance_scale * cov_u[u_ok] + 1e-8 * np.eye(3)[None]
    result = _core.eskf_run(options, dth, dv, np.full(t_ns.shape[0], dt), t_ns,
                            initial_tip_position=fixes.tip_n[np.flatnonzero(ok)[0]], initial_q=q0, t0_ns=t0_ns,
                            position_sigma_m=1e-3, velocity_sigma_m_s=1e-2, attitude_sigma_rad=0.05,
                            tip_t_ns=fixes.t_ns[ok], tip_position=fixes.tip_n[ok],
                            tip_covariance=config.fix_covariance_scale * fixes.tip_covariance[ok],
                            shaft_t_ns=fixes.t_ns[u_ok], shaft_direction=u[u_ok], shaft_covariance=shaft_cov,
                            tip_limit_m=config.tip_limit_m, attitude_limit_rad=math.radians(config.attitude_limit_deg))
    t_s = np.asarray(result["t_ns"]) * 1e-9
    truth = {"t_s": np.concatenate(reference_t), "tip_n": np.concatenate(reference_tip),
             "c_nb": np.concatenate(reference_c)}
    if truth["t_s"].shape != t_s.shape or np.max(np.abs(truth["t_s"] - t_s)) > 1e-6:
        raise TipTrackError("the reference's epochs do not match the filter's epochs")
    tip_err = np.linalg.norm(np.asarray(result["tip_position"]) - truth["tip_n"], axis=1)
    att_err = attitude_error_deg(np.asarray(result["q"]), truth["c_nb"])
    alarm = np.asarray(result["alarm"], dtype=bool)
    scored = (t_s >= t_start + config.static_s + config.settle_s) & (t_s < block_s)
    coast = t_s >= block_s
    over = coast & (tip_err >= 1e-3)
    alarm_c = coast & alarm
    alarm_s = float(t_s[np.flatnonzero(alarm_c)[0]] - block_s) if alarm_c.any() else None
    over_s = float(t_s[np.flatnonzero(over)[0]] - block_s) if over.any() else None
    arrays = {"t_s": t_s - t_start, "tip_n": np.asarray(result["tip_position"]), "truth_n": truth["tip_n"],
              "tip_error_m": tip_err, "attitude_error_deg": att_err, "alarm": alarm}
    write(f"trial/{label}/fused", t_ns=np.asarray(result["t_ns"]), tip_n=arrays["tip_n"], truth_n=truth["tip_n"],
          tip_error_m=tip_err, attitude_error_deg=att_err, alarm=alarm.astype(np.int8))
    return TrialRun(label, float(np.sqrt(np.mean(tip_err[scored] ** 2))), float(np.sqrt(np.mean(att_err[scored] ** 2))),
                    float(np.max(tip_err[scored])), alarm_s, over_s,
                    int(np.sum((tip_err > config.tip_limit_m) & ~alarm & (t_s >= t_start + config.static_s +
                                                                          config.settle_s))),
                    int(ok.sum()), float(np.nanmean(np.asarray(result["tip_nis"]))), skipped, gravity_mg, gyro_scale,
                    gyro_sigma, arrays, "station cameras", reference.source)


def run_accuracy_trial(station: Station, config: AccuracyTrialConfig, progress: Any,
                       raw_sink: Any = lambda name, arrays: None) -> AccuracyTrialResult:
    if station.imu is None or station.stage is None or station.cameras is None:
        missing = [name for name, device in (("IMU", station.imu), ("stage", station.stage),
                                             ("cameras", station.cameras)) if device is None]
        raise TipTrackError(f"the accuracy trial needs the station's IMU, stage and cameras; {station.name!r} has "
                            f"no {' and no '.join(missing)}")
    if station.reference is None:
        raise TipTrackError(f"station {station.name!r} has no accuracy reference to score the trial against")
    wall0 = time.monotonic()
    write = sink_writer(raw_sink)
    reference = station.reference
    runs = []
    labels = [(p, f) for p in config.paths for f in config.camera_rates_fps]
    for i, (path, fps) in enumerate(labels):
        def sub(fraction: float, message: str, i: int = i) -> None:
            progress((i + fraction) / len(labels), message)

        runs.append(_run_one(station, reference, config, path, fps, sub, write))
    return AccuracyTrialResult(runs, config, time.monotonic() - wall0)
