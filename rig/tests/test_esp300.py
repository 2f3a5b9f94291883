"""The ESP300 rate-table driver (rig/tiptrack/devices/esp300.py) against the emulated controller and table
(esp300_server.py, turntable_physics.py): limits on the host, the error queue, moves with settling, rate mode,
stop, home and safe(); and the emulated controller as third-party clients drive it: raw serial (read-only
commands with and without their ``?``) and pymeasure's ESP300 class, when pymeasure is installed."""

from __future__ import annotations

import numpy as np
import pytest
import serial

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


# ------------------------------------------------------------------ third-party clients: raw serial, pymeasure
READ_ONLY = ("1TP", "2TP", "1TV", "2TV", "1DP", "2DP", "1DV", "2DV", "1MD", "2MD", "VE", "TB")


def test_read_only_commands_answer_with_and_without_the_question_mark(bench: SerialBench) -> None:
    """Raw serial on the pty: a read-only command (``TP TV DP DV MD``, ``VE TE TB``) answers the same with or
    without its ``?`` and queues no error; a command that also sets reads only with the ``?``."""
    with serial.Serial(bench.endpoints()["turntable"], 19200, timeout=2.0) as port:

        def ask(line: str) -> str:
            port.write(line.encode() + b"\r")
            reply = port.read_until(b"\r\n")
            assert reply.endswith(b"\r\n"), (line, reply)
            return reply[:-2].decode()

        def silent(line: str) -> None:  # no answer: ask the error queue behind it, on the same line
            assert ask(f"{line};TE?") in ("0", "38"), line

        silent("1MO")
        silent("1PA12.5")
        bench.clock.sleep(3.0)  # 12.5 deg at 20 deg/s, then the servo settles
        for command in READ_ONLY:
            assert ask(command) == ask(f"{command}?"), command
            assert ask("TE") == "0", command
        assert ask("1TP") == "12.50000" and ask("1MD") == "1" and ask("2TP") == "0.00000"
        assert ask("1TP;2TP?;1MD;TE") == "12.50000,0.00000,1,0"  # several on one line, both forms
        assert ask("VE").startswith("ESP300")
        assert ask("1MO?") == "1"  # MO sets (motor on) without its "?"
        port.write(b"1SL;TE?\r")  # SL sets: without a value it is refused, parameter missing
        assert port.read_until(b"\r\n") == b"38\r\n"
        assert ask("2SL?") == "-95.00000" and ask("TE?") == "0"


@pytest.mark.filterwarnings("ignore:It is not known whether this device support SCPI")
def test_pymeasure_esp300_reads_positions_and_states(bench: SerialBench) -> None:
    """pymeasure's ESP300 class (it reads positions with ``1TP``, states with ``MO?``, ``MD?``, ``SN?``,
    ``SL?``): motor on, a move, the position it reports, and an empty error queue after all of it."""
    esp300 = pytest.importorskip("pymeasure.instruments.newport.esp300")
    adapters = pytest.importorskip("pymeasure.adapters")
    adapter = adapters.SerialAdapter(bench.endpoints()["turntable"], baudrate=19200, timeout=2.0,
                                     write_termination="\r", read_termination="\r\n")
    controller = esp300.ESP300(adapter)
    try:
        tilt = controller.y
        assert tilt.units == "degree" and tilt.left_limit == -95.0 and tilt.right_limit == 95.0
        tilt.enable()
        assert tilt.enabled and tilt.position == pytest.approx(0.0)
        tilt.position = -20.0  # 2PA-20
        assert not tilt.motion_done
        for _ in range(100):
            if tilt.motion_done:
                break
            bench.clock.sleep(0.1)
        assert tilt.motion_done
        assert tilt.position == pytest.approx(-20.0, abs=0.002)
        assert controller.x.position == pytest.approx(0.0)
        assert controller.errors == []
        tilt.disable()
        assert not tilt.enabled
    finally:
        adapter.close()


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
