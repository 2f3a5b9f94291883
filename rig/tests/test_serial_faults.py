"""Every injected fault gives the typed error it should, within its deadline, or is recovered from where that is
right (a resend after a garbled frame). Faults go in through the backdoor (rig/tiptrack/emulators/backdoor.py), in
process and over its JSON socket. pytest-timeout bounds every test, so a hang fails instead of blocking."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from tiptrack.devices import mip_codec as mip
from tiptrack.devices.errors import DeviceDisconnected, DeviceFault, DeviceProtocolError, DeviceRejected, DeviceTimeout
from tiptrack.devices.esp300 import Esp300Config, Esp300Table
from tiptrack.devices.imu_gx1 import Gx1Imu, Gx1ImuConfig
from tiptrack.devices.imu_mip import MipImu, MipImuConfig
from tiptrack.devices.watlow_f4 import WatlowF4Chamber, WatlowF4Config
from tiptrack.emulators.backdoor import BackdoorSocket
from tiptrack.emulators.faults import (
    ChamberOvershoot,
    ChamberStuck,
    DelayBytes,
    Direction,
    Disconnect,
    DropBytes,
    ErrorReply,
    GarbleBytes,
)
from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig

pytestmark = pytest.mark.timeout(60)

TIMEOUT_S = 0.5  # every driver's per-exchange deadline here, run time
SPEED = 5.0
# A deadline never passes before TIMEOUT_S of run time (tiptrack.devices.deadline). It is noticed within the last
# wait at the simulated clock's wall floor (50 ms), plus the time a loaded machine keeps the driver thread
# waiting (HOST_LATENCY_S; one exchange per call here, so less than the stage's in test_canopen_stage.py), both
# turned into run time by the speed factor.
HOST_LATENCY_S = 0.25
SLACK_S = (0.05 + HOST_LATENCY_S) * SPEED + 0.05


@pytest.fixture
def bench():
    with SerialBench(SerialBenchConfig(speed=SPEED)) as running:
        yield running


def _elapsed_s(bench: SerialBench, start_ns: int) -> float:
    return (bench.clock.now_ns() - start_ns) * 1e-9


@pytest.fixture
def imu(bench: SerialBench):
    driver = MipImu(MipImuConfig(bench.endpoints()["imu"], timeout_s=TIMEOUT_S), bench.clock)
    driver.open()
    yield driver
    driver.close()


# ------------------------------------------------------------------------------------------------------ MIP
def test_mip_garbled_reply_is_resent_and_recovers(bench: SerialBench, imu: MipImu) -> None:
    bench.backdoor.inject("imu", GarbleBytes(count=1, skip=6))  # a payload byte of the next reply
    imu.ping()
    assert imu.resends == 1
    assert bench.backdoor.truth()["endpoints"]["imu"]["faults"]["garbled"] == 1


def test_mip_garbled_command_draws_nack_2_and_the_resend_recovers(bench: SerialBench, imu: MipImu) -> None:
    bench.backdoor.inject("imu", GarbleBytes(count=1, skip=6, direction=Direction.TO_DEVICE))
    assert imu.base_rate_hz() == 100
    assert imu.resends == 1


def test_mip_nack_raises_rejected_with_the_device_code(bench: SerialBench, imu: MipImu) -> None:
    bench.backdoor.inject("imu", ErrorReply(code=mip.NACK_BAD_PARAMETER, command=mip.CMD_MESSAGE_FORMAT))
    with pytest.raises(DeviceRejected) as refused:
        imu.start_stream(100.0)
    assert refused.value.code == mip.NACK_BAD_PARAMETER


def test_mip_dropped_reply_times_out_within_the_deadline(bench: SerialBench, imu: MipImu) -> None:
    bench.backdoor.inject("imu", DropBytes(count=200))
    start = bench.clock.now_ns()
    with pytest.raises(DeviceTimeout):
        imu.ping()
    assert TIMEOUT_S <= _elapsed_s(bench, start) <= TIMEOUT_S + SLACK_S


def test_mip_delay_inside_the_deadline_succeeds_beyond_it_times_out(bench: SerialBench, imu: MipImu) -> None:
    bench.backdoor.inject("imu", DelayBytes(seconds=0.2 * TIMEOUT_S))
    imu.ping()
    bench.backdoor.inject("imu", DelayBytes(seconds=4 * TIMEOUT_S))
    with pytest.raises(DeviceTimeout):
        imu.ping()


def test_mip_disconnect_raises_disconnected(bench: SerialBench, imu: MipImu) -> None:
    bench.backdoor.inject("imu", Disconnect())
    bench.clock.sleep(0.5)
    with pytest.raises(DeviceDisconnected):
        imu.ping()
        imu.ping()


def test_mip_corrupt_stream_packet_is_counted_skipped_and_shows_as_one_missing_sample(
    bench: SerialBench, imu: MipImu
) -> None:
    imu.start_stream(100.0)
    imu.read(20)
    bench.backdoor.inject("imu", GarbleBytes(count=1, skip=20))  # inside the next data packet's payload
    batch = imu.read(100)
    statistics = imu.statistics
    assert statistics.rejected_frames == 1
    assert statistics.missing_samples == 1 and statistics.out_of_order == 0
    steps = set((batch.t_ns[1:] - batch.t_ns[:-1]).tolist())
    assert steps <= {10_000_000, 20_000_000}  # one gap where the corrupt packet was skipped, nothing else
    imu.safe()


# --------------------------------------------------------------------------------------------------- ESP300
@pytest.fixture
def table(bench: SerialBench):
    driver = Esp300Table(Esp300Config(bench.endpoints()["turntable"], timeout_s=TIMEOUT_S), bench.clock)
    driver.open()
    yield driver
    driver.close()


def test_esp300_garbled_answer_is_asked_again(bench: SerialBench, table: Esp300Table) -> None:
    bench.backdoor.inject("turntable", GarbleBytes(count=1, skip=0))  # the first character of the answer
    assert table.position_deg(1) == pytest.approx(0.0)
    assert table.requeries == 1


def test_esp300_garbled_error_queue_read_is_not_repeated(bench: SerialBench, table: Esp300Table) -> None:
    bench.backdoor.inject("turntable", GarbleBytes(count=1, skip=0))
    with pytest.raises(DeviceProtocolError):
        table.motor_on(1)


def test_esp300_injected_error_code_is_raised(bench: SerialBench, table: Esp300Table) -> None:
    bench.backdoor.inject("turntable", ErrorReply(code=102, command="MO"))  # axis 1: amplifier fault
    with pytest.raises(DeviceRejected) as refused:
        table.motor_on(1)
    assert refused.value.code == 102


def test_esp300_dropped_answer_times_out(bench: SerialBench, table: Esp300Table) -> None:
    bench.backdoor.inject("turntable", DropBytes(count=100))
    with pytest.raises(DeviceTimeout):
        table.velocity_dps(1)


def test_esp300_dropped_command_byte_times_out_then_the_next_exchange_is_clean(
    bench: SerialBench, table: Esp300Table
) -> None:
    bench.backdoor.inject("turntable", DropBytes(count=1, skip=4, direction=Direction.TO_DEVICE))  # the CR
    with pytest.raises(DeviceTimeout):
        table.position_deg(1)
    # the half command is completed by the next line and refused as unknown; the driver reports that code
    with pytest.raises(DeviceRejected):
        table.motor_on(1)
    table.motor_on(1)  # and then works again


def test_esp300_disconnect(bench: SerialBench, table: Esp300Table) -> None:
    bench.backdoor.inject("turntable", Disconnect())
    bench.clock.sleep(0.5)
    with pytest.raises(DeviceDisconnected):
        table.position_deg(1)
        table.position_deg(1)


# --------------------------------------------------------------------------------------------- Watlow F4
@pytest.fixture
def chamber(bench: SerialBench):
    driver = WatlowF4Chamber(WatlowF4Config(bench.endpoints()["chamber"], timeout_s=TIMEOUT_S), bench.clock)
    driver.open()
    yield driver
    driver.close()


def test_f4_garbled_response_is_retried(bench: SerialBench, chamber: WatlowF4Chamber) -> None:
    bench.backdoor.inject("chamber", GarbleBytes(count=1, skip=3))  # a data byte: the CRC fails
    assert chamber.temperature_c() == pytest.approx(23.0, abs=0.2)
    assert chamber.retried == 1


def test_f4_exception_response_carries_its_code(bench: SerialBench, chamber: WatlowF4Chamber) -> None:
    bench.backdoor.inject("chamber", ErrorReply(code=4, command=300))
    with pytest.raises(DeviceRejected) as refused:
        chamber.set_setpoint_c(30.0)
    assert refused.value.code == 4


def test_f4_no_answer_times_out(bench: SerialBench, chamber: WatlowF4Chamber) -> None:
    bench.backdoor.inject("chamber", DropBytes(count=50))
    with pytest.raises(DeviceTimeout):
        chamber.temperature_c()


def test_f4_disconnect(bench: SerialBench, chamber: WatlowF4Chamber) -> None:
    bench.backdoor.inject("chamber", Disconnect())
    bench.clock.sleep(0.5)
    with pytest.raises(DeviceDisconnected):
        chamber.temperature_c()
        chamber.temperature_c()


@pytest.fixture
def fast_bench():
    # minutes of chamber time in about a second; steps well under the 1 s Modbus deadline, so that a step the
    # world takes while the emulator's thread waits for the CPU costs a fraction of it (rig/tiptrack/emulators/line_hold.py)
    with SerialBench(SerialBenchConfig(speed=250.0, step_ns=250_000_000, serve_gx1=False)) as running:
        yield running


def test_stuck_chamber_is_a_fault(fast_bench: SerialBench) -> None:
    chamber = WatlowF4Chamber(WatlowF4Config(fast_bench.endpoints()["chamber"], stuck_window_s=120.0), fast_bench.clock)
    chamber.open()
    chamber.set_setpoint_c(40.0)
    fast_bench.clock.sleep(30.0)
    fast_bench.backdoor.inject("chamber", ChamberStuck())
    with pytest.raises(DeviceFault, match="stuck"):
        chamber.wait_stable(40.0, tolerance_c=0.5, hold_s=60.0, timeout_s=3600.0)
    chamber.close()


def test_overshooting_chamber_is_a_fault(fast_bench: SerialBench) -> None:
    fast_bench.backdoor.inject("chamber", ChamberOvershoot(damping_ratio=0.1))
    chamber = WatlowF4Chamber(WatlowF4Config(fast_bench.endpoints()["chamber"], overshoot_limit_c=2.0), fast_bench.clock)
    chamber.open()
    chamber.set_setpoint_c(30.0)
    with pytest.raises(DeviceFault, match="overshoots"):
        chamber.wait_stable(30.0, tolerance_c=0.3, hold_s=60.0, timeout_s=3600.0)
    chamber.close()


# ---------------------------------------------------------------------------------------------- 3DM-GX1
def test_gx1_garbled_reply_is_resent_and_ignored_command_times_out(bench: SerialBench) -> None:
    imu = Gx1Imu(Gx1ImuConfig(bench.endpoints()["imu_gx1"], timeout_s=TIMEOUT_S), bench.clock)
    imu.open()
    bench.backdoor.inject("imu_gx1", GarbleBytes(count=1, skip=2))
    assert 10.0 < imu.temperature_c() < 40.0
    assert imu.resends == 1
    bench.backdoor.inject("imu_gx1", ErrorReply(code=0, command=0x07))  # the unit has no NACK: it stays silent
    with pytest.raises(DeviceTimeout):
        imu.temperature_c()
    imu.close()


# ------------------------------------------------------------------------------------------ backdoor socket
def test_backdoor_socket_reads_truth_and_injects(bench: SerialBench, imu: MipImu, tmp_path: Path) -> None:
    server = BackdoorSocket(bench.backdoor, str(tmp_path / "backdoor.sock"))
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as client:
            client.settimeout(5.0)
            client.connect(server.path)
            stream = client.makefile("rwb")

            def call(request: dict) -> dict:
                stream.write((json.dumps(request) + "\n").encode())
                stream.flush()
                return json.loads(stream.readline())

            truth = call({"op": "truth"})
            assert truth["ok"] and set(truth["truth"]["endpoints"]) == {"imu", "imu_gx1", "turntable", "chamber"}
            assert call({"op": "inject", "endpoint": "imu", "fault": {"type": "GarbleBytes", "skip": 6}})["ok"]
            imu.ping()
            assert imu.resends == 1
            assert not call({"op": "inject", "endpoint": "imu", "fault": {"type": "Nonsense"}})["ok"]
    finally:
        server.close()


def test_drivers_do_not_import_the_emulators() -> None:
    code = (
        "import sys, tiptrack.devices.imu_mip, tiptrack.devices.imu_gx1, tiptrack.devices.esp300, "
        "tiptrack.devices.watlow_f4, tiptrack.devices.interfaces; "
        "print(sorted(m for m in sys.modules if m.startswith('tiptrack.emulators')))"
    )
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=30)
    assert result.stdout.strip() == "[]"
