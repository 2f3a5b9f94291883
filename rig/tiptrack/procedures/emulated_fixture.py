"""The emulated station's stand-ins for two things its drivers do not provide yet: turning the IMU on its
fixture (an operator's job on the bench) and reading the IMU's temperature while the MIP stream runs.

* ``EmulatedFixture`` rotates the emulated IMU on the table's inner platform (the world's ``ImuPhysics``
  mounting), under the world's lock, between two samples. It writes ``ImuPhysics._imu_from_platform``, the one
  place the mounting lives, because ImuPhysics has no public ``remount`` yet (asked for: see
  docs/procedures-imu.md).
* ``Gx1TemperatureProbe`` reads the sensor temperature through the 3DM-GX1 protocol's temperature command on
  the emulator's second IMU port (the same emulated unit): the MIP stream carries no temperature field.
"""

from __future__ import annotations

from typing import Any

import numpy as np


class EmulatedFixture:
    def __init__(self, world: Any, imu_physics: Any) -> None:
        self.world = world
        self.imu_physics = imu_physics
        self.mounted: str | None = None

    def mount(self, name: str, platform_from_imu: np.ndarray) -> None:
        matrix = np.asarray(platform_from_imu, dtype=float)
        if matrix.shape != (3, 3) or not np.allclose(matrix @ matrix.T, np.eye(3), atol=1e-9):
            raise ValueError(f"mount {name!r}: platform_from_imu must be a rotation matrix")
        with self.world.lock:
            self.imu_physics._imu_from_platform = matrix.T.copy()  # noqa: SLF001 - see the module note
        self.mounted = name


class Gx1TemperatureProbe:
    """``probe()`` -> degC, through a Gx1Imu driver opened on the emulator's 3DM-GX1 port."""

    def __init__(self, port: str, clock: Any) -> None:
        from tiptrack.devices.imu_gx1 import Gx1Imu, Gx1ImuConfig

        speed = getattr(clock, "speed", None)
        timeout = 1.0 if speed is None else max(1.0, 0.5 * speed)  # see emulated_bench.py on run-time deadlines
        self.driver = Gx1Imu(Gx1ImuConfig(port, timeout_s=timeout), clock)
        self.driver.open()

    def __call__(self) -> float:
        return float(self.driver.temperature_c())

    def close(self) -> None:
        self.driver.close()


def emulated_extras(station: Any) -> tuple[EmulatedFixture | None, Gx1TemperatureProbe | None]:
    """Fixture and temperature probe for an emulated station (None, None on hardware or when the station
    provides its own ``fixture`` / ``imu_temperature``)."""
    if not getattr(station, "emulated", False):
        return None, None
    fixture = None
    if getattr(station, "fixture", None) is None:
        bench = station.emulator.bench
        fixture = EmulatedFixture(bench.world, bench.imu)
    probe = None
    if getattr(station, "imu_temperature", None) is None:
        port = station.endpoints().get("imu_gx1")
        if port:
            probe = Gx1TemperatureProbe(port, station.clock)
    return fixture, probe
