"""The serial devices of a station, end to end: open the station (every driver, self-check: identity, error
queues), run a short rate-table + chamber + IMU sequence on the station's clock, and put everything safe in
reverse order (Station.close).

``--station emulated`` (the default) runs against the emulated world; ``--station FILE`` opens the same drivers on
a hardware station's ports (rig/station).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from tiptrack.devices.interfaces import Chamber, ImuSource, RateTable
from tiptrack.station import EmulatorOverrides, Station, load_station, open_station

pytestmark = pytest.mark.timeout(120)


@pytest.fixture
def station(station_name: str) -> Iterator[Station]:
    config = load_station(station_name)
    if config.emulated:
        # a speed factor leaves the host budget / speed of wall time per call (the stage's 2 s: 0.2 s at speed 10),
        # which a loaded 2-core machine still meets; a coarse physics step lets the world keep its pace
        opened = open_station(config, seed=1, speed=10.0, overrides=EmulatorOverrides(step_ns=100_000_000))
    else:
        opened = open_station(config)
    with opened as st:
        yield st
    assert st.safe_report is not None and st.safe_report.ok, st.safe_report


def test_self_check_and_a_short_rate_and_temperature_sequence(station: Station) -> None:
    table, chamber, imu = station.table, station.chamber, station.imu
    assert station.check_report is not None and station.check_report.ok
    assert isinstance(table, RateTable) and isinstance(chamber, Chamber) and isinstance(imu, ImuSource)
    identities = [d.identity() for d in (table, chamber, imu)]
    assert [i.kind for i in identities] == ["turntable", "chamber", "imu"]
    assert all(i.model for i in identities)
    assert table.errors() == []

    chamber.ramp_to(35.0, rate_c_per_min=5.0)
    table.motor_on(1)
    table.spin(1, 60.0)
    station.clock.sleep(2.0)
    imu.start_stream(50.0)
    batch = imu.read(500)
    rate_dps = np.degrees(batch.dtheta[:, 2].sum() / (len(batch) * 0.02))
    assert rate_dps == pytest.approx(60.0, abs=1.5)  # turn-on bias and scale factor of a 3dm-gx1 unit, 3 sigma
    assert imu.statistics.missing_samples == 0
    assert chamber.status_name() == "profile running"
    assert chamber.setpoint_c() > 23.0
