"""Glue between the procedures (rig/procedures) and the run: their configuration from the run's context, their
results as the run records them (measurements, calibration sections, report data), and the soak's per-step
checkpoint. Each adapter imports its procedure only when its phase runs."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tiptrack.run.phases import PhaseContext


def _ambient_calibration(context: PhaseContext) -> Any:
    from tiptrack.procedures.imu_calibration_model import ImuCalibration

    imu = context.calibration.get("imu")
    return ImuCalibration.from_dict(imu) if imu else None


# ---------------------------------------------------------------------------------------- IMU calibration
class ImuCalibrationOutputs:
    """The IMU calibration's result: its measurements, the ``imu`` section (``ImuCalibration.to_dict()``: the
    core's ImuParameters layout) and its fit and hold-out residuals. The result's own ``to_calibration`` /
    ``to_report`` win where it has them."""

    def __init__(self, result: Any) -> None:
        self.result = result

    def to_record(self) -> list[dict[str, Any]]:
        return self.result.to_record()

    def to_calibration(self) -> dict[str, Any]:
        own = getattr(self.result, "to_calibration", None)
        return own() if own is not None else {"imu": self.result.calibration.to_dict()}

    def to_report(self) -> dict[str, Any]:
        own = getattr(self.result, "to_report", None)
        if own is not None:
            return own()
        data = self.result.plot_data()
        names = {"fit_accel_residual_mg": "accel fit [mg]", "holdout_accel_residual_mg": "accel hold-out [mg]",
                 "fit_gyro_residual_dps": "gyro fit [deg/s]", "holdout_gyro_residual_dps": "gyro hold-out [deg/s]"}
        return {"calibration_residuals": {label: data[key] for key, label in names.items() if key in data}}


def run_imu_calibration(station: Any, config: Any, progress: Any) -> ImuCalibrationOutputs:
    from tiptrack.procedures.imu_calibration import run_imu_calibration as run

    return ImuCalibrationOutputs(run(station, config, progress))


def imu_calibration_config(context: PhaseContext) -> Any:
    from tiptrack.procedures.imu_calibration import ImuCalibrationConfig

    return ImuCalibrationConfig(raw_sink=context.raw_sink, limits=context.limits.phase("imu_calibration"))


# ------------------------------------------------------------------------------------------------ thermal
class ThermalOutputs:
    """A soak or ramp result: measurements, the ``thermal`` section (the fitted model, and the ambient
    calibration with it applied, in the core's layout) and bias/scale against temperature for the report."""

    def __init__(self, result: Any, kind: str, extra: list[dict[str, Any]] | None = None) -> None:
        self.result, self.kind, self.extra = result, kind, extra or []

    def to_record(self) -> list[dict[str, Any]]:
        return [*self.result.to_record(), *self.extra]

    def to_calibration(self) -> dict[str, Any]:
        own = getattr(self.result, "to_calibration", None)
        if own is not None:
            return own()
        return {"thermal": {self.kind: {"model": self.result.model,
                                        "imu_with_model": self.result.calibration.to_dict(),
                                        "simulated_s": self.result.simulated_s}}}

    def to_report(self) -> dict[str, Any]:
        own = getattr(self.result, "to_report", None)
        if own is not None:
            return own()
        a = self.result.arrays()
        grid = np.linspace(float(np.min(a["temperature_c"])), float(np.max(a["temperature_c"])), 81)
        model = self.result.model
        return {f"thermal_{self.kind}": {
            "temperature_c": a["temperature_c"], "gyro_bias": a["gyro_bias"], "accel_bias": a["accel_bias"],
            "gyro_scale": a["gyro_scale"], "accel_scale": a["accel_scale"], "model_temperature_c": grid,
            "model_gyro_bias": model.gyro.bias_at(grid), "model_accel_bias": model.accel.bias_at(grid),
            "model_gyro_scale": model.gyro.scale_at(grid), "model_accel_scale": model.accel.scale_at(grid)}}


def soak_config(context: PhaseContext) -> Any:
    from tiptrack.procedures.thermal import SoakConfig

    return SoakConfig(calibration=_ambient_calibration(context), limits=context.limits.phase("thermal_soak"))


@dataclass(frozen=True)
class RampJob:
    """The ramp's configuration, and the soak's result when this process ran it (for the soak/ramp comparison)."""

    config: Any
    soak: Any = None


def ramp_config(context: PhaseContext) -> RampJob:
    from tiptrack.procedures.thermal import RampConfig

    soak = context.results.get("thermal_soak")
    return RampJob(RampConfig(calibration=_ambient_calibration(context), limits=context.limits.phase("thermal_ramp")),
                   soak.result if isinstance(soak, ThermalOutputs) else None)


class _StepCheckpointSink:
    """The soak's raw sink: everything goes to the run's sink; a completed step's result (the soak sinks it as
    ``<step>/result``) is also added to the phase checkpoint, which ``--resume`` hands back as ``resume_from``."""

    def __init__(self, sink: Any, steps: list[dict[str, Any]]) -> None:
        self.sink, self.steps = sink, steps

    def __call__(self, name: str, arrays: dict[str, Any]) -> None:
        self.sink(name, arrays)
        if name.endswith("/result"):
            step: dict[str, Any] = {"name": name[: -len("/result")]}
            for key, value in arrays.items():
                v = np.asarray(value, dtype=float)
                step[key] = float(v.reshape(-1)[0]) if v.size == 1 else v.tolist()
            self.steps.append(step)
            self.sink.checkpoint({"steps": self.steps})


def run_soak(station: Any, config: Any, progress: Any, resume_from: dict[str, Any] | None = None,
             raw_sink: Any = None) -> ThermalOutputs:
    from tiptrack.procedures.thermal import run_soak as run

    steps = list((resume_from or {}).get("steps", []))
    result = run(station, config, progress, resume_from=[dict(s) for s in steps] or None,
                 raw_sink=_StepCheckpointSink(raw_sink, steps))
    return ThermalOutputs(result, "soak")


def run_ramp(station: Any, job: RampJob, progress: Any, raw_sink: Any = None) -> ThermalOutputs:
    from tiptrack.procedures.thermal import compare_soak_ramp, run_ramp as run

    result = run(station, job.config, progress, raw_sink=raw_sink)
    extra = compare_soak_ramp(job.soak, result) if job.soak is not None else []
    return ThermalOutputs(result, "ramp", extra)


# ------------------------------------------------------------------------------------------ thermal cycle
def thermal_cycle_config(context: PhaseContext) -> Any:
    from tiptrack.procedures.thermal_cycle import CycleConfig

    return CycleConfig(calibration=_ambient_calibration(context), limits=context.limits.phase("thermal_cycle"))


def run_thermal_cycle(station: Any, config: Any, progress: Any, raw_sink: Any = None) -> ThermalOutputs:
    """The production thermal calibration (procedures/thermal_cycle.py): ``(station, config, progress) -> result``;
    the result's own record, ``thermal.cycle`` calibration section and report data."""
    from tiptrack.procedures.thermal_cycle import run_thermal_cycle as run

    return ThermalOutputs(run(station, config, progress, raw_sink=raw_sink), "cycle")
