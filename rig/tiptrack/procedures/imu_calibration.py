"""IMU calibration on the two-axis table: the phase entry point, its configuration and its result.

    result = run_imu_calibration(station, ImuCalibrationConfig(), progress)
    result.calibration            # ImuCalibration: apply() to raw increments, to_core_dict() / to_core()
    result.to_record()            # [{name, value, unit, low, high, marginal}]

The sequence (imu_calibration_sequence.py) records static and spin windows in two mountings; the estimation
(imu_calibration_estimation.py) fits both triads by the thesis' MIMO RLS (eq. 2.9) with a batch
least-squares cross-check; hold-out orientations and rates validate the result. What the emulator's error
model contains and how each term is handled: docs/procedures-imu.md.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tiptrack.imu_specs import DEFAULT_SPEC, load_spec
from tiptrack.limits import PhaseLimits, default_phase_limits
from tiptrack.procedures.imu_bias_process import BiasProcess
from tiptrack.procedures.imu_calibration_estimation import CalibrationFit, Window, fit_imu, predict
from tiptrack.procedures.imu_calibration_model import ImuCalibration
from tiptrack.procedures.imu_calibration_sequence import (
    CalibrationRig,
    Progress,
    RawSink,
    SequenceConfig,
    _no_progress,
    _no_sink,
    run_sequence,
)
from tiptrack.station.protocol import Station

MG = 9.80665e-3
DPS = math.pi / 180.0


def _plain(value: Any) -> Any:
    return value.item() if isinstance(value, (np.floating, np.integer)) else value


def measurement(name: str, value: Any, unit: str = "", low: float | None = None, high: float | None = None,
                marginal: float | None = None) -> dict[str, Any]:
    return {"name": name, "value": _plain(value), "unit": unit, "low": low, "high": high, "marginal": marginal}


def _phase_limits() -> PhaseLimits:
    return default_phase_limits("imu_calibration")


@dataclass(frozen=True)
class ImuCalibrationConfig:
    sequence: SequenceConfig = field(default_factory=SequenceConfig)
    reference_temperature_c: float = 25.0
    g_sensitivity: bool = True
    # The bias wander the fit carries as correlated noise: the unit class' spec (its Gauss-Markov bank and rate
    # random walk, rig/tiptrack/data/imu_specs/<spec>.yaml; imu_bias_process.py). The fit is then generalised least
    # squares with honest sigmas (reduced chi-square 0.8-1.0 on the emulated 3DM-GX1) and the reported bias is
    # the best estimate of the bias' mean over the test. None: a random walk of the rates below instead (0 = a
    # constant bias; the 3DM-GX1 wander's random-walk equivalent at the test's time scale, which understates the
    # fast wander: chi-square 1.5-2.1 and sigmas ~40 % short).
    bias_model_spec: str | None = DEFAULT_SPEC
    accel_bias_walk_mg_per_sqrt_s: float = 0.025
    gyro_bias_walk_dps_per_sqrt_s: float = 0.0012
    # the accelerometer from the spins too (True), or from the statics only. A unit off the azimuth axis (a
    # multi-slot fixture's slot at r) reads w x (w x r) of centripetal force in the spins: valid once the sequence
    # knows r (SequenceConfig.lever_arm_m, which the batch sets per slot), its correction then fitted per mounting
    accel_from_spins: bool = True
    # the plausibility of the estimates (a unit outside them is faulty, not calibrated), the RLS-batch agreement
    # and the hold-out limits: the limits file's (tiptrack.limits)
    limits: PhaseLimits = field(default_factory=_phase_limits)
    raw_sink: RawSink = _no_sink


@dataclass
class Validation:
    """Hold-out residuals (observed mean - calibrated model), per window."""

    labels: list[str]
    gyro_residual: np.ndarray  # N x 3 rad/s
    accel_residual: np.ndarray  # N x 3 m/s^2

    @property
    def gyro_rms_dps(self) -> float:
        return float(np.sqrt(np.mean(self.gyro_residual**2)) / DPS) if len(self.labels) else float("nan")

    @property
    def accel_rms_mg(self) -> float:
        static = [i for i, label in enumerate(self.labels) if "spin" not in label]
        if not static:
            return float("nan")
        return float(np.sqrt(np.mean(self.accel_residual[static] ** 2)) / MG)


def validate(calibration: ImuCalibration, windows: list[Window]) -> Validation:
    gyro, accel = [], []
    for w in windows:
        g, a = predict(calibration, w)
        gyro.append(w.gyro - g)
        accel.append(w.accel - a)
    return Validation(labels=[w.label for w in windows], gyro_residual=np.array(gyro).reshape(-1, 3),
                      accel_residual=np.array(accel).reshape(-1, 3))


@dataclass
class ImuCalibrationResult:
    calibration: ImuCalibration
    fit: CalibrationFit
    windows: list[Window]
    holdout: list[Window]
    validation: Validation
    simulated_s: float
    wall_s: float
    limits: PhaseLimits = field(default_factory=_phase_limits)

    @property
    def span_ns(self) -> tuple[int, int]:
        """Run time from the first fitted window's start to the last one's end (the span the bias averages)."""
        return (min(w.t_start_ns for w in self.windows),
                max(w.t_start_ns + int(round(w.duration_s * 1e9)) for w in self.windows))

    def to_record(self) -> list[dict[str, Any]]:
        c = self.calibration
        lim = self.limits
        prefix = "imu_cal"
        out: list[dict[str, Any]] = []
        for triad, cal, bias_unit, bias_scale in (("accel", c.accel, "mg", MG), ("gyro", c.gyro, "deg/s", DPS)):
            fit = self.fit.accel if triad == "accel" else self.fit.gyro
            sigma = dict(zip(fit.names, fit.sigma()))
            for i, axis in enumerate("xyz"):
                out.append(lim.measure(f"{prefix}.{triad}.scale_factor.{{axis}}", _plain(cal.scale_factor[i] * 1e6),
                                       "ppm", axis=axis))
                out.append(measurement(f"{prefix}.{triad}.scale_factor_sigma.{axis}",
                                       sigma[f"M{axis}{axis}"] * 1e6, "ppm"))
                out.append(lim.measure(f"{prefix}.{triad}.bias.{{axis}}", _plain(cal.bias[i] / bias_scale), bias_unit,
                                       axis=axis))
                out.append(measurement(f"{prefix}.{triad}.bias_sigma.{axis}", sigma[f"b{axis}"] / bias_scale,
                                       bias_unit))
                out.append(measurement(f"{prefix}.{triad}.asymmetry.{axis}", cal.asymmetry[i] * 1e6, "ppm"))
                out.append(measurement(f"{prefix}.{triad}.nonlinearity.{axis}",
                                       cal.nonlinearity[i] * bias_scale * 1e6, f"ppm/{bias_unit}"))
                for j, other in enumerate("xyz"):
                    if i != j:
                        out.append(lim.measure(f"{prefix}.{triad}.misalignment.{{pair}}",
                                               math.degrees(cal.misalignment[i, j]), "deg", pair=f"{axis}{other}"))
                        if f"M{axis}{other}" in sigma:  # the matrix term's sigma (a small angle, to first order)
                            out.append(measurement(f"{prefix}.{triad}.misalignment_sigma.{axis}{other}",
                                                   math.degrees(sigma[f"M{axis}{other}"]), "deg"))
            out.append(measurement(f"{prefix}.{triad}.condition_number", fit.condition_number, ""))
            out.append(measurement(f"{prefix}.{triad}.reduced_chi2", fit.reduced_chi2, ""))
            out.append(lim.measure(f"{prefix}.{triad}.rls_vs_batch", _plain(fit.rls_vs_batch_sigma), "sigma"))
        for i, axis in enumerate("xyz"):
            for j, other in enumerate("xyz"):
                out.append(measurement(f"{prefix}.gyro.g_sensitivity.{axis}{other}",
                                       c.g_sensitivity[i, j] / DPS * 9.80665, "deg/s/g"))
        out.append(lim.measure(f"{prefix}.holdout.accel_rms", self.validation.accel_rms_mg, "mg"))
        out.append(lim.measure(f"{prefix}.holdout.gyro_rms", self.validation.gyro_rms_dps, "deg/s"))
        out.append(measurement(f"{prefix}.windows_fitted", len(self.windows), ""))
        out.append(measurement(f"{prefix}.windows_holdout", len(self.holdout), ""))
        out.append(measurement(f"{prefix}.temperature", c.temperature_c, "degC"))
        out.append(measurement(f"{prefix}.simulated_time", self.simulated_s, "s"))
        out.append(measurement(f"{prefix}.wall_time", self.wall_s, "s"))
        return out

    def plot_data(self) -> dict[str, np.ndarray]:
        """Arrays for the report: fit residuals (accel mg, gyro deg/s) per window and the hold-out ones."""
        static = np.array([w.kind == "static" for w in self.windows])
        return {
            "fit_accel_residual_mg": self.fit.accel.residuals / MG,
            "fit_gyro_residual_dps": self.fit.gyro.residuals / DPS,
            "fit_window_is_static": static,
            "holdout_accel_residual_mg": self.validation.accel_residual / MG,
            "holdout_gyro_residual_dps": self.validation.gyro_residual / DPS,
        }


def calibrate_windows(windows: list[Window], holdout: list[Window], config: ImuCalibrationConfig
                      ) -> tuple[CalibrationFit, Validation]:
    gyro_process = accel_process = None
    if config.bias_model_spec is not None:
        spec = load_spec(config.bias_model_spec)
        gyro_process, accel_process = BiasProcess.from_spec(spec.gyro), BiasProcess.from_spec(spec.accel)
    fit = fit_imu(windows, reference_c=config.reference_temperature_c, g_sensitivity=config.g_sensitivity,
                  gyro_bias_walk=(config.gyro_bias_walk_dps_per_sqrt_s * DPS) ** 2,
                  accel_bias_walk=(config.accel_bias_walk_mg_per_sqrt_s * MG) ** 2,
                  gyro_process=gyro_process, accel_process=accel_process,
                  accel_from_spins=config.accel_from_spins)
    return fit, validate(fit.calibration, holdout)


def run_imu_calibration(station: Station, config: ImuCalibrationConfig | None = None,
                        progress: Progress = _no_progress) -> ImuCalibrationResult:
    """The phase: run the sequence on the station (the fixture turned between mountings), fit, validate."""
    config = config or ImuCalibrationConfig()
    rig = CalibrationRig.from_station(station)
    clock = rig.clock
    t0_sim, t0_wall = clock.now_ns(), time.monotonic()
    recorded = run_sequence(rig, config.sequence, progress, config.raw_sink)
    # the test's time ends with its last window (the fit's wall time is no test time)
    simulated_s = (clock.now_ns() - t0_sim) * 1e-9
    windows = [r.window for r in recorded if not r.holdout]
    holdout = [r.window for r in recorded if r.holdout]
    fit, validation = calibrate_windows(windows, holdout, config)
    progress(1.0, "IMU calibration fitted")
    return ImuCalibrationResult(
        calibration=fit.calibration, fit=fit, windows=windows, holdout=holdout, validation=validation,
        simulated_s=simulated_s, wall_s=time.monotonic() - t0_wall, limits=config.limits)
