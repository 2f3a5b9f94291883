"""The registration phase: the stage's frame in the navigation frame and the tool's mount on the wrist, from static
poses, before the accuracy trial (the estimator: registration_fit.py; the model: reference_model.py).

The tool is clamped in the stage's wrist holder (the operator, through the station's fixture). The stage visits
``carriage_points_m`` (spanning the trial's workspace), at each two of ``wrist_poses_deg`` (so that every wrist
angle is seen across the workspace), with profile moves. At each pose, once the drives have reached and settled:

* the IMU records ``imu_static_s`` at rest: the mean calibrated specific force (gravity in body axes), its
  covariance from the scatter of 0.1 s block means, with a floor of the accelerometer calibration's bias
  uncertainty (``accel_floor_mg``);
* the cameras take frame sets: the tip and shaft-marker fixes are averaged over them. They acquire throughout;
  the sets exposed while the stage moved wait in the receive buffers (those that found none free are lost), and
  are read off at once after the settle, up to the pose's first set, so that the IMU record's second of sets (20
  at 20 fps, under the driver's 24 buffers) waits in free buffers and none of the pose's is lost. A pose takes the
  sets exposed from two frame periods after the settle: which sets that is does not depend on the host's timing.
  How many: the first pose takes ``pilot_frames``; their scatter is the detector's real single-frame noise, and
  every pose then takes enough frames to bring the mean's sigma to ``target_tip_sigma_m`` (within
  ``min_frames``..``max_frames``). The mean's covariance is the sample covariance over the frame count;
* the encoders give the axis positions (read last: the stage stands still through the pose).

The fit's result is the ``reference`` calibration section (the trial reads it) and, in the record, the sigmas of
the stage's placement (translation, rotation) and of the tool's mount (the tip in wrist axes, the IMU's rotation),
the residuals and the reduced chi-square, judged by the limits file's limits (``config.limits``, tiptrack.limits):
the inliers' tip residual, the registration's tip sigma at the workspace centre, the poses fitted and the fraction
rejected as outliers.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tiptrack.errors import TipTrackError
from tiptrack.limits import PhaseLimits, default_phase_limits
from tiptrack.procedures.accuracy_trial import park
from tiptrack.procedures.raw_sink import sink_writer
from tiptrack.procedures.reference_model import PARAMETERS, Registration, tip_jacobian_registration
from tiptrack.procedures.registration_fit import RegistrationFit, StaticPose, fit_registration
from tiptrack.procedures.tip_calibration import _calibrated
from tiptrack.station.protocol import Station

logger = logging.getLogger(__name__)

MG = 9.80665e-3
R_WRIST_BODY_NOMINAL = np.diag([1.0, -1.0, -1.0])  # body z (the tool axis, towards the tip) along the wrist's -z


@dataclass(frozen=True)
class RegistrationConfig:
    # the corners of the trial's workspace and its centre
    carriage_points_m: tuple[tuple[float, float, float], ...] = tuple(
        (x, y, z) for x in (0.09, 0.21) for y in (0.09, 0.21) for z in (0.10, 0.20)) + ((0.15, 0.15, 0.15),)
    # about the trial's base attitude (roll 15 deg), wider than its sway: the tip in wrist axes needs the spread
    wrist_poses_deg: tuple[tuple[float, float], ...] = ((15.0, 0.0), (30.0, -12.0), (0.0, 12.0), (27.0, 12.0),
                                                        (3.0, -12.0))
    poses_per_point: int = 2
    camera_fps: float = 20.0
    settle_s: float = 0.3
    pilot_frames: int = 40
    target_tip_sigma_m: float = 15e-6
    min_frames: int = 10
    max_frames: int = 80
    imu_rate_hz: float = 100.0
    imu_static_s: float = 1.0
    accel_floor_mg: float = 0.1
    move_velocity_m_s: float = 0.1
    imu_calibration: Any = None
    # where the registration's part of the reference's tip uncertainty is judged (k = 1): the stage's origin itself
    # is far from the workspace, and its sigma says little on its own
    centre_m: tuple[float, float, float] = (0.15, 0.15, 0.15)
    centre_wrist_deg: tuple[float, float] = (15.0, 0.0)  # the trial's base attitude
    limits: PhaseLimits = field(default_factory=lambda: default_phase_limits("registration"))

    @staticmethod
    def from_calibration(calibration: dict[str, Any], limits: PhaseLimits | None = None) -> RegistrationConfig:
        from tiptrack.procedures.imu_calibration_model import ImuCalibration

        imu = calibration.get("imu")
        config = RegistrationConfig(imu_calibration=ImuCalibration.from_dict(imu) if imu else None)
        return config if limits is None else replace(config, limits=limits)

    def poses(self) -> list[dict[str, float]]:
        out = []
        for k, (x, y, z) in enumerate(self.carriage_points_m):
            for j in range(self.poses_per_point):
                roll, pitch = self.wrist_poses_deg[(k + j * 2) % len(self.wrist_poses_deg)]
                out.append({"x": x, "y": y, "z": z, "roll": math.radians(roll), "pitch": math.radians(pitch)})
        return out


@dataclass
class RegistrationResult:
    fit: RegistrationFit
    config: RegistrationConfig
    frames_per_pose: int
    single_frame_sigma_m: float
    poses: list[StaticPose] = field(default_factory=list)
    wall_s: float = 0.0
    centre_tip_sigma_m: float = float("nan")  # the registration's tip sigma at the workspace's centre

    def to_calibration(self) -> dict[str, Any]:
        return {"reference": self.fit.registration.to_dict()}

    def to_record(self) -> list[dict[str, Any]]:
        lim, f = self.config.limits, self.fit
        sigma = f.sigma
        rms = float(np.sqrt(np.mean(np.sum(f.tip_residuals_m[f.inliers] ** 2, axis=1))))
        translation = float(np.linalg.norm(sigma[3:6]))
        out = [
            lim.measure("registration.tip_residual_rms", rms * 1e3, "mm"),
            dict(name="registration.axis_residual_rms", value=math.degrees(float(np.sqrt(np.mean(
                f.axis_residuals_rad**2)))) if f.axis_residuals_rad.size else float("nan"), unit="deg", low=None,
                 high=None, marginal=None),
            dict(name="registration.gravity_residual_rms", value=math.degrees(float(np.sqrt(np.mean(
                f.gravity_residuals_rad**2)))) if f.gravity_residuals_rad.size else float("nan"), unit="deg",
                 low=None, high=None, marginal=None),
            dict(name="registration.reduced_chi2", value=f.reduced_chi2, unit="", low=None, high=None, marginal=None),
            lim.measure("registration.centre_tip_sigma", self.centre_tip_sigma_m * 1e3, "mm"),
            dict(name="registration.placement_translation_sigma", value=translation * 1e3, unit="mm", low=None,
                 high=None, marginal=None),
            dict(name="registration.placement_rotation_sigma", value=math.degrees(float(np.linalg.norm(sigma[0:3]))),
                 unit="deg", low=None, high=None, marginal=None),
            dict(name="registration.mount_tip_sigma", value=float(np.linalg.norm(sigma[6:9])) * 1e3, unit="mm",
                 low=None, high=None, marginal=None),
            dict(name="registration.mount_rotation_sigma", value=math.degrees(float(np.linalg.norm(sigma[9:12]))),
                 unit="deg", low=None, high=None, marginal=None),
            lim.measure("registration.poses", len(self.poses), ""),
            dict(name="registration.rejected_poses", value=len(f.rejected), unit="", low=None, high=None,
                 marginal=None),
            lim.measure("registration.rejected_fraction",
                        len(f.rejected) / len(self.poses) if self.poses else math.nan, ""),
            dict(name="registration.rejected_pose_numbers", value=" ".join(str(k + 1) for k in f.rejected) or "none",
                 unit="", low=None, high=None, marginal=None),
            dict(name="registration.tracker_tip_sigma", value=f.tracker_tip_sigma_m * 1e3, unit="mm", low=None,
                 high=None, marginal=None),
            *[dict(name=f"registration.accel_bias_{axis}", value=float(f.accel_bias_b[i]) / MG, unit="mg", low=None,
                   high=None, marginal=None, uncertainty=2.0 * float(f.accel_bias_sigma_b[i]) / MG)
              for i, axis in enumerate("xyz")],
            dict(name="registration.tracker_axis_sigma", value=math.degrees(f.tracker_axis_sigma_rad), unit="deg",
                 low=None, high=None, marginal=None),
            dict(name="registration.frames_per_pose", value=self.frames_per_pose, unit="", low=None, high=None,
                 marginal=None),
            dict(name="registration.single_frame_tip_sigma", value=self.single_frame_sigma_m * 1e3, unit="mm",
                 low=None, high=None, marginal=None),
            dict(name="registration.wall_time", value=self.wall_s, unit="s", low=None, high=None, marginal=None),
        ]
        registration = f.registration
        for i, axis in enumerate("xyz"):
            out.append(dict(name=f"registration.origin_{axis}", value=registration.origin_n[i] * 1e3, unit="mm",
                            low=None, high=None, marginal=None))
            out.append(dict(name=f"registration.tip_w_{axis}", value=registration.tip_w[i] * 1e3, unit="mm",
                            low=None, high=None, marginal=None))
        return out

    def to_report(self) -> dict[str, Any]:
        return {"registration": {"tip_residual_mm": (self.fit.tip_residuals_m * 1e3).tolist(),
                                 "rejected": list(self.fit.rejected), "parameters": list(PARAMETERS),
                                 "sigma": self.fit.sigma.tolist()}}


def _mean_and_covariance(samples: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = samples.shape[0]
    mean = samples.mean(axis=0)
    return mean, np.cov(samples.T, ddof=1) / n if n > 3 else np.eye(3) * 1e-12


def _take_frame_sets(cameras: Any, tracker: Any, from_ns: int, taken: int, count: int) -> int:
    """Frame sets into the tracker until it has ``count`` (it has ``taken``), those exposed before ``from_ns``
    skipped (exposed while the stage still moved, or before the pose's first set); returns ``count``."""
    from tiptrack.procedures.vision_fixes import frame_set_time_ns

    while taken < count:
        frame_set = cameras.read_frame_set()
        t_ns = frame_set_time_ns(frame_set)
        if t_ns >= from_ns:
            tracker.add(t_ns, np.asarray(frame_set.images))
            taken += 1
    return taken


def _sets_missing(t_ns: np.ndarray, fps: float) -> int:
    """Frame sets missing between the first and the last of ``t_ns`` (ascending), on the free-run grid."""
    if t_ns.size < 2:
        return 0
    periods = np.rint(np.diff(t_ns.astype(np.int64)) * fps * 1e-9).astype(np.int64)
    return int(np.sum(np.maximum(periods - 1, 0)))


def run_registration(station: Station, config: RegistrationConfig, progress: Any,
                     raw_sink: Any = lambda name, arrays: None) -> RegistrationResult:
    from tiptrack.procedures.vision_fixes import MarkerTracker

    if station.imu is None or station.stage is None or station.cameras is None:
        raise TipTrackError(f"the registration needs the station's IMU, stage and cameras ({station.name!r})")
    wall0 = time.monotonic()
    write = sink_writer(raw_sink)
    imu, stage, cameras, clock = station.imu, station.stage, station.cameras, station.clock
    poses_q = config.poses()
    park(stage, poses_q[0])
    station.fixture.move_tool("stage")
    rig = station.camera_rig()
    dt = 1.0 / config.imu_rate_hz
    measured: list[StaticPose] = []
    frames = config.pilot_frames
    single_sigma = float("nan")
    cameras.start(fps=config.camera_fps)
    try:
        for k, target in enumerate(poses_q):
            progress(k / len(poses_q), f"pose {k + 1} of {len(poses_q)}")
            park(stage, target)
            clock.sleep(config.settle_s)
            # the run's time on waking from the settle is the world's (it waits for a sleeper); a host exchange later
            # it may be a world step more or less, with the host's timing
            settled_ns = int(clock.now_ns()) + 2 * int(round(1e9 / config.camera_fps))
            tracker = MarkerTracker(rig, frame_rate_hz=config.camera_fps)
            taken = _take_frame_sets(cameras, tracker, settled_ns, 0, 1)  # the move's sets off the buffers first
            imu.start_stream(config.imu_rate_hz)
            try:
                batch = imu.read(int(round(config.imu_static_s * config.imu_rate_hz)))
            finally:
                imu.stop_stream()
            _, dvel = _calibrated(config.imu_calibration, batch.dtheta, batch.dvel, dt)
            force = dvel / dt
            blocks = force[: force.shape[0] // 10 * 10].reshape(-1, 10, 3).mean(axis=1)
            force_mean, force_cov = _mean_and_covariance(blocks)
            force_cov = force_cov + (config.accel_floor_mg * MG) ** 2 * np.eye(3)
            taken = _take_frame_sets(cameras, tracker, settled_ns, taken, frames)
            # the encoders last: the stage stands still through the pose, and their exchanges, which take run time,
            # come after the sets (before them, the sets they let the world expose met buffers still full)
            positions = {a: stage.position(a) for a in target if a in stage.axes}
            fixes = tracker.fixes()
            missing = _sets_missing(fixes.t_ns, config.camera_fps)
            if missing:  # the receive buffers overflowed within the pose: which sets depends on the host's timing
                logger.warning("registration pose %d: %d frame sets missing between its first and last (the "
                               "cameras' receive buffers full while the host read the IMU?)", k + 1, missing)
            both = fixes.tip_ok & fixes.shaft_ok
            if both.sum() < max(3, frames // 2):
                raise TipTrackError(f"registration pose {k + 1}: the cameras fixed the tool in {int(both.sum())} of "
                                    f"{frames} frame sets (is the tool in view?)")
            tip_mean, tip_cov = _mean_and_covariance(fixes.tip_n[both])
            axis = fixes.shaft_n[both] - fixes.tip_n[both]
            axis /= np.linalg.norm(axis, axis=1, keepdims=True)
            axis_mean, axis_cov = _mean_and_covariance(axis)
            axis_mean /= np.linalg.norm(axis_mean)
            if k == 0:  # the detector's real noise: frames enough for the target sigma of the mean
                single_sigma = float(np.sqrt(np.max(np.var(fixes.tip_n[both], axis=0, ddof=1))))
                frames = int(np.clip(math.ceil((single_sigma / config.target_tip_sigma_m) ** 2), config.min_frames,
                                     config.max_frames))
            measured.append(StaticPose(positions, tip_mean, tip_cov, axis_mean, axis_cov, force_mean, force_cov))
            write("registration/poses", pose=np.array([k]), tip_n=tip_mean[None], axis_n=axis_mean[None],
                  force_b=force_mean[None], **{f"q_{a}": np.array([v]) for a, v in positions.items()})
    finally:
        cameras.stop()
    progress(0.97, "fitting the registration")
    placement = station.stage_placement()
    nominal = Registration(np.asarray(placement.origin_n, dtype=float), np.asarray(placement.r_nav_stage, dtype=float),
                           np.zeros(3), R_WRIST_BODY_NOMINAL, np.zeros((12, 12)))
    kinematics = station.stage_kinematics()
    fit = fit_registration(kinematics, measured, nominal)
    roll, pitch = (math.radians(v) for v in config.centre_wrist_deg)
    centre = {"x": np.array([config.centre_m[0]]), "y": np.array([config.centre_m[1]]),
              "z": np.array([config.centre_m[2]]), "roll": np.array([roll]), "pitch": np.array([pitch])}
    jac = tip_jacobian_registration(kinematics, centre, fit.registration)[0]
    centre_sigma = float(math.sqrt(max(0.0, np.trace(jac @ fit.registration.covariance @ jac.T))))
    progress(1.0, "registration done")
    return RegistrationResult(fit, config, frames, single_sigma, measured, time.monotonic() - wall0, centre_sigma)
