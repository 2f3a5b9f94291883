"""Thermal chamber physics: the air under its controller, and the IMU case on the table inside it.

**Air.** The controller (heater, refrigeration and PID of the Watlow F4 loop) closes a loop around the air
temperature that behaves as a rate-limited second-order system:

    T'' = wn^2 (SP - T) - 2 zeta wn T',   with T' clamped to [-max cooling rate, +max heating rate]

The rate limit is the heater's (refrigeration's) power; ``zeta`` < 1 gives the overshoot of a real chamber
after a set-point step (about exp(-pi zeta / sqrt(1 - zeta^2)) of the part of the step that is not rate
limited) and the settling of a PID loop. Integrated with semi-implicit Euler in sub-steps of at most 0.5 s
(``wn h`` <= 0.011 for the default 300 s period).

**IMU case.** The unit on the table follows the air through a first-order lag (its enclosure and mount),
discretised exactly for an air temperature constant over a sub-step:
``T_case += (T_air - T_case) (1 - exp(-h / tau_case))``. The sensor die lags the case once more, inside the
IMU error model (the spec's ``thermal_lag_time_constant_s``), so the IMU's temperature-dependent bias appears
after both lags.

**PV.** The controller's reading of the air carries seeded white noise (``pv_noise_c``).

Faults: ``stuck`` freezes the air (the heater and refrigeration no longer act: a real chamber would then drift
toward ambient over hours; frozen is the worst case for detection), ``damping_override`` replaces ``zeta`` (an
overshooting chamber).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

_MAX_SUBSTEP_S = 0.5


@dataclass(frozen=True)
class ChamberSpec:
    ambient_c: float = 23.0
    natural_period_s: float = 300.0
    damping_ratio: float = 0.7
    max_heating_c_per_min: float = 5.0
    max_cooling_c_per_min: float = 3.5
    case_time_constant_s: float = 300.0
    pv_noise_c: float = 0.02
    seed: int = 7

    def __post_init__(self) -> None:
        for name in ("natural_period_s", "damping_ratio", "max_heating_c_per_min", "max_cooling_c_per_min",
                     "case_time_constant_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"chamber: {name} must be positive, got {getattr(self, name)!r}")
        if self.pv_noise_c < 0:
            raise ValueError(f"chamber: pv_noise_c must not be negative, got {self.pv_noise_c!r}")


@dataclass
class ChamberPhysics:
    spec: ChamberSpec = field(default_factory=ChamberSpec)
    name: str = "chamber"

    def __post_init__(self) -> None:
        self.setpoint_c = self.spec.ambient_c
        self.air_c = self.spec.ambient_c
        self.air_rate_c_per_s = 0.0
        self.case_c = self.spec.ambient_c
        self.stuck = False
        self.damping_override: float | None = None
        self.peak_air_c = self.air_c
        self._rng = np.random.default_rng(self.spec.seed)
        # the case temperature at the start and end of the last step, for sampling inside it
        self._case_span = (0, 0, self.case_c, self.case_c)

    def step(self, t_ns: int, dt_ns: int) -> None:
        dt = dt_ns * 1e-9
        substeps = max(1, math.ceil(dt / _MAX_SUBSTEP_S))
        h = dt / substeps
        wn = 2.0 * math.pi / self.spec.natural_period_s
        zeta = self.damping_override if self.damping_override is not None else self.spec.damping_ratio
        heat = self.spec.max_heating_c_per_min / 60.0
        cool = self.spec.max_cooling_c_per_min / 60.0
        case_gain = -math.expm1(-h / self.spec.case_time_constant_s)
        case_start = self.case_c
        for _ in range(substeps):
            if not self.stuck:
                accel = wn * wn * (self.setpoint_c - self.air_c) - 2.0 * zeta * wn * self.air_rate_c_per_s
                self.air_rate_c_per_s = min(heat, max(-cool, self.air_rate_c_per_s + accel * h))
                self.air_c += self.air_rate_c_per_s * h
            else:
                self.air_rate_c_per_s = 0.0
            self.case_c += (self.air_c - self.case_c) * case_gain
        self.peak_air_c = max(self.peak_air_c, self.air_c)
        self._case_span = (t_ns, t_ns + dt_ns, case_start, self.case_c)

    def max_step_ns(self) -> int | None:
        """No limit: the air and case are integrated in sub-steps of at most _MAX_SUBSTEP_S inside any step."""
        return None

    def case_temperature_c(self, t_ns: np.ndarray) -> np.ndarray:
        """The IMU case temperature at instants inside (or at the ends of) the last step, interpolated."""
        t0, t1, c0, c1 = self._case_span
        if t1 <= t0:
            return np.full(np.shape(t_ns), c1)
        fraction = np.clip((np.asarray(t_ns, dtype=float) - t0) / (t1 - t0), 0.0, 1.0)
        return c0 + (c1 - c0) * fraction

    def pv_c(self) -> float:
        """The controller's reading of the air temperature."""
        noise = self._rng.normal(0.0, self.spec.pv_noise_c) if self.spec.pv_noise_c > 0 else 0.0
        return self.air_c + noise
