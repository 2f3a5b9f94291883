"""Motion of the reference stage: linear axes (x, y, z) and the rotary wrist axes (roll, pitch), each a drive's
profile generator or cyclic set-point interpolator feeding a servo loop.

One axis is two parts, both stepped by the world. Everything is in the axis' own SI unit: metres for a linear
axis (``AxisSpec``), radians for a rotary one (``RotaryAxisSpec``); the formulas are the same.

* the **demand** the drive generates, in one of two ways:

  - the **profile generator** (profile position mode) turns a target into a demand position ``p`` and velocity
    ``v`` with a velocity limit and separate acceleration and deceleration limits. It is the time-optimal online
    form of a trapezoidal profile: the velocity it heads for is the fastest from which the rest can still be
    braked,

        v_des = sign(e) * min(v_max, sqrt((d h)^2 + 2 d |e|) - d h),   e = target - p,

    the sub-step form of ``sqrt(2 d |e|)``: after moving ``v_des * h`` the braking distance ``v_des^2 / 2d``
    still fits, so the target is never passed. ``v`` moves toward ``v_des`` by at most ``a * h`` per sub-step
    (``d * h`` when slowing down). The result is the trapezoid (or triangle) that brakes at ``d`` onto the
    target, to within a sub-step.
  - the **interpolator** (cyclic synchronous position mode, ``command_interpolate``): at each SYNC the drive
    hands over a new set-point ``p_k``; the demand moves linearly from where it is to ``p_k`` over the
    interpolation period ``T`` (0x60C2), at the constant velocity ``(p_k - p) / T``, and holds there until the
    next set-point. This is CiA 402's linear interpolation: the demand is the set-point sequence delayed by one
    period and joined by straight lines, so the servo's feed-forward velocity is the set-points' difference
    quotient. For a sinusoidal set-point ``A sin(w t)`` sampled every ``T`` the demand is, exactly at the SYNCs
    and to ``O((w T)^2)`` between them, ``A sinc^2(w T / 2) sin(w (t - T))`` (the triangle kernel of linear
    interpolation has the transform ``sinc^2``, centred one period late).

* the **servo** (motor, mechanics, position loop with velocity feed-forward) is a second-order follower of the
  demand:

      x'' = wn^2 * (p - x) + 2 * zeta * wn * (v - x')

  so the axis lags the demand while accelerating (by about ``a / wn^2``), overshoots a little when the demand
  stops (``zeta`` < 1) and settles with time constant ``1 / (zeta * wn)``. The motor's peak torque bounds that
  acceleration (``servo_peak_acceleration_*``, ten times the profile limit: a servo motor's peak torque is several
  times its continuous one), which a profile move never reaches; a cyclic set-point step the axis cannot follow
  therefore leaves a following error (a step ``D`` stays beyond a window ``w`` for at least
  ``sqrt(2 (D - w) / a_peak)``), on which the drive's monitor faults. Its response to a demand
  ``p = e^{st}`` (with ``v = p'``) is ``H(s) = (wn^2 + 2 zeta wn s) / (s^2 + 2 zeta wn s + wn^2)``. It is
  integrated in sub-steps of at most ``1 ms * 8 Hz / f_n`` (1 ms for the linear axes' 8 Hz, 0.2 ms for the
  wrist's 40 Hz) with the acceleration held over each sub-step (``x += v h + a h^2 / 2``, ``v += a h``): that
  keeps ``wn * h`` at 0.05 whatever the bandwidth, where the growth factor ``1 - 2 zeta wn h + O((wn h)^2)``
  stays below 1 and the discrete poles lie within 2 % of the continuous ones; each sub-step's acceleration acts on
  the demand at the sub-step's end, so the integrated servo leads the continuous one by one sub-step. Holding the acceleration makes the
  integrated path *exactly* a C1 piecewise-quadratic curve: every sub-step is recorded (start time, position,
  velocity, acceleration) in a short history per axis (``StageTrack``), from which the tool on the carriage and
  wrist (tool_motion.py) reads position, velocity and acceleration at any instant of the last seconds,
  consistent to rounding with the truth the drives see. An axis at rest (settled to 1e-12 of its unit with
  nothing commanded) is not integrated (one constant piece per world step is recorded), which keeps a
  multi-hour soak cheap.

With the power stage off the axis coasts to rest (viscous friction, ``coast_time_constant_s``) and the demand
follows it, so enabling never makes a jump. A jammed axis (fault injection) cannot move: the demand runs away
from it and the drive's following-error monitor trips. The axis stops hard at its end stops. Encoder readings
carry seeded white noise (``encoder_noise_m`` / ``encoder_noise_rad``); the truth does not. The stage's
geometric errors (stage_geometry.py) are not here: the axes' positions are the joint coordinates the encoders
measure; the errors enter only where the tool truly is.

The drive (``canopen_node402``) converts to its counts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from tiptrack.emulators.stage_geometry import StageGeometry, StageGeometrySpec

_MAX_SUBSTEP_S = 1e-3
_REFERENCE_BANDWIDTH_HZ = 8.0  # the linear servo's default, for which 1 ms sub-steps give wn h = 0.05
_REST = 1e-12  # m, m/s (rad, rad/s): below this an axis at rest is not integrated (it cannot move by itself)


def _substep_limit_s(natural_frequency_hz: float) -> float:
    """The longest servo sub-step: 1 ms up to 8 Hz, shorter in proportion above (``wn * h`` <= 0.05)."""
    return _MAX_SUBSTEP_S * min(1.0, _REFERENCE_BANDWIDTH_HZ / natural_frequency_hz)


@dataclass(frozen=True)
class AxisSpec:
    """One linear axis of the stage: travel, drive limits and servo response (metres)."""

    kind: ClassVar[str] = "linear"
    travel_min_m: float = 0.0
    travel_max_m: float = 0.300
    max_velocity_m_s: float = 0.100
    max_acceleration_m_s2: float = 1.0
    servo_natural_frequency_hz: float = 8.0
    servo_damping: float = 0.6
    coast_time_constant_s: float = 0.02
    encoder_noise_m: float = 1e-7
    start_m: float = 0.0
    servo_peak_acceleration_m_s2: float = 10.0

    def __post_init__(self) -> None:
        if not self.travel_max_m > self.travel_min_m:
            raise ValueError(f"travel_max_m must exceed travel_min_m, got {self.travel_min_m}..{self.travel_max_m}")
        for name in ("max_velocity_m_s", "max_acceleration_m_s2", "servo_natural_frequency_hz", "servo_damping",
                     "coast_time_constant_s", "servo_peak_acceleration_m_s2"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.encoder_noise_m < 0:
            raise ValueError(f"encoder_noise_m must not be negative, got {self.encoder_noise_m!r}")
        if not self.travel_min_m <= self.start_m <= self.travel_max_m:
            raise ValueError(f"start_m must lie in the travel, got {self.start_m!r}")

    # the axis' settings in its own unit, alike for both kinds
    @property
    def travel_min(self) -> float:
        return self.travel_min_m

    @property
    def travel_max(self) -> float:
        return self.travel_max_m

    @property
    def max_velocity(self) -> float:
        return self.max_velocity_m_s

    @property
    def max_acceleration(self) -> float:
        return self.max_acceleration_m_s2

    @property
    def encoder_noise(self) -> float:
        return self.encoder_noise_m

    @property
    def start(self) -> float:
        return self.start_m

    @property
    def servo_peak_acceleration(self) -> float:
        return self.servo_peak_acceleration_m_s2

    @property
    def max_substep_s(self) -> float:
        return _substep_limit_s(self.servo_natural_frequency_hz)


# a wrist drive (the station file's rotary defaults): +-35 deg, 90 deg/s, 900 deg/s^2, a 40 Hz servo and a 22-bit
# encoder whose noise is about one count (2 pi / 2^22 = 1.5 urad)
@dataclass(frozen=True)
class RotaryAxisSpec:
    """One rotary (wrist) axis: travel, drive limits and servo response (radians)."""

    kind: ClassVar[str] = "rotary"
    travel_min_rad: float = math.radians(-35.0)
    travel_max_rad: float = math.radians(35.0)
    max_velocity_rad_s: float = math.radians(90.0)
    max_acceleration_rad_s2: float = math.radians(900.0)
    servo_natural_frequency_hz: float = 40.0
    servo_damping: float = 0.6
    coast_time_constant_s: float = 0.02
    encoder_noise_rad: float = 1.5e-6
    start_rad: float = 0.0
    servo_peak_acceleration_rad_s2: float = math.radians(9000.0)

    def __post_init__(self) -> None:
        if not self.travel_max_rad > self.travel_min_rad:
            raise ValueError(f"travel_max_rad must exceed travel_min_rad, got {self.travel_min_rad}.."
                             f"{self.travel_max_rad}")
        for name in ("max_velocity_rad_s", "max_acceleration_rad_s2", "servo_natural_frequency_hz",
                     "servo_damping", "coast_time_constant_s", "servo_peak_acceleration_rad_s2"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")
        if self.encoder_noise_rad < 0:
            raise ValueError(f"encoder_noise_rad must not be negative, got {self.encoder_noise_rad!r}")
        if not self.travel_min_rad <= self.start_rad <= self.travel_max_rad:
            raise ValueError(f"start_rad must lie in the travel, got {self.start_rad!r}")

    @property
    def travel_min(self) -> float:
        return self.travel_min_rad

    @property
    def travel_max(self) -> float:
        return self.travel_max_rad

    @property
    def max_velocity(self) -> float:
        return self.max_velocity_rad_s

    @property
    def max_acceleration(self) -> float:
        return self.max_acceleration_rad_s2

    @property
    def encoder_noise(self) -> float:
        return self.encoder_noise_rad

    @property
    def start(self) -> float:
        return self.start_rad

    @property
    def servo_peak_acceleration(self) -> float:
        return self.servo_peak_acceleration_rad_s2

    @property
    def max_substep_s(self) -> float:
        return _substep_limit_s(self.servo_natural_frequency_hz)


AnyAxisSpec = AxisSpec | RotaryAxisSpec


@dataclass
class _Profile:
    target: float
    velocity: float
    acceleration: float
    deceleration: float


@dataclass
class _Interpolation:
    """A cyclic set-point being approached: the demand moves at ``velocity`` for ``remaining_s`` more, then
    rests on ``target``."""

    target: float
    velocity: float
    remaining_s: float


class StageAxis:
    """One axis: demand generator plus servo. Commands come from the drive emulator under ``world.lock``.
    Positions are in the axis' unit (``position``, ``velocity``, ``demand``, ``demand_velocity``); the ``_m``
    names are the same values, kept for the linear axes' callers."""

    def __init__(self, name: str, spec: AnyAxisSpec, rng: np.random.Generator) -> None:
        self.name = name
        self.spec = spec
        self._rng = rng
        self.position = spec.start  # truth: the axis' joint position
        self.velocity = 0.0
        self.demand = spec.start
        self.demand_velocity = 0.0
        self.enabled = False
        self._jammed = False
        self.at_end_stop = False
        self.quiet = False  # at rest with nothing commanded: step() has nothing to do until the next command
        self._profile: _Profile | None = None
        self._interpolation: _Interpolation | None = None
        self._stop_deceleration: float | None = None
        self._max_substep_s = spec.max_substep_s

    @property
    def kind(self) -> str:
        return self.spec.kind

    # linear names of the same state (metres on a linear axis)
    @property
    def position_m(self) -> float:
        return self.position

    @position_m.setter
    def position_m(self, value: float) -> None:
        self.position = value

    @property
    def velocity_m_s(self) -> float:
        return self.velocity

    @velocity_m_s.setter
    def velocity_m_s(self, value: float) -> None:
        self.velocity = value

    @property
    def demand_m(self) -> float:
        return self.demand

    @demand_m.setter
    def demand_m(self, value: float) -> None:
        self.demand = value

    @property
    def demand_velocity_m_s(self) -> float:
        return self.demand_velocity

    @demand_velocity_m_s.setter
    def demand_velocity_m_s(self, value: float) -> None:
        self.demand_velocity = value

    @property
    def jammed(self) -> bool:
        return self._jammed

    @jammed.setter
    def jammed(self, value: bool) -> None:
        self._jammed = bool(value)
        self.quiet = False

    # --- commands (from the drive) ---
    def set_enabled(self, enabled: bool) -> None:
        """Power stage on (servo holds the demand) or off (the axis coasts)."""
        self.quiet = False
        if enabled and not self.enabled:
            self.demand = self.position
            self.demand_velocity = 0.0
        if not enabled:
            self._profile = None
            self._interpolation = None
            self._stop_deceleration = None
        self.enabled = enabled

    def command_move(self, target: float, velocity: float, acceleration: float, deceleration: float) -> None:
        """Start (or retarget) a profiled move; the limits are clipped to the axis' own."""
        spec = self.spec
        self.quiet = False
        if not all(value > 0 for value in (velocity, acceleration, deceleration)):
            raise ValueError("profile velocity, acceleration and deceleration must be positive")
        self._stop_deceleration = None
        self._interpolation = None
        self._profile = _Profile(
            target=min(max(target, spec.travel_min), spec.travel_max),
            velocity=min(velocity, spec.max_velocity),
            acceleration=min(acceleration, spec.max_acceleration),
            deceleration=min(deceleration, spec.max_acceleration),
        )

    def command_interpolate(self, target: float, period_s: float) -> None:
        """A cyclic synchronous set-point: the demand goes linearly from where it is to ``target`` (clipped to the
        travel) in ``period_s``, then rests there (see the module text). A set-point where the demand already
        rests changes nothing (an axis at rest stays quiet)."""
        if not period_s > 0:
            raise ValueError(f"the interpolation period must be positive, got {period_s!r}")
        spec = self.spec
        target = min(max(target, spec.travel_min), spec.travel_max)
        self._profile = None
        self._stop_deceleration = None
        if target == self.demand and self.demand_velocity == 0.0 and self._interpolation is None:
            return
        self.quiet = False
        self._interpolation = _Interpolation(target, (target - self.demand) / period_s, period_s)

    def command_hold(self) -> None:
        """End any interpolation or profile where the demand is now (a mode change)."""
        self.quiet = False
        self._profile = None
        self._interpolation = None
        self._stop_deceleration = None
        self.demand_velocity = 0.0

    def command_stop(self, deceleration: float) -> None:
        """Ramp the demand to rest at ``deceleration`` (halt, quick stop, fault reaction)."""
        if not deceleration > 0:
            raise ValueError("stop deceleration must be positive")
        self.quiet = False
        self._profile = None
        self._interpolation = None
        self._stop_deceleration = deceleration if self.demand_velocity != 0.0 else None

    # --- state for the drive ---
    @property
    def profile_done(self) -> bool:
        """The generator has nothing left to do (target reached by the demand, or stopped)."""
        return self._profile is None and self._stop_deceleration is None and self._interpolation is None

    @property
    def following_error(self) -> float:
        return self.demand - self.position

    @property
    def following_error_m(self) -> float:
        return self.demand - self.position

    def encoder(self) -> float:
        noise = self.spec.encoder_noise
        return self.position + (float(self._rng.normal(0.0, noise)) if noise > 0 else 0.0)

    def encoder_m(self) -> float:
        return self.encoder()

    # --- physics ---
    def at_rest(self) -> bool:
        return (self.profile_done and abs(self.velocity) < _REST and abs(self.demand_velocity) < _REST
                and (not self.enabled or abs(self.demand - self.position) < _REST))

    def step(self, dt_s: float) -> tuple[float, np.ndarray] | None:
        """Advance by ``dt_s``. Returns the sub-steps taken, ``(h, pieces)`` with one row (position, velocity,
        acceleration) at the start of each sub-step, or None when the axis did not move (quiet or at rest)."""
        if self.quiet:
            return None
        if self.at_rest():
            self.velocity = 0.0
            if self.enabled:
                self.position = self.demand
            self.quiet = True
            return None
        substeps = max(1, math.ceil(dt_s / self._max_substep_s - 1e-9))
        h = dt_s / substeps
        pieces = np.empty((substeps, 3))
        for k in range(substeps):
            pieces[k] = self._substep(h)
        return h, pieces

    def _substep(self, h: float) -> tuple[float, float, float]:
        """One sub-step with the acceleration held; returns (position, velocity, acceleration) at its start."""
        spec = self.spec
        if self._jammed:
            self.velocity = 0.0
            acceleration = 0.0
            if self.enabled:
                self._advance_demand(h)
        elif self.enabled:
            self._advance_demand(h)
            wn = 2.0 * math.pi * spec.servo_natural_frequency_hz
            acceleration = wn * wn * (self.demand - self.position) + 2.0 * spec.servo_damping * wn * (
                self.demand_velocity - self.velocity)
            peak = spec.servo_peak_acceleration  # the motor's torque (never reached by a profile move)
            acceleration = min(max(acceleration, -peak), peak)
        else:  # coasting: the velocity decays by exp(-h / tau) over the sub-step
            acceleration = self.velocity * math.expm1(-h / spec.coast_time_constant_s) / h
        x0, v0 = self.position, self.velocity
        self.position = x0 + v0 * h + 0.5 * acceleration * h * h
        self.velocity = v0 + acceleration * h
        self.at_end_stop = False
        if self.position < spec.travel_min or self.position > spec.travel_max:
            self.position = min(max(self.position, spec.travel_min), spec.travel_max)
            self.velocity = 0.0
            self.at_end_stop = True
        if not self.enabled:
            self.demand = self.position
            self.demand_velocity = 0.0
        return x0, v0, acceleration

    def _advance_demand(self, h: float) -> None:
        v = self.demand_velocity
        if self._stop_deceleration is not None:
            d = self._stop_deceleration
            v = math.copysign(max(abs(v) - d * h, 0.0), v)
            self.demand += v * h
            self.demand_velocity = v
            if v == 0.0:
                self._stop_deceleration = None
            return
        interpolation = self._interpolation
        if interpolation is not None:
            self._advance_interpolation(interpolation, h)
            return
        profile = self._profile
        if profile is None:
            self.demand_velocity = 0.0
            return
        a, d = profile.acceleration, profile.deceleration
        error = profile.target - self.demand
        if abs(error) <= d * h * h and abs(v) <= d * h:  # one sub-step's braking lands it
            self.demand = profile.target
            self.demand_velocity = 0.0
            self._profile = None
            return
        # The fastest speed after this sub-step from which the remaining distance can still be braked at d:
        # e - v' h >= v'^2 / (2 d)  <=>  v' <= sqrt((d h)^2 + 2 d e) - d h  (so the target is never passed).
        v_brake = math.sqrt((d * h) ** 2 + 2.0 * d * abs(error)) - d * h
        v_des = math.copysign(min(profile.velocity, v_brake), error)
        speeding_up = abs(v_des) > abs(v) and v_des * v >= 0.0
        limit = (a if speeding_up else d) * h
        v += min(max(v_des - v, -limit), limit)
        step = v * h
        if abs(step) >= abs(error) and step * error > 0:  # lands on the target in this sub-step
            self.demand = profile.target
            self.demand_velocity = 0.0 if abs(v) <= d * h else v
            if self.demand_velocity == 0.0:
                self._profile = None
            return
        self.demand += step
        self.demand_velocity = v

    def _advance_interpolation(self, interpolation: _Interpolation, h: float) -> None:
        """The demand velocity over the sub-step is the interpolation's (the servo's feed-forward); the sub-step
        that reaches the set-point lands on it exactly (its velocity the average that does), and the demand
        rests from the next sub-step on."""
        remaining = interpolation.remaining_s
        if remaining <= 0.0:
            self._interpolation = None
            self.demand_velocity = 0.0
            return
        if h >= remaining * (1.0 - 1e-9):
            self.demand_velocity = (interpolation.target - self.demand) / h
            self.demand = interpolation.target
            self._interpolation = None
            return
        self.demand += interpolation.velocity * h
        self.demand_velocity = interpolation.velocity
        interpolation.remaining_s = remaining - h


def _default_axes() -> dict[str, AnyAxisSpec]:
    return {"x": AxisSpec(), "y": AxisSpec(), "z": AxisSpec()}


def wrist_axes() -> dict[str, AnyAxisSpec]:
    """The stage with its wrist: x, y, z and the rotary roll and pitch, each at its kind's defaults."""
    return {"x": AxisSpec(), "y": AxisSpec(), "z": AxisSpec(), "roll": RotaryAxisSpec(), "pitch": RotaryAxisSpec()}


@dataclass(frozen=True)
class StageSpec:
    """The stage's axes (by name; linear ``AxisSpec`` or rotary ``RotaryAxisSpec``), the seed of the encoders'
    noise, and the geometry of the true stage (stage_geometry.py; None: the nominal stage, no errors)."""

    axes: dict[str, AnyAxisSpec] = field(default_factory=_default_axes)
    seed: int = 5
    geometry: StageGeometrySpec | None = None


class _AxisTrack:
    """One axis' pieces of constant acceleration, in growing arrays (amortised O(1) appends; the rows older than
    the history are dropped by moving the start, and the live rows are moved to the front when the arrays fill)."""

    def __init__(self) -> None:
        self._data = np.empty((5, 256))  # rows: t, h, x, v, a
        self._start = 0
        self._end = 0

    @property
    def size(self) -> int:
        return self._end - self._start

    def view(self) -> np.ndarray:
        return self._data[:, self._start:self._end]

    def append(self, t: np.ndarray, h: np.ndarray, x: np.ndarray, v: np.ndarray, a: np.ndarray,
               history_s: float) -> None:
        n = t.shape[0]
        if self._end + n > self._data.shape[1]:
            live = self.size
            capacity = self._data.shape[1]
            while live + n > capacity // 2:
                capacity *= 2
            data = np.empty((5, capacity)) if capacity != self._data.shape[1] else self._data
            data[:, :live] = self._data[:, self._start:self._end]
            self._data, self._start, self._end = data, 0, live
        block = self._data[:, self._end:self._end + n]
        block[0], block[1], block[2], block[3], block[4] = t, h, x, v, a
        self._end += n
        times = self._data[0, self._start:self._end]
        first = int(np.searchsorted(times, times[-1] - history_s, side="left"))
        self._start += first

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        data = self.view()
        times = data[0]
        index = np.clip(np.searchsorted(times, t, side="right") - 1, 0, times.size - 1)
        tau = np.maximum(t - times[index], 0.0)
        x0, v0, a = data[2, index], data[3, index], data[4, index]
        return x0 + v0 * tau + 0.5 * a * tau * tau, v0 + a * tau, a.copy()


class StageTrack:
    """The recent motion of every axis: pieces of constant acceleration, each starting at ``t_s`` with position
    ``x`` and velocity ``v`` and lasting ``h`` s (per axis: the axes sub-step at their own rates).
    ``sample(t)`` evaluates the exact piecewise-quadratic path; ``history_s`` bounds the memory (older pieces are
    dropped)."""

    def __init__(self, axes: tuple[str, ...], history_s: float = 180.0) -> None:
        self.axes = axes
        self.history_s = history_s
        self._tracks = {axis: _AxisTrack() for axis in axes}

    @property
    def end_s(self) -> float:
        """The end of the recorded motion (the time up to which ``sample`` is exact, for every axis)."""
        ends = []
        for track in self._tracks.values():
            if not track.size:
                return -math.inf
            data = track.view()
            ends.append(float(data[0, -1] + data[1, -1]))
        return min(ends) if ends else -math.inf

    @property
    def start_s(self) -> float:
        starts = [float(track.view()[0, 0]) for track in self._tracks.values() if track.size]
        return max(starts) if starts else math.inf

    def append_axis(self, axis: str, t_s: np.ndarray, h_s: np.ndarray, x: np.ndarray, v: np.ndarray,
                    a: np.ndarray) -> None:
        self._tracks[axis].append(t_s, h_s, x, v, a, self.history_s)

    def append(self, t_s: np.ndarray, h_s: np.ndarray, x: np.ndarray, v: np.ndarray, a: np.ndarray) -> None:
        """Pieces for every axis alike (``x``, ``v``, ``a``: n x axes)."""
        for j, axis in enumerate(self.axes):
            self.append_axis(axis, t_s, h_s, x[:, j], v[:, j], a[:, j])

    def sample(self, t_s: np.ndarray, axes: tuple[str, ...] | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration (n x axes; default every axis, in order) at the times ``t_s``
        (inside the history; a time before it takes the first piece's start, one after it is extrapolated from
        the last piece)."""
        names = self.axes if axes is None else axes
        t = np.asarray(t_s, dtype=float)
        columns = []
        for name in names:
            track = self._tracks[name]
            if not track.size:
                raise ValueError("the stage has recorded no motion yet")
            columns.append(track.sample(t))
        if not columns:
            empty = np.empty((t.shape[0], 0))
            return empty, empty.copy(), empty.copy()
        return tuple(np.stack([c[k] for c in columns], axis=1) for k in range(3))  # type: ignore[return-value]

    def sample_axis(self, axis: str, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One axis' position, velocity and acceleration (n,) at ``t_s``."""
        track = self._tracks[axis]
        if not track.size:
            raise ValueError("the stage has recorded no motion yet")
        return track.sample(np.asarray(t_s, dtype=float))


class StagePhysics:
    """World component holding the stage's axes (the truth of where each is), the track of their recent motion
    (``track``) and the true stage's geometry (``geometry``: its drawn errors and forward kinematics)."""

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
        travel = {name: (a.spec.travel_min, a.spec.travel_max) for name, a in self.axes.items() if a.kind == "linear"}
        self.geometry = StageGeometry.draw(self.spec.geometry or StageGeometrySpec(), travel)

    def axis(self, name: str) -> StageAxis:
        try:
            return self.axes[name]
        except KeyError:
            raise KeyError(f"no stage axis {name!r}; the axes are {sorted(self.axes)}") from None

    @property
    def finest_substep_s(self) -> float:
        """The shortest sub-step any axis takes (the pieces of constant acceleration are no shorter)."""
        return min((a.spec.max_substep_s for a in self._axis_list), default=_MAX_SUBSTEP_S)

    def max_step_ns(self) -> int | None:
        """No limit with every axis quiet (at rest, nothing commanded); else the fine step."""
        return None if all(axis.quiet for axis in self._axis_list) else 0

    def step(self, t_ns: int, dt_ns: int) -> None:
        dt_s = dt_ns * 1e-9
        t0 = t_ns * 1e-9
        track = self.track
        for axis in self._axis_list:
            result = axis.step(dt_s)
            if result is None:  # at rest: one constant piece
                track.append_axis(axis.name, np.array([t0]), np.array([dt_s]), np.array([axis.position]),
                                  np.zeros(1), np.zeros(1))
                continue
            h, pieces = result
            n = pieces.shape[0]
            track.append_axis(axis.name, t0 + h * np.arange(n), np.full(n, h), pieces[:, 0], pieces[:, 1],
                              pieces[:, 2])

    def truth_m(self) -> dict[str, float]:
        """The linear axes' positions, metres (no encoder noise)."""
        return {name: axis.position for name, axis in self.axes.items() if axis.kind == "linear"}

    def truth(self) -> dict[str, float]:
        """Every axis' position, SI of the axis (m, rad; no encoder noise)."""
        return {name: axis.position for name, axis in self.axes.items()}
