"""The production thermal calibration: one heat-and-cool cycle with a rotate-and-static slice sequence
throughout (after Niu et al. 2013), fitting bias, scale factor and misalignment over temperature, that stops
when the data say it has enough.

    result = run_thermal_cycle(station, CycleConfig(calibration=cal), progress)   # -> CycleResult
    result.stop.reason        # why it stopped ("targets met", or "cycles exhausted: targets missed")
    result.to_record()        # measurements judged by the limits file's thermal_cycle limits

The interface ``run_thermal_cycle(station, config, progress, raw_sink=None) -> CycleResult`` is stable: a batch
of units in one chamber calls it once per unit's stream.

**Profile.** From room temperature (the IMU turned to the skew mounting first, at room temperature): heat to
``high_c``, cool to ``low_c``, heat back to ``room_c``, each leg through the chamber's profile engine at
``heat_rate_c_per_min`` / ``cool_rate_c_per_min``. The air is driven ``overshoot_c`` past each end and the leg
ends when the IMU's own temperature is ``end_margin_c`` past the end, so the unit, which lags the air by several
minutes at these rates, covers the span without dwelling there. The heating legs (room..high, low..room) and the
cooling leg (high..low) cover the span in both directions, so the dT/dt term (hysteresis) is fitted from balanced data.

**Slices.** The slice sequence runs back to back throughout: statics at five tilts and azimuth spins at
+-270 deg/s at the tilts that put the rate on each axis, in the skew mounting (every axis 0.816 in the plane the
table excites). Each slice estimates per triad the bias, the scale factor (diagonal) and three misalignment terms
(xy, yz, zx: in one mounting the plane of inputs determines six terms of the triad's matrix; the other three,
the matrix along the tilt axis, stay the ambient calibration's, as do the asymmetry, the quadratic terms and
the g-sensitivity).

**Stop rule.** After each slice from the end of the cooling leg on, the thermal model is fitted to the slices so
far and the cycle stops once (a) the slices span ``low_c + span_margin_c .. high_c - span_margin_c`` with both
signs of dT/dt, and (b) every term's model uncertainty (the fit's covariance, its largest standard uncertainty
over the span) is at or below ``targets``. The cycle then only brings the unit back to room temperature. If the
return leg ends first, another heat-cool-return cycle runs, up to ``max_cycles``; the reason it stopped and
the uncertainties at that point are recorded (``CycleStop``). With ``stop_early=False`` (a batch) every cycle runs
and the targets are judged at the end.

**Off the table's axis** (a multi-slot fixture's slot) the spins carry the centripetal force of the lever arm:
the sequence's ``lever_arm_m`` puts the nominal one's into the spins' reference force and the accelerometer's fit
estimates its correction (the batch sets it per slot; SequenceConfig.lever_arm_m); ``accel_from_spins=False``
fits the accelerometer from the statics alone instead (the IMU calibration's switch).

**A window judged not steady** (the static detector) is skipped, not fatal (slice_sequence: ``unsteady_windows =
"skip"``): its raw stream is kept, the slice is fitted from the rest, and the count is recorded
(``thermal_cycle.windows_skipped``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from tiptrack.limits import PhaseLimits, default_phase_limits
from tiptrack.procedures.imu_calibration import DPS, MG, measurement
from tiptrack.procedures.imu_calibration_estimation import FREE_PAIRS, TriadOptions, Window, accel_windows, \
    centripetal_operator, \
    fit_triad
from tiptrack.procedures.imu_calibration_model import ImuCalibration
from tiptrack.procedures.imu_calibration_sequence import (
    CalibrationRig,
    Progress,
    RawSink,
    SequenceConfig,
    _no_progress,
    _no_sink,
    ensure_mounting,
    steady_windows,
    run_sequence,
)
from tiptrack.procedures.thermal import StepResult, ThermalResult, _adjusted, slice_sequence, step_arrays
from tiptrack.procedures.thermal_model import AxisModel, ThermalModel, ThermalModelConfig, ThermalModelError, \
    fit_axis, fit_thermal
from tiptrack.station.protocol import Station

PAIR_NAMES = tuple("xyz"[i] + "xyz"[j] for i, j in FREE_PAIRS)  # xy, yz, zx
TRIADS = ("gyro", "accel")


@dataclass(frozen=True)
class StopTargets:
    """When the data are enough. Bias and scale factor: the model's expanded uncertainty (k = 2, the largest over
    the span, root-sum-square over the axes) at most this fraction of the triad's uncompensated spread (half the
    limits file's 10 %); misalignment: each term's standard uncertainty, the largest over the span, at most this
    many degrees (half the ambient calibration's 0.01 deg for the gyros; the accelerometers' slices carry the
    unit's wander, ~0.2 mg of 1 g, and get the ambient limit itself)."""

    bias_fraction: float = 0.05
    scale_fraction: float = 0.05
    gyro_misalignment_deg: float = 0.005
    accel_misalignment_deg: float = 0.01

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            if not (value > 0 and math.isfinite(value)):
                raise ValueError(f"thermal cycle: targets.{name} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class CycleConfig:
    calibration: ImuCalibration | None = None  # the ambient calibration (all terms at room temperature)
    low_c: float = -20.0
    high_c: float = 60.0
    room_c: float = 23.0  # start and end: the unit is handled here
    # the chamber's profile rates: heating near the emulated chamber's 5 degC/min, cooling below its 3.5; the two
    # differ, which also separates the dT/dt term from the polynomial
    heat_rate_c_per_min: float = 4.5
    cool_rate_c_per_min: float = 3.0
    overshoot_c: float = 10.0  # the air's target beyond each end of the span
    end_margin_c: float = 2.0  # a heating or cooling leg ends with the IMU this far past its end
    span_margin_c: float = 2.0  # the slices' mean temperatures must reach this close to each end
    poll_s: float = 30.0  # the IMU temperature's poll while the unit returns without slices
    return_tolerance_c: float = 3.0  # the last leg ends with the IMU this close to room temperature
    max_cycles: int = 2
    leg_timeout_s: float = 3 * 3600.0
    targets: StopTargets = field(default_factory=StopTargets)
    min_slices: int = 12
    sequence: SequenceConfig = field(default_factory=slice_sequence)
    # bias and scale: at most quadratic (the unit class' thermal terms are linear and quadratic; on one cycle's
    # 30-40 slices the cross-validation let a cubic follow the wander: seed 3's gyro z came out at 21 % of its
    # spread against the truth as a cubic, 13 % as a quadratic)
    model: ThermalModelConfig = field(default_factory=lambda: ThermalModelConfig(max_order=2))
    # the misalignment's temperature model: a line (the slices' scatter, ~0.02 deg for the accelerometers, cannot
    # resolve a curvature, and a higher order's uncertainty at the span's ends is what the stop rule judges)
    misalignment_max_order: int = 1
    accel_bias_walk_mg_per_sqrt_s: float = 0.025
    gyro_bias_walk_dps_per_sqrt_s: float = 0.0012
    # the accelerometer from the spins too, or from the statics only (the IMU calibration's switch,
    # ImuCalibrationConfig.accel_from_spins); off the table's axis the spins are valid once the sequence knows the
    # unit's lever arm (SequenceConfig.lever_arm_m, which the batch sets per slot)
    accel_from_spins: bool = True
    # stop once the targets are met (True), or always run the max_cycles cycles and judge the targets at the end:
    # a batch, whose table follows the lead's cycle while each unit's replay judges its own data (a unit that
    # stopped sooner than the lead would leave its tape)
    stop_early: bool = True
    # the spins' lever-arm correction: each slice's own estimates pooled into one for the cycle and every slice
    # fitted again with it (True: a unit whose lever arm does not change over the span, the spins' bias
    # information kept), or each slice's own (False: a fixture whose slots move with its temperature)
    pool_lever_arm: bool = True
    raw_sink: RawSink = _no_sink
    limits: PhaseLimits = field(default_factory=lambda: default_phase_limits("thermal_cycle"))

    def __post_init__(self) -> None:
        if not self.low_c < self.room_c < self.high_c:
            raise ValueError(f"thermal cycle: room_c {self.room_c!r} must lie between low_c {self.low_c!r} and "
                             f"high_c {self.high_c!r}")
        for name in ("heat_rate_c_per_min", "cool_rate_c_per_min", "leg_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"thermal cycle: {name} must be positive, got {getattr(self, name)!r}")
        if self.max_cycles < 1:
            raise ValueError(f"thermal cycle: max_cycles must be at least 1, got {self.max_cycles!r}")


@dataclass
class SliceResult(StepResult):
    """A slice: a thermal step with the three free misalignment terms of each triad (rad, N_ij = M_ij / M_ii for
    xy, yz, zx) and its leg."""

    gyro_misalignment: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel_misalignment: np.ndarray = field(default_factory=lambda: np.zeros(3))
    leg: str = ""
    # the slice's own estimate of the spins' lever-arm correction (m, IMU axes) and its covariance, when its
    # accelerometer fitted one with all three components (lever_arm_columns); NaN otherwise
    lever_arm_m: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    lever_arm_cov: np.ndarray = field(default_factory=lambda: np.full((3, 3), np.nan))


def fit_slice(name: str, windows: list[Window], base: ImuCalibration, accel_walk: float, gyro_walk: float,
              start_s: float, end_s: float, leg: str = "", accel_from_spins: bool = True) -> SliceResult:
    """One slice's estimates: per triad bias, scale (diag(M) - 1) and the xy, yz, zx misalignment, the other
    terms fixed at ``base``'s; the accelerometer's from the statics alone unless ``accel_from_spins``."""
    adjusted = _adjusted(windows, base)
    out: dict[str, Any] = {}
    lever = (np.full(3, np.nan), np.full((3, 3), np.nan))
    for triad, walk in (("accel", accel_walk), ("gyro", gyro_walk)):
        fitted = accel_windows(adjusted, accel_from_spins) if triad == "accel" else adjusted
        cal, _, fit = fit_triad(fitted, triad, TriadOptions(asymmetry=False, nonlinearity=False,
                                                            fixed_matrix=getattr(base, triad).matrix,
                                                            free_misalignment=True), passes=1, bias_walk=walk)
        m = cal.matrix
        out[triad] = (cal.bias, cal.scale_factor, np.array([m[i, j] / m[i, i] for i, j in FREE_PAIRS]))
        index = [k for k, n in enumerate(fit.names) if n.startswith("r") and n[-1] in "xyz"]
        if triad == "accel" and len(index) == 3:
            lever = (fit.theta_batch[index].copy(), fit.covariance[np.ix_(index, index)].copy())
    temps = np.array([w.temperature_c for w in windows])
    times = np.array([w.t_start_ns * 1e-9 for w in windows])
    rate = float(np.polyfit(times, temps, 1)[0]) if len(windows) > 2 and np.ptp(times) > 0 else 0.0
    return SliceResult(name=name, temperature_c=float(np.mean(temps)), temperature_rate_c_s=rate,
                       gyro_bias=out["gyro"][0], accel_bias=out["accel"][0], gyro_scale=out["gyro"][1],
                       accel_scale=out["accel"][1], start_s=start_s, end_s=end_s,
                       gyro_misalignment=out["gyro"][2], accel_misalignment=out["accel"][2], leg=leg,
                       lever_arm_m=lever[0], lever_arm_cov=lever[1])


def pooled_lever_arm(slices: list[SliceResult]) -> np.ndarray | None:
    """The slices' lever-arm corrections pooled (inverse-covariance mean, m, IMU axes), or None when a slice has
    none (all three components are needed: one skew mounting, spun at three tilts, gives them)."""
    if not slices or not all(np.all(np.isfinite(s.lever_arm_m)) for s in slices):
        return None
    inverses = [np.linalg.inv(s.lever_arm_cov) for s in slices]
    return np.linalg.solve(sum(inverses), sum(w @ s.lever_arm_m for w, s in zip(inverses, slices)))


def with_lever_arm(windows: list[Window], correction_m: np.ndarray) -> list[Window]:
    """The windows with a known correction of their spins' lever arm in the reference force ([w x]^2 dr; IMU
    axes) and no free one: the spins' bias information back to the fit."""
    return [replace(w, force=w.force + centripetal_operator(w.rate) @ correction_m, lever_arm_free=False)
            if w.lever_arm_free and w.kind == "rate" else w for w in windows]


def refit_with_pooled_lever_arm(slices: list[SliceResult], windows: list[list[Window]], base: ImuCalibration,
                                accel_walk: float, gyro_walk: float, accel_from_spins: bool = True
                                ) -> list[SliceResult]:
    """Every slice fitted again with the correction pooled over all of them held (``pooled_lever_arm``): one
    correction for the cycle instead of one per slice, for a unit whose lever arm does not change with
    temperature. The slices unchanged when there is nothing to pool."""
    pooled = pooled_lever_arm(slices)
    if pooled is None:
        return slices
    out = []
    for piece, own in zip(slices, windows):
        again = fit_slice(piece.name, with_lever_arm(own, pooled), base, accel_walk, gyro_walk, piece.start_s,
                          piece.end_s, leg=piece.leg, accel_from_spins=accel_from_spins)
        again.skipped_windows = piece.skipped_windows
        again.lever_arm_m, again.lever_arm_cov = pooled.copy(), piece.lever_arm_cov
        out.append(again)
    return out


# ------------------------------------------------------------------------------------------------ the model
@dataclass
class CycleModel:
    """The cycle's temperature model: bias (with dT/dt) and scale factor per axis (``thermal``), and the three
    free misalignment terms of each triad (``misalignment[triad][k]`` for FREE_PAIRS[k], rad)."""

    thermal: ThermalModel
    misalignment: dict[str, list[AxisModel]]

    def sigmas(self, low_c: float, high_c: float) -> dict[str, np.ndarray]:
        """Largest standard uncertainty over the span of each term, per axis (pair), in deg/s, mg, ppm, deg."""
        grid = np.linspace(low_c, high_c, 41)
        out: dict[str, np.ndarray] = {}
        for triad in TRIADS:
            m = getattr(self.thermal, triad)
            unit = DPS if triad == "gyro" else MG
            out[f"{triad}_bias"] = np.array([b.sigma_at(grid).max() for b in m.bias]) / unit
            out[f"{triad}_scale"] = np.array([s.sigma_at(grid).max() for s in m.scale]) * 1e6
            out[f"{triad}_misalignment"] = np.degrees([a.sigma_at(grid).max() for a in self.misalignment[triad]])
        return out

    def misalignment_at(self, triad: str, temperature_c: np.ndarray) -> np.ndarray:
        """N x 3 (xy, yz, zx), rad."""
        return np.stack([a(temperature_c) for a in self.misalignment[triad]], axis=-1)

    def to_dict(self) -> dict[str, Any]:
        """The misalignment models as the calibration file keeps them (coefficients about the reference, rad)."""
        return {triad: {pair: {"coefficients": a.coefficients.tolist(), "order": a.order}
                        for pair, a in zip(PAIR_NAMES, self.misalignment[triad])} for triad in TRIADS}


def fit_cycle_model(slices: list[SliceResult], config: ThermalModelConfig, misalignment_max_order: int = 1
                    ) -> CycleModel:
    a = step_arrays(slices)
    thermal = fit_thermal(a["temperature_c"], a["temperature_rate_c_s"], a["gyro_bias"], a["accel_bias"],
                          a["gyro_scale"], a["accel_scale"], config)
    zero = np.zeros_like(a["temperature_c"])
    line = replace(config, max_order=misalignment_max_order)
    mis = {}
    for triad in TRIADS:
        values = np.array([getattr(s, f"{triad}_misalignment") for s in slices]).reshape(-1, 3)
        mis[triad] = [fit_axis(a["temperature_c"], zero, values[:, k], None, line, f"{triad} misalignment {pair}")
                      for k, pair in enumerate(PAIR_NAMES)]
    return CycleModel(thermal=thermal, misalignment=mis)


# ------------------------------------------------------------------------------------------------ stop rule
@dataclass
class CycleStop:
    """Why the cycle stopped: ``reason``, whether the span and the targets were met, and the uncertainties
    (``sigmas``: CycleModel.sigmas) and the terms over their target at that point."""

    reason: str
    span_covered: bool
    targets_met: bool
    sigmas: dict[str, np.ndarray]
    over_target: list[str]
    slices: int


def span_covered(temperature_c: np.ndarray, rate_c_s: np.ndarray, low_c: float, high_c: float,
                 margin_c: float) -> bool:
    """The slices reach both ends of the span (within ``margin_c``) and the data hold both signs of dT/dt."""
    t = np.asarray(temperature_c, dtype=float)
    r = np.asarray(rate_c_s, dtype=float)
    if t.size == 0:
        return False
    return bool(t.min() <= low_c + margin_c and t.max() >= high_c - margin_c and (r > 0).any() and (r < 0).any())


def uncertainty_fractions(model: CycleModel, low_c: float, high_c: float) -> dict[str, float]:
    """Per triad and term ("gyro_bias", "accel_scale", ...): the model's expanded uncertainty (k = 2, largest over
    the span, root-sum-square over the axes) over the triad's uncompensated spread (the model's vector spread)."""
    grid = np.linspace(low_c, high_c, 41)
    sigmas = model.sigmas(low_c, high_c)
    out = {}
    for triad in TRIADS:
        m = getattr(model.thermal, triad)
        for term, values in (("bias", m.bias_at(grid) / (DPS if triad == "gyro" else MG)),
                             ("scale", m.scale_at(grid) * 1e6)):
            spread = _vector_spread(values)
            k2 = 2.0 * float(np.sqrt(np.sum(sigmas[f"{triad}_{term}"] ** 2)))
            out[f"{triad}_{term}"] = k2 / spread if spread > 0 else math.inf
    return out


def over_targets(sigmas: dict[str, np.ndarray], fractions: dict[str, float], targets: StopTargets) -> list[str]:
    """The terms (``"gyro_bias"``, ``"accel_misalignment.yz"``, ...) whose uncertainty exceeds its target."""
    out = [key for key, value in fractions.items()
           if not value <= (targets.bias_fraction if key.endswith("bias") else targets.scale_fraction)]
    for triad in TRIADS:
        limit = getattr(targets, f"{triad}_misalignment_deg")
        out += [f"{triad}_misalignment.{n}" for n, v in zip(PAIR_NAMES, sigmas[f"{triad}_misalignment"])
                if not v <= limit]
    return out


def stop_check(slices: list[SliceResult], config: CycleConfig) -> CycleStop:
    """The stop rule on the slices so far (the module docstring): reason "targets met" when it may stop, else
    what is missing."""
    a = step_arrays(slices)
    covered = span_covered(a["temperature_c"], a["temperature_rate_c_s"], config.low_c, config.high_c,
                           config.span_margin_c)
    if not covered or len(slices) < config.min_slices:
        return CycleStop("span not covered" if not covered else "too few slices", covered, False, {}, [],
                         len(slices))
    try:
        model = fit_cycle_model(slices, config.model, config.misalignment_max_order)
    except ThermalModelError as error:
        return CycleStop(f"no model yet: {error}", covered, False, {}, [], len(slices))
    sigmas = model.sigmas(config.low_c, config.high_c)
    over = over_targets(sigmas, uncertainty_fractions(model, config.low_c, config.high_c), config.targets)
    return CycleStop("targets met" if not over else f"{len(over)} terms over target", covered, not over, sigmas,
                     over, len(slices))


# ------------------------------------------------------------------------------------------------ result
@dataclass
class CycleResult(ThermalResult):
    cycle_model: CycleModel | None = None
    stop: CycleStop | None = None
    legs: list[dict[str, Any]] = field(default_factory=list)

    def to_record(self) -> list[dict[str, Any]]:
        assert self.cycle_model is not None and self.stop is not None
        lim = self.limits or default_phase_limits("thermal_cycle")
        out = super().to_record()
        p = "thermal_cycle"
        out.append(measurement(f"{p}.stop_reason", self.stop.reason, ""))
        out.append(measurement(f"{p}.targets_met", bool(self.stop.targets_met), ""))
        out.append(measurement(f"{p}.cycles", sum(1 for leg in self.legs if leg["leg"].startswith("heat")), ""))
        a = self.arrays()
        low, high = float(a["temperature_c"].min()), float(a["temperature_c"].max())
        sigmas = self.cycle_model.sigmas(low, high)
        fractions = uncertainty_fractions(self.cycle_model, low, high)
        for triad in TRIADS:
            bias_unit = "deg/s" if triad == "gyro" else "mg"
            # the compensated residual's expected size (k = 2 of the model's own uncertainty) against the
            # uncompensated spread the model measures
            out.append(lim.measure(f"{p}.{triad}.bias_uncertainty_fraction", fractions[f"{triad}_bias"], ""))
            out.append(lim.measure(f"{p}.{triad}.scale_uncertainty_fraction", fractions[f"{triad}_scale"], ""))
            for i, axis in enumerate("xyz"):
                out.append(measurement(f"{p}.{triad}.bias_sigma_max.{axis}", sigmas[f"{triad}_bias"][i], bias_unit))
                out.append(measurement(f"{p}.{triad}.scale_sigma_max.{axis}", sigmas[f"{triad}_scale"][i], "ppm"))
            for k, pair in enumerate(PAIR_NAMES):
                model = self.cycle_model.misalignment[triad][k]
                out.append(lim.measure(f"{p}.{triad}.misalignment_sigma_max.{{pair}}",
                                       sigmas[f"{triad}_misalignment"][k], "deg", pair=pair))
                out.append(measurement(f"{p}.{triad}.misalignment_order.{pair}", model.order, ""))
                if len(model.coefficients) > 1:
                    out.append(measurement(f"{p}.{triad}.misalignment_tc1.{pair}",
                                           math.degrees(model.coefficients[1]), "deg/degC"))
        return out

    def to_calibration(self) -> dict[str, Any]:
        assert self.cycle_model is not None
        return {"thermal": {"cycle": {"model": self.model, "misalignment": self.cycle_model.to_dict(),
                                      "imu_with_model": self.calibration.to_dict(),
                                      "simulated_s": self.simulated_s,
                                      "stop_reason": self.stop.reason if self.stop else ""}}}


def _vector_spread(values: np.ndarray) -> float:
    diff = values[:, None, :] - values[None, :, :]
    return float(np.sqrt((diff**2).sum(axis=-1)).max())


def _applied(model: CycleModel, base: ImuCalibration) -> ImuCalibration:
    """The ambient calibration with the cycle's bias and scale model (ThermalModel.applied_to) and its xy, yz, zx
    misalignment at the reference temperature (the misalignment's temperature terms are in the calibration
    file's ``thermal.cycle.misalignment``; the core's parameters have no place for them)."""
    out = model.thermal.applied_to(base)
    for triad in TRIADS:
        m = getattr(out, triad).matrix
        for k, (i, j) in enumerate(FREE_PAIRS):
            m[i, j] = m[i, i] * float(model.misalignment[triad][k].coefficients[0])
        getattr(out, triad).matrix = m
    return out


# ------------------------------------------------------------------------------------------------ the cycle
def _check_leg_time(rig: CalibrationRig, chamber: Any, start_ns: int, config: CycleConfig, end_c: float, leg: str,
                    now_c: float) -> None:
    if (rig.clock.now_ns() - start_ns) * 1e-9 > config.leg_timeout_s:
        chamber.terminate_profile()
        raise TimeoutError(f"thermal cycle: the IMU did not reach {end_c:g} degC within {config.leg_timeout_s:g} s "
                           f"of the {leg} leg (at {now_c:.1f} degC)")


def run_thermal_cycle(station: Station, config: CycleConfig | None = None, progress: Progress = _no_progress,
                      raw_sink: RawSink | None = None) -> CycleResult:
    config = config or CycleConfig()
    sink = raw_sink or config.raw_sink
    if station.chamber is None:
        raise ValueError(f"the thermal cycle needs the station's chamber; {station.name!r} has none")
    rig = CalibrationRig.from_station(station)
    if rig.temperature is None:
        raise ValueError(f"the thermal cycle needs the IMU's temperature; {station.name!r} gives none")
    ensure_mounting(rig, config.sequence, config.sequence.mounts[0])
    chamber = station.chamber
    base = config.calibration if config.calibration is not None else ImuCalibration()
    accel_walk = (config.accel_bias_walk_mg_per_sqrt_s * MG) ** 2
    gyro_walk = (config.gyro_bias_walk_dps_per_sqrt_s * DPS) ** 2
    fitted: list[SliceResult] = []  # each slice with its own lever-arm correction
    windows_by_slice: list[list[Window]] = []
    legs: list[dict[str, Any]] = []

    refitted: dict[int, list[SliceResult]] = {}  # by the number of slices: the stop rule's and the end's

    def current() -> list[SliceResult]:
        if not config.pool_lever_arm:
            return fitted
        if len(fitted) not in refitted:
            refitted.clear()
            refitted[len(fitted)] = refit_with_pooled_lever_arm(fitted, windows_by_slice, base, accel_walk,
                                                                gyro_walk, config.accel_from_spins)
        return refitted[len(fitted)]

    t0_sim, t0_wall = rig.clock.now_ns(), time.monotonic()
    stop = CycleStop("not started", False, False, {}, [], 0)
    plan = [("heat", config.high_c, 1.0), ("cool", config.low_c, -1.0), ("return", config.room_c, 1.0)]
    total_legs = len(plan) * config.max_cycles

    def sensor() -> float:
        return float(rig.temperature())  # type: ignore[misc]

    def reached(end_c: float, sign: float, beyond_c: float) -> bool:
        return sign * (sensor() - end_c) >= beyond_c

    done_legs = 0
    for cycle in range(config.max_cycles):
        for leg, end_c, sign in plan:
            name = f"{leg} {cycle}"
            # a heating or cooling leg ends with the IMU past its end, so that the last slice straddles it; the
            # return leg once the IMU is near room temperature
            beyond = -config.return_tolerance_c if leg == "return" else config.end_margin_c
            air_c = end_c if leg == "return" else end_c + sign * config.overshoot_c
            chamber.ramp_to(air_c, config.cool_rate_c_per_min if sign < 0 else config.heat_rate_c_per_min)
            start = rig.clock.now_ns()
            record: dict[str, Any] = {"leg": name, "start_s": (start - t0_sim) * 1e-9, "start_c": sensor(),
                                      "slices": 0}
            while not stop.targets_met and not reached(end_c, sign, beyond):
                _check_leg_time(rig, chamber, start, config, end_c, name, sensor())
                label = f"cycle {name} slice {len(fitted)}"
                t_start = rig.clock.now_ns() * 1e-9
                recorded = run_sequence(rig, config.sequence, raw_sink=sink, name=label)
                steady = steady_windows(recorded)
                piece = fit_slice(label, steady, base, accel_walk, gyro_walk, t_start, rig.clock.now_ns() * 1e-9,
                                  leg=name, accel_from_spins=config.accel_from_spins)
                piece.skipped_windows = sum(1 for r in recorded if r.unsteady)
                fitted.append(piece)
                windows_by_slice.append(steady)
                record["slices"] += 1
                sink(f"{label}/result", {k: np.atleast_1d(np.asarray(v, dtype=float))
                                         for k, v in piece.to_dict().items() if k not in ("name", "leg")})
                if config.stop_early and (leg != "heat" or cycle > 0):
                    stop = stop_check(current(), config)
                progress(min(0.99, (done_legs + 0.5) / total_legs),
                         f"{label} at {piece.temperature_c:.1f} degC: {stop.reason}")
            record.update(end_s=(rig.clock.now_ns() - t0_sim) * 1e-9, end_c=sensor())
            legs.append(record)
            done_legs += 1
            if stop.targets_met:
                break
        if stop.targets_met:
            break
    slices = current()
    if not stop.targets_met:
        stop = stop_check(slices, config)
        stop.reason = f"cycles exhausted ({config.max_cycles}): " + (
            ", ".join(stop.over_target) + " over target" if stop.over_target else stop.reason)
    elif legs[-1]["leg"].split()[0] != "return" or not reached(config.room_c, 1.0, -config.return_tolerance_c):
        # enough data: straight back to room temperature without slices (the air driven past it when the unit
        # is cold, so that the unit, lagging, gets there sooner)
        progress(0.99, f"thermal cycle: {stop.reason}; back to {config.room_c:g} degC")
        cold = sensor() < config.room_c
        overshoot = config.overshoot_c if cold else -config.overshoot_c
        chamber.ramp_to(config.room_c + overshoot, config.heat_rate_c_per_min if cold else config.cool_rate_c_per_min)
        start = rig.clock.now_ns()
        while abs(sensor() - config.room_c) > config.return_tolerance_c:
            _check_leg_time(rig, chamber, start, config, config.room_c, "return", sensor())
            rig.clock.sleep(config.poll_s)
        legs.append({"leg": "return (no slices)", "start_s": (start - t0_sim) * 1e-9, "slices": 0,
                     "end_s": (rig.clock.now_ns() - t0_sim) * 1e-9, "end_c": sensor()})
    chamber.terminate_profile()
    chamber.set_setpoint_c(config.room_c)
    model = fit_cycle_model(slices, config.model, config.misalignment_max_order)
    progress(1.0, f"thermal cycle: {stop.reason}")
    return CycleResult(kind="cycle", steps=list(slices), model=model.thermal, calibration=_applied(model, base),
                       simulated_s=(rig.clock.now_ns() - t0_sim) * 1e-9, wall_s=time.monotonic() - t0_wall,
                       limits=config.limits, cycle_model=model, stop=stop, legs=legs)
