"""End-to-end accuracy trial: the tool on the reference stage, tracked by IMU + cameras through the ESKF, scored
against the stage's encoders (docs/accuracy-reference.md).

Per path, one motion: the stage parks at the path's start with the wrist at its base attitude; the tool
is clamped in the wrist's holder (through the station's fixture, before the first run); the stage then makes
the whole motion in cyclic synchronous position mode: the path of the carriage with a hand-like wobble and
physiological tremor of the wrist (trial_motion.HandMotion: still for ``static_s``, for levelling and the initial
fix, then faded in; faded out at the end), a set-point per axis per SYNC, the encoders' positions recorded at
every SYNC (Stage.stream). The IMU streams at 100 Hz through its driver; frame sets come from the station's cameras
at the highest camera rate, detected as they arrive; every lower rate that divides it is a run of its own on every
k-th frame set (5 fps: every fourth set of 20 fps) through its own tracker (acquisition_groups), so that the rates
are compared on the same motion, IMU data and reference, and the trial makes one motion per path, not one per path
and rate. Per run (path x camera rate): detection -> triangulation -> ``_core.eskf_run`` (tip fixes and shaft
directions, lever arm = the tool's tip calibration, increments corrected with the tool's IMU calibration).
Initial attitude: roll/pitch from the static accelerometer mean, yaw from the first shaft direction seen by the
cameras; initial tip: the first fix.

The reference (trial_scoring.py): the tip and attitude from the encoders through the stage's kinematics, the
registration and the tool's mount (the registration phase's result), on the tracker's clock by the time offset
this run's gyros give; the fused tip and attitude against it at the IMU epochs; the run's tip RMS and attitude
RMS each with the reference's expanded uncertainty, judged by ISO 14253-1 (PASS, FAIL or INCONCLUSIVE).

Calibration consistency (so that a wrongly calibrated tool cannot pass silently): the static specific force
must have the magnitude of local gravity (an accelerometer scale error of 1 % is 10 mg; the limit is 3 mg),
and the calibrated gyros must turn as the reference does (trial_scoring.gyro_scale_against_reference: per body
axis the stage turns the tool about, the scale error per run, pooled over the motions by inverse variance; limit
0.5 %, widened to 3 sigma of the pooled estimate so that a short trial cannot fail a good tool), and the lever
arm the tip calibration gave must be the one the accelerometers feel (trial_scoring.lever_arm_against_reference;
per body axis, pooled likewise; limit 0.5 mm, widened to 3 sigma). The cameras fix the tip itself, so a lever
arm 1.5 mm off hardly moves the fused tip while they see it (its RMS changed by a micrometre on the emulated
station): without this check such a tool would pass, and fail its user in the first camera outage.

Coast test: for the last ``coast_s`` of each run the cameras are blocked (no frame sets reach the filter); the
integrity alarm must fire before the tip error against the reference first reaches 1 mm. Verdict per run: tip
RMS <= 1 mm and attitude RMS <= 1 deg by the decision rule (outside the coast window and the first
``settle_s``).

Every limit named here is the limits file's (``config.limits``, tiptrack.limits; the figures above are the
shipped file's); the tip and attitude RMS limits are also the tracker's integrity bounds (its alarm).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tiptrack.devices.interfaces import Stage
from tiptrack.errors import TipTrackError
from tiptrack.frames import euler_zyx_matrix, matrix_to_quaternion
from tiptrack.imu_specs import DEFAULT_SPEC
from tiptrack.limits import Limit, PhaseLimits, default_phase_limits
from tiptrack.procedures.raw_sink import sink_writer
from tiptrack.procedures.tip_calibration import _calibrated
from tiptrack.procedures.reference_budget import ReferenceBudget
from tiptrack.procedures.reference_model import Registration
from tiptrack.procedures.tip_estimation import level_attitude
from tiptrack.procedures.trial_motion import HandMotion
from tiptrack.procedures.trial_scoring import (
    GyroScaleCheck,
    LeverArmCheck,
    gyro_scale_against_reference,
    lever_arm_against_reference,
    reference_track,
    score,
)
from tiptrack.station.protocol import Station
from tiptrack.tool_drawing import DRAWING


@dataclass(frozen=True)
class AccuracyTrialConfig:
    paths: tuple[str, ...] = ("planar", "3d")
    camera_rates_fps: tuple[float, ...] = (20.0, 5.0)  # the cameras acquire at each rate in turn
    duration_s: float = 60.0
    coast_s: float = 3.0
    static_s: float = 2.0
    settle_s: float = 2.0
    ramp_s: float = 1.0  # the motion fades in after static_s and out after the run, over ramp_s
    motion_seed: int = 1  # the hand-like wobble and tremor the stage is commanded to make (trial_motion.py)
    imu_rate_hz: float = 100.0
    stage_centre_m: tuple[float, float, float] = (0.15, 0.15, 0.15)
    imu_calibration: Any = None
    tip_offset_b: tuple[float, float, float] = DRAWING.tip_offset_b
    registration: Registration | None = None  # the stage-to-world registration and the tool's mount
    spec: str = DEFAULT_SPEC
    # The triangulation covariance (from the detector's pixel covariance) is ~30 % optimistic on rendered frames:
    # the tip fixes' mean NIS is 3.9 for 3 dof with the true IMU model. Inflated by this factor the filter is
    # consistent, so that its integrity bound covers the error between fixes at 5 fps.
    fix_covariance_scale: float = 1.5
    gravity_m_s2: float = 9.80665  # local gravity at the station
    # the tip and attitude RMS, the static gravity error, and the gyro scale and lever arm against the reference
    limits: PhaseLimits = field(default_factory=lambda: default_phase_limits("accuracy_trial"))

    @property
    def tip_limit_m(self) -> float:
        """The tip RMS limit (the limits file's, in mm there), also the tracker's integrity bound on the tip."""
        return self.limits["trial.{run}.tip_rms"].required("high") * 1e-3

    @property
    def attitude_limit_deg(self) -> float:
        """The attitude RMS limit, also the tracker's integrity bound on the attitude."""
        return self.limits["trial.{run}.attitude_rms"].required("high")

    @property
    def gravity_limit(self) -> Limit:
        """|mean static specific force| - g, in mg (a 1 % scale error is 10 mg)."""
        return self.limits["trial.{run}.static_gravity_error"]

    @staticmethod
    def from_calibration(calibration: dict[str, Any], limits: PhaseLimits | None = None) -> AccuracyTrialConfig:
        """The trial of a tool whose calibration sections so far are ``calibration`` (its ``imu`` and ``tip``),
        judged by ``limits`` (None: the shipped file's)."""
        from tiptrack.procedures.imu_calibration_model import ImuCalibration

        imu = calibration.get("imu")
        tip = calibration.get("tip") or {}
        reference = calibration.get("reference")
        config = AccuracyTrialConfig(imu_calibration=ImuCalibration.from_dict(imu) if imu else None,
                                     tip_offset_b=tuple(tip.get("offset_b_m", DRAWING.tip_offset_b)),
                                     registration=Registration.from_dict(reference) if reference else None)
        return config if limits is None else replace(config, limits=limits)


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
    gravity_error_mg: float = float("nan")
    gyro_scale: GyroScaleCheck | None = None  # the calibrated gyros against the reference, per body axis
    lever_arm: LeverArmCheck | None = None  # the tip calibration's lever arm against the reference
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    frame_source: str = ""
    reference: str = ""
    budget: ReferenceBudget | None = None  # the reference's uncertainty over the scored epochs
    time_offset_s: float = float("nan")  # the stage's clock against the tracker's
    time_offset_sigma_s: float = float("nan")
    stage_syncs: int = 0
    stage_missing: int = 0  # TPDOs that never came
    stage_late: int = 0  # TPDOs after the next SYNC
    setpoints_late: int = 0
    t_start_s: float = float("nan")  # the run's start on the station clock (arrays["t_s"] are from it)
    alarm_share: float = float("nan")  # share of the scored epochs (normal running) with the alarm up
    reinitializations: int = 0  # the ESKF's re-initializations from vision (a failed consistency test)
    motion: str = ""  # the stage motion (acquisition) the run was scored on; the rates of a path share one

    @property
    def tip_uncertainty_m(self) -> float:
        return self.budget.expanded_tip_m if self.budget is not None else float("nan")

    @property
    def attitude_uncertainty_deg(self) -> float:
        return self.budget.expanded_attitude_deg if self.budget is not None else float("nan")

    def calibration_consistent(self, c: AccuracyTrialConfig) -> bool:
        """The tool's IMU calibration agrees with the run: gravity at rest and the angles the cameras saw."""
        return c.gravity_limit.inside(self.gravity_error_mg)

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
        lim = self.config.limits
        out: list[dict[str, Any]] = []
        for r in self.runs:
            # judged by ISO 14253-1 with the reference's expanded uncertainty (records/measurements.py)
            out.append(lim.measure("trial.{run}.tip_rms", r.tip_rms_m * 1e3, "mm",
                                   uncertainty=r.tip_uncertainty_m * 1e3, run=r.label))
            out.append(lim.measure("trial.{run}.attitude_rms", r.attitude_rms_deg, "deg",
                                   uncertainty=r.attitude_uncertainty_deg, run=r.label))
            out.append(dict(name=f"trial.{r.label}.tip_max", value=r.tip_max_m * 1e3, unit="mm", low=None, high=None,
                            marginal=None))
            out.append(dict(name=f"trial.{r.label}.coast_alarm_before_1mm", value=bool(r.coast_ok), unit="",
                            low=None, high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.unalarmed_epochs_over_1mm", value=r.unalarmed_over_limit, unit="",
                            low=None, high=None, marginal=None))  # record only: the limit is the coast test
            out.append(dict(name=f"trial.{r.label}.alarm_share_normal_running", value=r.alarm_share, unit="",
                            low=None, high=None, marginal=None))  # record only: continuity, not a pass criterion
            out.append(dict(name=f"trial.{r.label}.eskf_reinitializations", value=r.reinitializations, unit="",
                            low=None, high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.stage.syncs", value=r.stage_syncs, unit="", low=None, high=None,
                            marginal=None))
            out.append(dict(name=f"trial.{r.label}.stage.missing_pdos", value=r.stage_missing, unit="", low=None,
                            high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.stage.late_pdos", value=r.stage_late, unit="", low=None,
                            high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.stage.late_setpoints", value=r.setpoints_late, unit="",
                            low=None, high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.time_offset", value=r.time_offset_s * 1e3, unit="ms", low=None,
                            high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.time_offset_sigma", value=r.time_offset_sigma_s * 1e3, unit="ms",
                            low=None, high=None, marginal=None))
            if r.budget is not None:
                out += r.budget.to_record(f"trial.{r.label}")
            out.append(dict(name=f"trial.{r.label}.tip_fix_mean_nis", value=r.mean_nis, unit="", low=None,
                            high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.frame_sets_fixed", value=r.fixes, unit="", low=None,
                            high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.frame_source", value=r.frame_source, unit="", low=None,
                            high=None, marginal=None))
            out.append(dict(name=f"trial.{r.label}.reference", value=r.reference, unit="", low=None,
                            high=None, marginal=None))
            out.append(lim.measure("trial.{run}.static_gravity_error", r.gravity_error_mg, "mg", run=r.label))
            if r.gyro_scale is not None:
                for i, axis in enumerate("xyz"):
                    if r.gyro_scale.excited[i]:
                        out.append(dict(name=f"trial.{r.label}.gyro_scale_{axis}_vs_reference",
                                        value=float(r.gyro_scale.error_pct[i]), unit="%", low=None, high=None,
                                        marginal=None, uncertainty=2.0 * float(r.gyro_scale.sigma_pct[i])))
            if r.lever_arm is not None:
                for i, axis in enumerate("xyz"):
                    out.append(dict(name=f"trial.{r.label}.lever_arm_{axis}_vs_reference",
                                    value=float(r.lever_arm.error_b[i]) * 1e3, unit="mm", low=None, high=None,
                                    marginal=None, uncertainty=2e3 * float(r.lever_arm.sigma_b[i])))
        for i, axis in enumerate("xyz"):
            value, sigma = self.lever_arm_pooled()[i]
            if not math.isfinite(value):
                continue
            out.append(lim.measure("trial.lever_arm_{axis}_vs_reference", value * 1e3, "mm",
                                   limit=self.lever_arm_limit(i), axis=axis))
            out.append(dict(name=f"trial.lever_arm_{axis}_vs_reference_sigma", value=sigma * 1e3, unit="mm",
                            low=None, high=None, marginal=None))
        pooled = self.gyro_scale_pooled()
        for i, axis in enumerate("xyz"):
            value, sigma = pooled[i]
            if not math.isfinite(value):
                continue  # the stage does not turn the tool about this axis
            out.append(lim.measure("trial.gyro_scale_{axis}_vs_reference", value, "%", limit=self.gyro_scale_limit(i),
                                   axis=axis))
            out.append(dict(name=f"trial.gyro_scale_{axis}_vs_reference_sigma", value=sigma, unit="%", low=None,
                            high=None, marginal=None))
        out.append(dict(name="trial.wall_time", value=self.wall_s, unit="s", low=None, high=None, marginal=None))
        return out

    def to_report(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for r in self.runs:
            a = r.arrays
            out[f"trajectory/{r.label}"] = {"t_s": a["t_s"].tolist(), "tip_m": a["tip_n"].tolist(),
                                            "reference_m": a["reference_n"].tolist()}
            if r.budget is not None:
                out[f"budget/{r.label}"] = r.budget.to_report()
            alarm = a["alarm"]
            edges = np.flatnonzero(np.diff(np.concatenate([[0], alarm.astype(int), [0]])))
            episodes = [[float(a["t_s"][s]), float(a["t_s"][min(e, len(alarm)) - 1])] for s, e in zip(edges[::2],
                                                                                                  edges[1::2])]
            scored = np.asarray(a.get("scored", np.zeros(0, dtype=bool)), dtype=bool)
            scored_span = ([float(a["t_s"][scored][0]), float(a["t_s"][scored][-1])]
                           if scored.size == a["t_s"].size and scored.any() else None)
            out[f"error/{r.label}"] = {"t_s": a["t_s"].tolist(), "tip_error_m": a["tip_error_m"].tolist(),
                                       "attitude_error_deg": a["attitude_error_deg"].tolist(), "alarm": episodes,
                                       "scored_s": scored_span,  # normal running (what the RMS is scored on)
                                       "coast_from_s": scored_span[1] if scored_span else None}  # cameras blocked
        return out

    @property
    def _motions(self) -> list[TrialRun]:
        """One run per stage motion: the gyro and lever-arm checks read the IMU against the reference, which the
        rates of one motion share, so pooling every run would count the same data twice."""
        seen: set[str] = set()
        out = []
        for r in self.runs:
            if r.motion not in seen or not r.motion:
                seen.add(r.motion)
                out.append(r)
        return out

    def gyro_scale_pooled(self) -> list[tuple[float, float]]:
        """The gyro scale check over all motions, per body axis: the inverse-variance mean of their estimates (%)
        and its sigma (NaN for an axis no run excited)."""
        checks = [r.gyro_scale for r in self._motions]
        return _pooled_per_axis([(c.error_pct, c.sigma_pct) if c is not None else None for c in checks])

    def gyro_scale_limit(self, axis: int) -> Limit:
        """The gyro check's limit on one axis (%): the limits file's, widened to 3 sigma of the pooled estimate (a
        short trial that cannot resolve 0.5 % must not fail a good tool)."""
        _, sigma = self.gyro_scale_pooled()[axis]
        limit = self.config.limits["trial.gyro_scale_{axis}_vs_reference"]
        return limit.widened_to(3.0 * sigma if math.isfinite(sigma) else math.inf)

    def lever_arm_pooled(self) -> list[tuple[float, float]]:
        """The lever-arm check over all motions, per body axis: inverse-variance mean (m) and its sigma."""
        checks = [r.lever_arm for r in self._motions]
        return _pooled_per_axis([(c.error_b, c.sigma_b) if c is not None else None for c in checks])

    def lever_arm_limit(self, axis: int) -> Limit:
        """The lever-arm check's limit on one axis (mm): the limits file's, widened to 3 sigma of the pooled
        estimate."""
        _, sigma = self.lever_arm_pooled()[axis]
        limit = self.config.limits["trial.lever_arm_{axis}_vs_reference"]
        return limit.widened_to(3e3 * sigma if math.isfinite(sigma) else math.inf)

    @property
    def lever_arm_consistent(self) -> bool:
        return all(not math.isfinite(value) or self.lever_arm_limit(i).inside(value * 1e3)
                   for i, (value, _) in enumerate(self.lever_arm_pooled()))

    @property
    def gyro_consistent(self) -> bool:
        return all(not math.isfinite(value) or self.gyro_scale_limit(i).inside(value)
                   for i, (value, _) in enumerate(self.gyro_scale_pooled()))

    @property
    def passed(self) -> bool:
        """Conformance proven: every run's tip and attitude RMS below its limit by more than the reference's U,
        the coast alarm in time, the calibration consistent."""
        c = self.config
        return self.gyro_consistent and self.lever_arm_consistent and all(
            r.tip_rms_m + r.tip_uncertainty_m <= c.tip_limit_m
            and r.attitude_rms_deg + r.attitude_uncertainty_deg <= c.attitude_limit_deg and r.coast_ok
            and r.calibration_consistent(c) for r in self.runs)


def _pooled_per_axis(estimates: list[tuple[Any, Any] | None]) -> list[tuple[float, float]]:
    """Per body axis, the inverse-variance mean of the (estimate, sigma) pairs given per motion (None: no check)
    and its sigma; NaN for an axis with no finite estimate of positive sigma."""
    out = []
    for i in range(3):
        est = np.array([e[0][i] if e is not None else np.nan for e in estimates], dtype=float)
        sig = np.array([e[1][i] if e is not None else np.nan for e in estimates], dtype=float)
        good = np.isfinite(est) & np.isfinite(sig) & (sig > 0)
        if not good.any():
            out.append((float("nan"), float("nan")))
            continue
        w = 1.0 / sig[good] ** 2
        out.append((float(np.sum(w * est[good]) / np.sum(w)), float(1.0 / math.sqrt(np.sum(w)))))
    return out


def static_gravity_error_mg(dvel: np.ndarray, dt: float, static: int, gravity_m_s2: float) -> float:
    """|mean calibrated specific force at rest| - g, in mg: a scale-factor (or bias) error of the accelerometer
    calibration shows as a wrong gravity (1 % = 10 mg; noise of a 2 s mean 0.3 mg for the 3DM-GX1)."""
    f = dvel[:static].mean(axis=0) / dt
    return float((np.linalg.norm(f) - gravity_m_s2) / 9.80665e-3)


def _initial_attitude(dv: np.ndarray, dt: float, static: int, shaft_u: np.ndarray) -> np.ndarray:
    c = level_attitude(dv[:static].mean(axis=0) / dt)
    predicted = c @ np.array([0.0, 0.0, -1.0])
    yaw = math.atan2(shaft_u[1], shaft_u[0]) - math.atan2(predicted[1], predicted[0])
    return euler_zyx_matrix(np.array([[0.0, 0.0, yaw]]))[0] @ c


def park(stage: Stage, targets: dict[str, float], timeout_s: float = 30.0) -> None:
    """Every axis named (and present) enabled and moved to its target by a profile move; wait until all are."""
    axes = [a for a in targets if a in stage.axes]
    for axis in axes:
        stage.enable(axis)
        stage.move_to(axis, targets[axis])
    for axis in axes:
        stage.wait_reached(axis, timeout_s)


def acquisition_groups(rates_fps: tuple[float, ...]) -> list[tuple[float, dict[float, int]]]:
    """The camera rates grouped into acquisitions: each at the highest rate not yet covered, with every rate that
    divides it (a rate and its decimation factor: 5 fps is every fourth frame set of a 20 fps acquisition). Rates
    in their given order inside a group."""
    groups: list[tuple[float, dict[float, int]]] = []
    left = list(rates_fps)
    while left:
        base = max(left)
        members = {}
        for rate in list(left):
            factor = base / rate
            if abs(factor - round(factor)) < 1e-9:
                members[rate] = int(round(factor))
                left.remove(rate)
        groups.append((base, members))
    return groups


@dataclass
class _Acquisition:
    """One motion of the stage along a path, recorded once: the IMU, the stage's SYNC record and, per camera rate,
    the fixes of a tracker fed every k-th frame set."""

    path: str
    base_fps: float
    t_start: float
    total_s: float
    parts: list[Any]
    record: Any
    trackers: dict[float, Any]


def _acquire(station: Station, config: AccuracyTrialConfig, path: str, base_fps: float, rates: dict[float, int],
             progress: Any, write: Any, first: bool) -> _Acquisition:
    from tiptrack.procedures.vision_fixes import MarkerTracker, frame_set_time_ns

    assert station.imu is not None and station.stage is not None and station.cameras is not None
    imu, stage, cameras, clock = station.imu, station.stage, station.cameras, station.clock
    fps = base_fps
    label = f"{path} at {fps:g} fps" + (f" (scored at {', '.join(f'{r:g}' for r in rates)} fps)" if len(rates) > 1
                                         else "")
    total_s = config.static_s + config.duration_s
    motion = HandMotion(path, config.stage_centre_m, seed=config.motion_seed, static_s=config.static_s,
                        ramp_s=config.ramp_s, stop_s=total_s)
    axes = tuple(a for a in motion.axes if a in stage.axes)
    park(stage, motion.start())
    if first:
        station.fixture.move_tool("stage")  # the tool clamped in the wrist's holder; it stays for every run
    rig = station.camera_rig()
    trackers = {rate: MarkerTracker(rig, frame_rate_hz=rate) for rate in rates}
    frame_sets = 0
    last_set_ns = -1
    frame_period_ns = int(round(1e9 / fps))
    per_chunk = max(1, int(round(0.1 * config.imu_rate_hz)))
    parts = []
    imu.start_stream(config.imu_rate_hz)
    cameras.start(fps=fps)
    streams_from = [math.nan]

    def setpoints(cycle: int, t_s: float) -> dict[str, float]:
        if not math.isfinite(streams_from[0]):
            streams_from[0] = t_s  # the motion's time 0: the first set-point's SYNC
        values = motion.setpoints(t_s - streams_from[0])
        return {a: float(values[a][0]) for a in axes}

    try:
        with stage.stream(axes, setpoints) as stream:
            t_start = clock.now_s()
            first_ns = int(round((t_start + 1.0 / config.imu_rate_hz) * 1e9))
            read_s = 0.0
            while read_s < total_s:
                batch = imu.read(per_chunk)
                keep = batch.t_ns > first_ns
                if not keep.any():
                    continue
                if not keep.all():
                    batch = type(batch)(t_ns=batch.t_ns[keep], dtheta=batch.dtheta[keep], dvel=batch.dvel[keep])
                parts.append(batch)
                write(f"trial/{path}/imu", t_ns=batch.t_ns, dtheta=batch.dtheta, dvel=batch.dvel)
                while last_set_ns < int(batch.t_ns[-1]) - frame_period_ns:  # frame sets up to the chunk, as they come
                    frame_set = cameras.read_frame_set()
                    last_set_ns = frame_set_time_ns(frame_set)
                    if last_set_ns >= int(round(t_start * 1e9)):
                        images = np.asarray(frame_set.images)
                        for rate, factor in rates.items():
                            if frame_sets % factor == 0:
                                trackers[rate].add(last_set_ns, images)
                        frame_sets += 1
                read_s = (batch.t_ns[-1] - first_ns) * 1e-9
                progress(min(1.0, read_s / total_s), f"{label}: {read_s:.0f} s")
            clock.sleep(config.ramp_s + 0.1)  # the motion dies out and the stage comes to rest
            record = stream.stop()
    finally:
        imu.stop_stream()
        cameras.stop()
    write(f"trial/{path}/stage", sync_t_ns=record.sync_t_ns,
          **{f"position_{a}": record.positions[a] for a in record.axes},
          **{f"setpoint_{a}": record.setpoints[a] for a in record.axes})
    return _Acquisition(path, base_fps, t_start, total_s, parts, record, trackers)


def _score_run(station: Station, config: AccuracyTrialConfig, acquisition: _Acquisition, fps: float,
               write: Any) -> TrialRun:
    """One run (a path at a camera rate) from its acquisition: the IMU calibrated, the rate's fixes into the ESKF,
    the reference along the run, the errors, the budget and the checks."""
    from tiptrack import _core
    from tiptrack.imu_specs import load_spec
    from tiptrack.procedures.tip_estimation import bandwidth_filter, gyro_bandwidth_filter, sensor_delays_s

    assert config.registration is not None
    label = f"{acquisition.path}@{fps:g}fps"
    parts, record, tracker = acquisition.parts, acquisition.record, acquisition.trackers[fps]
    t_start, total_s = acquisition.t_start, acquisition.total_s
    t_ns = np.concatenate([b.t_ns for b in parts])
    dt = 1.0 / config.imu_rate_hz
    dth, dv = _calibrated(config.imu_calibration, np.concatenate([b.dtheta for b in parts]),
                          np.concatenate([b.dvel for b in parts]), dt)
    t_end = t_start + total_s
    block_s = t_end - config.coast_s
    fixes = tracker.fixes()
    fixes = fixes.select(fixes.t_ns <= int(round(block_s * 1e9)))  # the coast: the cameras are blocked from block_s on
    write(f"trial/{label}/vision", t_ns=fixes.t_ns, tip_n=fixes.tip_n, shaft_n=fixes.shaft_n)
    ok = fixes.tip_ok
    u, cov_u, u_ok = fixes.shaft_directions()
    static = int((t_start + config.static_s - t_ns[0] * 1e-9 + dt) / dt) - 20
    first_fix = int(np.flatnonzero(u_ok)[0])
    c0 = _initial_attitude(dv, dt, max(static, 50), u[first_fix])
    gravity_mg = static_gravity_error_mg(dv, dt, max(static, 50), config.gravity_m_s2)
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
    kinematics = station.stage_kinematics()
    gyro_delay = sensor_delays_s(config.spec, config.imu_rate_hz)[0]
    track = reference_track(kinematics, record, config.registration, t_s, t_ns * 1e-9, dth, dt, gyro_delay,
                            gyro_bandwidth_filter(config.spec, config.imu_rate_hz))
    moving = (t_ns * 1e-9 >= t_start + config.static_s + config.ramp_s) & (t_ns * 1e-9 <= t_end)
    gyro_scale = gyro_scale_against_reference(track, dth, dt, moving)
    lever_arm = lever_arm_against_reference(track, t_ns * 1e-9, dv, dt, np.asarray(config.tip_offset_b, dtype=float),
                                            config.gravity_m_s2, moving,
                                            bandwidth_filter(config.spec, config.imu_rate_hz, "accel"))
    scored = (t_s >= t_start + config.static_s + config.settle_s) & (t_s < block_s)
    errors = score(kinematics, track, config.registration, np.asarray(result["tip_position"]),
                   np.asarray(result["q"]), scored, station.stage_encoder_steps())
    tip_err, att_err = errors.tip_error_m, errors.attitude_error_deg
    alarm = np.asarray(result["alarm"], dtype=bool)
    coast = t_s >= block_s
    over = coast & (tip_err >= 1e-3)
    alarm_c = coast & alarm
    alarm_s = float(t_s[np.flatnonzero(alarm_c)[0]] - block_s) if alarm_c.any() else None
    over_s = float(t_s[np.flatnonzero(over)[0]] - block_s) if over.any() else None
    arrays = {"t_s": t_s - t_start, "tip_n": np.asarray(result["tip_position"]), "reference_n": track.tip_n,
              "reference_c_nb": track.c_nb, "tip_error_m": tip_err, "attitude_error_deg": att_err, "alarm": alarm,
              "scored": scored}
    write(f"trial/{label}/fused", t_ns=np.asarray(result["t_ns"]), tip_n=arrays["tip_n"], reference_n=track.tip_n,
          tip_error_m=tip_err, attitude_error_deg=att_err, alarm=alarm.astype(np.int8))
    tip_rms, att_rms = errors.rms(scored)
    unalarmed = int(np.sum((tip_err > config.tip_limit_m) & ~alarm & (t_s >= t_start + config.static_s +
                                                                        config.settle_s)))
    return TrialRun(label, tip_rms, att_rms, float(np.max(tip_err[scored])), alarm_s, over_s, unalarmed,
                    fixes=int(ok.sum()), mean_nis=float(np.nanmean(np.asarray(result["tip_nis"]))),
                    gravity_error_mg=gravity_mg, gyro_scale=gyro_scale, lever_arm=lever_arm,
                    arrays=arrays, frame_source="station cameras", reference="the stage's encoders",
                    budget=errors.budget, time_offset_s=track.offset.offset_s,
                    time_offset_sigma_s=track.offset.sigma_s, stage_syncs=len(record),
                    stage_missing=sum(record.missing.values()), stage_late=sum(record.late.values()),
                    setpoints_late=record.setpoints_late, t_start_s=t_start,
                    alarm_share=float(np.mean(alarm[scored])) if scored.any() else float("nan"),
                    reinitializations=int(result["diagnostics"]["reinitializations"]),
                    motion=f"{acquisition.path}@{acquisition.base_fps:g}fps")


def run_accuracy_trial(station: Station, config: AccuracyTrialConfig, progress: Any,
                       raw_sink: Any = lambda name, arrays: None) -> AccuracyTrialResult:
    if station.imu is None or station.stage is None or station.cameras is None:
        missing = [name for name, device in (("IMU", station.imu), ("stage", station.stage),
                                             ("cameras", station.cameras)) if device is None]
        raise TipTrackError(f"the accuracy trial needs the station's IMU, stage and cameras; {station.name!r} has "
                            f"no {' and no '.join(missing)}")
    if config.registration is None:
        raise TipTrackError("the accuracy trial is scored against the stage's encoders through the stage-to-world "
                            "registration: run the registration phase first (it comes before the trial in the "
                            "production sequence), or give a calibration file that holds its reference section")
    wall0 = time.monotonic()
    write = sink_writer(raw_sink)
    runs = []
    motions = [(path, base, rates) for path in config.paths for base, rates in acquisition_groups(
        config.camera_rates_fps)]
    for i, (path, base, rates) in enumerate(motions):
        def sub(fraction: float, message: str, i: int = i) -> None:
            progress((i + fraction) / len(motions), message)

        acquisition = _acquire(station, config, path, base, rates, sub, write, first=i == 0)
        runs.extend(_score_run(station, config, acquisition, fps, write) for fps in rates)
    return AccuracyTrialResult(runs, config, time.monotonic() - wall0)
