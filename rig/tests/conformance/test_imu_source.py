"""ImuSource conformance (tiptrack.devices.interfaces.ImuSource): every IMU driver, on the emulated unit's own
serial line, keeps the protocol's promises.

Implementations: the MIP driver as the emulated station opens it (``st.imu``, MipImu) and the 3DM-GX1 driver
(Gx1Imu) opened on the same world's second IMU port (``imu_gx1``). Both talk to the same emulated unit, so only
one of them streams at a time (every test leaves its IMU idle).

What is checked: the identity's kind; a stream read of ``count`` samples (device time in int64 ns, increasing
at the rate; increments, rates and the sensor temperature in SI units and degC, each N long or None); the
angular rate in rad/s while the table spins; the temperature idle and while streaming (or DeviceRejected where
the device cannot tell it then); ``stop_stream`` and ``safe`` (twice) end the data on the line; a rate that is
not a divisor of the base rate is refused before anything is sent; no answer raises DeviceTimeout.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from tiptrack.devices.errors import DeviceLimitError, DeviceRejected, DeviceTimeout
from tiptrack.devices.imu_gx1 import Gx1Imu, Gx1ImuConfig
from tiptrack.devices.imu_mip import MipImu
from tiptrack.devices.interfaces import DeviceIdentity, ImuBatch, ImuSource, StreamStatistics
from tiptrack.emulators.faults import DropBytes
from tiptrack.station.factory import Station as FactoryStation

pytestmark = pytest.mark.timeout(120)

RATE_HZ = 100.0
STANDARD_GRAVITY = 9.80665
SETTLE_WALL_S = 0.2  # wall time for the endpoint's thread to take in (or send) whatever is on the line


@dataclass(frozen=True)
class ImuUnderTest:
    imu: ImuSource
    station: FactoryStation
    endpoint: str  # the emulated unit's endpoint (its faults and byte counters)
    new_driver: Callable[[], Any]  # a new, unopened driver on the same port and settings (open/close)


@contextmanager
def _mip(station: FactoryStation) -> Iterator[ImuUnderTest]:
    imu = station.imu
    assert isinstance(imu, MipImu)
    yield ImuUnderTest(imu, station, "imu", lambda: MipImu(imu.config, station.clock))


@contextmanager
def _gx1(station: FactoryStation) -> Iterator[ImuUnderTest]:
    imu = Gx1Imu(Gx1ImuConfig(station.endpoints()["imu_gx1"], rate_hz=RATE_HZ), station.clock)
    imu.open()
    try:
        yield ImuUnderTest(imu, station, "imu_gx1", lambda: Gx1Imu(imu.config, station.clock))
    finally:
        imu.close()


IMPLEMENTATIONS = [pytest.param(_mip, id="MipImu"), pytest.param(_gx1, id="Gx1Imu")]

# What each implementation is known not to meet, by test: the parameter is marked xfail (strict) in that test only.
DEVIATIONS: dict[str, dict[str, str]] = {
}


def _implementations(test: str) -> list[Any]:
    """IMPLEMENTATIONS, each marked xfail (strict, with its reason) where DEVIATIONS lists it for ``test``."""
    known = DEVIATIONS.get(test, {})
    marked = []
    for p in IMPLEMENTATIONS:
        xfail = [pytest.mark.xfail(strict=True, reason=known[p.id])] if p.id in known else []
        marked.append(pytest.param(*p.values, id=p.id, marks=[*p.marks, *xfail]))
    return marked


@pytest.fixture(scope="module", params=IMPLEMENTATIONS)
def opened(request: pytest.FixtureRequest, emulated_station: FactoryStation) -> Iterator[ImuUnderTest]:
    with request.param(emulated_station) as under_test:
        yield under_test


@pytest.fixture
def imu(opened: ImuUnderTest) -> Iterator[ImuUnderTest]:
    """The implementation; afterwards its line is cleared of faults and the IMU put idle again."""
    yield opened
    opened.station.clear(opened.endpoint)
    opened.imu.safe()


# ------------------------------------------------------------------------------------------------ helpers
def _endpoint(station: FactoryStation, name: str) -> Any:
    return station.emulator.backdoor.endpoints[name]  # type: ignore[union-attr]


def _bytes_from_host(station: FactoryStation, name: str) -> int:
    """Bytes the emulated unit has received, once the line has had SETTLE_WALL_S of wall time to deliver them."""
    time.sleep(SETTLE_WALL_S)
    return int(_endpoint(station, name).bytes_in)


def _bytes_to_host(station: FactoryStation, name: str) -> int:
    time.sleep(SETTLE_WALL_S)
    return int(_endpoint(station, name).bytes_out)


def _assert_silent(under_test: ImuUnderTest) -> None:
    """Nothing comes from the unit over half a second of run time: it is not streaming."""
    before = _bytes_to_host(under_test.station, under_test.endpoint)
    under_test.station.clock.sleep(0.5)
    assert _bytes_to_host(under_test.station, under_test.endpoint) == before


def _sensor_temperature_c(station: FactoryStation) -> float:
    return float(station.truth()["imu"]["sensor_temperature_c"])


def _mean_rate(batch: ImuBatch, rate_hz: float) -> np.ndarray:
    """The mean angular rate over the batch (rad/s), from the rates or from the increments."""
    if batch.gyro is not None:
        return batch.gyro.mean(axis=0)
    assert batch.dtheta is not None
    return batch.dtheta.sum(axis=0) * rate_hz / len(batch)


def _mean_specific_force(batch: ImuBatch, rate_hz: float) -> np.ndarray:
    if batch.accel is not None:
        return batch.accel.mean(axis=0)
    assert batch.dvel is not None
    return batch.dvel.sum(axis=0) * rate_hz / len(batch)


# ------------------------------------------------------------------------------------------------ the tests
@pytest.mark.parametrize(
    "implementation",
    _implementations("test_a_rate_that_is_not_a_divisor_of_the_base_rate_is_refused_before_anything_is_sent"),
)
def test_a_rate_that_is_not_a_divisor_of_the_base_rate_is_refused_before_anything_is_sent(
    implementation: Callable[[FactoryStation], Any], emulated_station: FactoryStation
) -> None:
    """On a driver just opened (the state every run starts in): 37 Hz and 250 Hz divide no 100 Hz base rate.
    Measured as the bytes the emulated unit received across the refused calls, and the line staying silent."""
    with implementation(emulated_station) as under_test:
        driver = under_test.new_driver()
        driver.open()
        try:
            before = _bytes_from_host(emulated_station, under_test.endpoint)
            for rate_hz in (37.0, 250.0):
                with pytest.raises(DeviceLimitError):
                    driver.start_stream(rate_hz)
            assert _bytes_from_host(emulated_station, under_test.endpoint) == before
            _assert_silent(under_test)
        finally:
            driver.close()


def test_is_an_imu_source_that_identifies_as_an_imu(imu: ImuUnderTest) -> None:
    assert isinstance(imu.imu, ImuSource)
    identity = imu.imu.identity()
    assert isinstance(identity, DeviceIdentity)
    assert identity.kind == "imu"
    assert identity.model and identity.firmware


def test_a_stream_read_gives_count_samples_in_device_time_and_si_units(imu: ImuUnderTest) -> None:
    """At rest on the level table: 50 samples at 100 Hz. The specific force's norm is g in m/s^2 (not 1, as in
    units of g), the rate is the Earth's and the bias (0.005 rad/s here; under 0.05 rad/s is asked), the
    temperature the sensor's (degC)."""
    before = imu.imu.statistics
    assert isinstance(before, StreamStatistics)
    samples_before = before.samples
    imu.imu.start_stream(RATE_HZ)
    count = 50
    batch = imu.imu.read(count)
    truth_c = _sensor_temperature_c(imu.station)
    imu.imu.stop_stream()

    assert isinstance(batch, ImuBatch) and len(batch) == count
    assert batch.t_ns.shape == (count,) and batch.t_ns.dtype == np.int64
    steps = np.diff(batch.t_ns)
    assert np.all(steps > 0)
    assert float(steps.mean()) == pytest.approx(1e9 / RATE_HZ, rel=0.2)  # ns at the rate (device time)
    vectors = {name: getattr(batch, name) for name in ("dtheta", "dvel", "gyro", "accel")}
    for name, value in vectors.items():
        if value is not None:
            assert value.shape == (count, 3) and value.dtype.kind == "f", name
    assert vectors["dtheta"] is not None or vectors["gyro"] is not None
    assert vectors["dvel"] is not None or vectors["accel"] is not None
    assert float(np.linalg.norm(_mean_specific_force(batch, RATE_HZ))) == pytest.approx(STANDARD_GRAVITY, abs=0.3)
    assert float(np.linalg.norm(_mean_rate(batch, RATE_HZ))) < 0.05
    if batch.temperature_c is not None:
        assert batch.temperature_c.shape == (count,)
        assert np.all(np.abs(batch.temperature_c - truth_c) < 0.5)  # degC, the sensor's
    assert imu.imu.statistics.samples >= samples_before + count


def test_the_angular_rate_is_in_rad_per_s_while_the_table_spins(imu: ImuUnderTest) -> None:
    """The table's azimuth axis at 30 deg/s: the IMU's mean rate has the norm 0.5236 rad/s (in deg/s it would be
    57 times that), whichever way the IMU is mounted; the Earth's rate and the bias add 0.0054 rad/s (MIP) and
    0.0041 rad/s (3DM-GX1) here, within the 3 % allowed."""
    table = imu.station.table
    assert table is not None
    try:
        table.motor_on(1)
        table.spin(1, 30.0)
        imu.station.clock.sleep(1.0)  # up to speed
        imu.imu.start_stream(RATE_HZ)
        batch = imu.imu.read(50)
        imu.imu.stop_stream()
    finally:
        table.safe()
    assert float(np.linalg.norm(_mean_rate(batch, RATE_HZ))) == pytest.approx(math.radians(30.0), rel=0.03)


def test_the_temperature_when_idle_is_the_sensors_in_degc(imu: ImuUnderTest) -> None:
    value = imu.imu.temperature_c()
    assert isinstance(value, float)
    assert value == pytest.approx(_sensor_temperature_c(imu.station), abs=0.1)


def test_the_temperature_while_streaming_is_the_last_streamed_reading_or_rejected(imu: ImuUnderTest) -> None:
    """The protocol allows DeviceRejected where the device cannot tell it while streaming (a 3DM-GX1)."""
    imu.imu.start_stream(RATE_HZ)
    imu.imu.read(10)
    try:
        value = imu.imu.temperature_c()
    except DeviceRejected:
        return
    finally:
        imu.imu.stop_stream()
    assert isinstance(value, float)
    assert value == pytest.approx(_sensor_temperature_c(imu.station), abs=0.1)


def test_stop_stream_ends_the_data_on_the_line(imu: ImuUnderTest) -> None:
    imu.imu.start_stream(RATE_HZ)
    imu.imu.read(10)
    imu.imu.stop_stream()
    _assert_silent(imu)


def test_safe_stops_streaming_leaves_the_imu_idle_and_can_be_called_twice(imu: ImuUnderTest) -> None:
    """Idle: the line stays silent and the unit answers a command (its temperature) again."""
    imu.imu.start_stream(RATE_HZ)
    imu.imu.read(10)
    imu.imu.safe()
    _assert_silent(imu)
    imu.imu.safe()
    _assert_silent(imu)
    assert imu.imu.temperature_c() == pytest.approx(_sensor_temperature_c(imu.station), abs=0.1)


def test_samples_that_do_not_arrive_in_time_raise_device_timeout(imu: ImuUnderTest) -> None:
    """100 samples (1 s of stream) within 2 s: a healthy stream delivers them; with the unit's output lost from
    here on only what was already on the line arrives."""
    imu.imu.start_stream(RATE_HZ)
    imu.imu.read(5)
    imu.station.inject(imu.endpoint, DropBytes(count=10**8))
    with pytest.raises(DeviceTimeout):
        imu.imu.read(100, timeout_s=2.0)


def test_a_command_the_unit_does_not_answer_raises_device_timeout(imu: ImuUnderTest) -> None:
    imu.station.inject(imu.endpoint, DropBytes(count=10**8))
    with pytest.raises(DeviceTimeout):
        imu.imu.temperature_c(timeout_s=0.5)
