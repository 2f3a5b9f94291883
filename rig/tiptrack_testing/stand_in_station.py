"""A station of stand-ins for tests of the run and its own phases that need no emulated world: a rate table whose
axes reach every command, a chamber that holds every set point, and an IMU at rest (white noise, or the rate the
table spins it at) on a clock that only counts. Opened by :func:`stand_in_opener` as the runner opens a station.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import nullcontext
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tiptrack.devices.interfaces import ImuBatch
from tiptrack.station.report import SafeReport, SelfCheckReport


class CountingClock:
    """Run time that passes only when the code sleeps (no wall time)."""

    def __init__(self) -> None:
        self.t_ns = 0

    def now_ns(self) -> int:
        return self.t_ns

    def sleep(self, seconds: float) -> None:
        self.t_ns += int(max(0.0, seconds) * 1e9)

    def wall_timeout(self, seconds: float) -> float:
        return max(0.0, seconds)

    def waiting(self, ready: Callable[[], bool] | None = None) -> Any:
        return nullcontext()

    def gate(self) -> None:
        return None


@dataclass
class StandInTable:
    axes: tuple[int, ...] = (1, 2)
    positions: dict[int, float] = field(default_factory=dict)
    rate_dps: float = 0.0

    def motor_on(self, axis: int) -> None: ...
    def motor_off(self, axis: int) -> None: ...
    def wait_done(self, axis: int, timeout_s: float) -> None: ...

    def move_to(self, axis: int, angle_deg: float) -> None:
        self.positions[axis] = angle_deg

    def position_deg(self, axis: int) -> float:
        return self.positions.get(axis, 0.0)

    def spin(self, axis: int, rate_dps: float) -> None:
        self.rate_dps = rate_dps

    def stop(self, axis: int) -> None:
        self.rate_dps = 0.0


@dataclass
class StandInChamber:
    setpoint_c: float = 23.0

    def ramp_to(self, target_c: float, rate_c_per_min: float) -> None:
        self.setpoint_c = target_c

    def wait_stable(self, target_c: float, tolerance_c: float, hold_s: float, timeout_s: float) -> float:
        return target_c + 0.05

    def safe(self) -> None: ...


@dataclass
class _Statistics:
    missing_samples: int = 0


class StandInImu:
    """At rest (gravity along -z, white noise) or turning about z at the table's rate."""

    def __init__(self, clock: CountingClock, table: StandInTable | None = None, seed: int = 1) -> None:
        self.clock, self.table = clock, table
        self.rng = np.random.default_rng(seed)
        self.rate_hz = 100.0
        self.statistics = _Statistics()

    def start_stream(self, rate_hz: float) -> None:
        self.rate_hz = rate_hz

    def stop_stream(self) -> None: ...

    def read(self, count: int) -> ImuBatch:
        dt = 1.0 / self.rate_hz
        start = self.clock.now_ns()
        self.clock.sleep(count * dt)
        t_ns = start + (np.arange(1, count + 1) * dt * 1e9).astype(np.int64)
        rate = np.radians(self.table.rate_dps if self.table is not None else 0.0)
        dtheta = self.rng.normal(0.0, 1e-3 * np.sqrt(dt), (count, 3)) + np.array([0.0, 0.0, rate * dt])
        dvel = self.rng.normal(0.0, 3e-3 * np.sqrt(dt), (count, 3)) + np.array([0.0, 0.0, -9.80665 * dt])
        return ImuBatch(t_ns=t_ns, dtheta=dtheta, dvel=dvel)


class StandInStation:
    """What the runner and the run's own phases use of a station."""

    name = "stand-in"
    operator: Any = None
    fixture: Any = None
    stage: Any = None
    cameras: Any = None
    prompt_timeout_s = 60.0

    def __init__(self) -> None:
        self.clock = CountingClock()
        self.table = StandInTable()
        self.chamber = StandInChamber()
        self.imu = StandInImu(self.clock, self.table)

    def self_check(self) -> SelfCheckReport:
        return SelfCheckReport(())

    def safe(self) -> SafeReport:
        return SafeReport(())

    def close(self) -> SafeReport | None:
        return None


def stand_in_opener() -> Callable[..., StandInStation]:
    """A StationOpener that ignores the station file and opens a StandInStation."""

    def opener(config: Any, **kwargs: Any) -> StandInStation:
        return StandInStation()

    return opener
