"""IMU driver for the MicroStrain 3DM-GX1 binary protocol (an :class:`~tiptrack.devices.interfaces.ImuSource`).

On open the driver stops any continuous mode, reads the firmware version and serial number, and reads the
three gain scales from EEPROM (gyro 130, accel 230, magnetometer 232): every scaled value uses them. A polled
exchange (one command, one fixed-length reply) whose reply fails its checksum or echo is resent up to
``retries`` times (the unit has no NACK, so a garbled exchange can only be repeated), then raises
DeviceProtocolError; no complete reply within the deadline raises DeviceTimeout.

Streaming is continuous mode of the 0x03 vectors at the unit's fixed rate. Samples carry the unit's timer
ticks (6.5536 ms, wrapping at 65536), unwrapped here into device time. The tick is coarser than the 10 ms
sample period (ticks advance by 1 or 2 per sample), so missing samples are estimated from the time gap
(round(gap / period) - 1) rather than counted exactly. The increments are rate x period (the 3DM-GX1 gives
rates, not increments).

``temperature_c`` is the temperature command (0x07), a polled exchange: the unit answers single commands only
while it is not in continuous mode, so during a stream it raises DeviceRejected (stop the stream first). The
continuous-mode 0x03 frames carry no temperature: ``ImuBatch.temperature_c`` is None.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from tiptrack.clock import Clock
from tiptrack.devices import gx1_codec as gx1
from tiptrack.devices.deadline import Deadline
from tiptrack.devices.errors import DeviceError, DeviceLimitError, DeviceProtocolError, DeviceRejected, DeviceTimeout
from tiptrack.devices.interfaces import DeviceIdentity, ImuBatch, SafeOnExit, StreamStatistics
from tiptrack.devices.serial_port import SerialPort, SerialSettings

STANDARD_GRAVITY = 9.80665
TICK_NS = 6_553_600


@dataclass(frozen=True)
class Gx1ImuConfig:
    port: str
    baudrate: int = 38400
    rate_hz: float = 100.0  # the unit's continuous-mode rate
    timeout_s: float = 1.0
    retries: int = 2
    name: str = "imu"

    def __post_init__(self) -> None:
        if not self.timeout_s > 0 or not self.rate_hz > 0:
            raise ValueError("3DM-GX1: timeout_s and rate_hz must be positive")


class Gx1Imu(SafeOnExit):
    def __init__(self, config: Gx1ImuConfig, clock: Clock) -> None:
        self.config = config
        self.clock = clock
        self.device = f"{config.name} {config.port}"
        self._port = SerialPort(SerialSettings(config.port, config.baudrate), self.device)
        self._gains: gx1.GainScales | None = None
        self._firmware = 0
        self._serial = 0
        self._parser = gx1.Gx1StreamParser(gx1.CMD_INSTANT_VECTORS)
        self._frames: deque[bytes] = deque()
        self._statistics = StreamStatistics()
        self._streaming = False
        self._last_ticks: int | None = None
        self._tick_total = 0
        self.resends = 0

    # ------------------------------------------------------------------------------------------ life cycle
    def open(self) -> DeviceIdentity:
        self.stop_stream()
        self._firmware = self._exchange(gx1.command(gx1.CMD_FIRMWARE_VERSION), gx1.CMD_FIRMWARE_VERSION)[0]
        self._serial = self._exchange(gx1.command(gx1.CMD_SERIAL_NUMBER), gx1.CMD_SERIAL_NUMBER)[0]
        self._gains = gx1.GainScales(
            gyro=self.read_eeprom(gx1.EEPROM_GYRO_GAIN_SCALE),
            accel=self.read_eeprom(gx1.EEPROM_ACCEL_GAIN_SCALE),
            mag=self.read_eeprom(gx1.EEPROM_MAG_GAIN_SCALE),
        )
        return self.identity()

    def close(self) -> None:
        self._port.close()

    def identity(self) -> DeviceIdentity:
        version = f"{self._firmware // 1000}.{(self._firmware // 100) % 10}.{self._firmware % 100:02d}"
        return DeviceIdentity("imu", "3DM-GX1", version, str(self._serial), self.config.port)

    @property
    def gains(self) -> gx1.GainScales:
        if self._gains is None:
            raise DeviceError(self.device, "gain scales not read yet (open the device first)")
        return self._gains

    # ------------------------------------------------------------------------------------------- exchanges
    def _exchange(self, command: bytes, header: int, timeout_s: float | None = None) -> list[int]:
        length = gx1.REPLY_LENGTH[header]
        for attempt in range(self.config.retries + 1):
            deadline = Deadline(self.clock, timeout_s or self.config.timeout_s)
            self._port.discard_input()
            self._port.write(command, deadline)
            frame = self._port.read_exact(length, deadline)
            try:
                return gx1.decode_reply(frame, header)
            except gx1.Gx1FrameError as error:
                if attempt == self.config.retries:
                    raise DeviceProtocolError(self.device, str(error)) from None
                self.resends += 1
        raise AssertionError("unreachable")  # pragma: no cover

    def read_eeprom(self, address: int) -> int:
        return self._exchange(gx1.read_eeprom(address), gx1.CMD_READ_EEPROM)[0]

    def temperature_c(self, timeout_s: float | None = None) -> float:
        """The sensor temperature (degC) by the temperature command; DeviceRejected in continuous mode."""
        if self._streaming:
            raise DeviceRejected(self.device, "the 3DM-GX1 answers the temperature command only when not in "
                                              "continuous mode: stop the stream first")
        words = self._exchange(gx1.command(gx1.CMD_TEMPERATURE), gx1.CMD_TEMPERATURE, timeout_s)
        return gx1.temperature_c_from_raw(words[0])

    def instant_vectors(self) -> gx1.InstantVectors:
        words = self._exchange(gx1.command(gx1.CMD_INSTANT_VECTORS), gx1.CMD_INSTANT_VECTORS)
        frame = gx1.encode_reply(gx1.CMD_INSTANT_VECTORS, words)
        return gx1.decode_instant_vectors(frame, self.gains)

    # ----------------------------------------------------------------------------------------------- stream
    def start_stream(self, rate_hz: float, timeout_s: float | None = None) -> None:
        if abs(rate_hz - self.config.rate_hz) > 1e-9:
            raise DeviceLimitError(self.device, f"the 3DM-GX1 streams at {self.config.rate_hz:g} Hz only, not {rate_hz:g}")
        self.gains  # noqa: B018 - must be known before samples can be scaled
        words = self._exchange(gx1.continuous_mode(gx1.CMD_INSTANT_VECTORS), gx1.CMD_CONTINUOUS)
        if words[0] != gx1.CMD_INSTANT_VECTORS:
            raise DeviceProtocolError(self.device, f"continuous mode echoed command 0x{words[0]:02X}")
        self._parser.clear()
        self._frames.clear()
        self._last_ticks = None
        self._streaming = True

    def stop_stream(self, timeout_s: float | None = None) -> None:
        """Send ``10 00 00`` and find its reply among the stream frames still arriving."""
        command = gx1.continuous_mode(0x00)
        for attempt in range(self.config.retries + 1):
            deadline = Deadline(self.clock, timeout_s or self.config.timeout_s)
            self._port.write(command, deadline)
            seen = bytearray()
            while not deadline.expired:
                seen += self._port.read_available(deadline)
                if self._find_stop_reply(seen):
                    self._streaming = False
                    self._frames.clear()
                    self._port.discard_input()
                    return
            self.resends += 1
        raise DeviceTimeout(self.device, "no reply to the continuous-mode stop")

    @staticmethod
    def _find_stop_reply(data: bytearray) -> bool:
        start = data.find(bytes((gx1.CMD_CONTINUOUS,)))
        while 0 <= start <= len(data) - 7:
            try:
                if gx1.decode_reply(bytes(data[start : start + 7]), gx1.CMD_CONTINUOUS)[0] == 0:
                    return True
            except gx1.Gx1FrameError:
                pass
            start = data.find(bytes((gx1.CMD_CONTINUOUS,)), start + 1)
        return False

    @property
    def statistics(self) -> StreamStatistics:
        self._statistics.rejected_frames = self._parser.counters.corrupt
        self._statistics.skipped_bytes = self._parser.counters.skipped_bytes
        return self._statistics

    def read(self, count: int, timeout_s: float | None = None) -> ImuBatch:
        if not self._streaming:
            raise DeviceError(self.device, "read before start_stream")
        budget = timeout_s if timeout_s is not None else 1.1 * count / self.config.rate_hz + self.config.timeout_s
        deadline = Deadline(self.clock, budget)
        while len(self._frames) < count:
            chunk = self._port.read_available(deadline)
            if chunk:
                self._frames.extend(self._parser.feed(chunk))
            elif deadline.expired:
                raise DeviceTimeout(self.device, f"{len(self._frames)} of {count} samples within {deadline.seconds:g} s")
        frames = [self._frames.popleft() for _ in range(count)]
        return self._batch(frames)

    def _batch(self, frames: list[bytes]) -> ImuBatch:
        gains = self.gains
        period_ns = 1e9 / self.config.rate_hz
        t_ns = np.empty(len(frames), dtype=np.int64)
        gyro = np.empty((len(frames), 3))
        accel = np.empty((len(frames), 3))
        for i, frame in enumerate(frames):
            vectors = gx1.decode_instant_vectors(frame, gains)
            if self._last_ticks is not None:
                delta = (vectors.ticks - self._last_ticks) % gx1.TICK_WRAP
                missing = int(round(delta * TICK_NS / period_ns)) - 1
                if missing > 0:
                    self._statistics.missing_samples += missing
                self._tick_total += delta
            self._last_ticks = vectors.ticks
            t_ns[i] = self._tick_total * TICK_NS
            gyro[i] = vectors.rate
            accel[i] = np.asarray(vectors.accel) * STANDARD_GRAVITY
        self._statistics.samples += len(frames)
        dt = 1.0 / self.config.rate_hz
        return ImuBatch(t_ns=t_ns, dtheta=gyro * dt, dvel=accel * dt, gyro=gyro, accel=accel)

    def safe(self) -> None:
        self.stop_stream()
