"""Motion of the reference XYZ stage: three linear axes, each a drive's profile generator feeding a servo loop.

One axis is two parts, both stepped by the world:

* the **profile generator** (drive firmware) turns a target into a demand position ``p`` and velocity ``v``
  with a velocity limit and separate acceleration and deceleration limits. It is the time-optimal online form
  of a trapezoidal profile: the velocity it heads for is the fastest from which the rest can still be braked,

      v_des = sign(e) * min(v_max, sqrt((d h)^2 + 2 d |e|) - d h),   e = target - p,

  the sub-step form of ``sqrt(2 d |e|)``: after moving ``v_des * h`` the braking distance ``v_des^2 / 2d`` still
  fits, so the target is never passed. ``v`` moves toward ``v_des`` by at most ``a * h`` per sub-step (``d * h``
  when slowing down). The result is the trapezoid (or triangle) that brakes at ``d`` onto the target, to within
  a sub-step.
* the **servo** (motor, mechanics, position loop with velocity feed-forward) is a second-order follower of the
  demand:

      x'' = wn^2 * (p - x) + 2 * zeta * wn * (v - x')

  so the carriage lags the demand while accelerating (by about ``a / wn^2``), overshoots a little when the
  demand stops (``zeta`` < 1) and settles with time constant ``1 / (zeta * wn)``. It is integrated with
  semi-implicit Euler in sub-steps of at most 1 ms (``wn * h`` = 0.05 at 8 Hz, far inside the stability
  bound 2). An axis at rest (settled to 1e-12 m with nothing commanded) is not integrated, which keeps a
  multi-hour soak cheap.

With the power stage off the carriage coasts to rest (viscous friction, ``coast_time_constant_s``) and the
demand follows it, so enabling never makes a jump. A jammed axis (fault injection) cannot move: the demand
runs away from it and the drive's following-error monitor trips. The carriage stops hard at the end stops.
Encoder readings carry seeded white noise (``encoder_noise_m``); the truth does not.

Units are SI (metres, seconds). The drive (``canopen_node402``) converts to its counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

_MAX_SUBSTEP_S = 1e-3
_REST = 1e-12  # m, m/s: below this an axis at rest is not integrated (it cannot move by itself)


@dataclass(frozen=True)
class AxisSpec:
    """One linear axis of the stage: travel, drive limits and servo response."""

    travel_min_m: float = 0.0
    travel_max_m: float = 0.300
    max_velocity_m_s: float = 0.100
    max_acceleration_m_s2: float = 1.0
    servo_natural_frequency_hz: float = 8.0
    servo_damping: float = 0.6
    coast_time_constant_s: float = 0.02
    encoder_noise_m: float = 1e-7
    start_m: float = 0.0

    def __post_init__(self) -> None:
        if not self.travel_max_m > self.travel_min_m:
            raise ValueError(f"travel_max_m must exceed travel_min_m, got {self.travel_min_m}..{self.travel_max_m}")
        for name in ("max_velocity_m_s", "max_acceleration_m_s2", "servo_natural_frequency_hz", "servo_damping",
                     "coast_time_constant_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.encoder_noise_m < 0:
            raise ValueError(f"encoder_noise_m must not be negative, got {self.encoder_noise_m!r}")
        if not self.travel_min_m <= self.start_m <= self.travel_max_m:
            raise ValueError(f"start_m must lie in the travel, got {self.start_m!r}")


@dataclass
class _Profile:
    target_m: float
    velocity_m_s: float
    acceleration_m_s2: float
    deceleration_m_s2: float


class StageAxis:
    """One axis: profile generator plus servo. Commands come from the drive emulator under ``world.lock``."""

    def __init__(self, name: str, spec: AxisSpec, rng: np.random.Generator) -> None:
        self.name = name
        self.spec = spec
        self._rng = rng
        self.position_m = spec.start_m  # truth: carriage position
        self.velocity_m_s = 0.0
        self.demand_m = spec.start_m
        self.demand_velocity_m_s = 0.0
        self.enabled = False
        self._jammed = False
        self.at_end_stop = False
        self.quiet = False  # at rest with nothing commanded: step() has nothing to do until the next command
        self._profile: _Profile | None = None
        self._stop_deceleration: float | None = None

    @property
    def jammed(self) -> bool:
        return self._jammed

    @jammed.setter
    def jammed(self, value: bool) -> None:
        self._jammed = bool(value)
        self.quiet = False

    # --- commands (from the drive) ---
    def set_enabled(self, enabled: bool) -> None:
        """Power stage on (servo holds the demand) or off (the carriage coasts)."""
        self.quiet = False
        if enabled and not self.enabled:
            self.demand_m = self.position_m
            self.demand_velocity_m_s = 0.0
        if not enabled:
            self._profile = None
            self._stop_deceleration = None
        self.enabled = enabled

    def command_move(self, target_m: float, velocity_m_s: float, acceleration_m_s2: float,
                     deceleration_m_s2: float) -> None:
        """Start (or retarget) a profiled move; the limits are clipped to the axis' own."""
        spec = self.spec
        self.quiet = False
        if not all(value > 0 for value in (velocity_m_s, acceleration_m_s2, deceleration_m_s2)):
            raise ValueError("profile velocity, acceleration and deceleration must be positive")
        self._stop_deceleration = None
        self._profile = _Profile(
            target_m=min(max(target_m, spec.travel_min_m), spec.travel_max_m),
            velocity_m_s=min(velocity_m_s, spec.max_velocity_m_s),
            acceleration_m_s2=min(acceleration_m_s2, spec.max_acceleration_m_s2),
            deceleration_m_s2=min(deceleration_m_s2, spec.max_acceleration_m_s2),
        )

    def command_stop(self, deceleration_m_s2: float) -> None:
        """Ramp the demand to rest at ``deceleration_m_s2`` (halt, quick stop, fault reaction)."""
        if not deceleration_m_s2 > 0:
            raise ValueError("stop deceleration must be positive")
        self.quiet = False
        self._profile = None
        self._stop_deceleration = deceleration_m_s2 if self.demand_velocity_m_s != 0.0 else None

    # --- state for the drive ---
    @property
    def profile_done(self) -> bool:
        """The generator has nothing left to do (target reached by the demand, or stopped)."""
        return self._profile is None and self._stop_deceleration is None

    @property
    def following_error_m(self) -> float:
        return self.demand_m - self.position_m

    def encoder_m(self) -> float:
        noise = self.spec.encoder_noise_m
        return self.position_m + (float(self._rng.normal(0.0, noise)) if noise > 0 else 0.0)

    # --- physics ---
    def at_rest(self) -> bool:
        return (self.profile_done and abs(self.velocity_m_s) < _REST and abs(self.demand_velocity_m_s) < _REST
                and (not self.enabled or abs(self.demand_m - self.position_m) < _REST))

    def step(self, dt_s: float) -> None:
        if self.quiet:
            return
        if self.at_rest():
            self.velocity_m_s = 0.0
            if self.enabled:
                self.position_m = self.demand_m
            self.quiet = True
            return
        substeps = max(1, math.ceil(dt_s / _MAX_SUBSTEP_S - 1e-9))
        h = dt_s / substeps
        for _ in range(substeps):
            self._substep(h)

    def _substep(self, h: float) -> None:
        spec = self.spec
        if self.enabled:
            self._advance_demand(h)
            wn = 2.0 * math.pi * spec.servo_natural_frequency_hz
            acceleration = wn * wn * (self.demand_m - self.position_m) + 2.0 * spec.servo_damping * wn * (
                self.demand_velocity_m_s - self.velocity_m_s)
            self.velocity_m_s += acceleration * h
        else:
            self.velocity_m_s *= math.exp(-h / spec.coast_time_constant_s)
        if self._jammed:
            self.velocity_m_s = 0.0
        self.position_m += self.velocity_m_s * h
        self.at_end_stop = False
        if self.position_m < spec.travel_min_m or self.position_m > spec.travel_max_m:
            self.position_m = min(max(self.position_m, spec.travel_min_m), spec.travel_max_m)
            self.velocity_m_s = 0.0
            self.at_end_stop = True
        if not self.enabled:
            self.demand_m = self.position_m
            self.demand_velocity_m_s = 0.0

    def _advance_demand(self, h: float) -> None:
        v = self.demand_velocity_m_s
        if self._stop_deceleration is not None:
            d = self._stop_deceleration
            v = math.copysign(max(abs(v) - d * h, 0.0), v)
            self.demand_m += v * h
            self.demand_velocity_m_s = v
            if v == 0.0:
                self._stop_deceleration = None
            return
        profile = self._profile
        if profile is None:
            self.demand_velocity_m_s = 0.0
            return
        a, d = profile.acceleration_m_s2, profile.deceleration_m_s2
        error = profile.target_m - self.demand_m
        if abs(error) <= d * h * h and abs(v) <= d * h:  # one sub-step's braking lands it
            self.demand_m = profile.target_m
            self.demand_velocity_m_s = 0.0
            self._profile = None
            return
        # The fastest speed after this sub-step from which the remaining distance can still be braked at d:
        # e - v' h >= v'^2 / (2 d)  <=>  v' <= sqrt((d h)^2 + 2 d e) - d h  (so the target is never passed).
        v_brake = math.sqrt((d * h) ** 2 + 2.0 * d * abs(error)) - d * h
        v_des = math.copysign(min(profile.velocity_m_s, v_brake), error)
        speeding_up = abs(v_des) > abs(v) and v_des * v >= 0.0
        limit = (a if speeding_up else d) * h
        v += min(max(v_des - v, -limit), limit)
        step = v * h
        if abs(step) >= abs(error) and step * error > 0:  # lands on the target in this sub-step
            self.demand_m = profile.target_m
            self.demand_velocity_m_s = 0.0 if abs(v) <= d * h else v
            if self.demand_velocity_m_s == 0.0:
                self._profile = None
            return
        self.demand_m += step
        self.demand_velocity_m_s = v


@dataclass(frozen=True)
class StageSpec:
    axes: dict[str, AxisSpec] = field(default_factory=lambda: {"x": AxisSpec(), "y": AxisSpec(), "z": AxisSpec()})
    seed: int = 5


class StagePhysics:
    """World component holding the stage's three axes (the truth of where the carriage is)."""

    name = "stage"

    def __init__(self, spec: StageSpec | None = None) -> None:
        self.spec = spec or StageSpec()
        streams = np.random.SeedSequence(self.spec.seed).spawn(len(self.spec.axes))
        self.axes = {
            axis: StageAxis(axis, axis_spec, np.random.default_rng(stream))
            for (axis, axis_spec), stream in zip(self.spec.axes.items(), streams)
        }
        self._axis_list = list(self.axes.values())

    def axis(self, name: str) -> StageAxis:
        try:
            return self.axes[name]
        except KeyError:
            raise KeyError(f"no stage axis {name!r}; the axes are {sorted(self.axes)}") from None

    def step(self, t_ns: int, dt_ns: int) -> None:
        dt_s = dt_ns * 1e-9
        for axis in self._axis_list:
            if not axis.quiet:
                axis.step(dt_s)

    def truth_m(self) -> dict[str, float]:
        """Carriage positions, metres (no encoder noise)."""
        return {name: axis.position_m for name, axis in self.axes.items()}
