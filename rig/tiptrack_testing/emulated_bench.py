"""A light emulated station for procedure tests: the serial bench alone (rate table, chamber, IMU; no stage, no
cameras, no tool) behind what the IMU and thermal procedures use of ``tiptrack.station.protocol.Station``
(name, clock, imu, table, chamber, fixture), plus the tests' access to the world (emulator.bench, endpoints(),
truth(), safe()). The full station is ``open_station``; this one opens in a fraction of the time and has no
CANopen traffic competing for the CPU. Its fixture turns the emulated IMU through ``ImuPhysics.remount`` at
once, as a motorized fixture would."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tiptrack.devices.esp300 import AxisLimits, Esp300Config, Esp300Table
from tiptrack.devices.imu_mip import MipImu, MipImuConfig
from tiptrack.devices.watlow_f4 import ChamberLimits, WatlowF4Chamber, WatlowF4Config
from tiptrack.emulators.chamber_physics import ChamberSpec
from tiptrack.emulators.imu_physics import ImuPhysicsConfig
from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig


@dataclass
class _Emulator:
    bench: SerialBench


class RemountFixture:
    """A motorized IMU fixture on the serial bench: turns the emulated IMU on the table's platform at once."""

    def __init__(self, bench: SerialBench) -> None:
        self.bench = bench
        self._mounting: str | None = None

    @property
    def mounting(self) -> str | None:
        return self._mounting

    def mount_imu(self, mounting: str, platform_from_imu: np.ndarray) -> None:
        with self.bench.world.lock:
            self.bench.imu.remount(platform_from_imu)
        self._mounting = mounting

    def move_tool(self, place: str) -> None:
        raise ValueError(f"the serial bench has no tool to move (to {place!r}); open a full station")

    def seat_tool(self, place: str) -> None:
        raise ValueError("the serial bench has no tool to seat; open a full station")


class EmulatedBench:
    emulated = True
    name = "serial-bench"
    operator = None  # no prompts: the fixture is motorized, there is no tool to move
    stage = None
    cameras = None

    def __init__(self, seed: int, speed: float | None = None, step_ns: int = 250_000_000,
                 imu: ImuPhysicsConfig | None = None, chamber: ChamberSpec | None = None) -> None:
        imu_config = imu if imu is not None else ImuPhysicsConfig()
        imu_config = ImuPhysicsConfig(**{**imu_config.__dict__, "seed": seed})
        extra = {} if chamber is None else {"chamber": chamber}  # a faster chamber for small-scale thermal tests
        self.bench = SerialBench(SerialBenchConfig(speed=speed, step_ns=step_ns, imu=imu_config, **extra))
        self.emulator = _Emulator(self.bench)
        self.clock = self.bench.clock
        self.world = self.bench.world
        self.imu: Any = None
        self.table: Any = None
        self.chamber: Any = None
        self.fixture = RemountFixture(self.bench)

    def endpoints(self) -> dict[str, str]:
        return self.bench.endpoints()

    def truth(self) -> dict[str, Any]:
        return self.bench.backdoor.truth()

    def __enter__(self) -> EmulatedBench:
        self.clock.gate()  # the world waits for this thread (SimulatedClock, "The host gate")
        self.bench.start()
        ports = self.bench.endpoints()
        # Reply deadlines are run time; at a finite speed factor a starved host turns 1 s of run time into 10 ms
        # of wall time at 100x, so the bench's drivers get generous ones
        timeout = 1.0 if self.clock.speed is None else max(1.0, 0.5 * self.clock.speed)
        self.table = Esp300Table(Esp300Config(ports["turntable"], axes={
            1: AxisLimits(max_velocity_dps=300.0), 2: AxisLimits(min_deg=-90.0, max_deg=90.0, max_velocity_dps=300.0)},
            timeout_s=timeout), self.clock)
        self.imu = MipImu(MipImuConfig(ports["imu"], timeout_s=timeout), self.clock)
        self.chamber = WatlowF4Chamber(WatlowF4Config(ports["chamber"], limits=ChamberLimits(-40.0, 130.0, 5.0),
                                                      timeout_s=timeout), self.clock)
        for device in (self.table, self.imu, self.chamber):
            device.open()
        return self

    def safe(self) -> None:
        for device in (self.imu, self.table, self.chamber):
            if device is not None:
                try:
                    device.safe()
                except Exception:  # noqa: BLE001 - teardown tries every device
                    pass

    def __exit__(self, *exc: object) -> None:
        try:
            self.safe()
        finally:
            for device in (self.imu, self.table, self.chamber):
                if device is not None:
                    device.close()
            self.bench.stop()
            self.clock.ungate()
