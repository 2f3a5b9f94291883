"""A MicroStrain 3DM-GX1 on a pseudo-terminal (the thesis' IMU and protocol), fed by the world's IMU physics.

Commands (see :mod:`tiptrack.devices.gx1_codec`): 0x03 instantaneous vectors of the latest sample, 0x07
temperature, 0x10 continuous mode (``10 00 03`` streams a 0x03 reply for every sample, ``10 00 00`` stops), 0x28
EEPROM read (the gain scales at 130/230/232, zero elsewhere), 0x06 capture gyro bias (acknowledged, no
effect), 0xF0 firmware version, 0xF1 serial number. Unknown command bytes are ignored, as the unit does.

The unit has no error replies, so ``ErrorReply`` makes it ignore the next (matching) command: the host sees a
timeout.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tiptrack.devices import gx1_codec as gx1
from tiptrack.emulators.faults import ErrorReply
from tiptrack.emulators.imu_physics import ImuPhysics
from tiptrack.emulators.pty_endpoint import PtyEndpoint

STANDARD_GRAVITY = 9.80665


@dataclass(frozen=True)
class Gx1DeviceConfig:
    gains: gx1.GainScales = field(default_factory=lambda: gx1.GainScales(gyro=6000, accel=6554, mag=2000))
    firmware_version: int = 3105
    serial_number: int = 4242


class Gx1ImuServer:
    def __init__(self, physics: ImuPhysics, config: Gx1DeviceConfig = Gx1DeviceConfig()) -> None:
        self.physics = physics
        self.config = config
        self._queue = physics.subscribe()
        self._buffer = bytearray()
        self.continuous: int | None = None
        self._pending: list[ErrorReply] = []
        self._latest: tuple[int, np.ndarray, np.ndarray, np.ndarray, float] | None = None
        self.eeprom = {
            gx1.EEPROM_GYRO_GAIN_SCALE: config.gains.gyro,
            gx1.EEPROM_ACCEL_GAIN_SCALE: config.gains.accel,
            gx1.EEPROM_MAG_GAIN_SCALE: config.gains.mag,
        }
        self.frames_sent = 0

    def inject(self, fault: ErrorReply) -> None:
        self._pending.append(fault)

    def _ignored(self, command: int) -> bool:
        for i, fault in enumerate(self._pending):
            if fault.command is None or int(fault.command) == command:
                if fault.count <= 1:
                    self._pending.pop(i)
                else:
                    self._pending[i] = ErrorReply(fault.code, fault.command, fault.count - 1)
                return True
        return False

    @property
    def streaming(self) -> bool:
        """Continuous mode is on (a reply per sample; the world then keeps its fine step)."""
        return self.continuous is not None

    @property
    def wants_step_ticks(self) -> bool:
        """The endpoint must run ``on_tick`` after every world step (the serial bench's listener): only while it
        streams. Otherwise a tick only keeps the latest sample for a poll, and ``on_bytes`` takes what is due
        before it answers, so the answers are the same without a thread hand-over per step."""
        return self.streaming

    # ---------------------------------------------------------------------------------------------- handler
    def on_bytes(self, data: bytes, endpoint: PtyEndpoint) -> None:
        self._take_due(endpoint)  # what a tick after the last world step would have taken (wants_step_ticks)
        self._buffer += data
        while self._buffer:
            command = self._buffer[0]
            if command not in gx1.REPLY_LENGTH:
                del self._buffer[:1]
                continue
            length = gx1.COMMAND_LENGTH.get(command, 1)
            if len(self._buffer) < length:
                return
            argument = bytes(self._buffer[1:length])
            del self._buffer[:length]
            if self._ignored(command):
                continue
            reply = self._execute(command, argument, endpoint.clock.now_ns())
            if reply:
                endpoint.send(reply)

    def _execute(self, command: int, argument: bytes, now_ns: int) -> bytes:
        ticks = gx1.ticks_at(now_ns)
        if command == gx1.CMD_INSTANT_VECTORS:
            return self._vectors() if self._latest is not None else b""
        if command == gx1.CMD_TEMPERATURE:
            # before the unit's first sample: the model's sensor temperature as it stands (what the MIP unit
            # reports too, and what the truth says), not the ambient the first sample will bring it to
            temperature = (self._latest[4] if self._latest is not None
                           else float(self.physics.model.sensor_temperature_c))
            return gx1.encode_reply(command, [gx1.temperature_raw_from_c(temperature), ticks])
        if command == gx1.CMD_CONTINUOUS:
            if argument[0] != 0x00:
                return b""
            requested = argument[1]
            self.continuous = requested if requested == gx1.CMD_INSTANT_VECTORS else None
            return gx1.encode_reply(command, [requested, ticks])
        if command == gx1.CMD_READ_EEPROM:
            address = int.from_bytes(argument, "big")
            return gx1.encode_reply(command, [self.eeprom.get(address, 0), ticks])
        if command == gx1.CMD_CAPTURE_GYRO_BIAS:
            return gx1.encode_reply(command, [ticks])
        if command == gx1.CMD_FIRMWARE_VERSION:
            return gx1.encode_reply(command, [self.config.firmware_version])
        if command == gx1.CMD_SERIAL_NUMBER:
            return gx1.encode_reply(command, [self.config.serial_number])
        return b""

    def _vectors(self, sample: tuple[int, np.ndarray, np.ndarray, np.ndarray, float] | None = None) -> bytes:
        t_ns, rate, accel_g, mag, _ = sample if sample is not None else self._latest  # type: ignore[misc]
        self.frames_sent += 1
        return gx1.encode_instant_vectors(mag, accel_g, rate, gx1.ticks_at(t_ns), self.config.gains)

    def on_tick(self, endpoint: PtyEndpoint) -> None:
        self._take_due(endpoint)

    def _take_due(self, endpoint: PtyEndpoint) -> None:
        """The samples up to the clock's time: each streamed in continuous mode, the latest kept for a poll."""
        batches = self._queue.take_until(endpoint.clock.now_ns())
        if batches and self.continuous != gx1.CMD_INSTANT_VECTORS:  # only the latest sample counts
            last, i = batches[-1], len(batches[-1]) - 1
            self._latest = (int(last.t_ns[i]), last.dtheta[i] / last.dt_s, last.dvel[i] / last.dt_s / STANDARD_GRAVITY,
                            last.mag_b[i], float(last.temperature_c[i]))
            return
        out = bytearray()
        for batch in batches:
            rates = batch.dtheta / batch.dt_s
            accels = batch.dvel / batch.dt_s / STANDARD_GRAVITY
            for i in range(len(batch)):
                sample = (int(batch.t_ns[i]), rates[i], accels[i], batch.mag_b[i], float(batch.temperature_c[i]))
                if self.continuous == gx1.CMD_INSTANT_VECTORS:
                    out += self._vectors(sample)
                self._latest = sample
        if out:
            endpoint.send(bytes(out))
