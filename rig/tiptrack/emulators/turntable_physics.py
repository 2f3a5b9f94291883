"""Motion of a two-axis rate table: per axis a trajectory generator and a servo, both in closed form.

**Demand.** The controller turns each command into a piecewise-constant-acceleration profile (segments
``t0, theta0, v0, a``): a position move is a trapezoid (a triangle when the cruise velocity is not reached)
with separate acceleration and deceleration limits, preceded by a stop if the axis was moving; rate mode ramps
to the commanded velocity at the acceleration limit and holds it; stop ramps to rest at the deceleration;
switching the motor off lets the axis coast to rest at the friction deceleration. Velocity and acceleration
never exceed the axis' limits because the commands are checked against them first (the ESP300 emulator
refuses what exceeds ``max_velocity_dps`` / ``max_acceleration_dps2``).

**Servo.** The platform follows the demand through a second-order loop with velocity and acceleration
feed-forward, so the tracking error ``e = demand - actual`` obeys ``e'' + 2 zeta wn e' + wn^2 e = alpha(t)``
with alpha the demand acceleration. For alpha piecewise constant with jumps ``d_alpha_j`` at ``t_j`` the exact
solution is

    e(t) = alpha(t) / wn^2 - sum_j d_alpha_j / wn^2 * g(t - t_j),
    g(tau) = exp(-sigma tau) (cos(wd tau) + sigma / wd * sin(wd tau)),  sigma = zeta wn,  wd = wn sqrt(1 - zeta^2)

(g(0) = 1, g'(0) = 0: the error starts from its steady value before each jump). So the platform lags by
``a / wn^2`` while accelerating, overshoots the target after the deceleration ends and settles with time
constant ``1 / sigma``: "motion done" waits for ``|e|`` inside the in-position window. Everything is evaluated
at arbitrary instants, vectorised, so the IMU gets exact increments at its own sample times whatever the
world's step.

Angles in degrees and rates in deg/s (the table's controller units); positive = right-handed about the axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tiptrack.emulators.turntable_geometry import TableGeometry
from tiptrack.emulators.world import STREAM_STEP_NS


@dataclass(frozen=True)
class TableAxisSpec:
    """One axis. ``travel_min_deg``/``travel_max_deg`` None = continuous rotation (slip ring)."""

    name: str = "axis"
    max_velocity_dps: float = 500.0
    max_acceleration_dps2: float = 1000.0
    travel_min_deg: float | None = None
    travel_max_deg: float | None = None
    velocity_dps: float = 20.0
    acceleration_dps2: float = 100.0
    servo_frequency_hz: float = 12.0
    servo_damping: float = 0.6
    coast_deceleration_dps2: float = 30.0
    in_position_deg: float = 0.002
    start_deg: float = 0.0

    def __post_init__(self) -> None:
        for name in ("max_velocity_dps", "max_acceleration_dps2", "velocity_dps", "acceleration_dps2",
                     "servo_frequency_hz", "coast_deceleration_dps2", "in_position_deg"):
            if not getattr(self, name) > 0:
                raise ValueError(f"table axis {self.name}: {name} must be positive, got {getattr(self, name)!r}")
        if not 0 < self.servo_damping < 1:
            raise ValueError(f"table axis {self.name}: servo_damping must lie in (0, 1), got {self.servo_damping!r}")
        if (self.travel_min_deg is None) != (self.travel_max_deg is None):
            raise ValueError(f"table axis {self.name}: give both travel limits or neither")
        if self.limited and not self.travel_min_deg < self.travel_max_deg:  # type: ignore[operator]
            raise ValueError(f"table axis {self.name}: travel_min_deg must be below travel_max_deg")

    @property
    def limited(self) -> bool:
        return self.travel_min_deg is not None


@dataclass
class _Segment:
    t0: float
    theta0: float
    v0: float
    a: float


@dataclass
class AxisState:
    angle_deg: float
    rate_dps: float
    acceleration_dps2: float


class TableAxis:
    """One axis' demand profile and servo. Times are run-time seconds (float)."""

    def __init__(self, spec: TableAxisSpec) -> None:
        self.spec = spec
        self.motor_on = False
        self.rate_mode = False
        self.motion_end_s = -math.inf
        self.position_offset_deg = 0.0  # controller reading = physical angle + offset
        wn = 2.0 * math.pi * spec.servo_frequency_hz
        self._wn2 = wn * wn
        self._sigma = spec.servo_damping * wn
        self._wd = wn * math.sqrt(1.0 - spec.servo_damping**2)
        self._horizon_s = max(2.0, 25.0 / self._sigma)
        self._segments: list[_Segment] = [_Segment(-1e9, spec.start_deg, 0.0, 0.0)]

    @property
    def at_rest(self) -> bool:
        only = self._segments[0]
        return len(self._segments) == 1 and only.v0 == 0.0 and only.a == 0.0

    # ------------------------------------------------------------------------------------------- evaluation
    def _demand(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if len(self._segments) == 1:  # steady (at rest or at constant rate): the common case of a long run
            only = self._segments[0]
            tau = t - only.t0
            return (only.theta0 + only.v0 * tau + 0.5 * only.a * tau * tau, only.v0 + only.a * tau,
                    np.full_like(t, only.a), np.array([only.t0]))
        starts = np.fromiter((s.t0 for s in self._segments), float, len(self._segments))
        index = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self._segments) - 1)
        theta0 = np.fromiter((s.theta0 for s in self._segments), float, len(self._segments))[index]
        v0 = np.fromiter((s.v0 for s in self._segments), float, len(self._segments))[index]
        a = np.fromiter((s.a for s in self._segments), float, len(self._segments))[index]
        tau = t - starts[index]
        return theta0 + v0 * tau + 0.5 * a * tau * tau, v0 + a * tau, a, starts

    def _servo_error(self, t: np.ndarray, alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        e = alpha / self._wn2
        de = np.zeros_like(t)
        for previous, segment in zip(self._segments, self._segments[1:]):
            jump = segment.a - previous.a
            if jump == 0.0:
                continue
            tau = t - segment.t0
            active = (tau >= 0.0) & (tau < self._horizon_s)
            if not active.any():
                continue
            tau = np.where(active, tau, 0.0)
            decay = np.exp(-self._sigma * tau)
            cos, sin = np.cos(self._wd * tau), np.sin(self._wd * tau)
            g = decay * (cos + self._sigma / self._wd * sin)
            dg = -(self._wn2 / self._wd) * decay * sin
            e = e - np.where(active, jump / self._wn2 * g, 0.0)
            de = de - np.where(active, jump / self._wn2 * dg, 0.0)
        dde = alpha - 2.0 * self._sigma * de - self._wn2 * e
        return e, de, dde

    def sample(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Actual angle (deg), rate (deg/s) and angular acceleration (deg/s^2) at the instants ``t`` (s)."""
        t = np.asarray(t, dtype=float)
        theta, omega, alpha, _ = self._demand(t)
        e, de, dde = self._servo_error(t, alpha)
        return theta - e, omega - de, alpha - dde

    def state(self, t_s: float) -> AxisState:
        theta, omega, alpha = self.sample(np.array([t_s]))
        return AxisState(float(theta[0]), float(omega[0]), float(alpha[0]))

    def demand_state(self, t_s: float) -> AxisState:
        theta, omega, alpha, _ = self._demand(np.array([t_s]))
        return AxisState(float(theta[0]), float(omega[0]), float(alpha[0]))

    def tracking_error_deg(self, t_s: float) -> float:
        theta, _, alpha, _ = self._demand(np.array([t_s]))
        e, _, _ = self._servo_error(np.array([t_s]), alpha)
        return float(e[0])

    def is_done(self, t_s: float) -> bool:
        """Demand finished and the platform inside the in-position window (never while in rate mode)."""
        if self.rate_mode or t_s < self.motion_end_s:
            return False
        return abs(self.tracking_error_deg(t_s)) <= self.spec.in_position_deg

    # --------------------------------------------------------------------------------------------- planning
    def _cut(self, t_s: float) -> tuple[float, float]:
        """Drop the plan after ``t_s``; return the demand angle and velocity there."""
        state = self.demand_state(t_s)
        while len(self._segments) > 1 and self._segments[-1].t0 >= t_s:
            self._segments.pop()
        return state.angle_deg, state.rate_dps

    def _append(self, segment: _Segment) -> None:
        if segment.t0 <= self._segments[-1].t0:
            self._segments[-1] = segment  # same instant: the later plan wins
        else:
            self._segments.append(segment)

    def _ramp(self, t_s: float, theta: float, v: float, v_target: float, rate: float) -> tuple[float, float]:
        """Append a ramp from v to v_target at |rate|; return the time and angle where it ends."""
        if v == v_target:
            self._append(_Segment(t_s, theta, v, 0.0))
            return t_s, theta
        duration = abs(v_target - v) / rate
        a = math.copysign(rate, v_target - v)
        self._append(_Segment(t_s, theta, v, a))
        end_theta = theta + v * duration + 0.5 * a * duration * duration
        self._append(_Segment(t_s + duration, end_theta, v_target, 0.0))
        return t_s + duration, end_theta

    def plan_velocity(self, t_s: float, v_target: float, rate_dps2: float) -> None:
        """Ramp to ``v_target`` and hold it (rate mode; 0 = stop)."""
        theta, v = self._cut(t_s)
        end, _ = self._ramp(t_s, theta, v, v_target, rate_dps2)
        self.rate_mode = v_target != 0.0
        self.motion_end_s = math.inf if self.rate_mode else end

    def plan_move(self, t_s: float, target_deg: float, velocity_dps: float, accel_dps2: float, decel_dps2: float) -> float:
        """Trapezoidal move to ``target_deg`` (stopping first if moving); returns the end time of the demand."""
        theta, v = self._cut(t_s)
        t1 = t_s
        if v != 0.0:
            t1, theta = self._ramp(t_s, theta, v, 0.0, decel_dps2)
        distance = target_deg - theta
        direction = math.copysign(1.0, distance)
        d = abs(distance)
        if d < 1e-12:
            self._append(_Segment(t1, target_deg, 0.0, 0.0))
        else:
            peak = min(velocity_dps, math.sqrt(2.0 * d * accel_dps2 * decel_dps2 / (accel_dps2 + decel_dps2)))
            t_acc, t_dec = peak / accel_dps2, peak / decel_dps2
            d_acc, d_dec = 0.5 * peak * t_acc, 0.5 * peak * t_dec
            t_cruise = max(0.0, d - d_acc - d_dec) / peak
            self._append(_Segment(t1, theta, 0.0, direction * accel_dps2))
            t2 = t1 + t_acc
            self._append(_Segment(t2, theta + direction * d_acc, direction * peak, 0.0))
            t3 = t2 + t_cruise
            self._append(_Segment(t3, theta + direction * (d_acc + peak * t_cruise), direction * peak,
                                  -direction * decel_dps2))
            t1 = t3 + t_dec
            self._append(_Segment(t1, target_deg, 0.0, 0.0))
        self.rate_mode = False
        self.motion_end_s = t1
        return t1

    def define_position(self, t_s: float, angle_deg: float) -> None:
        """Make the controller's reading of the present demand angle ``angle_deg`` (home found, DH) without
        moving: only ``position_offset_deg`` changes, the physical angle the IMU sees does not."""
        self.position_offset_deg = angle_deg - self.demand_state(t_s).angle_deg

    def prune(self, t_s: float) -> None:
        """Forget segments that ended more than the servo horizon ago."""
        keep_from = t_s - self._horizon_s
        while len(self._segments) > 1 and self._segments[1].t0 < keep_from:
            self._segments.pop(0)


@dataclass
class TurntablePhysics:
    """The two-axis table as a world component (axis 1 outer/vertical, axis 2 inner/horizontal)."""

    axes: tuple[TableAxisSpec, ...] = field(
        default_factory=lambda: (
            TableAxisSpec(name="azimuth"),
            TableAxisSpec(name="tilt", travel_min_deg=-95.0, travel_max_deg=95.0),
        )
    )
    name: str = "turntable"
    # where the axes truly point (turntable_geometry.py): exact by default; the emulated station draws its own
    geometry: TableGeometry = field(default_factory=TableGeometry)

    def __post_init__(self) -> None:
        self.axis = tuple(TableAxis(spec) for spec in self.axes)

    def step(self, t_ns: int, dt_ns: int) -> None:
        for axis in self.axis:
            axis.prune(t_ns * 1e-9)

    def max_step_ns(self) -> int | None:
        """No limit with every axis at rest and its servo settled (one segment left after pruning, no rate, no
        acceleration); in motion, STREAM_STEP_NS (the motion is analytic; the step only quantises when the
        controller's motion-done flag is seen)."""
        return None if all(axis.at_rest for axis in self.axis) else STREAM_STEP_NS

    def sample(self, t_s: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Per axis: actual angle, rate and acceleration (deg, deg/s, deg/s^2) at the instants ``t_s``."""
        return [axis.sample(t_s) for axis in self.axis]

    def platform_motion(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The inner platform at ``t_s`` through the table's true geometry: platform_from_nav (n x 3 x 3), its
        rate and the rate's derivative in platform axes (rad/s, rad/s^2; turntable_geometry.py)."""
        (th1, w1, a1), (th2, w2, a2) = self.sample(t_s)[:2]
        return self.geometry.platform(*(np.radians(v) for v in (th1, w1, a1, th2, w2, a2)))
