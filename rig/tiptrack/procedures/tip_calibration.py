"""Tip (lever-arm) calibration: pivot the tool about its tip in a divot and find the tip twice, independently.

1. The stage parks the divot block (on its carriage) at the centre of its travel, in the cameras' view.
2. The tool is seated in the divot and pivoted (emulated: the wrist actuator's pivoting program,
   tool_motion.WristProgram.pivoting: 2 s still, then a cone with roll/pitch swings and a twist about the axis).
3. The IMU streams at 100 Hz through the station's driver; the cameras take frame sets (the station's cameras,
   or, when the station serves none, the same renderer in process for the emulated truth: vision_fixes.py).
4. IMU estimate (tip_estimation.estimate_tip_from_imu, thesis eq. 2.23-2.27): the lever arm r (IMU origin ->
   tip, body axes) from the centripetal and tangential accelerations, with the tool's IMU calibration applied.
5. Vision estimate (standard pivot calibration): the pivot point from a sphere fit of the shaft marker (checked
   against the tip marker, which sits on the tip), and the tip -> shaft-marker distance rho.
6. Agreement: both give the IMU-to-tip length along the tool axis, the IMU as r_z, vision as rho plus the
   drawing's IMU-to-shaft-marker distance.

Limits (acceptance 3 of issue 6): against the emulator's truth, |r_IMU - r| <= 1 mm and the vision tip
(pivot point and rho) within 0.2 mm. On hardware there is no truth: the record keeps the estimates, their
sigmas and the agreement.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tiptrack.procedures.station_tool import mount_tool, sink_writer
from tiptrack.procedures.tip_estimation import (
    ImuTipEstimate,
    PivotFit,
    estimate_tip_from_imu,
    fit_pivot_sphere,
    sensor_delays_s,
)


@dataclass(frozen=True)
class TipCalibrationConfig:
    duration_s: float = 60.0  # pivoting, after the static start (the IMU estimate: sigma ~0.3 mm per axis)
    static_s: float = 2.0
    imu_rate_hz: float = 100.0
    camera_fps: float = 20.0
    stage_centre_m: tuple[float, float, float] = (0.15, 0.15, 0.15)
    imu_calibration: Any = None  # procedures.imu_calibration_model.ImuCalibration; None: raw increments
    spec: str = "3dm-gx1"
    imu_to_shaft_marker_m: float = 0.030  # the tool drawing
    imu_limit_m: float = 1.0e-3
    vision_limit_m: float = 0.2e-3
    agreement_limit_m: float = 1.0e-3
    seed: int = 1

    @staticmethod
    def from_context(context: Any) -> TipCalibrationConfig:
        from tiptrack.procedures.imu_calibration_model import ImuCalibration

        calibration = getattr(context, "calibration", {}) or {}
        imu = calibration.get("imu")
        return TipCalibrationConfig(imu_calibration=ImuCalibration.from_dict(imu) if imu else None)


@dataclass
class TipCalibrationResult:
    imu: ImuTipEstimate
    vision: PivotFit | None
    vision_rho_m: float | None  # mean per-frame tip-marker -> shaft-marker distance
    tip_marker_pivot_n: np.ndarray | None
    config: TipCalibrationConfig
    truth: dict[str, Any] | None = None
    wall_s: float = 0.0
    frames: int = 0
    samples: int = 0
    frame_source: str = ""
    notes: list[str] = field(default_factory=list)

    @property
    def imu_error_m(self) -> float | None:
        if self.truth is None:
            return None
        return float(np.linalg.norm(self.imu.tip_offset_b - self.truth["tip_offset_b"]))

    @property
    def vision_pivot_error_m(self) -> float | None:
        """The pivot point as the tip marker sees it (it sits on the tip) against the divot."""
        if self.truth is None or self.tip_marker_pivot_n is None or self.truth.get("divot_n") is None:
            return None
        return float(np.linalg.norm(self.tip_marker_pivot_n - self.truth["divot_n"]))

    @property
    def sphere_pivot_error_m(self) -> float | None:
        """The sphere fit's centre against the divot (record only: the fit is poorly conditioned along the
        tool axis for a +-20-30 deg cap, sigma ~0.2 mm there)."""
        if self.truth is None or self.vision is None or self.truth.get("divot_n") is None:
            return None
        return float(np.linalg.norm(self.vision.pivot_n - self.truth["divot_n"]))

    @property
    def vision_rho_error_m(self) -> float | None:
        if self.truth is None or self.vision_rho_m is None:
            return None
        return abs(self.vision_rho_m - float(self.truth["shaft_marker_distance_m"]))

    @property
    def agreement_m(self) -> float | None:
        if self.vision_rho_m is None:
            return None
        return float(self.imu.tip_offset_b[2] - (self.vision_rho_m + self.config.imu_to_shaft_marker_m))

    def to_record(self) -> list[dict[str, Any]]:
        c = self.config
        mm = 1e3
        out: list[dict[str, Any]] = []
        for axis, value, sigma in zip("xyz", self.imu.tip_offset_b, self.imu.sigma_m):
            out.append(dict(name=f"tip.imu.offset_{axis}", value=value * mm, unit="mm", low=None, high=None,
                            marginal=None))
            out.append(dict(name=f"tip.imu.sigma_{axis}", value=sigma * mm, unit="mm", low=None,
                            high=c.imu_limit_m * mm / 2, marginal=c.imu_limit_m * mm / 10))
        out.append(dict(name="tip.imu.residual_rms", value=self.imu.residual_rms_m_s2, unit="m/s^2", low=None,
                        high=None, marginal=None))
        if self.imu_error_m is not None:
            out.append(dict(name="tip.imu.error_vs_truth", value=self.imu_error_m * mm, unit="mm", low=None,
                            high=c.imu_limit_m * mm, marginal=0.2 * c.imu_limit_m * mm))
        if self.vision is not None:
            for axis, value in zip("xyz", self.vision.pivot_n):
                out.append(dict(name=f"tip.vision.pivot_{axis}", value=value * mm, unit="mm", low=None, high=None,
                                marginal=None))
            out.append(dict(name="tip.vision.sphere_radius", value=self.vision.radius_m * mm, unit="mm", low=None,
                            high=None, marginal=None))
            out.append(dict(name="tip.vision.sphere_residual_rms", value=self.vision.residual_rms_m * mm, unit="mm",
                            low=None, high=None, marginal=None))
        if self.vision_rho_m is not None:
            out.append(dict(name="tip.vision.tip_to_shaft_marker", value=self.vision_rho_m * mm, unit="mm", low=None,
                            high=None, marginal=None))
        if self.vision_pivot_error_m is not None:
            out.append(dict(name="tip.vision.pivot_error_vs_truth", value=self.vision_pivot_error_m * mm, unit="mm",
                            low=None, high=c.vision_limit_m * mm, marginal=0.25 * c.vision_limit_m * mm))
        if self.sphere_pivot_error_m is not None:
            out.append(dict(name="tip.vision.sphere_centre_error_vs_truth", value=self.sphere_pivot_error_m * mm,
                            unit="mm", low=None, high=None, marginal=None))
        if self.tip_marker_pivot_n is not None and self.vision is not None:
            out.append(dict(name="tip.vision.sphere_centre_vs_tip_marker",
                            value=float(np.linalg.norm(self.vision.pivot_n - self.tip_marker_pivot_n)) * mm, unit="mm",
                            low=None, high=1.0, marginal=0.2))
        if self.vision_rho_error_m is not None:
            out.append(dict(name="tip.vision.offset_error_vs_truth", value=self.vision_rho_error_m * mm, unit="mm",
                            low=None, high=c.vision_limit_m * mm, marginal=0.25 * c.vision_limit_m * mm))
        if self.agreement_m is not None:
            lim = c.agreement_limit_m * mm
            out.append(dict(name="tip.imu_vs_vision.axial_length", value=self.agreement_m * mm, unit="mm", low=-lim,
                            high=lim, marginal=0.2 * lim))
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


def park_stage(station: Any, position_m: tuple[float, float, float], timeout_s: float = 30.0) -> None:
    stage = getattr(station, "stage", None)
    if stage is None:
        return
    for axis, target in zip(("x", "y", "z"), position_m):
        if axis not in stage.axes:
            continue
        stage.enable(axis)
        stage.move_to(axis, target, 0.05)
    for axis in stage.axes:
        stage.wait_reached(axis, timeout_s)


def _record_imu(station: Any, seconds: float, rate_hz: float, progress: Any, write: Any, stream: str,
                on_chunk: Any = None, on_start: Any = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stream ``seconds`` of IMU data. ``on_start()`` (e.g. the mount) runs once the stream runs and returns a
    simulated time: samples up to one period after it are dropped, so the record starts with the new motion
    however long the stream took to start."""
    imu = station.imu
    imu.start_stream(rate_hz)
    start_s = on_start() if on_start is not None else -math.inf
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


def run_tip_calibration(station: Any, config: TipCalibrationConfig, progress: Any,
                        raw_sink: Any = lambda name, arrays: None) -> TipCalibrationResult:
    from tiptrack.procedures.vision_fixes import frame_set_time_ns, measure_markers, render_frames

    wall0 = time.monotonic()
    write = sink_writer(raw_sink)
    progress(0.0, "parking the stage with the divot in view")
    park_stage(station, config.stage_centre_m)
    tool = None
    t_mount = 0.0

    def mount() -> float:
        nonlocal tool, t_mount
        tool = mount_tool(station, "pivot", seed=config.seed)
        t_mount = station.clock.now_s()
        return t_mount
    cameras = getattr(station, "cameras", None)
    frame_sets: list[tuple[int, np.ndarray]] = []
    if cameras is not None:
        cameras.start(fps=config.camera_fps)

        def on_chunk(t_end_ns: int) -> None:
            while not frame_sets or frame_sets[-1][0] < t_end_ns - int(1e9 / config.camera_fps):
                fs = cameras.read_frame_set()
                frame_sets.append((frame_set_time_ns(fs), np.asarray(fs.images)))
    else:
        on_chunk = None
    seconds = config.static_s + config.duration_s
    try:
        t_ns, dtheta, dvel = _record_imu(station, seconds, config.imu_rate_hz, lambda f, m: progress(0.8 * f, m),
                                         write, "tip/imu", on_chunk, on_start=mount)
    finally:
        if cameras is not None:
            cameras.stop()
    dt = 1.0 / config.imu_rate_hz
    notes = []
    # the stream starts when the driver starts it: the static part is what is left of it after the mount
    static_left = config.static_s - (t_ns[0] * 1e-9 - dt - t_mount)
    if static_left < 1.0:
        notes.append(f"only {static_left:.2f} s of the static start were recorded")
    progress(0.82, "IMU estimate")
    dth_c, dv_c = _calibrated(config.imu_calibration, dtheta, dvel, dt)
    imu = estimate_tip_from_imu(dth_c, dv_c, dt, static_left, delays_s=sensor_delays_s(config.spec,
                                                                                        config.imu_rate_hz))
    truth = None
    if tool is not None:
        full = tool.truth(np.array([station.clock.now_s()]))
        truth = {"tip_offset_b": full["tip_offset_b"], "shaft_marker_distance_m": full["shaft_marker_distance_m"],
                 "divot_n": full["divot_n"]}
    rig = station.camera_rig()
    if cameras is None and tool is not None:
        source = "rendered in process (the station serves no cameras)"
        times = np.arange(math.ceil((t_mount + config.static_s) * config.camera_fps),
                          math.floor((t_ns[-1] * 1e-9) * config.camera_fps) + 1) / config.camera_fps
        frames = render_frames(rig, tool, times)
    elif cameras is not None:
        source = "station cameras"
        start = int((t_mount + config.static_s) * 1e9)
        frames = [f for f in frame_sets if f[0] >= start]
    else:
        source = "none"
        frames = []
    progress(0.85, f"vision: frames {source}")
    fixes = measure_markers(rig, frames)
    vision = None
    rho = None
    pivot_tip = None
    if fixes.t_ns.size:
        write("tip/vision", t_ns=fixes.t_ns, tip_n=fixes.tip_n, shaft_n=fixes.shaft_n)
        both = fixes.tip_ok & fixes.shaft_ok
        if fixes.shaft_ok.sum() >= 10:
            vision = fit_pivot_sphere(fixes.shaft_n[fixes.shaft_ok])
        if both.sum() >= 10:
            rho = float(np.median(np.linalg.norm(fixes.shaft_n[both] - fixes.tip_n[both], axis=1)))
            pivot_tip = fixes.tip_n[fixes.tip_ok].mean(axis=0)
    progress(1.0, "tip calibration done")
    return TipCalibrationResult(imu=imu, vision=vision, vision_rho_m=rho, tip_marker_pivot_n=pivot_tip,
                                config=config, truth=truth, wall_s=time.monotonic() - wall0,
                                frames=int(fixes.t_ns.size), samples=int(t_ns.size), frame_source=source, notes=notes)
