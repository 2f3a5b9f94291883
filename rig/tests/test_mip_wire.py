"""The emulated MIP unit (rig/tiptrack/emulators/imu_mip_server.py) as a third-party client sees it: raw bytes on
its pseudo-terminal through pyserial, framed and checked here (docs/serial-devices.md, the protocols), no
TipTrack codec or driver on the client's side: the read form of the control-data-stream command, byte for
byte."""

from __future__ import annotations

import pytest
import serial

from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig

pytestmark = pytest.mark.timeout(60)


def fletcher(data: bytes) -> bytes:
    a = b = 0
    for byte in data:
        a = (a + byte) & 0xFF
        b = (b + a) & 0xFF
    return bytes([a, b])


def frame(descriptor_set: int, payload: str) -> bytes:
    body = bytes([0x75, 0x65, descriptor_set]) + bytes([len(bytes.fromhex(payload))]) + bytes.fromhex(payload)
    return body + fletcher(body)


# ------------------------------------------------------------------------------------ control data stream
def test_read_form_of_the_stream_command_answers_the_enable_state_byte_for_byte() -> None:
    """0x0C/0x11 function 2 with the selector and no enable byte: the ACK and field 0x85 (selector, enabled),
    off and then on; the form with an enable byte after the selector reads the same; an apply without its enable
    byte, and a selector the unit has no stream for, are NACKed 3."""
    read = bytes.fromhex("75 65 0C 04 04 11 02 01 02 0F")
    assert read == frame(0x0C, "04 11 02 01")
    off = bytes.fromhex("75 65 0C 08 04 F1 11 00 04 85 01 00 7E 51")
    on = bytes.fromhex("75 65 0C 08 04 F1 11 00 04 85 01 01 7F 52")
    assert (off, on) == (frame(0x0C, "04 F1 11 00 04 85 01 00"), frame(0x0C, "04 F1 11 00 04 85 01 01"))
    with SerialBench(SerialBenchConfig(speed=20.0, serve_gx1=False)) as bench:
        with serial.Serial(bench.endpoints()["imu"], 115200, timeout=2.0) as port:

            def ask(command: bytes, answer_length: int) -> bytes:
                port.reset_input_buffer()
                port.write(command)
                return port.read(answer_length)

            assert ask(frame(0x01, "02 02"), 10) == frame(0x01, "04 F1 02 00")  # idle: no stream in the way
            assert ask(read, 14) == off
            assert ask(frame(0x0C, "05 11 01 01 01"), 10) == frame(0x0C, "04 F1 11 00")  # enable (still idle)
            assert ask(read, 14) == on
            assert ask(frame(0x0C, "05 11 02 01 00"), 14) == on  # the byte after the selector is not looked at
            assert ask(frame(0x0C, "04 11 02 80"), 14) == frame(0x0C, "04 F1 11 00 04 85 80 01")  # by data set
            assert ask(frame(0x0C, "04 11 01 01"), 10) == frame(0x0C, "04 F1 11 03")  # apply needs the byte
            assert ask(frame(0x0C, "04 11 02 02"), 10) == frame(0x0C, "04 F1 11 03")  # no such stream
