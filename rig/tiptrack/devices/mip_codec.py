"""MIP, the MicroStrain Inertial Protocol (3DM-GX3/GX4/GX5, CV7): packets, checksum, commands and IMU data.

A packet is ``75 65 | descriptor set | payload length | fields | ck1 ck2``; a field is ``length descriptor
data`` where the length counts itself and the descriptor. Multi-byte values are big-endian, floats IEEE-754.
The checksum is Fletcher-16 over the header and the payload: ``a += byte; b += a`` (both modulo 256), sent as
``a, b``. Examples (the conformance tests): ``75 65 0C 02 02 06`` -> ``F0 F7``; ``75 65 01 02 02 03`` ->
``E2 C8``; ``75 65 0C 05 05 11 01 01 01`` -> ``04 1A``.

Commands used here, per descriptor set:

* base 0x01: ping 0x01, set to idle 0x02, get device information 0x03 (reply field 0x81), resume 0x06;
* 3DM 0x0C: poll IMU message 0x01 (option selector u8, 0 = reply with the ACK and the data packet; count u8;
  count x (descriptor u8, reserved u16 = 0)): the device ACKs (``04 F1 01 00`` in set 0x0C), then sends one
  IMU data packet (set 0x80) with the requested fields, in that order, for the current instant; get IMU base
  rate 0x06 (reply 0x83, u16 Hz; the GX3/GX4 form), get base rate of a data set 0x0E (reply 0x8E: set, u16
  Hz), message format 0x0F (function, data set, count, count x (descriptor, u16 decimation); read reply
  0x8F), control data stream 0x11 (function, device selector 1 = IMU or data set 0x80, enable; the read form,
  function 2, has no enable byte (``75 65 0C 04 04 11 02 01 02 0F``) and is answered by the ACK and a 0x85 field
  with the selector and that stream's enable state: ``75 65 0C 08 04 F1 11 00 04 85 01 01 7F 52`` while on).

Every command is answered in its own descriptor set by an ACK/NACK field ``04 F1 <command> <code>`` (0 ok,
1 unknown command, 2 bad checksum, 3 bad parameter, 4 failed, 5 timeout), followed by any reply fields.

IMU data set 0x80: 0x04 scaled accelerometer (3 x f32, g), 0x05 scaled gyro (3 x f32, rad/s), 0x07 delta theta
(3 x f32, rad), 0x08 delta velocity (3 x f32, g*s), 0x14 temperature statistics (3 x f32: minimum, maximum and
mean sensor temperature, degC; the span they cover depends on the device's firmware, see docs/serial-devices.md),
and the shared field 0xD5 reference time (u64, ns). Decoded, 0x14 gives ``temperature_c``, its mean. Every
field but 0xD5 is 3 x f32 (14 bytes with its length and descriptor), 0xD5 is 10.

The stream parser never decodes a packet whose checksum or field structure is wrong: it counts it, drops its
sync bytes and hunts for the next sync, so a short (truncated) packet costs that packet and nothing else.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from itertools import accumulate

import numpy as np

SYNC = b"\x75\x65"
HEADER_LENGTH = 4
CHECKSUM_LENGTH = 2
MAX_PAYLOAD = 255

# Descriptor sets
BASE_SET = 0x01
THREEDM_SET = 0x0C
IMU_DATA_SET = 0x80

# Base commands (set 0x01)
CMD_PING = 0x01
CMD_SET_IDLE = 0x02
CMD_DEVICE_INFO = 0x03
CMD_RESUME = 0x06
REPLY_DEVICE_INFO = 0x81

# 3DM commands (set 0x0C)
CMD_POLL_IMU_MESSAGE = 0x01
POLL_WITH_ACK = 0x00  # option selector of a poll: reply with the ACK and the data packet
CMD_IMU_BASE_RATE = 0x06
REPLY_IMU_BASE_RATE = 0x83
CMD_BASE_RATE = 0x0E
REPLY_BASE_RATE = 0x8E
CMD_MESSAGE_FORMAT = 0x0F
REPLY_MESSAGE_FORMAT = 0x8F
CMD_STREAM_ENABLE = 0x11
REPLY_STREAM_ENABLE = 0x85

# Function selectors of settings commands
FUNCTION_APPLY = 0x01
FUNCTION_READ = 0x02
FUNCTION_SAVE = 0x03
FUNCTION_LOAD = 0x04
FUNCTION_DEFAULT = 0x05

DEVICE_SELECTOR_IMU = 0x01

FIELD_ACK = 0xF1
ACK_OK = 0
NACK_UNKNOWN_COMMAND = 1
NACK_BAD_CHECKSUM = 2
NACK_BAD_PARAMETER = 3
NACK_FAILED = 4
NACK_TIMEOUT = 5
NACK_NAMES = {
    ACK_OK: "ok",
    NACK_UNKNOWN_COMMAND: "unknown command",
    NACK_BAD_CHECKSUM: "bad checksum",
    NACK_BAD_PARAMETER: "bad parameter",
    NACK_FAILED: "command failed",
    NACK_TIMEOUT: "timeout",
}

# IMU data fields (set 0x80)
FIELD_SCALED_ACCEL = 0x04
FIELD_SCALED_GYRO = 0x05
FIELD_DELTA_THETA = 0x07
FIELD_DELTA_VELOCITY = 0x08
FIELD_TEMPERATURE_STATISTICS = 0x14
FIELD_REFERENCE_TIME = 0xD5
VECTOR_FIELDS = (FIELD_SCALED_ACCEL, FIELD_SCALED_GYRO, FIELD_DELTA_THETA, FIELD_DELTA_VELOCITY)
IMU_DATA_FIELDS = VECTOR_FIELDS + (FIELD_TEMPERATURE_STATISTICS, FIELD_REFERENCE_TIME)

STANDARD_GRAVITY = 9.80665  # m/s^2 per g: MIP's accelerometer unit

_VECTOR = struct.Struct(">3f")
_U64 = struct.Struct(">Q")


def fletcher16(data: bytes | bytearray | memoryview) -> bytes:
    """The MIP checksum of ``data`` (header plus payload): two bytes ``a, b``."""
    # b is the sum of the running sums a; both reduce modulo 256 at the end (C-level loops, no per-byte Python)
    return bytes((sum(data) & 0xFF, sum(accumulate(data)) & 0xFF))


class MipFrameError(ValueError):
    """A frame that must not be decoded: ``reason`` is 'checksum', 'short' or 'malformed'."""

    def __init__(self, reason: str, message: str) -> None:
        self.reason = reason
        super().__init__(message)


@dataclass(frozen=True)
class MipField:
    descriptor: int
    data: bytes = b""

    def encode(self) -> bytes:
        if len(self.data) > 253:
            raise ValueError(f"MIP field 0x{self.descriptor:02X}: {len(self.data)} data bytes exceed 253")
        return bytes((len(self.data) + 2, self.descriptor)) + self.data


@dataclass(frozen=True)
class MipPacket:
    descriptor_set: int
    fields: tuple[MipField, ...] = ()

    def encode(self) -> bytes:
        payload = b"".join(f.encode() for f in self.fields)
        if len(payload) > MAX_PAYLOAD:
            raise ValueError(f"MIP payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
        body = SYNC + bytes((self.descriptor_set, len(payload))) + payload
        return body + fletcher16(body)

    def field(self, descriptor: int) -> MipField | None:
        for f in self.fields:
            if f.descriptor == descriptor:
                return f
        return None


def encode_packet(descriptor_set: int, fields: Iterable[tuple[int, bytes]]) -> bytes:
    return MipPacket(descriptor_set, tuple(MipField(d, bytes(p)) for d, p in fields)).encode()


def _split_fields(descriptor_set: int, payload: bytes | memoryview) -> tuple[MipField, ...]:
    fields = []
    offset = 0
    while offset < len(payload):
        length = payload[offset]
        if length < 2 or offset + length > len(payload):
            raise MipFrameError(
                "malformed", f"MIP set 0x{descriptor_set:02X}: field length {length} at offset {offset} does not fit"
            )
        fields.append(MipField(payload[offset + 1], bytes(payload[offset + 2 : offset + length])))
        offset += length
    return tuple(fields)


def decode_frame(frame: bytes | bytearray | memoryview) -> MipPacket:
    """One complete frame (sync to checksum) -> packet; MipFrameError if it is short, corrupt or malformed."""
    frame = memoryview(bytes(frame))
    if len(frame) < HEADER_LENGTH + CHECKSUM_LENGTH or bytes(frame[:2]) != SYNC:
        raise MipFrameError("short", f"MIP frame of {len(frame)} bytes is shorter than a header and checksum")
    total = HEADER_LENGTH + frame[3] + CHECKSUM_LENGTH
    if len(frame) < total:
        raise MipFrameError("short", f"MIP frame of {len(frame)} bytes, its header announces {total}")
    if len(frame) > total:
        raise MipFrameError("malformed", f"MIP frame of {len(frame)} bytes, its header announces {total}")
    expected = fletcher16(frame[: total - 2])
    if bytes(frame[total - 2 : total]) != expected:
        raise MipFrameError(
            "checksum", f"MIP checksum {bytes(frame[total - 2:]).hex(' ')} where {expected.hex(' ')} was due"
        )
    return MipPacket(frame[2], _split_fields(frame[2], frame[HEADER_LENGTH : total - 2]))


@dataclass
class ParserCounters:
    """What a stream parser has seen. Corrupt = bad checksum; malformed = good checksum, bad field layout."""

    packets: int = 0
    corrupt: int = 0
    malformed: int = 0
    skipped_bytes: int = 0

    @property
    def rejected(self) -> int:
        return self.corrupt + self.malformed


@dataclass
class MipStreamParser:
    """Incremental parser for a byte stream: ``feed`` returns the packets completed by the new bytes."""

    counters: ParserCounters = field(default_factory=ParserCounters)
    keep_corrupt: bool = False  # keep the frames that failed the checksum in ``corrupt_frames`` (for NACKs)
    corrupt_frames: list[bytes] = field(default_factory=list)
    _buffer: bytearray = field(default_factory=bytearray)
    _layout: ImuPacketLayout | None = None
    _header: np.ndarray | None = None

    def expect_imu_layout(self, layout: ImuPacketLayout | None) -> None:
        """Decode runs of IMU data packets of this layout in bulk (returned as one ImuDataBlock each); every
        other packet, and any packet of the run that fails its checks, goes the packet-by-packet way."""
        self._layout = layout
        self._header = layout.header() if layout is not None else None

    @property
    def layout(self) -> ImuPacketLayout | None:
        """The layout decoded in bulk (``expect_imu_layout``), or None."""
        return self._layout

    @property
    def pending(self) -> int:
        """Bytes held back (an incomplete packet at the end of the stream so far)."""
        return len(self._buffer)

    def clear(self) -> None:
        self.counters.skipped_bytes += len(self._buffer)
        self._buffer.clear()

    def feed(self, data: bytes | bytearray) -> list[MipPacket | ImuDataBlock]:
        buffer = self._buffer
        buffer += data
        packets: list[MipPacket | ImuDataBlock] = []
        counters = self.counters
        layout, header = self._layout, self._header
        while True:
            start = buffer.find(SYNC)
            if start < 0:
                keep = 1 if buffer[-1:] == SYNC[:1] else 0
                counters.skipped_bytes += len(buffer) - keep
                del buffer[: len(buffer) - keep]
                return packets
            if start:
                counters.skipped_bytes += start
                del buffer[:start]
            if layout is not None and header is not None and len(buffer) >= layout.size:
                consumed, block = take_regular_run(buffer, layout, header)
                if block is not None:
                    packets.append(block)
                    counters.packets += len(block)
                    del buffer[:consumed]
                    continue
            if len(buffer) < HEADER_LENGTH:
                return packets
            total = HEADER_LENGTH + buffer[3] + CHECKSUM_LENGTH
            if len(buffer) < total:
                return packets
            frame = bytes(buffer[:total])
            if fletcher16(frame[:-2]) != frame[-2:]:
                counters.corrupt += 1
                if self.keep_corrupt:
                    self.corrupt_frames.append(frame)
                counters.skipped_bytes += 2
                del buffer[:2]  # hunt for the next sync inside what we took for this packet
                continue
            del buffer[:total]
            try:
                fields = _split_fields(frame[2], frame[HEADER_LENGTH:-2])
            except MipFrameError:
                counters.malformed += 1
                continue
            packets.append(MipPacket(frame[2], fields))
            counters.packets += 1


# ---------------------------------------------------------------------------------------------------- commands


def ping() -> MipPacket:
    return MipPacket(BASE_SET, (MipField(CMD_PING),))


def set_idle() -> MipPacket:
    return MipPacket(BASE_SET, (MipField(CMD_SET_IDLE),))


def get_device_info() -> MipPacket:
    return MipPacket(BASE_SET, (MipField(CMD_DEVICE_INFO),))


def resume() -> MipPacket:
    return MipPacket(BASE_SET, (MipField(CMD_RESUME),))


def get_imu_base_rate() -> MipPacket:
    return MipPacket(THREEDM_SET, (MipField(CMD_IMU_BASE_RATE),))


def get_base_rate(descriptor_set: int = IMU_DATA_SET) -> MipPacket:
    return MipPacket(THREEDM_SET, (MipField(CMD_BASE_RATE, bytes((descriptor_set,))),))


def poll_imu_message(descriptors: Sequence[int], option: int = POLL_WITH_ACK) -> MipPacket:
    """Ask for one IMU data packet with ``descriptors`` (in that order) now; answered by the ACK in set 0x0C,
    then the data packet in set 0x80. Each descriptor goes with a reserved u16, sent as 0."""
    data = bytes((option, len(descriptors))) + b"".join(struct.pack(">BH", d, 0) for d in descriptors)
    return MipPacket(THREEDM_SET, (MipField(CMD_POLL_IMU_MESSAGE, data),))


def message_format(
    entries: Sequence[tuple[int, int]], function: int = FUNCTION_APPLY, descriptor_set: int = IMU_DATA_SET
) -> MipPacket:
    """Set (or, with FUNCTION_READ and no entries, read) the fields and decimations of a data set's message."""
    data = bytes((function, descriptor_set))
    if function == FUNCTION_APPLY:
        data += bytes((len(entries),)) + b"".join(struct.pack(">BH", d, dec) for d, dec in entries)
    return MipPacket(THREEDM_SET, (MipField(CMD_MESSAGE_FORMAT, data),))


def stream_enable(enable: bool, selector: int = DEVICE_SELECTOR_IMU, function: int = FUNCTION_APPLY) -> MipPacket:
    return MipPacket(THREEDM_SET, (MipField(CMD_STREAM_ENABLE, bytes((function, selector, 1 if enable else 0))),))


def read_stream_enable(selector: int = DEVICE_SELECTOR_IMU) -> MipPacket:
    """Read whether a data stream is enabled (function 2, no enable byte): answered by the ACK and a 0x85 field
    ``selector, enabled``."""
    return MipPacket(THREEDM_SET, (MipField(CMD_STREAM_ENABLE, bytes((FUNCTION_READ, selector))),))


def ack_field(command: int, code: int) -> MipField:
    return MipField(FIELD_ACK, bytes((command, code)))


def ack_code(packet: MipPacket, command: int) -> int | None:
    """The ACK/NACK code that ``packet`` carries for ``command``, or None if it does not answer it."""
    for f in packet.fields:
        if f.descriptor == FIELD_ACK and len(f.data) == 2 and f.data[0] == command:
            return f.data[1]
    return None


def parse_message_format_entries(data: bytes) -> list[tuple[int, int]]:
    """The (descriptor, decimation) list after the count byte of a message-format payload or reply (from the
    count byte on; a poll's (descriptor, reserved) list has the same layout)."""
    count = data[0]
    if len(data) != 1 + 3 * count:
        raise MipFrameError("malformed", f"message format: {count} entries need {1 + 3 * count} bytes, got {len(data)}")
    return [struct.unpack_from(">BH", data, 1 + 3 * i) for i in range(count)]


# ------------------------------------------------------------------------------------------------- device info


@dataclass(frozen=True)
class MipDeviceInfo:
    firmware_version: int
    model_name: str
    model_number: str
    serial_number: str
    lot_number: str
    options: str

    _TEXT = 16

    def encode_field(self) -> MipField:
        def text(value: str) -> bytes:
            return value.encode("ascii")[: self._TEXT].rjust(self._TEXT, b" ")

        data = struct.pack(">H", self.firmware_version) + b"".join(
            text(v) for v in (self.model_name, self.model_number, self.serial_number, self.lot_number, self.options)
        )
        return MipField(REPLY_DEVICE_INFO, data)

    @classmethod
    def decode_field(cls, data: bytes) -> MipDeviceInfo:
        if len(data) != 2 + 5 * cls._TEXT:
            raise MipFrameError("malformed", f"device information field of {len(data)} bytes, expected 82")
        (version,) = struct.unpack_from(">H", data)
        texts = [data[2 + i * cls._TEXT : 2 + (i + 1) * cls._TEXT].decode("ascii", "replace").strip() for i in range(5)]
        return cls(version, *texts)


# ---------------------------------------------------------------------------------------------------- IMU data


@dataclass(frozen=True)
class ImuDataRecord:
    """One decoded 0x80 packet; a field the message did not carry is None. SI units except where MIP's own
    (g, g*s) are converted here once: accel and dvel come out in m/s^2 and m/s. From 0x14: ``temperature_c``
    (the mean), ``temperature_min_c`` and ``temperature_max_c``, degC."""

    accel: tuple[float, float, float] | None = None
    gyro: tuple[float, float, float] | None = None
    dtheta: tuple[float, float, float] | None = None
    dvel: tuple[float, float, float] | None = None
    t_ns: int | None = None
    temperature_c: float | None = None
    temperature_min_c: float | None = None
    temperature_max_c: float | None = None


def decode_imu_data(packet: MipPacket) -> ImuDataRecord:
    if packet.descriptor_set != IMU_DATA_SET:
        raise MipFrameError("malformed", f"not an IMU data packet: set 0x{packet.descriptor_set:02X}")
    values: dict[str, object] = {}
    for f in packet.fields:
        d = f.descriptor
        if d in VECTOR_FIELDS:
            if len(f.data) != 12:
                raise MipFrameError("malformed", f"IMU field 0x{d:02X} has {len(f.data)} bytes, expected 12")
            x, y, z = _VECTOR.unpack(f.data)
            if d == FIELD_SCALED_ACCEL:
                values["accel"] = (x * STANDARD_GRAVITY, y * STANDARD_GRAVITY, z * STANDARD_GRAVITY)
            elif d == FIELD_SCALED_GYRO:
                values["gyro"] = (x, y, z)
            elif d == FIELD_DELTA_THETA:
                values["dtheta"] = (x, y, z)
            else:
                values["dvel"] = (x * STANDARD_GRAVITY, y * STANDARD_GRAVITY, z * STANDARD_GRAVITY)
        elif d == FIELD_TEMPERATURE_STATISTICS:
            if len(f.data) != 12:
                raise MipFrameError("malformed", f"temperature statistics field has {len(f.data)} bytes, expected 12")
            low, high, mean = _VECTOR.unpack(f.data)
            values.update(temperature_c=mean, temperature_min_c=low, temperature_max_c=high)
        elif d == FIELD_REFERENCE_TIME:
            if len(f.data) != 8:
                raise MipFrameError("malformed", f"reference time field has {len(f.data)} bytes, expected 8")
            values["t_ns"] = _U64.unpack(f.data)[0]
    return ImuDataRecord(**values)  # type: ignore[arg-type]


@dataclass(frozen=True)
class ImuPacketLayout:
    """The fixed byte layout of an IMU data packet carrying ``descriptors`` in that order: a numpy record type
    for whole runs of such packets (the emulator's encoder and the driver's bulk decoder)."""

    descriptors: tuple[int, ...]

    def __post_init__(self) -> None:
        unknown = [d for d in self.descriptors if d not in IMU_DATA_FIELDS]
        if unknown or not self.descriptors or len(set(self.descriptors)) != len(self.descriptors):
            raise ValueError(f"IMU packet layout: descriptors must be distinct IMU fields, got {self.descriptors}")

    @property
    def dtype(self) -> np.dtype:
        columns: list[tuple] = [("sync", ">u2"), ("set", "u1"), ("length", "u1")]
        for d in self.descriptors:
            columns += [(f"l{d}", "u1"), (f"d{d}", "u1")]
            columns.append((f"v{d}", ">u8") if d == FIELD_REFERENCE_TIME else (f"v{d}", ">f4", (3,)))
        columns.append(("checksum", "u1", (2,)))
        return np.dtype(columns)

    @property
    def payload_length(self) -> int:
        return sum(10 if d == FIELD_REFERENCE_TIME else 14 for d in self.descriptors)

    @property
    def size(self) -> int:
        return HEADER_LENGTH + self.payload_length + CHECKSUM_LENGTH

    def header(self) -> np.ndarray:
        """The bytes every such packet shares (sync, set, length, field lengths and descriptors), and a mask
        of where they are."""
        template = np.zeros(1, dtype=self.dtype)
        self._fill_headers(template)
        raw = template.view(np.uint8)
        mask = np.zeros(self.size, dtype=bool)
        mask[:HEADER_LENGTH] = True
        offset = HEADER_LENGTH
        for d in self.descriptors:
            mask[offset : offset + 2] = True
            offset += 10 if d == FIELD_REFERENCE_TIME else 14
        return np.stack([raw, mask.astype(np.uint8)])

    def _fill_headers(self, packets: np.ndarray) -> None:
        packets["sync"] = 0x7565
        packets["set"] = IMU_DATA_SET
        packets["length"] = self.payload_length
        for d in self.descriptors:
            packets[f"d{d}"] = d
            packets[f"l{d}"] = 10 if d == FIELD_REFERENCE_TIME else 14


def _checksums(raw: np.ndarray) -> np.ndarray:
    """Fletcher-16 of each row (header and payload: every byte but the last two), as an (N, 2) array."""
    body = raw[:, :-2].astype(np.int64)
    weights = np.arange(body.shape[1], 0, -1, dtype=np.int64)  # b = sum over i of (L - i) * byte_i
    return np.stack([body.sum(axis=1) & 0xFF, (body @ weights) & 0xFF], axis=1).astype(np.uint8)


def encode_imu_data_packets(
    descriptors: Sequence[int],
    t_ns: np.ndarray,
    accel: np.ndarray,
    gyro: np.ndarray,
    dtheta: np.ndarray,
    dvel: np.ndarray,
    temperature_c: np.ndarray | None = None,
) -> bytes:
    """Encode N IMU data packets at once (the emulator's hot path), fields in the order of ``descriptors``.
    Inputs are SI (m/s^2, rad/s, rad, m/s, ns); accel and dvel are sent in g and g*s as MIP does.
    ``temperature_c`` (degC) is needed when the descriptors include 0x14: (N, 3) minimum, maximum and mean, or
    (N,) one value that is all three."""
    n = int(t_ns.shape[0])
    if n == 0:
        return b""
    layout = ImuPacketLayout(tuple(descriptors))
    if FIELD_TEMPERATURE_STATISTICS in layout.descriptors:
        if temperature_c is None:
            raise ValueError("IMU data packets with field 0x14 need temperature_c")
        temperature_c = np.asarray(temperature_c)
        if temperature_c.shape not in ((n,), (n, 3)):
            raise ValueError(f"temperature_c must be ({n},) or ({n}, 3), got {temperature_c.shape}")
    sources = {
        FIELD_SCALED_ACCEL: accel / STANDARD_GRAVITY,
        FIELD_SCALED_GYRO: gyro,
        FIELD_DELTA_THETA: dtheta,
        FIELD_DELTA_VELOCITY: dvel / STANDARD_GRAVITY,
        FIELD_TEMPERATURE_STATISTICS: temperature_c if temperature_c is None or temperature_c.ndim == 2
        else temperature_c[:, None],  # (N, 1) fills the three columns
        FIELD_REFERENCE_TIME: t_ns,
    }
    packets = np.zeros(n, dtype=layout.dtype)
    layout._fill_headers(packets)  # noqa: SLF001 - same module
    for d in descriptors:
        packets[f"v{d}"] = sources[d]
    raw = packets.view(np.uint8).reshape(n, layout.size)
    raw[:, -2:] = _checksums(raw)
    return raw.tobytes()


@dataclass(frozen=True)
class ImuDataBlock:
    """A run of consecutive, checksum-verified IMU data packets of one layout, decoded at once (SI units as in
    ImuDataRecord; a field the layout lacks is None). ``temperature_c`` (N,) is the mean of each packet's 0x14
    field, degC."""

    t_ns: np.ndarray | None
    accel: np.ndarray | None
    gyro: np.ndarray | None
    dtheta: np.ndarray | None
    dvel: np.ndarray | None
    temperature_c: np.ndarray | None = None

    def __len__(self) -> int:
        for value in (self.t_ns, self.dtheta, self.dvel, self.gyro, self.accel, self.temperature_c):
            if value is not None:
                return int(value.shape[0])
        return 0

    def select(self, index: slice | np.ndarray) -> ImuDataBlock:
        """The packets at ``index`` (a slice or a boolean mask), every column alike."""
        return ImuDataBlock(*(None if v is None else v[index] for v in
                              (self.t_ns, self.accel, self.gyro, self.dtheta, self.dvel, self.temperature_c)))


def decode_imu_block(layout: ImuPacketLayout, raw: np.ndarray) -> ImuDataBlock:
    packets = raw.reshape(-1).view(layout.dtype)

    def vector(d: int, scale: float = 1.0) -> np.ndarray | None:
        return packets[f"v{d}"].astype(np.float64) * scale if d in layout.descriptors else None

    return ImuDataBlock(
        t_ns=packets[f"v{FIELD_REFERENCE_TIME}"].astype(np.int64) if FIELD_REFERENCE_TIME in layout.descriptors else None,
        accel=vector(FIELD_SCALED_ACCEL, STANDARD_GRAVITY),
        gyro=vector(FIELD_SCALED_GYRO),
        dtheta=vector(FIELD_DELTA_THETA),
        dvel=vector(FIELD_DELTA_VELOCITY, STANDARD_GRAVITY),
        temperature_c=packets[f"v{FIELD_TEMPERATURE_STATISTICS}"][:, 2].astype(np.float64)
        if FIELD_TEMPERATURE_STATISTICS in layout.descriptors else None,
    )


def take_regular_run(buffer: bytearray, layout: ImuPacketLayout, header: np.ndarray) -> tuple[int, ImuDataBlock | None]:
    """The leading run of packets in ``buffer`` that have exactly ``layout`` and a good checksum: how many
    bytes they span, and their decoded block (None if the buffer does not start with one)."""
    size = layout.size
    count = len(buffer) // size
    if count == 0:
        return 0, None
    raw = np.frombuffer(bytes(buffer[: count * size]), dtype=np.uint8).reshape(count, size)
    template, mask = header[0], header[1].astype(bool)
    regular = np.all(raw[:, mask] == template[mask], axis=1)
    regular &= np.all(_checksums(raw) == raw[:, -2:], axis=1)
    run = count if regular.all() else int(np.argmin(regular))
    if run == 0:
        return 0, None
    return run * size, decode_imu_block(layout, raw[:run])
