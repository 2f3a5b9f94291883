"""slcan (Lawicel) framing and CANopen SDO transfers, byte for byte.

The frame examples are the ones printed in adapter manuals (Lawicel CAN232/CANUSB, Titan USB-2CAN, ICP DAS
I-7530): ``t00231199FF`` is id 0x002 with data 11 99 FF, ``t10021133`` id 0x100 with 11 33, ``r0023`` a remote
request for 3 bytes of id 0x002, ``t03F6112233445566`` id 0x03F with 6 bytes. The SDO sequences are CiA 301's:
an expedited upload of 0x1000 is ``40 00 10 00 00 00 00 00`` answered ``43 00 10 00 <4 bytes LE>``, a 2-byte
expedited download ``2B idx sub <2 bytes>`` answered ``60 idx sub``, a segmented upload starts with ``41 idx sub
<size u32>`` (the ICP DAS CAN-8x23 manual's 0x1008 example: ``41 08 10 00 09 00 00 00``), and an abort is
``80 idx sub <code u32 LE>``.
"""

from __future__ import annotations

import select
import time

import pytest
import serial

from tiptrack.emulators.canopen_node402 import Node402
from tiptrack.emulators.slcan_adapter import (
    BELL,
    OK,
    CanFrame,
    SlcanAdapter,
    SlcanAdapterState,
    VirtualCanBus,
    format_frame,
    parse_frame_command,
)
from tiptrack.emulators.sim_clock import SimulatedClock
from tiptrack.emulators.stage_physics import StagePhysics

pytestmark = pytest.mark.timeout(30)


# ------------------------------------------------------------------------------------------------- framing
@pytest.mark.parametrize(
    ("line", "frame"),
    [
        (b"t00231199FF", CanFrame(0x002, bytes([0x11, 0x99, 0xFF]))),
        (b"t10021133", CanFrame(0x100, bytes([0x11, 0x33]))),
        (b"t03F6112233445566", CanFrame(0x03F, bytes.fromhex("112233445566"))),
        (b"T0000010021133", CanFrame(0x100, bytes([0x11, 0x33]), extended=True)),
        (b"r0023", CanFrame(0x002, b"", remote=True, dlc=3)),
        (b"R1FFFFFFF0", CanFrame(0x1FFFFFFF, b"", extended=True, remote=True, dlc=0)),
        (b"t7FF0", CanFrame(0x7FF, b"")),
    ],
)
def test_documented_frames_parse_and_format_back(line: bytes, frame: CanFrame) -> None:
    assert parse_frame_command(line) == frame
    assert format_frame(frame) == line + b"\r"


@pytest.mark.parametrize(
    "line",
    [b"t12", b"t0029", b"t00231199", b"t002311999FF", b"tG001", b"t8000", b"T200000000", b"t0021ZZ", b"x0010",
     b"r0021AA"],
)
def test_malformed_frames_are_refused(line: bytes) -> None:
    with pytest.raises(ValueError):
        parse_frame_command(line)


def test_time_stamps_are_four_hex_digits_of_milliseconds_modulo_a_minute() -> None:
    assert format_frame(CanFrame(0x123, b"\x01"), timestamp_ms=61_234) == b"t123101" + b"04D2" + b"\r"


# ----------------------------------------------------------------------------------- the command interpreter
class Recorder:
    def __init__(self) -> None:
        self.frames: list[CanFrame] = []

    def __call__(self, frame: CanFrame) -> None:
        self.frames.append(frame)


def _adapter() -> tuple[SlcanAdapterState, Recorder]:
    bus = VirtualCanBus(500_000)
    far_end = Recorder()
    bus.attach(far_end)
    return SlcanAdapterState(bus=bus, bitrate=500_000), far_end


def test_command_answers_follow_the_lawicel_protocol() -> None:
    adapter, far_end = _adapter()
    answers = [adapter.handle(cmd, None) for cmd in
               (b"V", b"N", b"F", b"S6", b"O", b"O", b"S4", b"t10021133", b"T0000010021133", b"r0023", b"F", b"C",
                b"", b"Q", b"t1000")]
    assert answers == [b"V1013\r", b"NT1P5\r", BELL, OK, OK, BELL, BELL, b"z\r", b"Z\r", b"z\r", b"F00\r", OK,
                       OK, BELL, BELL]
    assert far_end.frames == [CanFrame(0x100, b"\x11\x33"), CanFrame(0x100, b"\x11\x33", extended=True),
                              CanFrame(0x002, b"", remote=True, dlc=3)]
    assert adapter.stats.errors == 5


def test_a_frame_nobody_acknowledges_sets_the_bus_error_flags() -> None:
    adapter, far_end = _adapter()
    assert adapter.handle(b"O", None) == OK
    adapter.bus.cable_connected = False
    assert adapter.handle(b"t00231199FF", None) == b"z\r"
    assert far_end.frames == []
    assert adapter.handle(b"F", None) == b"FA4\r"  # bus error | error passive | error warning
    assert adapter.handle(b"F", None) == b"F00\r"  # reading clears them


def test_a_wrong_bit_rate_reaches_nobody() -> None:
    adapter, far_end = _adapter()
    assert [adapter.handle(c, None) for c in (b"S4", b"O", b"t10021133")] == [OK, OK, b"z\r"]
    assert far_end.frames == [] and adapter.stats.unacknowledged == 1


def test_listen_only_refuses_to_send() -> None:
    adapter, far_end = _adapter()
    assert [adapter.handle(c, None) for c in (b"L", b"t10021133")] == [OK, BELL]
    assert far_end.frames == []


class LineCatcher:
    """Stands in for the adapter's pty endpoint: what the adapter hands to the host."""

    def __init__(self) -> None:
        self.lines: list[bytes] = []

    def send(self, data: bytes) -> None:
        self.lines.append(data)


def test_a_sync_and_the_frames_after_it_reach_the_host_once_the_clock_reads_the_sync() -> None:
    """While SYNCs pass, a frame goes to the host once its end on the bus is within a SYNC period of the clock,
    and not before the clock reads the latest SYNC before that end. The first step after SYNC production starts
    can be shorter than a period (3.750 s to a SYNC at 3.752 s): the drive sends that SYNC and its TPDO during
    the step, while the clock still reads 3.750 s, and their ends are within 4 ms of it."""
    bus, clock = VirtualCanBus(1_000_000), SimulatedClock(speed=None)
    adapter, host = SlcanAdapter(bus, clock), LineCatcher()
    adapter.state.is_open = True
    drive = Recorder()
    bus.attach(drive)
    bus.announce_sync(drive, 4_000_000)
    clock.advance(3_750_000_000)
    for instant_ns in (3_752_000_000, 3_756_000_000):
        bus.transmit(CanFrame(0x080), drive, at_ns=instant_ns)  # the SYNC, then the drive's TPDO behind it
        bus.transmit(CanFrame(0x181, bytes(6)), drive, at_ns=instant_ns)
    adapter.on_tick(host)  # type: ignore[arg-type]
    assert host.lines == []  # at 3.750 s: neither SYNC has come yet
    clock.advance(2_000_000)
    adapter.on_tick(host)  # type: ignore[arg-type]
    assert host.lines == [b"t0800\r", b"t1816000000000000\r"]  # at 3.752 s: the first SYNC and its TPDO only
    clock.advance(4_000_000)
    adapter.on_tick(host)  # type: ignore[arg-type]
    assert host.lines[2:] == [b"t0800\r", b"t1816000000000000\r"]
    adapter.stop()


# ---------------------------------------------------------------------------------------- over the pty
class Wire:
    """Raw access to the adapter's pseudo-terminal, as a terminal program would have."""

    def __init__(self, port: str) -> None:
        self.serial = serial.Serial(port, timeout=0)

    def send(self, text: str) -> None:
        self.serial.write(text.encode("ascii"))

    def read_lines(self, count: int, wall_s: float = 2.0) -> list[bytes]:
        """The next ``count`` answers (each ending in CR or BELL)."""
        lines: list[bytes] = []
        buffer = bytearray()
        end = time.monotonic() + wall_s
        while len(lines) < count and time.monotonic() < end:
            select.select([self.serial.fileno()], [], [], 0.05)
            buffer += self.serial.read(4096)
            while True:
                cuts = [i for i in (buffer.find(b"\r"), buffer.find(b"\a")) if i >= 0]
                if not cuts:
                    break
                cut = min(cuts) + 1
                lines.append(bytes(buffer[:cut]))
                del buffer[:cut]
        return lines

    def sdo(self, request_hex: str, node: int = 1) -> bytes:
        """Send one SDO request and return the response's 8 data bytes."""
        self.send(f"t{0x600 + node:03X}8{request_hex.replace(' ', '').upper()}\r")
        ack, response = self.read_lines(2)
        assert ack == b"z\r"
        assert response.startswith(f"t{0x580 + node:03X}8".encode())
        return bytes.fromhex(response[5:21].decode())

    def close(self) -> None:
        self.serial.close()


@pytest.fixture()
def wire():
    bus = VirtualCanBus(500_000)
    physics = StagePhysics()
    node = Node402(1, physics.axis("x"), bus, label="x")
    adapter = SlcanAdapter(bus, SimulatedClock(speed=None))
    client = Wire(adapter.start())
    client.send("C\rS6\rO\r")
    assert client.read_lines(3) == [OK, OK, OK]
    yield client, node, adapter
    client.close()
    adapter.stop()


def test_version_serial_and_errors_over_the_pty(wire) -> None:
    client, _, _ = wire
    client.send("V\rN\rS6\rZ1\rhello\r")
    assert client.read_lines(5) == [b"V1013\r", b"NT1P5\r", BELL, BELL, BELL]  # S and Z need a closed channel


def test_sdo_expedited_upload_of_the_device_type(wire) -> None:
    client, _, _ = wire
    client.send("t60184000100000000000\r")
    # 0x00020192: CiA 402 (0x0192), servo drive (additional information 0x0002)
    assert client.read_lines(2) == [b"z\r", b"t581843001000920102 00\r".replace(b" ", b"")]


def test_sdo_expedited_downloads_drive_the_state_machine(wire) -> None:
    client, node, _ = wire
    assert client.sdo("40 41 60 00 00 00 00 00") == bytes.fromhex("4B41600040020000")  # 0x0240 switch on disabled
    assert client.sdo("2B 40 60 00 06 00 00 00") == bytes.fromhex("6040600000000000")  # shutdown
    assert client.sdo("40 41 60 00 00 00 00 00") == bytes.fromhex("4B41600031020000")  # 0x0231 ready to switch on
    assert client.sdo("2F 60 60 00 01 00 00 00") == bytes.fromhex("6060600000000000")  # 1 byte: profile position
    assert client.sdo("40 61 60 00 00 00 00 00") == bytes.fromhex("4F61600001000000")
    assert client.sdo("23 7A 60 00 40 42 0F 00") == bytes.fromhex("607A600000000000")  # 4 bytes: 1 000 000 counts
    assert node.od[0x607A, 0].value == 1_000_000
    # a download without the size bit: the object's own size (0x6040: 2 bytes) is taken
    assert client.sdo("22 40 60 00 07 00 00 00") == bytes.fromhex("6040600000000000")
    assert node.state.name == "SWITCHED_ON"


def test_sdo_segmented_upload_of_the_device_name(wire) -> None:
    client, _, _ = wire
    name = b"TipTrack stage drive x"
    assert client.sdo("40 08 10 00 00 00 00 00") == bytes([0x41, 0x08, 0x10, 0x00, len(name), 0, 0, 0])
    received, toggle = b"", 0
    while True:
        segment = client.sdo(f"{0x60 | toggle << 4:02X} 00 00 00 00 00 00 00")
        assert segment[0] >> 5 == 0 and (segment[0] >> 4) & 1 == toggle
        unused = (segment[0] >> 1) & 7
        received += segment[1:8 - unused]
        toggle ^= 1
        if segment[0] & 1:
            break
    assert received == name
    assert segment[0] == 0x1D  # toggle 1, 6 bytes unused, last: 22 = 7 + 7 + 7 + 1


def test_sdo_segmented_download_then_read_back(wire) -> None:
    client, node, _ = wire
    label = b"x-axis lin"
    assert client.sdo(f"21 00 21 00 {len(label):02X} 00 00 00") == bytes.fromhex("6000210000000000")
    assert client.sdo("00 " + label[:7].hex(" ")) == bytes.fromhex("2000000000000000")
    last = label[7:]
    command = 0x10 | ((7 - len(last)) << 1) | 1
    assert client.sdo(f"{command:02X} " + last.hex(" ") + " 00" * (7 - len(last))) == bytes.fromhex("3000000000000000")
    assert node.od[0x2100, 0].value == label.decode()


@pytest.mark.parametrize(
    ("request_hex", "abort"),
    [
        ("40 FF 2F 00 00 00 00 00", "80 FF 2F 00 00 00 02 06"),  # no such object 0x06020000
        ("40 18 10 07 00 00 00 00", "80 18 10 07 11 00 09 06"),  # no sub-index 7: 0x06090011
        ("2B 41 60 00 00 00 00 00", "80 41 60 00 02 00 01 06"),  # statusword is read-only: 0x06010002
        ("2F 40 60 00 06 00 00 00", "80 40 60 00 10 00 07 06"),  # 1 byte into UNSIGNED16: 0x06070010
        ("2F 60 60 00 03 00 00 00", "80 60 60 00 30 00 09 06"),  # mode 3 not supported: 0x06090030
        ("23 7A 60 00 00 2D 31 01 ", "80 7A 60 00 31 00 09 06"),  # 20 000 000 counts = 2 m: 0x06090031 too high
        ("23 7A 60 00 FF FF FF FF", "80 7A 60 00 32 00 09 06"),  # -1 count: 0x06090032 too low
        ("A4 00 10 00 00 00 00 00", "80 00 10 00 01 00 04 05"),  # block upload refused: 0x05040001
        ("60 00 00 00 00 00 00 00", "80 00 00 00 01 00 04 05"),  # a segment without a transfer: 0x05040001
    ],
)
def test_sdo_aborts_carry_the_documented_codes(wire, request_hex: str, abort: str) -> None:
    client, _, _ = wire
    assert client.sdo(request_hex) == bytes.fromhex(abort)


def test_sdo_toggle_error_aborts_the_transfer(wire) -> None:
    client, _, _ = wire
    assert client.sdo("40 08 10 00 00 00 00 00")[0] == 0x41
    assert client.sdo("70 00 00 00 00 00 00 00") == bytes.fromhex("8008100000000305")  # 0x05030000


def test_nmt_boot_up_heartbeat_and_stopped_state(wire) -> None:
    client, node, _ = wire
    client.send("t000281 01\r".replace(" ", ""))  # reset node 1
    assert client.read_lines(2) == [b"z\r", b"t701100\r"]  # boot-up
    client.send("t00020201\r")  # stop node 1: SDO is no longer served
    assert client.read_lines(1) == [b"z\r"]
    client.send("t60184000100000000000\r")
    assert client.read_lines(2, wall_s=0.3) == [b"z\r"]
    client.send("r7011\r")  # node guarding: toggle 0, state 4 (stopped)
    assert client.read_lines(2) == [b"z\r", b"t701104\r"]
    client.send("t00020101\r")  # start
    assert client.read_lines(1) == [b"z\r"]
    assert client.sdo("2B 17 10 00 64 00 00 00") == bytes.fromhex("6017100000000000")  # heartbeat every 100 ms
    node.step(0, 100_000_000)
    assert client.read_lines(1) == [b"t701105\r"]  # heartbeat: operational


def test_closing_the_channel_stops_frames_and_unplugging_kills_the_port(wire) -> None:
    client, node, adapter = wire
    client.send("C\r")
    assert client.read_lines(1) == [OK]
    node.inject_fault(0x2310)  # an EMCY while closed is not forwarded
    assert client.read_lines(1, wall_s=0.2) == []
    adapter.unplug()
    end = time.monotonic() + 5.0  # the endpoint thread closes the pty when it next runs (later on a loaded machine)
    while adapter.endpoint.connected and time.monotonic() < end:
        time.sleep(0.01)
    assert not adapter.endpoint.connected
    with pytest.raises(serial.SerialException):
        client.send("O\r")
        client.read_lines(1, wall_s=0.2)
