"""The serial devices of a station, end to end: open every driver, self-check (identity, error queues), run a
short rate-table + chamber + IMU sequence on the station's clock, and put everything safe in reverse order.

On the emulated station the devices are the serial bench's pseudo-terminals (rig/emulators/serial_bench.py).
A hardware station needs the station factory (rig/station.py), which is not there yet: those runs skip.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from tiptrack.devices.errors import DeviceError
from tiptrack.devices.esp300 import Esp300Config, Esp300Table
from tiptrack.devices.imu_mip import MipImu, MipImuConfig
from tiptrack.devices.interfaces import Chamber, ImuSource, RateTable
from tiptrack.devices.watlow_f4 import WatlowF4Chamber, WatlowF4Config

pytestmark = pytest.mark.timeout(120)


@pytest.fixture
def devices(station_name: str) -> Iterator[tuple[object, Esp300Table, WatlowF4Chamber, MipImu]]:
    if station_name != "emulated":
        pytest.skip("hardware stations are opened by rig/station.py, which does not exist yet")
    from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig

    with SerialBench(SerialBenchConfig(speed=50.0, step_ns=100_000_000, serve_gx1=False)) as bench:
        endpoints = bench.endpoints()
        table = Esp300Table(Esp300Config(endpoints["turntable"]), bench.clock)
        chamber = WatlowF4Chamber(WatlowF4Config(endpoints["chamber"]), bench.clock)
        imu = MipImu(MipImuConfig(endpoints["imu"]), bench.clock)
        opened: list[object] = []
        try:
            for device in (table, chamber, imu):
                device.open()
                opened.append(device)
            yield bench, table, chamber, imu
        finally:
            failures = []
            for device in reversed(opened):  # teardown in reverse order, every device tried
                try:
                    device.safe()  # type: ignore[attr-defined]
                except DeviceError as error:
                    failures.append(error)
                finally:
                    device.close()  # type: ignore[attr-defined]
            if failures:
                raise failures[0]


def test_self_check_and_a_short_rate_and_temperature_sequence(devices) -> None:
    bench, table, chamber, imu = devices
    assert isinstance(table, RateTable) and isinstance(chamber, Chamber) and isinstance(imu, ImuSource)
    identities = [d.identity() for d in (table, chamber, imu)]
    assert [i.kind for i in identities] == ["turntable", "chamber", "imu"]
    assert all(i.model for i in identities)
    assert table.errors() == []

    chamber.ramp_to(35.0, rate_c_per_min=5.0)
    table.motor_on(1)
    table.spin(1, 60.0)
    bench.clock.sleep(2.0)
    imu.start_stream(50.0)
    batch = imu.read(500)
    rate_dps = np.degrees(batch.dtheta[:, 2].sum() / (len(batch) * 0.02))
    assert rate_dps == pytest.approx(60.0, abs=1.5)  # turn-on bias and scale factor of a 3dm-gx1 unit, 3 sigma
    assert imu.statistics.missing_samples == 0
    assert chamber.status_name() == "profile running"
    assert chamber.setpoint_c() > 23.0
