"""Modbus RTU CRC and framing (rig/tiptrack/devices/modbus_rtu.py), the emulated Watlow F4 seen by a third-party master
(minimalmodbus), the F4 driver (watlow_f4.py) with its host-side limits and profile ramps, and the chamber's
lag and overshoot (chamber_physics.py)."""

from __future__ import annotations

import minimalmodbus
import pytest

from tiptrack.devices import modbus_rtu as rtu
from tiptrack.devices.errors import DeviceLimitError, DeviceRejected
from tiptrack.devices.watlow_f4 import WatlowF4Chamber, WatlowF4Config
from tiptrack.emulators.chamber_physics import ChamberPhysics, ChamberSpec
from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig

pytestmark = pytest.mark.timeout(60)


# ------------------------------------------------------------------------------------------------- framing
def test_crc16_modbus_check_values() -> None:
    assert rtu.crc16(b"123456789") == 0x4B37  # the CRC catalogue's check value for CRC-16/MODBUS
    # read 3 holding registers from 0x006B of unit 17: the Modbus serial-line example frame
    assert rtu.with_crc(bytes.fromhex("11 03 00 6B 00 03")) == bytes.fromhex("11 03 00 6B 00 03 76 87")
    assert rtu.with_crc(bytes.fromhex("01 03 00 00 00 0A")) == bytes.fromhex("01 03 00 00 00 0A C5 CD")
    assert rtu.crc_ok(bytes.fromhex("11 03 00 6B 00 03 76 87"))
    assert not rtu.crc_ok(bytes.fromhex("11 03 00 6B 00 03 87 76"))


def test_request_parsing_and_responses() -> None:
    write_many = rtu.with_crc(bytes.fromhex("01 10 01 2C 00 02 04 02 58 FF 38"))
    assert rtu.request_length(write_many[:6]) is None and rtu.request_length(write_many) == len(write_many)
    request = rtu.parse_request(write_many)
    assert (request.function, request.start, request.count, request.values) == (16, 300, 2, (600, 0xFF38))
    assert rtu.write_response(request) == rtu.with_crc(bytes.fromhex("01 10 01 2C 00 02"))
    assert rtu.exception_response(1, 3, 2) == rtu.with_crc(bytes.fromhex("01 83 02"))
    assert rtu.read_response(1, [230, -5]) == rtu.with_crc(bytes.fromhex("01 03 04 00 E6 FF FB"))


# ------------------------------------------------------------------------------------------------ emulator
@pytest.fixture
def bench():
    # a coarse world step (the IMU's samples come in batches of 50) lets the world keep its speed factor
    with SerialBench(SerialBenchConfig(speed=300.0, step_ns=500_000_000, serve_gx1=False)) as running:
        yield running


def test_third_party_master_reads_pv_and_writes_the_setpoint_and_pv_follows(bench: SerialBench) -> None:
    instrument = minimalmodbus.Instrument(bench.endpoints()["chamber"], 1)
    instrument.serial.baudrate = 19200
    instrument.serial.timeout = 1.0
    assert instrument.read_register(606) == 1  # one decimal place
    assert instrument.read_register(901) == 1  # degC
    start = instrument.read_register(100, 1, signed=True)
    assert start == pytest.approx(23.0, abs=0.2)
    t0 = bench.clock.now_s()  # before the write: at 300x a round trip is a few simulated seconds
    instrument.write_register(300, 40.0, 1, functioncode=16, signed=True)
    assert instrument.read_register(300, 1, signed=True) == 40.0
    bench.clock.sleep(120.0)
    later = instrument.read_register(100, 1, signed=True)
    elapsed = bench.clock.now_s() - t0
    # moving toward 40 degC, and no faster than the 5 degC/min heating limit
    assert later > start + 1.0
    assert later - start <= 5.0 / 60.0 * elapsed + 0.2
    with pytest.raises(minimalmodbus.IllegalRequestError):
        instrument.read_register(7777)
    instrument.serial.close()


@pytest.fixture
def chamber(bench: SerialBench):
    driver = WatlowF4Chamber(WatlowF4Config(bench.endpoints()["chamber"]), bench.clock)
    driver.open()
    yield driver
    driver.close()


def test_driver_setpoint_status_units(bench: SerialBench, chamber: WatlowF4Chamber) -> None:
    assert chamber.units_celsius()
    assert chamber.status_name() == "constant"
    chamber.set_setpoint_c(35.5)
    assert chamber.setpoint_c() == pytest.approx(35.5)
    bench.clock.sleep(0.2)  # the controller hands its set point to the physics at the next world step
    assert bench.backdoor.truth()["chamber"]["setpoint_c"] == pytest.approx(35.5, abs=1e-9)


def test_host_limits_refuse_before_sending(bench: SerialBench, chamber: WatlowF4Chamber) -> None:
    server = bench.servers["chamber"]
    before = server.requests
    with pytest.raises(DeviceLimitError):
        chamber.set_setpoint_c(180.0)
    with pytest.raises(DeviceLimitError):
        chamber.ramp_to(60.0, rate_c_per_min=8.0)
    assert server.requests == before


def test_modbus_exception_carries_its_code(chamber: WatlowF4Chamber) -> None:
    with pytest.raises(DeviceRejected) as refused:
        chamber._call(lambda: chamber._instrument.read_register(7777))  # noqa: SLF001 - an unmapped register
    assert refused.value.code == 2


def test_profile_ramp_runs_at_its_rate_then_holds(bench: SerialBench, chamber: WatlowF4Chamber) -> None:
    chamber.ramp_to(33.0, rate_c_per_min=2.0)
    assert chamber.status_name() == "profile running"
    before0 = bench.clock.now_s()
    start = chamber.setpoint_c()
    after0 = bench.clock.now_s()
    bench.clock.sleep(60.0)
    before1 = bench.clock.now_s()
    ramped = chamber.setpoint_c() - start
    after1 = bench.clock.now_s()
    # each reading is taken somewhere inside its own round trip (bracketed in simulated time; at 300x a loaded
    # host's round trip can be seconds of it), and the set point has one decimal
    rate = 2.0 / 60.0
    assert rate * (before1 - after0) - 0.1 <= ramped <= rate * (after1 - before0) + 0.1
    bench.clock.sleep(300.0)  # 10 degC at 2 degC/min takes 5 min
    assert chamber.status_name() == "constant"  # the end step holds the target as the static set point
    assert chamber.setpoint_c() == pytest.approx(33.0)
    chamber.ramp_to(40.0, rate_c_per_min=1.0)
    chamber.terminate_profile()
    assert chamber.status_name() == "constant"


def test_safe_terminates_and_returns_to_ambient(bench: SerialBench, chamber: WatlowF4Chamber) -> None:
    chamber.ramp_to(80.0, rate_c_per_min=5.0)
    chamber.safe()
    assert chamber.status_name() == "constant"
    assert chamber.setpoint_c() == pytest.approx(23.0)


def test_wait_stable_returns_once_settled(chamber: WatlowF4Chamber) -> None:
    chamber.set_setpoint_c(30.0)
    pv = chamber.wait_stable(30.0, tolerance_c=0.3, hold_s=60.0, timeout_s=3600.0)
    assert pv == pytest.approx(30.0, abs=0.3)


# ------------------------------------------------------------------------------------------------- physics
def test_chamber_air_overshoots_and_the_imu_case_lags() -> None:
    physics = ChamberPhysics(ChamberSpec(ambient_c=23.0, pv_noise_c=0.0))
    physics.setpoint_c = 60.0
    step = 1_000_000_000
    air, case = [], []
    for k in range(3600):
        physics.step(k * step, step)
        air.append(physics.air_c)
        case.append(physics.case_c)
    rise = [a - b for a, b in zip(air[1:], air[:-1])]
    assert max(rise) <= 5.0 / 60.0 + 1e-12  # heating-rate limit, per 1 s step
    assert 60.2 < max(air) < 62.0  # underdamped loop: an overshoot, of a realistic size
    first_at_60 = next(i for i, a in enumerate(air) if a >= 59.9)
    assert case[first_at_60] < 55.0  # the case is still far behind when the air arrives
    assert abs(air[-1] - 60.0) < 0.05 and abs(case[-1] - 60.0) < 0.1
