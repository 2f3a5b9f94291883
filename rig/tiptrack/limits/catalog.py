"""The measurements each phase judges against a limit: what a limits file must declare, in the unit the phase's
code computes it in.

A name may hold placeholders in braces, each standing for one part of the measurement's name that the phase
fills in (``{axis}``: x, y, z; ``{pair}``: an off-diagonal pair such as xy; ``{run}``: a trial run such as
``planar 20 fps``; ``{angle}``, ``{target}``: a set point). One declaration then covers all of them, with one limit.

``bounds`` says which limits the phase's code reads itself (beyond judging): ``high`` or ``low`` must then be a
number, ``both`` both; ``either`` (the default) needs at least one of them; ``none`` allows a measurement that the
product judges only where a line sets a limit (``static.rms``).

A limits file is checked against this catalog when it is loaded (tiptrack.limits.file): a measurement missing or
unknown, or in another unit, is refused. rig/tests/test_limits.py runs every phase's measurement code and checks
that each measurement it gives a limit is declared here, and that each declaration here is produced.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Bounds = Literal["either", "low", "high", "both", "none"]


@dataclass(frozen=True)
class Declared:
    name: str  # the measurement's name, with placeholders
    unit: str
    bounds: Bounds = "either"


CATALOG: dict[str, tuple[Declared, ...]] = {
    "self_check": (),
    "table_check": (
        Declared("table axis {axis} at {angle} deg: position error", "deg"),
        Declared("IMU z rate at constant azimuth rate: error", "deg/s"),
        Declared("IMU samples missing", ""),
    ),
    "chamber_steps": (
        Declared("chamber at {target} degC: PV error", "degC"),
        Declared("steps missing", ""),
    ),
    "imu_noise": (
        Declared("imu_noise.gyro.white_noise_density.{axis}", "deg/sqrt(h)"),
        Declared("imu_noise.accel.white_noise_density.{axis}", "mg/sqrt(Hz)"),
        Declared("imu_noise.samples_missing", ""),
    ),
    "imu_calibration": (
        Declared("imu_cal.accel.scale_factor.{axis}", "ppm"),
        Declared("imu_cal.accel.bias.{axis}", "mg"),
        Declared("imu_cal.accel.misalignment.{pair}", "deg"),
        Declared("imu_cal.accel.rls_vs_batch", "sigma"),
        Declared("imu_cal.gyro.scale_factor.{axis}", "ppm"),
        Declared("imu_cal.gyro.bias.{axis}", "deg/s"),
        Declared("imu_cal.gyro.misalignment.{pair}", "deg"),
        Declared("imu_cal.gyro.rls_vs_batch", "sigma"),
        Declared("imu_cal.holdout.accel_rms", "mg"),
        Declared("imu_cal.holdout.gyro_rms", "deg/s"),
    ),
    "thermal_soak": (
        Declared("thermal_soak.temperature_span", "degC"),
        Declared("thermal_soak.gyro.bias_residual_rms", "deg/s"),
        Declared("thermal_soak.accel.bias_residual_rms", "mg"),
    ),
    "thermal_ramp": (
        Declared("thermal_ramp.temperature_span", "degC"),
        Declared("thermal_ramp.gyro.bias_residual_rms", "deg/s"),
        Declared("thermal_ramp.accel.bias_residual_rms", "mg"),
    ),
    "thermal_cycle": (
        Declared("thermal_cycle.temperature_span", "degC"),
        Declared("thermal_cycle.gyro.bias_residual_rms", "deg/s"),
        Declared("thermal_cycle.accel.bias_residual_rms", "mg"),
        Declared("thermal_cycle.gyro.bias_uncertainty_fraction", ""),
        Declared("thermal_cycle.accel.bias_uncertainty_fraction", ""),
        Declared("thermal_cycle.gyro.scale_uncertainty_fraction", ""),
        Declared("thermal_cycle.accel.scale_uncertainty_fraction", ""),
        Declared("thermal_cycle.gyro.misalignment_sigma_max.{pair}", "deg"),
        Declared("thermal_cycle.accel.misalignment_sigma_max.{pair}", "deg"),
    ),
    "tip_calibration": (
        Declared("tip.imu.sigma_{axis}", "mm"),
        Declared("tip.vision.sphere_residual_rms", "mm"),
        Declared("tip.vision.sphere_centre_vs_tip_marker", "mm"),
        Declared("tip.vision.pivot_vs_surveyed_divot_in_sigma", "sigma"),
        Declared("tip.imu_vs_vision.axial_length", "mm"),
        Declared("tip.imu_vs_vision.axial_length_in_sigma", "sigma"),
    ),
    "registration": (
        Declared("registration.tip_residual_rms", "mm"),
        Declared("registration.centre_tip_sigma", "mm"),
        Declared("registration.poses", ""),
        Declared("registration.rejected_fraction", ""),
    ),
    "accuracy_trial": (
        # the high limits are also the tracker's integrity bounds in the trial (its alarm)
        Declared("trial.{run}.tip_rms", "mm", "high"),
        Declared("trial.{run}.attitude_rms", "deg", "high"),
        Declared("trial.{run}.static_gravity_error", "mg"),
        # widened by the trial to 3 sigma of the pooled estimate where a short trial cannot resolve the limit
        Declared("trial.gyro_scale_{axis}_vs_reference", "%", "both"),
        Declared("trial.lever_arm_{axis}_vs_reference", "mm", "both"),
    ),
    "static_accuracy": (
        Declared("static.rms", "mm", "none"),
    ),
}
