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
  demand stops (``zeta`` < 1) and settles with time constant ``1 / (zeta * wn)``. It is integrated in
  sub-steps of at most 1 ms with the acceleration held over each sub-step (``x += v h + a h^2 / 2``,
  ``v += a h``; ``wn * h`` = 0.05 at 8 Hz, the growth factor ``1 - 2 zeta wn h + O((wn h)^2)`` stays below 1).
  Holding the acceleration makes the integrated path *exactly* a C1 piecewise-quadratic curve: every sub-step
  is recorded (start time, position, velocity, acceleration) in a short history (``StageTrack``), from which
  the tool on the carriage (tool_motion.py) reads position, velocity and acceleration at any instant of the
  last seconds, consistent to rounding with the truth the drives see. An axis at rest (settled to 1e-12 m
  with nothing commanded) is not integrated (one constant piece per world step is recorded), which keeps a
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

    def step(self, dt_s: float) -> tuple[float, np.ndarray] | None:
        """Advance by ``dt_s``. Returns the sub-steps taken, ``(h, pieces)`` with one row (position, velocity,
        acceleration) at the start of each sub-step, or None when the axis did not move (quiet or at rest)."""
        if self.quiet:
            return None
        if self.at_rest():
            self.velocity_m_s = 0.0
            if self.enabled:
                self.position_m = self.demand_m
            self.quiet = True
            return None
        substeps = max(1, math.ceil(dt_s / _MAX_SUBSTEP_S - 1e-9))
        h = dt_s / substeps
        pieces = np.empty((substeps, 3))
        for k in range(substeps):
            pieces[k] = self._substep(h)
        return h, pieces

    def _substep(self, h: float) -> tuple[float, float, float]:
        """One sub-step with the acceleration held; returns (position, velocity, acceleration) at its start."""
        spec = self.spec
        if self._jammed:
            self.velocity_m_s = 0.0
            acceleration = 0.0
            if self.enabled:
                self._advance_demand(h)
        elif self.enabled:
            self._advance_demand(h)
            wn = 2.0 * math.pi * spec.servo_natural_frequency_hz
            acceleration = wn * wn * (self.demand_m - self.position_m) + 2.0 * spec.servo_damping * wn * (
                self.demand_velocity_m_s - self.velocity_m_s)
        else:  # coasting: the velocity decays by exp(-h / tau) over the sub-step
            acceleration = self.velocity_m_s * math.expm1(-h / spec.coast_time_constant_s) / h
        x0, v0 = self.position_m, self.velocity_m_s
        self.position_m = x0 + v0 * h + 0.5 * acceleration * h * h
        self.velocity_m_s = v0 + acceleration * h
        self.at_end_stop = False
        if self.position_m < spec.travel_min_m or self.position_m > spec.travel_max_m:
            self.position_m = min(max(self.position_m, spec.travel_min_m), spec.travel_max_m)
            self.velocity_m_s = 0.0
            self.at_end_stop = True
        if not self.enabled:
            self.demand_m = self.position_m
            self.demand_velocity_m_s = 0.0
        return x0, v0, acceleration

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


class StageTrack:
    """The recent motion of the carriage, all axes: pieces of constant acceleration, each starting at ``t_s``
    with position ``x`` and velocity ``v`` (per axis) and lasting ``h`` s. ``sample(t)`` evaluates the exact
    piecewise-quadratic path; ``history_s`` bounds the memory (older pieces are dropped)."""

    def __init__(self, axes: tuple[str, ...], history_s: float = 180.0) -> None:
        self.axes = axes
        self.history_s = history_s
        n = len(axes)
        self._t = np.empty(0)
        self._h = np.empty(0)
        self._x = np.empty((0, n))
        self._v = np.empty((0, n))
        self._a = np.empty((0, n))
        self._pending: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    @property
    def end_s(self) -> float:
        """The end of the recorded motion (the time up to which ``sample`` is exact)."""
        self._flush()
        return float(self._t[-1] + self._h[-1]) if self._t.size else -math.inf

    @property
    def start_s(self) -> float:
        self._flush()
        return float(self._t[0]) if self._t.size else math.inf

    def append(self, t_s: np.ndarray, h_s: np.ndarray, x: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        self._pending.append((t_s, h_s, x, v, a))
        if len(self._pending) >= 100:  # bounded even when nobody samples (a soak)
            self._flush()

    def _flush(self) -> None:
        if not self._pending:
            return
        parts = list(zip(*self._pending))
        self._pending.clear()
        self._t = np.concatenate([self._t, *parts[0]])
        self._h = np.concatenate([self._h, *parts[1]])
        self._x = np.concatenate([self._x, *parts[2]])
        self._v = np.concatenate([self._v, *parts[3]])
        self._a = np.concatenate([self._a, *parts[4]])
        keep = self._t >= self._t[-1] - self.history_s
        if not keep[0]:
            first = int(np.argmax(keep))
            self._t, self._h = self._t[first:], self._h[first:]
            self._x, self._v, self._a = self._x[first:], self._v[first:], self._a[first:]

    def sample(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration (n x axes) at the times ``t_s`` (inside the history; a time
        before it takes the first piece's start, one after it is extrapolated from the last piece)."""
        self._flush()
        if not self._t.size:
            raise ValueError("the stage has recorded no motion yet")
        t = np.asarray(t_s, dtype=float)
        index = np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, self._t.size - 1)
        tau = np.maximum(t - self._t[index], 0.0)[:, None]
        x0, v0, a = self._x[index], self._v[index], self._a[index]
        return x0 + v0 * tau + 0.5 * a * tau * tau, v0 + a * tau, a.copy()


class StagePhysics:
    """World component holding the stage's three axes (the truth of where the carriage is) and the track of
    their recent motion (``track``)."""

    name = "stage"

    def __init__(self, spec: StageSpec | None = None) -> None:
        self.spec = spec or StageSpec()
        streams = np.random.SeedSequence(self.spec.seed).spawn(len(self.spec.axes))
        self.axes = {
            axis: StageAxis(axis, axis_spec, np.random.default_rng(stream))
            for (axis, axis_spec), stream in zip(self.spec.axes.items(), streams)
        }
        self._axis_list = list(self.axes.values())
        self.track = StageTrack(tuple(self.axes))

    def axis(self, name: str) -> StageAxis:
        try:
            return self.axes[name]
        except KeyError:
            raise KeyError(f"no stage axis {name!r}; the axes are {sorted(self.axes)}") from None

    def max_step_ns(self) -> int | None:
        """No limit with every axis quiet (at rest, nothing commanded); else the fine step."""
        return None if all(axis.quiet for axis in self._axis_list) else 0

    def step(self, t_ns: int, dt_ns: int) -> None:
        dt_s = dt_ns * 1e-9
        results = [axis.step(dt_s) for axis in self._axis_list]
        t0 = t_ns * 1e-9
        moving = [r for r in results if r is not None]
        if not moving:  # every axis at rest: one constant piece
            x = np.array([[axis.position_m for axis in self._axis_list]])
            zero = np.zeros_like(x)
            self.track.append(np.array([t0]), np.array([dt_s]), x, zero, zero)
            return
        h = moving[0][0]
        n = moving[0][1].shape[0]
        if any(r[1].shape[0] != n for r in moving):  # cannot happen: every axis sub-steps dt alike
            raise RuntimeError("stage axes took different sub-steps")
        x = np.empty((n, len(results)))
        v = np.zeros((n, len(results)))
        a = np.zeros((n, len(results)))
        for j, (axis, result) in enumerate(zip(self._axis_list, results)):
            if result is None:
                x[:, j] = axis.position_m
            else:
                x[:, j], v[:, j], a[:, j] = result[1].T
        self.track.append(t0 + h * np.arange(n), np.full(n, h), x, v, a)

    def truth_m(self) -> dict[str, float]:
        """Carriage positions, metres (no encoder noise)."""
        return {name: axis.position_m for name, axis in self.axes.items()}
