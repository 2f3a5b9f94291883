"""The MicroStrain 3DM-GX1 binary protocol (the thesis' IMU): one command byte, fixed-length replies.

38400 baud 8N1. A reply starts with the command byte it answers (the header), carries big-endian 16-bit words
and ends with a 16-bit checksum: the header byte plus every 16-bit word (as unsigned), modulo 65536.

| command | bytes sent | reply | reply words |
|---|---|---|---|
| 0x03 instantaneous vectors | ``03`` | 23 | mag x,y,z, accel x,y,z, rate x,y,z (int16), timer ticks |
| 0x07 temperature | ``07`` | 7 | temperature (raw), timer ticks |
| 0x10 continuous mode | ``10 00 <command>`` | 7 | the command byte, timer ticks; then ``<command>``'s reply at every sample; ``10 00 00`` stops |
| 0x28 read EEPROM | ``28 <address hi> <address lo>`` | 7 | value, timer ticks |
| 0xF0 firmware version | ``F0`` | 5 | version |
| 0xF1 serial number | ``F1`` | 5 | serial number |

Scaling: value = raw / (32768000 / GainScale), with the gain scales read from EEPROM (gyro 130, accel 230,
magnetometer 232); rate in rad/s, acceleration in g, field in gauss. Temperature: T = (raw * 5/65536 - 0.5) *
100 degC. Timer ticks count 6.5536 ms and wrap at 65536 (about 429.5 s).

The 3DM-GX1 has no sync pattern: a continuous stream is framed by its header byte, its fixed length and its
checksum. The stream parser only yields frames whose checksum holds; after a bad candidate it slides one byte.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass, field

CMD_INSTANT_VECTORS = 0x03
CMD_CAPTURE_GYRO_BIAS = 0x06
CMD_TEMPERATURE = 0x07
CMD_CONTINUOUS = 0x10
CMD_READ_EEPROM = 0x28
CMD_FIRMWARE_VERSION = 0xF0
CMD_SERIAL_NUMBER = 0xF1

REPLY_LENGTH = {
    CMD_INSTANT_VECTORS: 23,
    CMD_CAPTURE_GYRO_BIAS: 5,
    CMD_TEMPERATURE: 7,
    CMD_CONTINUOUS: 7,
    CMD_READ_EEPROM: 7,
    CMD_FIRMWARE_VERSION: 5,
    CMD_SERIAL_NUMBER: 5,
}
COMMAND_LENGTH = {CMD_CONTINUOUS: 3, CMD_READ_EEPROM: 3}  # all others: the command byte alone

EEPROM_GYRO_GAIN_SCALE = 130
EEPROM_ACCEL_GAIN_SCALE = 230
EEPROM_MAG_GAIN_SCALE = 232

GAIN_NUMERATOR = 32768000.0
TICK_SECONDS = 6.5536e-3
TICK_WRAP = 65536


class Gx1FrameError(ValueError):
    """A reply that must not be decoded: ``reason`` is 'checksum', 'short' or 'header'."""

    def __init__(self, reason: str, message: str) -> None:
        self.reason = reason
        super().__init__(message)


def checksum(header: int, words: Sequence[int]) -> int:
    """Header byte plus the 16-bit words (unsigned), modulo 65536."""
    return (header + sum(w & 0xFFFF for w in words)) & 0xFFFF


def encode_reply(header: int, words: Sequence[int]) -> bytes:
    """A reply frame: header, words (int16 or uint16 values, big-endian) and checksum."""
    unsigned = [w & 0xFFFF for w in words]
    return bytes((header,)) + struct.pack(f">{len(unsigned) + 1}H", *unsigned, checksum(header, unsigned))


def decode_reply(frame: bytes, header: int) -> list[int]:
    """Verify a reply to ``header`` and return its words as unsigned 16-bit values (checksum excluded)."""
    expected = REPLY_LENGTH[header]
    if len(frame) != expected:
        raise Gx1FrameError("short", f"3DM-GX1 reply to 0x{header:02X}: {len(frame)} bytes, expected {expected}")
    if frame[0] != header:
        raise Gx1FrameError("header", f"3DM-GX1 reply starts with 0x{frame[0]:02X}, expected 0x{header:02X}")
    words = list(struct.unpack(f">{(expected - 1) // 2}H", frame[1:]))
    received = words.pop()
    due = checksum(header, words)
    if received != due:
        raise Gx1FrameError("checksum", f"3DM-GX1 checksum 0x{received:04X} where 0x{due:04X} was due")
    return words


def signed(word: int) -> int:
    return word - 0x10000 if word & 0x8000 else word


# ---------------------------------------------------------------------------------------------------- commands


def command(code: int, argument: bytes = b"") -> bytes:
    length = COMMAND_LENGTH.get(code, 1)
    if len(argument) != length - 1:
        raise ValueError(f"3DM-GX1 command 0x{code:02X} takes {length - 1} argument bytes, got {len(argument)}")
    return bytes((code,)) + argument


def continuous_mode(reply_command: int) -> bytes:
    """Start continuous mode for ``reply_command`` (0x00 stops it)."""
    return command(CMD_CONTINUOUS, bytes((0x00, reply_command)))


def read_eeprom(address: int) -> bytes:
    return command(CMD_READ_EEPROM, struct.pack(">H", address))


# ------------------------------------------------------------------------------------------------ scaled values


@dataclass(frozen=True)
class GainScales:
    gyro: int
    accel: int
    mag: int

    def __post_init__(self) -> None:
        for name in ("gyro", "accel", "mag"):
            value = getattr(self, name)
            if not 0 < value < 65536:
                raise ValueError(f"3DM-GX1 {name} gain scale must be a positive 16-bit value, got {value!r}")

    @staticmethod
    def counts_per_unit(gain_scale: int) -> float:
        return GAIN_NUMERATOR / gain_scale


@dataclass(frozen=True)
class InstantVectors:
    """A 0x03 reply, scaled: field (gauss), acceleration (g), rate (rad/s), and the timer ticks."""

    mag: tuple[float, float, float]
    accel: tuple[float, float, float]
    rate: tuple[float, float, float]
    ticks: int


def decode_instant_vectors(frame: bytes, gains: GainScales) -> InstantVectors:
    words = decode_reply(frame, CMD_INSTANT_VECTORS)
    raw = [signed(w) for w in words[:9]]
    mag = tuple(v / GainScales.counts_per_unit(gains.mag) for v in raw[0:3])
    accel = tuple(v / GainScales.counts_per_unit(gains.accel) for v in raw[3:6])
    rate = tuple(v / GainScales.counts_per_unit(gains.gyro) for v in raw[6:9])
    return InstantVectors(mag, accel, rate, words[9])  # type: ignore[arg-type]


def _to_counts(value: float, gain_scale: int) -> int:
    counts = round(value * GainScales.counts_per_unit(gain_scale))
    return max(-32768, min(32767, counts))


def encode_instant_vectors(
    mag_gauss: Sequence[float], accel_g: Sequence[float], rate_rad_s: Sequence[float], ticks: int, gains: GainScales
) -> bytes:
    words = (
        [_to_counts(v, gains.mag) for v in mag_gauss]
        + [_to_counts(v, gains.accel) for v in accel_g]
        + [_to_counts(v, gains.gyro) for v in rate_rad_s]
        + [ticks % TICK_WRAP]
    )
    return encode_reply(CMD_INSTANT_VECTORS, words)


def temperature_c_from_raw(raw: int) -> float:
    return (raw * 5.0 / 65536.0 - 0.5) * 100.0


def temperature_raw_from_c(temperature_c: float) -> int:
    return max(0, min(65535, round((temperature_c / 100.0 + 0.5) * 65536.0 / 5.0)))


def ticks_at(t_ns: int) -> int:
    """The device timer at run time ``t_ns`` (wrapping)."""
    return int(t_ns // round(TICK_SECONDS * 1e9)) % TICK_WRAP


# ----------------------------------------------------------------------------------------------- stream parser


@dataclass
class Gx1StreamCounters:
    frames: int = 0
    corrupt: int = 0  # resynchronisations: a bad candidate frame after a good one (or at the start)
    skipped_bytes: int = 0


@dataclass
class Gx1StreamParser:
    """Frames of one reply type out of a continuous-mode byte stream."""

    header: int
    counters: Gx1StreamCounters = field(default_factory=Gx1StreamCounters)
    _buffer: bytearray = field(default_factory=bytearray)
    _in_sync: bool = True

    def clear(self) -> None:
        self.counters.skipped_bytes += len(self._buffer)
        self._buffer.clear()

    def feed(self, data: bytes) -> list[bytes]:
        length = REPLY_LENGTH[self.header]
        buffer = self._buffer
        buffer += data
        frames: list[bytes] = []
        while True:
            start = buffer.find(bytes((self.header,)))
            if start < 0:
                self.counters.skipped_bytes += len(buffer)
                buffer.clear()
                return frames
            if start:
                self.counters.skipped_bytes += start
                del buffer[:start]
            if len(buffer) < length:
                return frames
            frame = bytes(buffer[:length])
            try:
                decode_reply(frame, self.header)
            except Gx1FrameError:
                if self._in_sync:
                    self.counters.corrupt += 1
                    self._in_sync = False
                self.counters.skipped_bytes += 1
                del buffer[:1]
                continue
            self._in_sync = True
            self.counters.frames += 1
            frames.append(frame)
            del buffer[:length]
