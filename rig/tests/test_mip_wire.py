"""The emulated MIP unit (rig/tiptrack/emulators/imu_mip_server.py) as a third-party client sees it: raw bytes on
its pseudo-terminal through pyserial, framed and checked here (docs/serial-devices.md, the protocols), no
TipTrack codec or driver on the client's side. When the data packets reach the line (each at its own sample
instant, as a real unit sends them), and the read form of the control-data-stream command, byte for byte.

Arrival on the simulated clock is read from the emulator's own note of each write to the line
(``PtyEndpoint.trace_output``): a client's own clock reading after its read can be one world step late, the
emulator's is the instant the bytes went out."""

from __future__ import annotations

import bisect
import threading
import time

import pytest
import serial

from tiptrack.emulators.line_hold import OUTPUT_HOLD_S
from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig
from tiptrack.emulators.sim_clock import MAX_LAG_S

pytestmark = pytest.mark.timeout(60)

PERIOD_NS = 10_000_000  # the emulated unit's 100 Hz base rate


def fletcher(data: bytes) -> bytes:
    a = b = 0
    for byte in data:
        a = (a + byte) & 0xFF
        b = (b + a) & 0xFF
    return bytes([a, b])


def frame(descriptor_set: int, payload: str) -> bytes:
    body = bytes([0x75, 0x65, descriptor_set]) + bytes([len(bytes.fromhex(payload))]) + bytes.fromhex(payload)
    return body + fletcher(body)


def stream_commands(decimation: int) -> list[bytes]:
    """Idle, the message format (delta theta, delta velocity, reference time at ``decimation``), stream on,
    resume."""
    entries = "".join(f"{d:02X} {decimation:04X}" for d in (0x07, 0x08, 0xD5))
    return [frame(0x01, "02 02"), frame(0x0C, f"0E 0F 01 80 03 {entries}"), frame(0x0C, "05 11 01 01 01"),
            frame(0x01, "02 06")]


class Client:
    """Reads the raw line in its own thread, as a serial terminal would, and frames MIP packets: for each one
    its descriptor set, its fields, the offset of its last byte in the stream and the read that completed it."""

    def __init__(self, path: str) -> None:
        self.port = serial.Serial(path, 115200, timeout=0.05)
        self.stream = bytearray()
        self.packets: list[tuple[int, dict[int, bytes], int, int]] = []
        self.reads: list[float] = []  # time.monotonic() of each read that returned bytes
        self._scan = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            data = self.port.read(max(1, self.port.in_waiting))
            if data:
                self.stream += data
                self.reads.append(time.monotonic())
                self._frame(len(self.reads) - 1)

    def _frame(self, read: int) -> None:
        buffer = self.stream
        while True:
            start = buffer.find(b"\x75\x65", self._scan)
            if start < 0 or len(buffer) < start + 4 or len(buffer) < start + 6 + buffer[start + 3]:
                return
            end = start + 6 + buffer[start + 3]
            packet = bytes(buffer[start:end])
            assert packet[-2:] == fletcher(packet[:-2]), packet.hex(" ")
            fields, at = {}, 4
            while at < len(packet) - 2:
                length = packet[at]
                fields[packet[at + 1]] = packet[at + 2 : at + length]
                at += length
            self.packets.append((packet[2], fields, end - 1, read))
            self._scan = end

    def data_packets(self) -> list[tuple[int, int, int]]:
        """(0xD5 reference time in ns, offset of the last byte, read index) of each data packet (set 0x80)."""
        return [(int.from_bytes(fields[0xD5], "big"), last, read)
                for descriptor_set, fields, last, read in list(self.packets) if descriptor_set == 0x80]

    def send(self, command: bytes) -> None:
        self.port.write(command)

    def wait_for_packets(self, count: int, wall_s: float = 30.0) -> None:
        end = time.monotonic() + wall_s
        while len(self.data_packets()) < count:
            assert time.monotonic() < end, f"{len(self.data_packets())} of {count} data packets"
            time.sleep(0.01)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.port.close()


def arrivals(trace: list[tuple[int, float, int]], offsets: list[int]) -> list[tuple[int, int]]:
    """For each stream offset, the write that put it on the line: (its simulated ns, its index)."""
    ends = []
    total = 0
    for _, _, count in trace:
        total += count
        ends.append(total)
    out = []
    for offset in offsets:
        index = bisect.bisect_right(ends, offset)
        out.append((trace[index][0], index))
    return out


def stream_on(bench: SerialBench, decimation: int, count: int) -> tuple[Client, list[tuple[int, int, int]], list]:
    trace = bench.ports["imu"].trace_output()
    client = Client(bench.endpoints()["imu"])
    try:
        for command in stream_commands(decimation):
            client.send(command)
        client.wait_for_packets(count)
        client.send(frame(0x0C, "05 11 01 01 00"))
        packets = client.data_packets()[:count]
    finally:
        client.close()
    return client, packets, list(trace)


@pytest.mark.parametrize(("speed", "release", "decimation"),
                         [(None, "sample", 1), (None, "sample", 4), (5.0, "auto", 1)])
def test_each_data_packet_reaches_the_line_at_its_own_instant(speed: float | None, release: str,
                                                              decimation: int) -> None:
    """On the simulated clock a packet arrives when the clock reads its 0xD5 reference time, one per (decimated)
    sample period, each on its own write (unpaced on request, paced at speed 5 by default)."""
    config = SerialBenchConfig(speed=speed, serve_gx1=False, mip_release=release)
    with SerialBench(config) as bench:
        assert bench.mip_per_sample
        _, packets, trace = stream_on(bench, decimation, 120)
    references = [reference for reference, _, _ in packets]
    landed = arrivals(trace, [last for _, last, _ in packets])
    lag_ms = [(sim - reference) * 1e-6 for (sim, _), reference in zip(landed, references)]
    print(f"[ mip packet timing ] speed {speed}, decimation {decimation}: arrival minus reference "
          f"{min(lag_ms):.1f} to {max(lag_ms):.1f} ms over {len(packets)} packets")
    assert {b - a for a, b in zip(references, references[1:])} == {decimation * PERIOD_NS}
    assert [sim for sim, _ in landed] == references  # arrival - reference = 0 on the simulated clock
    assert len({index for _, index in landed}) == len(landed)  # no two packets on one write


def test_step_release_sends_a_world_step_of_packets_together() -> None:
    """The throughput mode ("step", the default when the world runs unpaced or faster than speed 5): a fine step's
    five packets go out together at its end, each with its own reference time."""
    config = SerialBenchConfig(speed=None, quiet_step_ns=None, serve_gx1=False)
    with SerialBench(config) as bench:
        assert not bench.mip_per_sample
        _, packets, trace = stream_on(bench, 1, 50)
    landed = arrivals(trace, [last for _, last, _ in packets])
    lags = sorted({(sim - reference) // PERIOD_NS for (sim, _), (reference, _, _) in zip(landed, packets)})
    assert lags == [0, 1, 2, 3, 4]  # a 50 ms step's samples leave at its end
    assert {b - a for a, b in zip([p[0] for p in packets], [p[0] for p in packets[1:]])} == {PERIOD_NS}


def test_at_speed_one_the_packets_come_one_at_a_time() -> None:
    """Paced at speed 1 (the default release there): every read the client makes carries at most one data
    packet, and the packets never run ahead of wall time. A read may carry two only after the client itself
    stalled past the line's output hold (then the world goes on without it, as a real unit does)."""
    config = SerialBenchConfig(speed=1.0, serve_gx1=False)
    with SerialBench(config) as bench:
        assert bench.mip_per_sample
        client, packets, trace = stream_on(bench, 1, 100)
    first_read = packets[0][2]
    span_s = client.reads[packets[-1][2]] - client.reads[first_read]
    together = {}
    for _, _, read in packets:
        together[read] = together.get(read, 0) + 1
    stalled = {read for read in together if read > 0 and client.reads[read] - client.reads[read - 1] > OUTPUT_HOLD_S}
    gaps = [client.reads[b] - client.reads[a] for a, b in zip(sorted(together), sorted(together)[1:])]
    print(f"[ mip packet timing ] speed 1: {len(packets)} packets over {span_s:.3f} s of wall time, at most "
          f"{max(together.values())} per read, wall gaps between packet reads {1e3 * min(gaps):.1f} to "
          f"{1e3 * max(gaps):.1f} ms")
    assert all(count == 1 for read, count in together.items() if read not in stalled), together
    # no faster than the sample rate in wall time, but for the pacing's catch-up (a world behind by less than
    # MAX_LAG_S runs on without sleeping until it is level)
    assert len(packets) - 1 <= (span_s + MAX_LAG_S) / (PERIOD_NS * 1e-9) + 2
    landed = arrivals(trace, [last for _, last, _ in packets])
    assert [sim for sim, _ in landed] == [reference for reference, _, _ in packets]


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
