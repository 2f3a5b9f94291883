"""Thermal tests (thesis §2.1.3): soak and ramp, each yielding a temperature model of bias and scale factor.

    soak = run_soak(station, SoakConfig(calibration=cal), progress, resume_from=None)
    ramp = run_ramp(station, RampConfig(calibration=cal), progress)
    compare_soak_ramp(soak, ramp)   # measurements: simulated time of each, residuals after compensation

**Soak.** For each chamber step (-20..60 degC): set the point, wait for the chamber air
(``Chamber.wait_stable``), then dwell until the IMU's own temperature is stable (its rate below
``imu_stable_c_per_min`` over ``imu_stable_polls`` polls), then run the step sequence. The stream is off while
dwelling. A step's result is complete or absent: ``resume_from`` takes the completed steps (``StepResult`` or
their ``to_dict()``) and runs only the rest.

**Ramp.** Cool to the low end (not recorded), then heat to the high end and cool back at ``rate_c_per_min``
through the chamber's profile engine, running the slice sequence back to back throughout; each slice gives
one estimate at its mean temperature and temperature rate (so the up and down legs give the dT/dt term).

**Step/slice sequence.** The IMU in the skew mounting ``S`` (every axis 0.816 in the plane the table
excites): statics and azimuth spins. The misalignment, asymmetry, quadratic terms and g-sensitivity are taken
from the ambient calibration (``calibration``; the emulator has no temperature dependence of those), so each
step estimates only the scale factor (diagonal) and the bias of each axis.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tiptrack.procedures.imu_calibration import DPS, MG, measurement
from tiptrack.procedures.imu_calibration_estimation import TriadOptions, Window, accel_windows, fit_triad
from tiptrack.procedures.imu_calibration_model import ImuCalibration
from tiptrack.procedures.imu_calibration_sequence import (
    MOUNT_S,
    CalibrationRig,
    Progress,
    RawSink,
    SequenceConfig,
    _no_progress,
    _no_sink,
    ensure_mounting,
    run_sequence,
    steady_windows,
)
from tiptrack.devices.interfaces import Chamber
from tiptrack.limits import PhaseLimits, default_phase_limits
from tiptrack.station.protocol import Station
from tiptrack.procedures.thermal_model import ThermalModel, ThermalModelConfig, ThermalModelError, fit_thermal


def step_sequence() -> SequenceConfig:
    return SequenceConfig(mounts=(MOUNT_S,), static_tilts_deg=(-90.0, 15.0, -60.0, 45.0, -30.0, 75.0, 0.0, -75.0,
                                                                 30.0, -45.0, 60.0, -15.0),
                          static_repeats=1, holdout_tilts_deg=(), static_dwell_s=6.0, spin_rates_dps=(270.0,),
                          holdout_rates_dps=(), spin_segment_s=6.0, spin_cycles=1)


def slice_sequence() -> SequenceConfig:
    # a window judged not steady is skipped, not fatal: the cycle has dozens of slices of like windows
    return SequenceConfig(mounts=(MOUNT_S,), static_tilts_deg=(-90.0, 0.0, 90.0, -45.0, 45.0), static_repeats=1,
                          holdout_tilts_deg=(), static_dwell_s=5.0, spin_rates_dps=(270.0,), holdout_rates_dps=(),
                          spin_segment_s=5.0, spin_cycles=1, unsteady_windows="skip")


# Soak and ramp are judged by their phase's limits (``limits``: the limits file's, tiptrack.limits): the temperature
# span covered, and the compensated bias' residual RMS over the steps, twice the unit class' bias instability B
# (3DM-GX1: 0.030 deg/s, 0.30 mg; rig/tiptrack/data/imu_specs/3dm-gx1.yaml). After compensation only the in-run
# wander should be left, and its scatter between steps hours apart is about B.
@dataclass(frozen=True)
class SoakConfig:
    calibration: ImuCalibration | None = None  # the ambient calibration (misalignment etc.); None = nominal
    # -20..60 degC in 10 degC steps and the two 5 degC in from the ends (where a quadratic's error is largest),
    # visited out of order: the bias wanders in time (the 3DM-GX1's rate random walk alone reaches ~0.05 deg/s
    # over a soak), and a monotonic order would turn that wander into a smooth function of temperature that
    # the polynomial absorbs; interleaved, its trend is separable (the model's drift term) and the rest is
    # scatter that the fit averages. Nine steps left the gyro at 11 % of its spread on one unit (seed 21).
    temperatures_c: tuple[float, ...] = (20.0, -20.0, 60.0, 0.0, 40.0, -10.0, 50.0, 10.0, 30.0, -15.0, 55.0)
    chamber_tolerance_c: float = 0.5
    chamber_hold_s: float = 60.0
    chamber_timeout_s: float = 4 * 3600.0
    # "stable": the sensor temperature moves by less than this rate over the polls (the model is keyed on the
    # measured sensor temperature, so the residual drift of the step, a few tenths of a degC, is measured)
    imu_stable_c_per_min: float = 0.05
    imu_poll_s: float = 60.0
    imu_stable_polls: int = 3
    imu_timeout_s: float = 3 * 3600.0
    sequence: SequenceConfig = field(default_factory=step_sequence)
    # after the last step the chamber goes to room temperature and the unit is left there until its temperature
    # is stable (no condensation on a cold unit, and the next phase starts warm); None: left where it is
    return_c: float | None = 23.0
    # the bias' drift in time fitted alongside (the interleaved order makes it separable from temperature)
    model: ThermalModelConfig = field(default_factory=lambda: ThermalModelConfig(drift_order=1))
    accel_bias_walk_mg_per_sqrt_s: float = 0.025
    gyro_bias_walk_dps_per_sqrt_s: float = 0.0012
    accel_from_spins: bool = True  # as CycleConfig.accel_from_spins (False: the statics only)
    raw_sink: RawSink = _no_sink
    limits: PhaseLimits = field(default_factory=lambda: default_phase_limits("thermal_soak"))


@dataclass(frozen=True)
class RampConfig:
    calibration: ImuCalibration | None = None
    low_c: float = -20.0
    high_c: float = 60.0
    rate_c_per_min: float = 1.0
    chamber_tolerance_c: float = 0.5
    chamber_hold_s: float = 60.0
    chamber_timeout_s: float = 4 * 3600.0
    start_soak_s: float = 1800.0  # at the low end before the cycle, so that the IMU starts near the air
    return_c: float | None = 23.0  # as SoakConfig.return_c
    imu_stable_c_per_min: float = 0.05
    imu_poll_s: float = 60.0
    imu_stable_polls: int = 3
    imu_timeout_s: float = 3 * 3600.0
    sequence: SequenceConfig = field(default_factory=slice_sequence)
    model: ThermalModelConfig = field(default_factory=ThermalModelConfig)
    accel_bias_walk_mg_per_sqrt_s: float = 0.025
    gyro_bias_walk_dps_per_sqrt_s: float = 0.0012
    accel_from_spins: bool = True  # as CycleConfig.accel_from_spins (False: the statics only)
    raw_sink: RawSink = _no_sink
    limits: PhaseLimits = field(default_factory=lambda: default_phase_limits("thermal_ramp"))


@dataclass
class StepResult:
    """One soak step or ramp slice: mean sensor temperature and its rate, and the estimates (SI; scale =
    diag(M) - 1)."""

    name: str
    temperature_c: float
    temperature_rate_c_s: float
    gyro_bias: np.ndarray
    accel_bias: np.ndarray
    gyro_scale: np.ndarray
    accel_scale: np.ndarray
    start_s: float
    end_s: float
    skipped_windows: int = 0  # windows the static detector judged not steady, left out (SequenceConfig "skip")

    def to_dict(self) -> dict[str, Any]:
        return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.__dict__.items()}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> StepResult:
        return StepResult(**{k: (np.asarray(v, dtype=float) if isinstance(v, list) else v) for k, v in d.items()})


def step_arrays(steps: list[StepResult]) -> dict[str, np.ndarray]:
    return {
        "temperature_c": np.array([x.temperature_c for x in steps]),
        "temperature_rate_c_s": np.array([x.temperature_rate_c_s for x in steps]),
        "gyro_bias": np.array([x.gyro_bias for x in steps]).reshape(-1, 3),
        "accel_bias": np.array([x.accel_bias for x in steps]).reshape(-1, 3),
        "gyro_scale": np.array([x.gyro_scale for x in steps]).reshape(-1, 3),
        "accel_scale": np.array([x.accel_scale for x in steps]).reshape(-1, 3),
    }


@dataclass
class ThermalResult:
    kind: str  # 'soak' | 'ramp'
    steps: list[StepResult]
    model: ThermalModel
    calibration: ImuCalibration  # the input calibration with the temperature model applied
    simulated_s: float
    wall_s: float

    def arrays(self) -> dict[str, np.ndarray]:
        return step_arrays(self.steps)

    def residuals(self) -> dict[str, np.ndarray]:
        """Measured minus model at each step (bias: SI; scale: ppm) and the uncompensated measured values."""
        a = self.arrays()
        t, r = a["temperature_c"], a["temperature_rate_c_s"]
        return {
            "gyro_bias": a["gyro_bias"] - self.model.gyro.bias_at(t, r),
            "accel_bias": a["accel_bias"] - self.model.accel.bias_at(t, r),
            "gyro_scale_ppm": (a["gyro_scale"] - self.model.gyro.scale_at(t)) * 1e6,
            "accel_scale_ppm": (a["accel_scale"] - self.model.accel.scale_at(t)) * 1e6,
        }

    def plot_data(self) -> dict[str, np.ndarray]:
        """Bias and scale against temperature (measured, model on a grid) and the residuals, in mg, deg/s, ppm."""
        a = self.arrays()
        grid = np.linspace(a["temperature_c"].min(), a["temperature_c"].max(), 81)
        res = self.residuals()
        return {
            "temperature_c": a["temperature_c"],
            "gyro_bias_dps": a["gyro_bias"] / DPS,
            "accel_bias_mg": a["accel_bias"] / MG,
            "gyro_scale_ppm": a["gyro_scale"] * 1e6,
            "accel_scale_ppm": a["accel_scale"] * 1e6,
            "grid_c": grid,
            "model_gyro_bias_dps": self.model.gyro.bias_at(grid) / DPS,
            "model_accel_bias_mg": self.model.accel.bias_at(grid) / MG,
            "model_gyro_scale_ppm": self.model.gyro.scale_at(grid) * 1e6,
            "model_accel_scale_ppm": self.model.accel.scale_at(grid) * 1e6,
            "residual_gyro_bias_dps": res["gyro_bias"] / DPS,
            "residual_accel_bias_mg": res["accel_bias"] / MG,
        }

    def residual_summary(self) -> dict[str, float]:
        """Per triad: spread (peak to peak) of the measured bias over the steps, before and after compensation."""
        a, res = self.arrays(), self.residuals()
        out = {}
        for triad, unit in (("gyro", DPS), ("accel", MG)):
            out[f"{triad}_bias_spread"] = float(np.ptp(a[f"{triad}_bias"], axis=0).max() / unit)
            out[f"{triad}_bias_residual_spread"] = float(np.ptp(res[f"{triad}_bias"], axis=0).max() / unit)
            out[f"{triad}_scale_residual_rms_ppm"] = float(np.sqrt(np.mean(res[f"{triad}_scale_ppm"] ** 2)))
            out[f"{triad}_bias_residual_rms"] = float(np.sqrt(np.mean(res[f"{triad}_bias"] ** 2)) / unit)
        return out

    def to_record(self) -> list[dict[str, Any]]:
        p = f"thermal_{self.kind}"
        lim = self.limits or default_phase_limits(p)
        out = [measurement(f"{p}.steps", len(self.steps), ""),
               measurement(f"{p}.windows_skipped", sum(s.skipped_windows for s in self.steps), ""),
               lim.measure(f"{p}.temperature_span", float(np.ptp([s.temperature_c for s in self.steps])), "degC")]
        summary = self.residual_summary()
        for triad, unit in (("gyro", "deg/s"), ("accel", "mg")):
            spread = summary[f"{triad}_bias_spread"]
            resid = summary[f"{triad}_bias_residual_spread"]
            out.append(measurement(f"{p}.{triad}.bias_spread_uncompensated", spread, unit))
            out.append(measurement(f"{p}.{triad}.bias_residual_spread", resid, unit))
            # The measured residual holds the unit's in-run wander between steps (hours apart), which no
            # temperature model removes: the limit is on its RMS, against the unit class' bias instability. The
            # fraction of the spread is recorded; against the emulator's truth it is the acceptance figure.
            out.append(measurement(f"{p}.{triad}.bias_residual_fraction", resid / spread if spread > 0 else math.nan,
                                   ""))
            out.append(lim.measure(f"{p}.{triad}.bias_residual_rms", summary[f"{triad}_bias_residual_rms"], unit))
            out.append(measurement(f"{p}.{triad}.scale_residual_rms", summary[f"{triad}_scale_residual_rms_ppm"],
                                   "ppm"))
            model = getattr(self.model, triad)
            for i, axis in enumerate("xyz"):
                out.append(measurement(f"{p}.{triad}.bias_order.{axis}", model.bias[i].order, ""))
                out.append(measurement(f"{p}.{triad}.scale_order.{axis}", model.scale[i].order, ""))
                bias_unit = DPS if triad == "gyro" else MG
                if len(model.bias[i].coefficients) > 1:
                    out.append(measurement(f"{p}.{triad}.bias_tc1.{axis}", model.bias[i].coefficients[1] / bias_unit,
                                           f"{unit}/degC"))
                if len(model.scale[i].coefficients) > 1:
                    out.append(measurement(f"{p}.{triad}.scale_tc1.{axis}", model.scale[i].coefficients[1] * 1e6,
                                           "ppm/degC"))
                out.append(measurement(f"{p}.{triad}.bias_hysteresis.{axis}", model.bias[i].hysteresis / bias_unit,
                                       f"{unit}/(degC/s)"))
        out.append(measurement(f"{p}.simulated_time", self.simulated_s, "s"))
        out.append(measurement(f"{p}.wall_time", self.wall_s, "s"))
        return out

    limits: PhaseLimits | None = None  # its phase's (thermal_soak, thermal_ramp); None: the shipped file's


# --------------------------------------------------------------------------------------------- per step
def _adjusted(windows: list[Window], base: ImuCalibration) -> list[Window]:
    """Windows with the base calibration's fixed terms removed: a |u| + n u^2 (both triads) and G f (gyro)."""
    out = []
    for w in windows:
        def fixed_terms(cal: Any, x: np.ndarray) -> np.ndarray:
            m = cal.matrix
            u = (m @ x) / np.diag(m)
            return cal.asymmetry * np.abs(u) + cal.nonlinearity * u * u

        gyro = w.gyro - fixed_terms(base.gyro, w.rate) - base.g_sensitivity @ w.force
        accel = w.accel - fixed_terms(base.accel, w.force)
        out.append(replace(w, gyro=gyro, accel=accel))
    return out


def fit_step(name: str, windows: list[Window], base: ImuCalibration, accel_walk: float, gyro_walk: float,
             start_s: float, end_s: float, accel_from_spins: bool = True) -> StepResult:
    """One step's (or slice's) bias and scale per triad, the misalignment fixed at ``base``'s; the accelerometer's
    from the statics alone unless ``accel_from_spins`` (off the axis, the spins carry the centripetal force of the
    lever arm: valid with the windows' ``lever_arm_free``)."""
    adjusted = _adjusted(windows, base)
    accel, _, _ = fit_triad(accel_windows(adjusted, accel_from_spins), "accel",
                            TriadOptions(asymmetry=False, nonlinearity=False, fixed_matrix=base.accel.matrix),
                            passes=1, bias_walk=accel_walk)
    gyro, _, _ = fit_triad(adjusted, "gyro", TriadOptions(asymmetry=False, nonlinearity=False,
                                                          fixed_matrix=base.gyro.matrix), passes=1,
                           bias_walk=gyro_walk)
    temps = np.array([w.temperature_c for w in windows])
    times = np.array([w.t_start_ns * 1e-9 for w in windows])
    rate = float(np.polyfit(times, temps, 1)[0]) if len(windows) > 2 and np.ptp(times) > 0 else 0.0
    return StepResult(name=name, temperature_c=float(np.mean(temps)), temperature_rate_c_s=rate,
                      gyro_bias=gyro.bias, accel_bias=accel.bias, gyro_scale=gyro.scale_factor,
                      accel_scale=accel.scale_factor, start_s=start_s, end_s=end_s)


def _rig(station: Station, config: SoakConfig | RampConfig) -> tuple[CalibrationRig, Chamber]:
    """The sequence's rig and the chamber from the station, the IMU turned to the thermal plan's mounting before
    the chamber moves (at room temperature: nobody opens a chamber at -20 degC to turn a fixture)."""
    if station.chamber is None:
        raise ValueError(f"the thermal tests need the station's chamber; {station.name!r} has none")
    rig = CalibrationRig.from_station(station)
    ensure_mounting(rig, config.sequence, config.sequence.mounts[0])
    return rig, station.chamber


def _walks(config: SoakConfig | RampConfig) -> tuple[float, float]:
    return (config.accel_bias_walk_mg_per_sqrt_s * MG) ** 2, (config.gyro_bias_walk_dps_per_sqrt_s * DPS) ** 2


def _run_step(rig: CalibrationRig, config: SoakConfig | RampConfig, name: str, base: ImuCalibration,
              raw_sink: RawSink) -> StepResult:
    start = rig.clock.now_ns() * 1e-9
    recorded = run_sequence(rig, config.sequence, raw_sink=raw_sink, name=name)
    accel_walk, gyro_walk = _walks(config)
    step = fit_step(name, steady_windows(recorded), base, accel_walk, gyro_walk, start, rig.clock.now_ns() * 1e-9,
                    accel_from_spins=config.accel_from_spins)
    return replace(step, skipped_windows=sum(1 for r in recorded if r.unsteady))


def wait_imu_stable(rig: CalibrationRig, rate_c_per_min: float, poll_s: float, polls: int, timeout_s: float
                    ) -> float:
    """Poll the IMU temperature until ``polls`` successive readings change by less than ``rate_c_per_min``."""
    clock = rig.clock
    end = clock.now_ns() + int(timeout_s * 1e9)
    readings: list[tuple[int, float]] = []
    while True:
        readings.append((clock.now_ns(), float(rig.temperature())))  # type: ignore[misc]
        recent = readings[-(polls + 1):]
        if len(recent) == polls + 1:
            t0, (t1, v1) = recent[0][0], recent[-1]
            span = max(recent, key=lambda r: r[1])[1] - min(recent, key=lambda r: r[1])[1]
            minutes = (t1 - t0) * 1e-9 / 60.0
            if minutes > 0 and span / minutes < rate_c_per_min:
                return v1
        if clock.now_ns() > end:
            raise TimeoutError(f"IMU temperature not stable after {timeout_s:g} s (last {readings[-1][1]:.2f} degC)")
        clock.sleep(poll_s)


def settle_at(rig: CalibrationRig, chamber: Chamber, config: SoakConfig | RampConfig, target_c: float,
              air_stable: Callable[[], None] = lambda: None) -> None:
    """The chamber to ``target_c``; wait for its air (then ``air_stable()``), then for the unit's own
    temperature (``wait_imu_stable``)."""
    chamber.set_setpoint_c(target_c)
    chamber.wait_stable(target_c, config.chamber_tolerance_c, config.chamber_hold_s, config.chamber_timeout_s)
    air_stable()
    wait_imu_stable(rig, config.imu_stable_c_per_min, config.imu_poll_s, config.imu_stable_polls,
                    config.imu_timeout_s)


def return_to_room(rig: CalibrationRig, chamber: Chamber, config: SoakConfig | RampConfig, progress: Progress,
                   fraction: float) -> None:
    """The chamber to ``config.return_c`` and the unit left there until its own temperature is stable."""
    if config.return_c is None:
        return
    progress(fraction, f"back to {config.return_c:g} degC before the unit is handled")
    settle_at(rig, chamber, config, config.return_c)


def _base(config: SoakConfig | RampConfig) -> ImuCalibration:
    return config.calibration if config.calibration is not None else ImuCalibration()


def run_soak(station: Station, config: SoakConfig | None = None, progress: Progress = _no_progress,
             resume_from: list[StepResult] | list[dict[str, Any]] | ThermalResult | None = None,
             raw_sink: RawSink | None = None) -> ThermalResult:
    config = config or SoakConfig()
    sink = raw_sink or config.raw_sink
    rig, chamber = _rig(station, config)
    base = _base(config)
    done: list[StepResult] = []
    if isinstance(resume_from, ThermalResult):
        done = list(resume_from.steps)
    elif resume_from:
        done = [s if isinstance(s, StepResult) else StepResult.from_dict(s) for s in resume_from]
    completed = {s.name for s in done}
    t0_sim, t0_wall = rig.clock.now_ns(), time.monotonic()
    for k, target in enumerate(config.temperatures_c):
        name = f"soak {target:+g}C"
        if name in completed:
            continue
        progress(k / len(config.temperatures_c), f"{name}: chamber to {target:g} degC")
        settle_at(rig, chamber, config, target,
                  lambda k=k, name=name: progress((k + 0.3) / len(config.temperatures_c),
                                                  f"{name}: waiting for the IMU temperature"))
        progress((k + 0.6) / len(config.temperatures_c), f"{name}: calibration sequence")
        step = _run_step(rig, config, name, base, sink)
        sink(f"{name}/result", {k2: np.atleast_1d(np.asarray(v, dtype=float))
                                for k2, v in step.to_dict().items() if k2 != "name"})
        done.append(step)
    return_to_room(rig, chamber, config, progress, 0.99)
    steps = sorted(done, key=lambda s: s.start_s)
    try:
        model = _model(steps, config.model)
    except ThermalModelError as error:
        error.steps = steps  # type: ignore[attr-defined] - the completed steps, for resume_from
        raise
    progress(1.0, "soak model fitted")
    return ThermalResult(kind="soak", steps=steps, model=model, calibration=model.applied_to(base),
                         simulated_s=(rig.clock.now_ns() - t0_sim) * 1e-9, wall_s=time.monotonic() - t0_wall,
                         limits=config.limits)


def _model(steps: list[StepResult], config: ThermalModelConfig) -> ThermalModel:
    a = step_arrays(steps)
    times = np.array([0.5 * (s.start_s + s.end_s) for s in steps])
    return fit_thermal(a["temperature_c"], a["temperature_rate_c_s"], a["gyro_bias"], a["accel_bias"],
                       a["gyro_scale"], a["accel_scale"], config, time_s=times)


def run_ramp(station: Station, config: RampConfig | None = None, progress: Progress = _no_progress,
             raw_sink: RawSink | None = None) -> ThermalResult:
    config = config or RampConfig()
    sink = raw_sink or config.raw_sink
    rig, chamber = _rig(station, config)
    base = _base(config)
    steps: list[StepResult] = []
    t0_sim, t0_wall = rig.clock.now_ns(), time.monotonic()
    span = config.high_c - config.low_c
    leg_s = span / config.rate_c_per_min * 60.0
    progress(0.0, f"ramp: chamber to the start {config.low_c:g} degC")
    chamber.set_setpoint_c(config.low_c)
    chamber.wait_stable(config.low_c, config.chamber_tolerance_c, config.chamber_hold_s, config.chamber_timeout_s)
    rig.clock.sleep(config.start_soak_s)
    for leg, target in enumerate((config.high_c, config.low_c)):
        chamber.ramp_to(target, config.rate_c_per_min)
        leg_start = rig.clock.now_ns()
        # slices until the profile has ended and the IMU has followed the air to within a slice's change
        while (rig.clock.now_ns() - leg_start) * 1e-9 < leg_s + 600.0:
            name = f"ramp leg {leg} slice {len(steps)}"
            step = _run_step(rig, config, name, base, sink)
            steps.append(step)
            done = (rig.clock.now_ns() - leg_start) * 1e-9 / (leg_s + 600.0)
            progress(min(1.0, (leg + min(done, 1.0)) / 2.0), f"{name} at {step.temperature_c:.1f} degC")
    chamber.terminate_profile()
    return_to_room(rig, chamber, config, progress, 0.99)
    model = _model(steps, config.model)
    progress(1.0, "ramp model fitted")
    return ThermalResult(kind="ramp", steps=steps, model=model, calibration=model.applied_to(base),
                         simulated_s=(rig.clock.now_ns() - t0_sim) * 1e-9, wall_s=time.monotonic() - t0_wall,
                         limits=config.limits)


def compare_soak_ramp(soak: ThermalResult, ramp: ThermalResult) -> list[dict[str, Any]]:
    """Time each took and the residual over temperature after compensation, each by its own model and by the
    other's (the soak model on the ramp slices shows what the dT/dt term buys)."""
    out = [measurement("thermal.soak.simulated_time", soak.simulated_s, "s"),
           measurement("thermal.ramp.simulated_time", ramp.simulated_s, "s")]
    for name, result, model in (("soak_on_soak", soak, soak.model), ("ramp_on_ramp", ramp, ramp.model),
                                ("soak_on_ramp", ramp, soak.model), ("ramp_on_soak", soak, ramp.model)):
        a = result.arrays()
        t, r = a["temperature_c"], a["temperature_rate_c_s"]
        g = (a["gyro_bias"] - model.gyro.bias_at(t, r)) / DPS
        acc = (a["accel_bias"] - model.accel.bias_at(t, r)) / MG
        out.append(measurement(f"thermal.{name}.gyro_bias_residual_rms", float(np.sqrt(np.mean(g**2))), "deg/s"))
        out.append(measurement(f"thermal.{name}.accel_bias_residual_rms", float(np.sqrt(np.mean(acc**2))), "mg"))
    return out
