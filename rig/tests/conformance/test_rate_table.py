"""RateTable conformance (tiptrack.devices.interfaces.RateTable): every rate-table driver, on the emulated
table's serial line, keeps the protocol's promises. Angles are degrees and rates deg/s (the table's own world);
the effect of every motion call is checked in the emulator's truth (``st.truth()["turntable"]``, one entry per
axis from axis 1).

Implementations: the ESP300 driver as the emulated station opens it (``st.table``, Esp300Table), with the
travel, velocity and acceleration limits of the station file.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import pytest

from tiptrack.devices.errors import DeviceLimitError, DeviceTimeout
from tiptrack.devices.esp300 import Esp300Table
from tiptrack.devices.interfaces import DeviceIdentity, RateTable
from tiptrack.emulators.faults import DropBytes
from tiptrack.station.factory import Station as FactoryStation

pytestmark = pytest.mark.timeout(120)

SETTLE_WALL_S = 0.2  # wall time for the endpoint's thread to take in whatever the host wrote
ANGLE_TOLERANCE_DEG = 0.01


@dataclass(frozen=True)
class AxisLimits:
    travel_deg: tuple[float, float] | None  # None: continuous rotation
    max_velocity_dps: float
    max_acceleration_dps2: float


@dataclass(frozen=True)
class TableUnderTest:
    table: RateTable
    station: FactoryStation
    endpoint: str  # the emulated table's endpoint (faults, byte counters)
    limits: dict[int, AxisLimits]  # the limits the driver was configured with, by axis


@contextmanager
def _esp300(station: FactoryStation) -> Iterator[TableUnderTest]:
    table = station.table
    assert isinstance(table, Esp300Table) and station.config.turntable is not None
    limits = {
        number: AxisLimits(None if a.min_deg is None else (a.min_deg, a.max_deg),  # type: ignore[arg-type]
                           a.max_velocity_dps, a.max_acceleration_dps2)
        for number, a in station.config.turntable.axes.items()
    }
    yield TableUnderTest(table, station, "turntable", limits)


IMPLEMENTATIONS = [pytest.param(_esp300, id="Esp300Table")]


@pytest.fixture(scope="module", params=IMPLEMENTATIONS)
def opened(request: pytest.FixtureRequest, emulated_station: FactoryStation) -> Iterator[TableUnderTest]:
    factory: Callable[[FactoryStation], Any] = request.param
    with factory(emulated_station) as under_test:
        yield under_test


@pytest.fixture
def table(opened: TableUnderTest) -> Iterator[TableUnderTest]:
    """The implementation; afterwards its line is cleared of faults and the table put safe again."""
    yield opened
    opened.station.clear(opened.endpoint)
    opened.table.safe()


# ------------------------------------------------------------------------------------------------ helpers
def _axis_truth(under_test: TableUnderTest, axis: int) -> dict[str, Any]:
    return under_test.station.truth()["turntable"][axis - 1]


def _bytes_from_host(under_test: TableUnderTest) -> int:
    time.sleep(SETTLE_WALL_S)
    return int(under_test.station.emulator.backdoor.endpoints[under_test.endpoint].bytes_in)  # type: ignore[union-attr]


def _continuous_axis(under_test: TableUnderTest) -> int:
    return next(axis for axis, limits in under_test.limits.items() if limits.travel_deg is None)


# ------------------------------------------------------------------------------------------------ the tests
def test_is_a_rate_table_that_identifies_as_a_turntable_with_axes_numbered_from_1(table: TableUnderTest) -> None:
    assert isinstance(table.table, RateTable)
    identity = table.table.identity()
    assert isinstance(identity, DeviceIdentity)
    assert identity.kind == "turntable" and identity.model and identity.firmware
    axes = table.table.axes
    assert isinstance(axes, tuple) and all(isinstance(a, int) for a in axes)
    assert sorted(axes) == list(range(1, len(axes) + 1))
    assert len(table.station.truth()["turntable"]) == len(axes)


def test_motor_on_and_off_switch_the_axis_motor(table: TableUnderTest) -> None:
    for axis in table.table.axes:
        table.table.motor_on(axis)
        assert _axis_truth(table, axis)["motor_on"] is True
        table.table.motor_off(axis)
        assert _axis_truth(table, axis)["motor_on"] is False


def test_move_to_returns_at_once_and_wait_done_ends_at_the_angle_in_degrees(table: TableUnderTest) -> None:
    """Every axis to 30 deg at 60 deg/s (half a second of travel from 0, more from elsewhere): the call returns
    while the table still moves, wait_done once it is there."""
    for axis in table.table.axes:
        table.table.motor_on(axis)
        table.table.move_to(axis, 0.0)
        table.table.wait_done(axis, 10.0)
        table.table.move_to(axis, 30.0, velocity_dps=60.0)
        assert _axis_truth(table, axis)["done"] is False
        assert table.table.is_done(axis) is False
        table.table.wait_done(axis, 10.0)
        assert _axis_truth(table, axis)["angle_deg"] == pytest.approx(30.0, abs=ANGLE_TOLERANCE_DEG)
        position = table.table.position_deg(axis)
        assert isinstance(position, float) and position == pytest.approx(30.0, abs=ANGLE_TOLERANCE_DEG)
        assert table.table.is_done(axis) is True


def test_move_by_moves_relative_to_where_the_axis_is(table: TableUnderTest) -> None:
    axis = table.table.axes[-1]
    table.table.motor_on(axis)
    table.table.move_to(axis, 20.0)
    table.table.wait_done(axis, 10.0)
    table.table.move_by(axis, -35.0, velocity_dps=100.0)
    table.table.wait_done(axis, 10.0)
    assert _axis_truth(table, axis)["angle_deg"] == pytest.approx(-15.0, abs=ANGLE_TOLERANCE_DEG)
    assert table.table.position_deg(axis) == pytest.approx(-15.0, abs=ANGLE_TOLERANCE_DEG)


def test_spin_turns_at_the_rate_in_deg_per_s_its_sign_the_direction_until_stop(table: TableUnderTest) -> None:
    axis = _continuous_axis(table)
    table.table.motor_on(axis)
    for rate_dps in (45.0, -20.0):
        table.table.spin(axis, rate_dps)
        table.station.clock.sleep(1.5)
        assert _axis_truth(table, axis)["rate_dps"] == pytest.approx(rate_dps, abs=0.05)
        assert table.table.velocity_dps(axis) == pytest.approx(rate_dps, abs=0.05)
        table.station.clock.sleep(0.5)
        assert _axis_truth(table, axis)["rate_dps"] == pytest.approx(rate_dps, abs=0.05)  # until stop
    table.table.stop(axis)
    table.table.wait_done(axis, 10.0)
    assert abs(_axis_truth(table, axis)["rate_dps"]) < 0.05


def test_set_acceleration_sets_the_ramp_in_deg_per_s2(table: TableUnderTest) -> None:
    """At 50 deg/s^2 a spin to 100 deg/s is at 50 deg/s after 1 s (at the maximum it would long be there)."""
    axis = _continuous_axis(table)
    table.table.motor_on(axis)
    table.table.set_acceleration(axis, 50.0)
    try:
        start_ns = table.station.clock.now_ns()
        table.table.spin(axis, 100.0)
        table.station.clock.sleep(1.0 - (table.station.clock.now_ns() - start_ns) * 1e-9)
        assert _axis_truth(table, axis)["rate_dps"] == pytest.approx(50.0, abs=5.0)
    finally:
        table.table.stop(axis)
        table.table.wait_done(axis, 10.0)
        table.table.set_acceleration(axis, table.limits[axis].max_acceleration_dps2)


def test_home_brings_the_axis_to_zero(table: TableUnderTest) -> None:
    axis = _continuous_axis(table)
    table.table.motor_on(axis)
    table.table.move_to(axis, 40.0)
    table.table.wait_done(axis, 10.0)
    table.table.home(axis)
    table.table.wait_done(axis, 30.0)
    assert _axis_truth(table, axis)["angle_deg"] == pytest.approx(0.0, abs=ANGLE_TOLERANCE_DEG)
    assert table.table.position_deg(axis) == pytest.approx(0.0, abs=ANGLE_TOLERANCE_DEG)


def test_errors_drain_the_error_queue_as_integer_codes(table: TableUnderTest) -> None:
    codes = table.table.errors()
    assert isinstance(codes, list) and all(isinstance(c, int) for c in codes)
    assert table.table.errors() == []  # drained


def test_requests_outside_the_limits_are_refused_before_anything_is_sent(table: TableUnderTest) -> None:
    """Targets beyond the travel, velocities and accelerations beyond the configured maxima, on every axis:
    DeviceLimitError, no byte on the table's line, and the table does not move (every refused target lies at
    least 5 deg from where the axis is; the servo's own settling is well under 0.001 deg)."""
    for axis in table.table.axes:
        table.table.motor_on(axis)
        table.table.move_to(axis, 0.0)
        table.table.wait_done(axis, 10.0)
    before_truth = table.station.truth()["turntable"]
    before = _bytes_from_host(table)
    refused = 0
    for axis, limits in table.limits.items():
        requests: list[Callable[[], None]] = [
            lambda a=axis, v=limits.max_velocity_dps: table.table.move_to(a, 10.0, velocity_dps=1.5 * v),
            lambda a=axis, v=limits.max_acceleration_dps2: table.table.set_acceleration(a, 2.0 * v),
        ]
        if limits.travel_deg is not None:
            low, high = limits.travel_deg
            requests += [lambda a=axis, h=high: table.table.move_to(a, h + 5.0),
                         lambda a=axis, lo=low: table.table.move_to(a, lo - 5.0)]
        for request in requests:
            with pytest.raises(DeviceLimitError):
                request()
            refused += 1
    assert refused >= 2 * len(table.table.axes)
    assert _bytes_from_host(table) == before
    table.station.clock.sleep(0.5)
    for axis, state in enumerate(table.station.truth()["turntable"], start=1):
        assert state["angle_deg"] == pytest.approx(before_truth[axis - 1]["angle_deg"], abs=1e-3)
        assert state["done"] is True


def test_a_relative_move_beyond_the_travel_is_refused_and_the_axis_does_not_move(table: TableUnderTest) -> None:
    """The target of a relative move depends on where the axis is, so the driver may ask the table for its
    position first (a query); what matters is that no move is commanded: the truth shows the axis where it was."""
    axis, limits = next((a, lim) for a, lim in table.limits.items() if lim.travel_deg is not None)
    assert limits.travel_deg is not None
    table.table.motor_on(axis)
    table.table.move_to(axis, 0.0)
    table.table.wait_done(axis, 10.0)
    span = limits.travel_deg[1] - limits.travel_deg[0]
    with pytest.raises(DeviceLimitError):
        table.table.move_by(axis, span)
    table.station.clock.sleep(0.5)
    state = _axis_truth(table, axis)
    assert state["angle_deg"] == pytest.approx(0.0, abs=ANGLE_TOLERANCE_DEG) and state["done"] is True


def test_safe_stops_every_axis_switches_the_motors_off_and_can_be_called_twice(table: TableUnderTest) -> None:
    spinning = _continuous_axis(table)
    for axis in table.table.axes:
        table.table.motor_on(axis)
    table.table.spin(spinning, 60.0)
    for axis in table.table.axes:
        if axis != spinning:
            table.table.move_to(axis, 45.0, velocity_dps=10.0)  # several seconds of travel
    table.station.clock.sleep(0.5)
    assert any(abs(state["rate_dps"]) > 5.0 for state in table.station.truth()["turntable"])
    for _ in range(2):
        table.table.safe()
        table.station.clock.sleep(0.2)
        for state in table.station.truth()["turntable"]:
            assert abs(state["rate_dps"]) < 0.05 and state["done"] is True and state["motor_on"] is False


def test_a_table_that_does_not_answer_raises_device_timeout(table: TableUnderTest) -> None:
    table.station.inject(table.endpoint, DropBytes(count=10**8))
    with pytest.raises(DeviceTimeout):
        table.table.position_deg(table.table.axes[0])
