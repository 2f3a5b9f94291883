"""The ESP300 rate-table driver (rig/tiptrack/devices/esp300.py) against the emulated controller and table
(esp300_server.py, turntable_physics.py): limits on the host, the error queue, moves with settling, rate mode,
stop, home and safe()."""

from __future__ import annotations

import numpy as np
import pytest

from tiptrack.devices.errors import DeviceLimitError, DeviceRejected
from tiptrack.devices.esp300 import AxisLimits, Esp300Config, Esp300Table
from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig
from tiptrack.emulators.turntable_physics import TableAxis, TableAxisSpec

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def bench():
    with SerialBench(SerialBenchConfig(speed=20.0, serve_gx1=False)) as running:
        yield running


@pytest.fixture
def table(bench: SerialBench):
    driver = Esp300Table(Esp300Config(bench.endpoints()["turntable"]), bench.clock)
    driver.open()
    yield driver
    driver.close()


def test_identity_and_units(table: Esp300Table) -> None:
    identity = table.identity()
    assert identity.model == "ESP300" and identity.firmware == "3.08"
    assert table.query("1SN?") == "7"
    assert table.errors() == []


def test_a_move_with_the_motor_off_is_rejected_with_the_axis_code(table: Esp300Table) -> None:
    with pytest.raises(DeviceRejected) as refused:
        table.move_to(1, 10.0)
    assert refused.value.code == 113  # axis 1, error 13: motor not enabled


def test_unknown_command_and_bad_axis_come_back_from_the_error_queue(table: Esp300Table) -> None:
    with pytest.raises(DeviceRejected) as unknown:
        table.command("1XX")
    assert unknown.value.code == 6
    with pytest.raises(DeviceRejected) as axis:
        table.command("5MO")
    assert axis.value.code == 9


def test_limits_are_checked_on_the_host_before_anything_is_sent(bench: SerialBench, table: Esp300Table) -> None:
    server = bench.servers["turntable"]
    seen = server.commands_seen
    with pytest.raises(DeviceLimitError):
        table.move_to(2, 120.0)  # tilt travel is +-90 on the host
    with pytest.raises(DeviceLimitError):
        table.spin(1, 400.0)  # above 300 deg/s
    with pytest.raises(DeviceLimitError):
        table.spin(2, 10.0)  # rate mode on an axis with travel limits
    with pytest.raises(DeviceLimitError):
        table.move_to(3, 0.0)
    assert server.commands_seen == seen


def test_controller_software_limit_is_reported_with_its_axis_code(bench: SerialBench) -> None:
    # host limits wider than the controller's: the controller refuses, the driver reports its code
    wide = Esp300Config(bench.endpoints()["turntable"], axes={1: AxisLimits(), 2: AxisLimits(-170.0, 170.0)})
    table = Esp300Table(wide, bench.clock)
    table.open()
    table.motor_on(2)
    with pytest.raises(DeviceRejected) as refused:
        table.move_to(2, 150.0)
    assert refused.value.code == 206  # axis 2, positive software limit
    table.close()


def test_position_move_arrives_and_settles(bench: SerialBench, table: Esp300Table) -> None:
    table.motor_on(1)
    table.set_acceleration(1, 200.0)
    table.move_to(1, 45.0, velocity_dps=60.0)
    assert not table.is_done(1)
    table.wait_done(1, timeout_s=10.0)
    # done = inside the 0.002 deg in-position window of the emulated servo (the reading has 5 decimals)
    assert table.position_deg(1) == pytest.approx(45.0, abs=0.002)
    truth = bench.backdoor.truth()["turntable"][0]
    assert truth["angle_deg"] == pytest.approx(45.0, abs=0.002) and truth["done"]


def test_rate_mode_reaches_the_commanded_rate_and_stops(bench: SerialBench, table: Esp300Table) -> None:
    table.motor_on(1)
    table.spin(1, -30.0)
    bench.clock.sleep(1.0)  # 0.3 s ramp at the default 100 deg/s^2
    assert table.velocity_dps(1) == pytest.approx(-30.0, abs=1e-6)
    assert not table.is_done(1)
    table.stop(1)
    table.wait_done(1, timeout_s=5.0)
    # the demand is at rest; the platform is inside the in-position window, its servo tail still decaying
    assert table.query_number("1DV?") == 0.0
    assert abs(table.velocity_dps(1)) < 0.1


def test_home_returns_to_zero(table: Esp300Table) -> None:
    table.motor_on(1)
    table.move_by(1, 20.0, velocity_dps=50.0)
    table.wait_done(1, 5.0)
    table.home(1)
    table.wait_done(1, 5.0)
    assert table.position_deg(1) == pytest.approx(0.0, abs=0.002)


def test_safe_stops_every_axis_and_switches_the_motors_off(bench: SerialBench, table: Esp300Table) -> None:
    table.motor_on(1)
    table.motor_on(2)
    table.spin(1, 100.0)
    table.move_to(2, 80.0, velocity_dps=5.0)
    bench.clock.sleep(1.0)
    table.safe()
    truth = bench.backdoor.truth()["turntable"]
    assert all(not axis["motor_on"] for axis in truth), truth
    assert all(axis["done"] and abs(axis["rate_dps"]) < 0.1 for axis in truth), truth  # at most the servo's tail
    assert table.query_number("1DV?") == 0.0 and table.query_number("2DV?") == 0.0


def test_servo_respects_limits_and_overshoots_by_the_deceleration_lag() -> None:
    spec = TableAxisSpec(servo_frequency_hz=10.0, servo_damping=0.5)
    axis = TableAxis(spec)
    end = axis.plan_move(0.0, 90.0, velocity_dps=40.0, accel_dps2=80.0, decel_dps2=160.0)
    t = np.linspace(0.0, end + 1.0, 20001)
    demand_theta, demand_rate, demand_accel, _ = axis._demand(t)  # noqa: SLF001 - the profile itself
    assert np.abs(demand_rate).max() == pytest.approx(40.0, abs=1e-9)
    assert demand_accel.max() == pytest.approx(80.0) and demand_accel.min() == pytest.approx(-160.0)
    angle, _, _ = axis.sample(t)
    # the deceleration lag d / wn^2 is where the error starts when the demand stops; with zeta 0.5 the response
    # then peaks at that amplitude times (1 + exp(-pi zeta / sqrt(1 - zeta^2))) / ... bounded by the lag itself
    lag = 160.0 / (2 * np.pi * 10.0) ** 2
    overshoot = angle.max() - 90.0
    assert 0.5 * lag < overshoot <= lag * 1.01
    assert axis.is_done(end + 1.0) and not axis.is_done(end)
