"""``tiptrack emulate`` as a separate process, driven only by third-party clients:
minimalmodbus reads the chamber's PV, python-can + canopen reads the stage's identity object over SDO, raw
pyserial bytes ping the MIP IMU, read its stream one data packet per sample period, and ask the ESP300 its
version, and the backdoor socket returns the truth.
Nothing here imports a TipTrack driver."""

from __future__ import annotations

import json
import os
import select
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import can
import canopen
import minimalmodbus
import pytest
import serial

pytestmark = pytest.mark.timeout(180)

STARTUP_WALL_S = 90.0  # importing the CLI (its commands' dependencies) is slow on a loaded 2-core machine
REPO = Path(__file__).resolve().parent.parent


def fletcher(data: bytes) -> bytes:
    """MIP checksum (docs/serial-devices.md, the protocols): a += byte; b += a; both uint8, sent a then b."""
    a = b = 0
    for byte in data:
        a = (a + byte) & 0xFF
        b = (b + a) & 0xFF
    return bytes([a, b])


def _first_line(process: subprocess.Popen[bytes], wall_s: float) -> bytes:
    assert process.stdout is not None
    end = time.monotonic() + wall_s
    line = b""
    while not line.endswith(b"\n"):
        left = end - time.monotonic()
        if left <= 0 or process.poll() is not None:
            raise AssertionError(f"no endpoint line from tiptrack emulate (exit {process.poll()}): {line!r}")
        ready, _, _ = select.select([process.stdout], [], [], min(left, 0.5))
        if ready:
            chunk = os.read(process.stdout.fileno(), 65536)
            line += chunk
    return line


@pytest.fixture(scope="module")
def emulate(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict]:
    socket_path = tmp_path_factory.mktemp("emulate") / "backdoor.sock"
    command = [sys.executable, "-m", "tiptrack.cli", "emulate", "--seed", "3", "--speed", "1",
               "--backdoor", str(socket_path)]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=REPO)
    try:
        endpoints = json.loads(_first_line(process, STARTUP_WALL_S))
        yield endpoints
    finally:
        process.send_signal(signal.SIGINT)
        try:
            code = process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            raise
        stderr = process.stderr.read().decode() if process.stderr else ""
        assert code == 0, stderr
    assert not socket_path.exists()  # cleaned up on exit


def test_endpoint_object_has_every_key(emulate: dict) -> None:
    assert {"imu", "imu_gx1", "turntable", "chamber", "stage", "cameras", "backdoor"} <= set(emulate)
    for name in ("imu", "imu_gx1", "turntable", "chamber"):
        assert Path(emulate[name]).exists()
    stage = emulate["stage"]
    assert stage["interface"] == "slcan"
    # the built-in station's stage: three linear carriages and the wrist's two rotary axes
    assert stage["nodes"] == {"x": 1, "y": 2, "z": 3, "roll": 4, "pitch": 5}
    assert {axis: scale["kind"] for axis, scale in stage["axes"].items()} == {
        "x": "linear", "y": "linear", "z": "linear", "roll": "rotary", "pitch": "rotary"}
    assert {"addresses", "netns"} <= set(emulate["cameras"])
    assert Path(emulate["backdoor"]["unix_socket"]).exists()


def test_minimalmodbus_reads_the_chamber_pv(emulate: dict) -> None:
    instrument = minimalmodbus.Instrument(emulate["chamber"], 1)
    instrument.serial.baudrate = 19200
    instrument.serial.timeout = 2.0
    try:
        decimals = instrument.read_register(606)
        pv = instrument.read_register(100, decimals, signed=True)
    finally:
        instrument.serial.close()
    assert decimals == 1
    assert pv == pytest.approx(23.0, abs=0.5)  # the chamber's ambient, PV noise 0.02 degC


def test_canopen_reads_the_stage_identity_object(emulate: dict) -> None:
    stage = emulate["stage"]
    network = canopen.Network()
    network.connect(interface="slcan", channel=stage["port"], bitrate=stage["bitrate"], sleep_after_open=0)
    try:
        for axis, node_id in stage["nodes"].items():
            node = canopen.RemoteNode(node_id, canopen.ObjectDictionary())
            network.add_node(node)
            node.sdo.RESPONSE_TIMEOUT = 2.0
            assert node.sdo.upload(0x1018, 0)[0] == 4  # identity object: vendor, product, revision, serial
            product = int.from_bytes(node.sdo.upload(0x1018, 2)[:4], "little")
            assert product == 0x04020001
            assert node.sdo.upload(0x1008, 0).decode().rstrip("\0") == f"TipTrack stage drive {axis}"
            assert int.from_bytes(node.sdo.upload(0x1000, 0)[:4], "little") & 0xFFFF == 402
    finally:
        network.disconnect()


def _read_until(port: serial.Serial, done, wall_s: float = 5.0) -> bytes:  # noqa: ANN001
    data = b""
    end = time.monotonic() + wall_s
    while not done(data) and time.monotonic() < end:
        select.select([port.fileno()], [], [], 0.1)
        data += port.read(4096)
    return data


def test_raw_mip_ping_is_acknowledged(emulate: dict) -> None:
    assert fletcher(bytes.fromhex("75650C020206")) == bytes.fromhex("F0F7")  # DESIGN.md's check values
    assert fletcher(bytes.fromhex("756501020203")) == bytes.fromhex("E2C8")
    ping = bytes.fromhex("756501020201")  # set 0x01, field (len 2, ping 0x01)
    ack_body = bytes.fromhex("75650104 04F10100")  # field (len 4, ACK 0xF1, echo 0x01, code 0 = ok)
    with serial.Serial(emulate["imu"], 115200, timeout=0) as port:
        port.write(ping + fletcher(ping))
        reply = _read_until(port, lambda d: ack_body + fletcher(ack_body) in d)
    assert ack_body + fletcher(ack_body) in reply


def _mip(descriptor_set: int, payload: str) -> bytes:
    body = bytes([0x75, 0x65, descriptor_set, len(bytes.fromhex(payload))]) + bytes.fromhex(payload)
    return body + fletcher(body)


def test_raw_mip_stream_comes_one_packet_per_sample_period(emulate: dict) -> None:
    """At --speed 1 a 100 Hz stream (delta theta and the reference time) reaches a raw client one data packet at a
    time, 10 ms apart in device time and no faster than that in wall time, as a real unit sends it."""
    commands = [_mip(0x01, "02 02"), _mip(0x0C, "0B 0F 01 80 02 07 00 01 D5 00 01"), _mip(0x0C, "05 11 01 01 01"),
                _mip(0x01, "02 06")]
    stream = bytearray()
    reads: list[tuple[float, int]] = []  # (wall time, stream length after the read)
    with serial.Serial(emulate["imu"], 115200, timeout=0.05) as port:
        for command in commands:
            port.write(command)
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            data = port.read(max(1, port.in_waiting))
            if data:
                stream += data
                reads.append((time.monotonic(), len(stream)))
        port.write(_mip(0x0C, "05 11 01 01 00"))
        port.write(_mip(0x01, "02 02"))
    packets = []  # (reference time ns, the read that completed the packet)
    at = 0
    while (start := stream.find(b"\x75\x65", at)) >= 0 and start + 4 <= len(stream):
        end_offset = start + 6 + stream[start + 3]
        if end_offset > len(stream):
            break
        frame = bytes(stream[start:end_offset])
        assert frame[-2:] == fletcher(frame[:-2]), frame.hex(" ")
        if frame[2] == 0x80:
            assert frame[4:6] == bytes([0x0E, 0x07]) and frame[18:20] == bytes([0x0A, 0xD5])
            read = next(i for i, (_, length) in enumerate(reads) if length >= end_offset)
            packets.append((int.from_bytes(frame[20:28], "big"), read))
        at = end_offset
    assert len(packets) > 50
    assert {b[0] - a[0] for a, b in zip(packets, packets[1:])} == {10_000_000}
    per_read: dict[int, int] = {}
    for _, read in packets:
        per_read[read] = per_read.get(read, 0) + 1
    # two in one read only after the client itself stalled past the emulator's output hold (0.25 s)
    stalled = {read for read in per_read if read and reads[read][0] - reads[read - 1][0] > 0.25}
    assert all(count == 1 for read, count in per_read.items() if read not in stalled), per_read
    wall_s = reads[packets[-1][1]][0] - reads[packets[0][1]][0]
    # never ahead of wall time at speed 1, but for the pacing's catch-up: a world that has fallen behind by less
    # than 0.2 s runs on without sleeping until it is level again (docs/serial-devices.md, "Time and deadlines")
    assert len(packets) - 1 <= (wall_s + 0.2) / 0.01 + 2


def test_esp300_answers_its_version(emulate: dict) -> None:
    with serial.Serial(emulate["turntable"], 19200, timeout=0) as port:
        port.write(b"VE?\r")
        reply = _read_until(port, lambda d: d.endswith(b"\n"))
    assert reply.startswith(b"ESP300") and b"Version" in reply


def test_backdoor_socket_returns_the_truth(emulate: dict) -> None:
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as client:
        client.settimeout(10.0)
        client.connect(emulate["backdoor"]["unix_socket"])
        with client.makefile("rwb") as stream:
            stream.write(b'{"op": "truth"}\n')
            stream.flush()
            reply = json.loads(stream.readline())
    assert reply["ok"] is True
    truth = reply["truth"]
    assert truth["t_ns"] > 0
    assert truth["chamber"]["setpoint_c"] == pytest.approx(23.0)
    assert len(truth["imu"]["gyro_bias_rad_s"]) == 3
    assert set(truth["stage"]["position_m"]) == {"x", "y", "z"}
    assert set(truth["endpoints"]) >= {"imu", "turntable", "chamber", "stage"}


@pytest.mark.skipif(shutil.which("arv-tool-0.8") is None, reason="arv-tool-0.8 (Debian aravis-tools-cli) not installed")
def test_arv_tool_lists_the_emulated_cameras(emulate: dict) -> None:
    """Aravis' own command-line tool, from another process, finds every camera at the address emulate printed."""
    cameras = emulate["cameras"]
    if not cameras.get("addresses"):
        pytest.skip("this core was built without the camera layer")
    if cameras.get("interface") == "fake":
        pytest.skip("in-process fake cameras (no network namespace here): not reachable from another process")
    command = ["arv-tool-0.8"]
    if cameras.get("netns"):
        command = ["nsenter", f"--net={cameras['netns']}", *command]
    listing = subprocess.run(command, capture_output=True, text=True, timeout=60, check=True).stdout
    found = [line for line in listing.splitlines() if line.strip()]
    assert len(found) == len(cameras["addresses"]), listing
    for address in cameras["addresses"]:
        assert address.split(":")[0] in listing, (address, listing)


def test_a_hardware_station_is_refused() -> None:
    from tiptrack.commands.emulate import serve
    from tiptrack.errors import InputError
    from tiptrack.station.config import STATIONS_DIR

    with pytest.raises(InputError, match="hardware station"):
        serve(str(STATIONS_DIR / "bench-example.yaml"), seed=1, speed=1.0, backdoor=None)
