"""Tip (lever-arm) calibration: pivot the tool about its tip in a divot and find the tip twice, independently.

1. The stage parks the divot block (on its carriage) at the centre of its travel, in the cameras' view.
2. The operator (through the station's fixture) takes the tool to the divot, seats the tip, holds the tool still
   for 2 s and then pivots it about the tip (a cone with swings and a turn about the tool's axis; a person's
   hand, or a robot cell).
3. The IMU streams at 100 Hz through the station's driver; the cameras take frame sets, detected as they come.
4. IMU estimate (tip_estimation.estimate_tip_from_imu, thesis eq. 2.23-2.27): the lever arm r (IMU origin ->
   tip, body axes) from the centripetal and tangential accelerations, with the tool's IMU calibration applied.
5. Vision estimate (standard pivot calibration): the pivot point from a sphere fit of the shaft marker (checked
   against the tip marker, which sits on the tip), and the tip -> shaft-marker distance rho.
6. Agreement: both give the IMU-to-tip length along the tool axis, the IMU as r_z, vision as rho plus the
   drawing's IMU-to-shaft-marker distance.

Verdict, from what the station measures only: the IMU estimate's sigma, the two estimates' axial agreement (in
mm and in its combined sigma), the sphere fit's residual and its centre against the tip marker's pivot, and the
vision pivot against where the station file says the divot is (the stage's placement, the divot on the carriage
and the carriage's encoder position, within their combined uncertainty); the limits are the limits file's
(``config.limits``, tiptrack.limits). How close the estimates come to the emulated tool's truth is a test's and a
benchmark's question (rig/tiptrack_testing/tip_truth.py), never the record's.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tiptrack.devices.interfaces import ImuSource, Stage
from tiptrack.errors import TipTrackError
from tiptrack.imu_specs import DEFAULT_SPEC
from tiptrack.limits import PhaseLimits, default_phase_limits
from tiptrack.procedures.raw_sink import sink_writer
from tiptrack.procedures.tip_estimation import (
    ImuTipEstimate,
    PivotFit,
    estimate_tip_from_imu,
    fit_pivot_sphere,
    sensor_delays_s,
)
from tiptrack.station.protocol import Station
from tiptrack.tool_drawing import DRAWING


@dataclass(frozen=True)
class TipCalibrationConfig:
    duration_s: float = 60.0  # pivoting, after the static start (the IMU estimate: sigma ~0.3 mm per axis)
    static_s: float = 2.0
    imu_rate_hz: float = 100.0
    camera_fps: float = 20.0
    stage_centre_m: tuple[float, float, float] = (0.15, 0.15, 0.15)
    imu_calibration: Any = None  # procedures.imu_calibration_model.ImuCalibration; None: raw increments
    spec: str = DEFAULT_SPEC
    imu_to_shaft_marker_m: float = DRAWING.imu_to_shaft_marker_m  # the tool drawing
    limits: PhaseLimits = field(default_factory=lambda: default_phase_limits("tip_calibration"))

    @staticmethod
    def from_calibration(calibration: dict[str, Any], limits: PhaseLimits | None = None) -> TipCalibrationConfig:
        """The configuration for a tool whose calibration sections so far are ``calibration`` (its ``imu``), judged
        by ``limits`` (None: the shipped file's)."""
        from tiptrack.procedures.imu_calibration_model import ImuCalibration

        imu = calibration.get("imu")
        config = TipCalibrationConfig(imu_calibration=ImuCalibration.from_dict(imu) if imu else None)
        return config if limits is None else replace(config, limits=limits)


@dataclass(frozen=True)
class SurveyedDivot:
    """Where the station file says the divot is, in the navigation frame (the stage's placement, the divot's
    offset on the carriage and the carriage's encoder position), and that position's standard uncertainty per
    axis (the placement's origin and rotation and the divot's offset, combined)."""

    position_n: np.ndarray
    sigma_m: float


@dataclass
class TipCalibrationResult:
    imu: ImuTipEstimate
    vision: PivotFit | None
    vision_rho_m: float | None  # median per-frame tip-marker -> shaft-marker distance
    tip_marker_pivot_n: np.ndarray | None
    config: TipCalibrationConfig
    wall_s: float = 0.0
    frames: int = 0
    samples: int = 0
    frame_source: str = ""
    notes: list[str] = field(default_factory=list)
    vision_rho_sigma_m: float | None = None  # of the median
    tip_marker_sigma_m: float | None = None  # of the tip marker's mean, per axis (its scatter over sqrt(n))
    divot: SurveyedDivot | None = None

    @property
    def agreement_m(self) -> float | None:
        if self.vision_rho_m is None:
            return None
        return float(self.imu.tip_offset_b[2] - (self.vision_rho_m + self.config.imu_to_shaft_marker_m))

    @property
    def agreement_sigma_m(self) -> float | None:
        """The combined sigma of the axial agreement: the IMU's along the axis and the vision rho's."""
        if self.vision_rho_m is None:
            return None
        return float(math.hypot(float(self.imu.sigma_m[2]), self.vision_rho_sigma_m or 0.0))

    @property
    def pivot_vs_divot_m(self) -> float | None:
        if self.divot is None or self.tip_marker_pivot_n is None:
            return None
        return float(np.linalg.norm(self.tip_marker_pivot_n - self.divot.position_n))

    @property
    def pivot_vs_divot_sigma_m(self) -> float | None:
        """The sigma of that distance's components: the survey's and the tip marker mean's, combined."""
        if self.divot is None or self.tip_marker_pivot_n is None:
            return None
        return float(math.hypot(self.divot.sigma_m, self.tip_marker_sigma_m or 0.0))

    def to_record(self) -> list[dict[str, Any]]:
        lim = self.config.limits
        mm = 1e3
        out: list[dict[str, Any]] = []
        for axis, value, sigma in zip("xyz", self.imu.tip_offset_b, self.imu.sigma_m):
            out.append(dict(name=f"tip.imu.offset_{axis}", value=value * mm, unit="mm", low=None, high=None,
                            marginal=None))
            out.append(lim.measure("tip.imu.sigma_{axis}", float(sigma) * mm, "mm", axis=axis))
        out.append(dict(name="tip.imu.residual_rms", value=self.imu.residual_rms_m_s2, unit="m/s^2", low=None,
                        high=None, marginal=None))
        if self.vision is not None:
            for axis, value in zip("xyz", self.vision.pivot_n):
                out.append(dict(name=f"tip.vision.pivot_{axis}", value=value * mm, unit="mm", low=None, high=None,
                                marginal=None))
            out.append(dict(name="tip.vision.sphere_radius", value=self.vision.radius_m * mm, unit="mm", low=None,
                            high=None, marginal=None))
            out.append(lim.measure("tip.vision.sphere_residual_rms", self.vision.residual_rms_m * mm, "mm"))
        if self.vision_rho_m is not None:
            out.append(dict(name="tip.vision.tip_to_shaft_marker", value=self.vision_rho_m * mm, unit="mm", low=None,
                            high=None, marginal=None))
        if self.tip_marker_pivot_n is not None and self.vision is not None:
            out.append(lim.measure("tip.vision.sphere_centre_vs_tip_marker",
                                   float(np.linalg.norm(self.vision.pivot_n - self.tip_marker_pivot_n)) * mm, "mm"))
        if self.pivot_vs_divot_m is not None and self.pivot_vs_divot_sigma_m is not None:
            out.append(dict(name="tip.vision.pivot_vs_surveyed_divot", value=self.pivot_vs_divot_m * mm, unit="mm",
                            low=None, high=None, marginal=None))
            out.append(dict(name="tip.vision.surveyed_divot_sigma", value=self.pivot_vs_divot_sigma_m * mm,
                            unit="mm", low=None, high=None, marginal=None))
            # a distance of three components: judged in units of sqrt(3) times the combined sigma per axis (the norm
            # of three independent sigma-sized components)
            scale = math.sqrt(3.0) * self.pivot_vs_divot_sigma_m
            out.append(lim.measure("tip.vision.pivot_vs_surveyed_divot_in_sigma",
                                   self.pivot_vs_divot_m / scale if scale > 0 else math.nan, "sigma"))
        if self.agreement_m is not None:
            out.append(lim.measure("tip.imu_vs_vision.axial_length", self.agreement_m * mm, "mm"))
            sigma = self.agreement_sigma_m
            if sigma:
                out.append(lim.measure("tip.imu_vs_vision.axial_length_in_sigma", self.agreement_m / sigma, "sigma"))
        out.append(dict(name="tip.frame_source", value=self.frame_source, unit="", low=None, high=None, marginal=None))
        out.append(dict(name="tip.wall_time", value=self.wall_s, unit="s", low=None, high=None, marginal=None))
        return out

    def to_calibration(self) -> dict[str, Any]:
        tip: dict[str, Any] = {
            "offset_b_m": self.imu.tip_offset_b.tolist(),
            "offset_sigma_m": self.imu.sigma_m.tolist(),
            "method": "imu pivot (thesis eq. 2.23-2.27)",
        }
        if self.vision_rho_m is not None:
            tip["tip_to_shaft_marker_m"] = self.vision_rho_m
        if self.vision is not None:
            tip["pivot_n_m"] = self.vision.pivot_n.tolist()
        return {"tip": tip}


def park_stage(stage: Stage, position_m: tuple[float, float, float], timeout_s: float = 30.0) -> None:
    """Every axis enabled and parked: the carriage at ``position_m`` and each rotary wrist axis at its neutral angle
    (0 rad, or the nearest end of its travel); waits until all of them are there. An axis left disabled would read
    SWITCH ON DISABLED to the wait, so none is skipped."""
    targets = dict(zip(("x", "y", "z"), position_m))
    moved: list[str] = []
    for axis in stage.axes:
        if axis in targets:
            target, velocity = targets[axis], 0.05
        elif stage.axis_kind(axis) == "rotary":
            low, high = stage.travel(axis)
            target, velocity = min(max(0.0, low), high), 0.5
        else:
            continue
        stage.enable(axis)
        stage.move_to(axis, target, velocity)
        moved.append(axis)
    for axis in moved:
        stage.wait_reached(axis, timeout_s)


def surveyed_divot(station: Station) -> SurveyedDivot:
    """The divot in nav from the station file's geometry and the parked carriage's encoder positions."""
    assert station.stage is not None
    placement = station.stage_placement()
    geometry = station.geometry
    carriage = np.array([station.stage.position_m(a) if a in station.stage.axes else 0.0 for a in ("x", "y", "z")])
    offset = np.asarray(geometry.divot.offset_stage_m, dtype=float)
    position = placement.to_nav(carriage + offset)
    # the rotation's sigma moves the divot by its lever arm from the placement's origin
    lever = float(np.linalg.norm(carriage + offset))
    sigma = math.sqrt(geometry.stage_placement.sigma_m ** 2 + geometry.divot.sigma_m ** 2
                      + (math.radians(geometry.stage_placement.sigma_deg) * lever) ** 2)
    return SurveyedDivot(position, sigma)


def _record_imu(imu: ImuSource, start_s: float, seconds: float, rate_hz: float, progress: Any, write: Any,
                stream: str, on_chunk: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stream ``seconds`` of IMU data; samples up to one period after ``start_s`` (run time: when the motion to
    record began) are dropped, so the record starts with it however long the stream took to start."""
    imu.start_stream(rate_hz)
    first_ns = start_s * 1e9 + 1e9 / rate_hz
    total = int(round(seconds * rate_hz))
    chunk = max(1, int(round(0.5 * rate_hz)))
    parts = []
    done = 0
    try:
        while done < total:
            n = min(chunk, total - done)
            batch = imu.read(n)
            keep = batch.t_ns > first_ns
            if not keep.all():
                if not keep.any():
                    continue
                batch = type(batch)(t_ns=batch.t_ns[keep], dtheta=batch.dtheta[keep], dvel=batch.dvel[keep])
                n = len(batch)
            parts.append(batch)
            write(stream, t_ns=batch.t_ns, dtheta=batch.dtheta, dvel=batch.dvel)
            done += n
            if on_chunk is not None:
                on_chunk(int(batch.t_ns[-1]))
            progress(done / total, f"{stream}: {done / rate_hz:.1f} of {seconds:.0f} s")
    finally:
        imu.stop_stream()
    t_ns = np.concatenate([b.t_ns for b in parts])
    return t_ns, np.concatenate([b.dtheta for b in parts]), np.concatenate([b.dvel for b in parts])


def _calibrated(config_calibration: Any, dtheta: np.ndarray, dvel: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    if config_calibration is None:
        return dtheta, dvel
    return config_calibration.apply(dtheta, dvel, dt)


def run_tip_calibration(station: Station, config: TipCalibrationConfig, progress: Any,
                        raw_sink: Any = lambda name, arrays: None) -> TipCalibrationResult:
    from tiptrack.procedures.vision_fixes import frame_set_time_ns, measure_markers

    if station.imu is None or station.stage is None or station.cameras is None:
        missing = [name for name, device in (("IMU", station.imu), ("stage", station.stage),
                                             ("cameras", station.cameras)) if device is None]
        raise TipTrackError(f"the tip calibration needs the station's IMU, stage and cameras; {station.name!r} "
                            f"has no {' and no '.join(missing)}")
    wall0 = time.monotonic()
    write = sink_writer(raw_sink)
    imu, cameras, clock = station.imu, station.cameras, station.clock
    progress(0.0, "parking the stage with the divot in view")
    park_stage(station.stage, config.stage_centre_m)
    divot = surveyed_divot(station)
    progress(0.01, "the tool to the divot (operator)")
    station.fixture.move_tool("pivot")
    station.fixture.seat_tool("pivot")
    t_mount = clock.now_s()  # still for 2 s from the answer, then pivoted
    frame_sets: list[tuple[int, np.ndarray]] = []
    cameras.start(fps=config.camera_fps)

    def on_chunk(t_end_ns: int) -> None:
        while not frame_sets or frame_sets[-1][0] < t_end_ns - int(1e9 / config.camera_fps):
            fs = cameras.read_frame_set()
            frame_sets.append((frame_set_time_ns(fs), np.asarray(fs.images)))

    seconds = config.static_s + config.duration_s
    try:
        t_ns, dtheta, dvel = _record_imu(imu, t_mount, seconds, config.imu_rate_hz, lambda f, m: progress(0.8 * f, m),
                                         write, "tip/imu", on_chunk)
    finally:
        cameras.stop()
    dt = 1.0 / config.imu_rate_hz
    notes = []
    # the stream starts when the driver starts it: the static part is what is left of it after the seat
    static_left = config.static_s - (t_ns[0] * 1e-9 - dt - t_mount)
    if static_left < 1.0:
        notes.append(f"only {static_left:.2f} s of the static start were recorded")
    progress(0.82, "IMU estimate")
    dth_c, dv_c = _calibrated(config.imu_calibration, dtheta, dvel, dt)
    imu_estimate = estimate_tip_from_imu(dth_c, dv_c, dt, static_left,
                                         delays_s=sensor_delays_s(config.spec, config.imu_rate_hz))
    rig = station.camera_rig()
    start = int((t_mount + config.static_s) * 1e9)
    frames = [f for f in frame_sets if f[0] >= start]
    progress(0.85, "vision: the station's cameras")
    fixes = measure_markers(rig, frames)
    vision = None
    rho = rho_sigma = None
    pivot_tip = pivot_sigma = None
    if fixes.t_ns.size:
        write("tip/vision", t_ns=fixes.t_ns, tip_n=fixes.tip_n, shaft_n=fixes.shaft_n)
        both = fixes.tip_ok & fixes.shaft_ok
        if fixes.shaft_ok.sum() >= 10:
            vision = fit_pivot_sphere(fixes.shaft_n[fixes.shaft_ok])
        if both.sum() >= 10:
            lengths = np.linalg.norm(fixes.shaft_n[both] - fixes.tip_n[both], axis=1)
            rho = float(np.median(lengths))
            # the median's sigma: 1.2533 sigma / sqrt(n) for a normal scatter
            rho_sigma = float(1.2533 * np.std(lengths, ddof=1) / math.sqrt(lengths.size))
            tips = fixes.tip_n[fixes.tip_ok]
            pivot_tip = tips.mean(axis=0)
            pivot_sigma = float(np.max(np.std(tips, axis=0, ddof=1)) / math.sqrt(tips.shape[0]))
    progress(1.0, "tip calibration done")
    return TipCalibrationResult(imu=imu_estimate, vision=vision, vision_rho_m=rho, tip_marker_pivot_n=pivot_tip,
                                config=config, wall_s=time.monotonic() - wall0, frames=int(fixes.t_ns.size),
                                samples=int(t_ns.size), frame_source="station cameras", notes=notes,
                                vision_rho_sigma_m=rho_sigma, tip_marker_sigma_m=pivot_sigma, divot=divot)
