"""An IMU that speaks MIP on a pseudo-terminal, fed by the world's IMU physics.

It answers the commands of :mod:`tiptrack.devices.mip_codec` (ping, idle, device information, resume, base
rate, message format, stream control) with ACK/NACK fields, and streams IMU data packets (set 0x80) when the
stream is enabled, the device is not idle and a message format is set. A message may carry any of the fields
0x04, 0x05, 0x07, 0x08 and 0xD5, all with one decimation d of the base rate: each packet then covers d base
samples (the increments summed, the scaled values their interval averages, the reference time the last
sample's stamp). A packet with a bad checksum that still shows its descriptor set is answered with NACK 2
(bad checksum) for the command descriptor it carries, so the host can resend.

Faults: ``ErrorReply(code, command)`` answers the next (matching) command with NACK ``code`` and does not
execute it. Byte faults and disconnects act in the endpoint.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tiptrack.devices import mip_codec as mip
from tiptrack.emulators.faults import ErrorReply
from tiptrack.emulators.imu_physics import ImuPhysics, ImuSampleBatch
from tiptrack.emulators.pty_endpoint import PtyEndpoint

_SUPPORTED_FIELDS = set(mip.IMU_DATA_FIELDS)


@dataclass(frozen=True)
class MipDeviceConfig:
    model_name: str = "TipTrack-MIP-IMU"
    model_number: str = "EMU-3DMGX1"
    serial_number: str = "0001"
    lot_number: str = "emulated"
    options: str = "5g 300dps"
    firmware_version: int = 1108
    stream_at_power_on: bool = False


@dataclass
class _Accumulator:
    """Base samples waiting to complete one decimated packet."""

    t_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    dtheta: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    dvel: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


class MipImuServer:
    """The protocol handler (runs in the endpoint's thread)."""

    def __init__(self, physics: ImuPhysics, config: MipDeviceConfig = MipDeviceConfig()) -> None:
        self.physics = physics
        self.config = config
        self._queue = physics.subscribe()
        self._parser = mip.MipStreamParser(keep_corrupt=True)
        self.idle = False
        self.stream_enabled = config.stream_at_power_on
        self.format: list[tuple[int, int]] = []
        self._pending_errors: list[ErrorReply] = []
        self._acc = _Accumulator()
        self.packets_sent = 0
        self.commands_seen = 0
        self.base_rate_hz = int(round(physics.rate_hz))

    # ------------------------------------------------------------------------------------------------ faults
    def inject(self, fault: ErrorReply) -> None:
        self._pending_errors.append(fault)

    def _injected_code(self, descriptor_set: int, command: int) -> int | None:
        for i, fault in enumerate(self._pending_errors):
            if fault.command is None or fault.command in (command, (descriptor_set << 8) | command):
                if fault.count <= 1:
                    self._pending_errors.pop(i)
                else:
                    self._pending_errors[i] = ErrorReply(fault.code, fault.command, fault.count - 1)
                return fault.code
        return None

    @property
    def streaming(self) -> bool:
        """Data packets go out as samples arrive (the world then keeps its fine step)."""
        return self.stream_enabled and not self.idle and bool(self.format)

    # ---------------------------------------------------------------------------------------------- handler
    def on_bytes(self, data: bytes, endpoint: PtyEndpoint) -> None:
        for packet in self._parser.feed(data):
            endpoint.send(self._answer(packet))
        while self._parser.corrupt_frames:
            endpoint.send(self._nack_corrupt(self._parser.corrupt_frames.pop(0)))

    @staticmethod
    def _nack_corrupt(frame: bytes) -> bytes:
        """NACK 2 for the command a corrupt frame seems to carry (its set and first field descriptor)."""
        if len(frame) < 6 or frame[3] < 2:
            return b""
        descriptor_set, command = frame[2], frame[5]
        return mip.MipPacket(descriptor_set, (mip.ack_field(command, mip.NACK_BAD_CHECKSUM),)).encode()

    def on_tick(self, endpoint: PtyEndpoint) -> None:
        batches = self._queue.take_until(endpoint.clock.now_ns())
        if not batches:
            return
        if self.idle or not self.stream_enabled or not self.format:
            self._acc = _Accumulator()
            return
        endpoint.send(self._encode(batches))

    # ---------------------------------------------------------------------------------------------- commands
    def _answer(self, packet: mip.MipPacket) -> bytes:
        fields: list[mip.MipField] = []
        for command in packet.fields:
            self.commands_seen += 1
            code = self._injected_code(packet.descriptor_set, command.descriptor)
            if code is not None:
                fields.append(mip.ack_field(command.descriptor, code))
                continue
            try:
                replies = self._execute(packet.descriptor_set, command)
            except _Nack as nack:
                fields.append(mip.ack_field(command.descriptor, nack.code))
                continue
            fields.append(mip.ack_field(command.descriptor, mip.ACK_OK))
            fields.extend(replies)
        return mip.MipPacket(packet.descriptor_set, tuple(fields)).encode()

    def _execute(self, descriptor_set: int, command: mip.MipField) -> list[mip.MipField]:
        d, data = command.descriptor, command.data
        if descriptor_set == mip.BASE_SET:
            if d == mip.CMD_PING:
                return []
            if d == mip.CMD_SET_IDLE:
                self.idle = True
                self._acc = _Accumulator()
                return []
            if d == mip.CMD_RESUME:
                self.idle = False
                return []
            if d == mip.CMD_DEVICE_INFO:
                c = self.config
                info = mip.MipDeviceInfo(c.firmware_version, c.model_name, c.model_number, c.serial_number,
                                         c.lot_number, c.options)
                return [info.encode_field()]
            raise _Nack(mip.NACK_UNKNOWN_COMMAND)
        if descriptor_set == mip.THREEDM_SET:
            if d == mip.CMD_IMU_BASE_RATE:
                return [mip.MipField(mip.REPLY_IMU_BASE_RATE, self.base_rate_hz.to_bytes(2, "big"))]
            if d == mip.CMD_BASE_RATE:
                if len(data) != 1 or data[0] != mip.IMU_DATA_SET:
                    raise _Nack(mip.NACK_BAD_PARAMETER)
                return [mip.MipField(mip.REPLY_BASE_RATE, bytes((mip.IMU_DATA_SET,)) + self.base_rate_hz.to_bytes(2, "big"))]
            if d == mip.CMD_MESSAGE_FORMAT:
                return self._message_format(data)
            if d == mip.CMD_STREAM_ENABLE:
                if len(data) != 3 or data[1] not in (mip.DEVICE_SELECTOR_IMU, mip.IMU_DATA_SET):
                    raise _Nack(mip.NACK_BAD_PARAMETER)
                if data[0] == mip.FUNCTION_APPLY:
                    self.stream_enabled = bool(data[2])
                    self._acc = _Accumulator()
                    return []
                if data[0] == mip.FUNCTION_READ:
                    return [mip.MipField(mip.REPLY_STREAM_ENABLE, bytes((data[1], int(self.stream_enabled))))]
                raise _Nack(mip.NACK_BAD_PARAMETER)
            raise _Nack(mip.NACK_UNKNOWN_COMMAND)
        raise _Nack(mip.NACK_UNKNOWN_COMMAND)

    def _message_format(self, data: bytes) -> list[mip.MipField]:
        if len(data) < 2 or data[1] != mip.IMU_DATA_SET:
            raise _Nack(mip.NACK_BAD_PARAMETER)
        function = data[0]
        if function == mip.FUNCTION_READ:
            body = bytes((mip.IMU_DATA_SET, len(self.format))) + b"".join(
                bytes((desc,)) + dec.to_bytes(2, "big") for desc, dec in self.format
            )
            return [mip.MipField(mip.REPLY_MESSAGE_FORMAT, body)]
        if function != mip.FUNCTION_APPLY:
            raise _Nack(mip.NACK_BAD_PARAMETER)
        try:
            entries = mip.parse_message_format_entries(data[2:])
        except (mip.MipFrameError, IndexError):
            raise _Nack(mip.NACK_BAD_PARAMETER) from None
        decimations = {dec for _, dec in entries}
        if any(desc not in _SUPPORTED_FIELDS for desc, _ in entries) or len(decimations) > 1 or 0 in decimations:
            raise _Nack(mip.NACK_BAD_PARAMETER)
        self.format = list(entries)
        self._acc = _Accumulator()
        return []

    # ------------------------------------------------------------------------------------------------ stream
    def _encode(self, batches: list[ImuSampleBatch]) -> bytes:
        decimation = self.format[0][1]
        carry = self._acc
        t_ns = np.concatenate([carry.t_ns] + [b.t_ns for b in batches])
        dtheta = np.concatenate([carry.dtheta] + [b.dtheta for b in batches])
        dvel = np.concatenate([carry.dvel] + [b.dvel for b in batches])
        dt = batches[0].dt_s * decimation
        used = (len(t_ns) // decimation) * decimation
        self._acc = _Accumulator(t_ns[used:], dtheta[used:], dvel[used:])
        if used == 0:
            return b""
        if decimation > 1:
            t_ns = t_ns[decimation - 1 : used : decimation]
            dtheta = dtheta[:used].reshape(-1, decimation, 3).sum(axis=1)
            dvel = dvel[:used].reshape(-1, decimation, 3).sum(axis=1)
        descriptors = [desc for desc, _ in self.format]
        self.packets_sent += len(t_ns)
        return mip.encode_imu_data_packets(descriptors, t_ns.astype(np.uint64), dvel / dt, dtheta / dt, dtheta, dvel)


class _Nack(Exception):
    def __init__(self, code: int) -> None:
        self.code = code
        super().__init__(code)
