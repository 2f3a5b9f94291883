"""An IMU that speaks MIP on a pseudo-terminal, fed by the world's IMU physics.

It answers the commands of :mod:`tiptrack.devices.mip_codec` (ping, idle, device information, resume, base
rate, message format, stream control, poll IMU message) with ACK/NACK fields, and streams IMU data packets (set
0x80) when the stream is enabled, the device is not idle and a message format is set. A message may carry any
of the fields 0x04, 0x05, 0x07, 0x08, 0x14 and 0xD5, all with one decimation d of the base rate: each packet
then covers d base samples (the increments summed, the scaled values their interval averages, the reference
time the last sample's stamp). A packet with a bad checksum that still shows its descriptor set is answered
with NACK 2 (bad checksum) for the command descriptor it carries, so the host can resend.

**Temperature (0x14).** The emulated unit reports the statistics over each packet's own interval: the minimum,
maximum and mean of the sensor temperature of the d samples the packet covers (``ImuSampleBatch.temperature_c``,
the model's die temperature at each sample), so with d = 1 all three are that sample's temperature. Statistics
since power-on or reset, as the MIP SDK describes the field, are not emulated (docs/serial-devices.md: the
bench engineer checks what their unit reports).

**Poll IMU message (0x0C/0x01).** Option 0 only (ACK, then the data packet; any other option NACK 3), at
least one descriptor, each one of the fields above and none twice (else NACK 3; the reserved u16 is not
looked at). The ACK goes out, then one data packet with the requested fields in the requested order, for the
current simulated instant: the unit's latest sample at or before it (the increments over one base period,
the scaled values that period's averages, its stamp), and for 0x14 minimum = maximum = mean = that sample's
sensor temperature, which is the model's current ``sensor_temperature_c``. Before the unit's first sample
(simulated time 0, the world not stepped yet) 0x14 is the model's ``sensor_temperature_c`` as it stands, its
initial value (the spec's reference temperature; the first sample sets it to the case's), 0xD5 the clock's
time, and a poll that asks for 0x04, 0x05, 0x07 or 0x08 is NACKed 4 (failed). The poll is answered whether or
not the stream runs.

**Control data stream (0x0C/0x11).** Apply (function 1) takes the device selector (1, the IMU, or its data set
0x80) and the enable byte. Read (function 2) takes the selector alone, as the MIP command reference gives it (an
enable byte after it is ignored), and is answered by the ACK and field 0x85: the selector as asked and 1 or 0,
whether that stream is enabled. The unit has one data stream, the IMU's: another selector, a short apply, and
the other functions are NACKed 3.

**When the packets leave.** Each data packet goes out at its own instant, the stamp of the last base sample it
covers, as a real unit sends one packet per (decimated) sample period: the serial bench steps the world to each
packet's instant (``next_packet_ns``; serial_bench, ``mip_release``), the packet is written in that step, so it
reaches the host when the simulated clock reads its 0xD5 time, and at speed 1 one packet a period. A command
that starts the stream (enable, resume, a new message format) while a world step is under way (a host that
the world does not gate can send one then) takes effect at the end of that step: the stream begins with the
step's last packet, and the step's earlier samples are not sent. In the bench's "step" release (its default
when the world runs unpaced or fast) the packets of one world step go out together at its end, each with its own
stamp.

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
_WITH_SAMPLE = set(mip.VECTOR_FIELDS)  # a poll for these needs a sample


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
    temperature_c: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class _Sample:
    """The unit's latest sample (what a poll reports)."""

    t_ns: int
    dt_s: float
    dtheta: np.ndarray
    dvel: np.ndarray
    temperature_c: float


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
        self._fresh = True  # the stream has sent nothing since it (re)started (see "When the packets leave")
        self.release_per_sample = False  # the serial bench's "sample" release (set by the bench)
        self._latest: _Sample | None = None
        self._polled: list[bytes] = []  # data packets that answer a poll, sent after its reply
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

    @property
    def wants_step_ticks(self) -> bool:
        """The endpoint must run ``on_tick`` after every world step (the serial bench's listener): only while it
        streams. Otherwise a tick only keeps the latest sample for a poll and restarts the stream's packet, and
        ``on_bytes`` takes what is due before it handles the host's bytes, so the answers are the same without a
        thread hand-over per step."""
        return self.streaming

    def next_packet_ns(self, now_ns: int) -> int | None:
        """While streaming, the instant of the next data packet: the stamp of the last of the d base samples it
        covers (``now_ns`` when its samples are already made and wait for the endpoint's tick); None otherwise."""
        entries = self.format  # read once: the endpoint thread may set a new one meanwhile
        if not (self.stream_enabled and not self.idle and entries):
            return None
        missing = entries[0][1] - len(self._acc.t_ns) - self._queue.pending_samples()
        if missing <= 0:
            return now_ns
        return self.physics.next_sample_ns(now_ns) + (missing - 1) * self.physics.period_ns

    # ---------------------------------------------------------------------------------------------- handler
    def on_bytes(self, data: bytes, endpoint: PtyEndpoint) -> None:
        if not self.streaming:
            self._take_samples(endpoint)  # what a tick after the last world step would have taken (wants_step_ticks)
        for packet in self._parser.feed(data):
            if packet.descriptor_set == mip.THREEDM_SET and packet.field(mip.CMD_POLL_IMU_MESSAGE) is not None:
                self._take_samples(endpoint)  # a poll answers for now (and the stream's packets up to now go first)
            endpoint.send(self._answer(packet, endpoint.clock.now_ns()))
            for polled in self._polled:
                endpoint.send(polled)
            self._polled.clear()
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
        self._take_samples(endpoint)

    def _take_samples(self, endpoint: PtyEndpoint) -> None:
        """The samples up to the clock's time: the latest one kept for a poll, all of them streamed (or dropped)."""
        batches = self._queue.take_until(endpoint.clock.now_ns())
        if not batches:
            return
        last = batches[-1]
        self._latest = _Sample(int(last.t_ns[-1]), last.dt_s, last.dtheta[-1].copy(), last.dvel[-1].copy(),
                               float(last.temperature_c[-1]))
        if not self.streaming:
            self._restart()
            return
        after_ns = None
        if self._fresh and self.release_per_sample:  # begun inside a world step: with that step's last packet
            after_ns = endpoint.clock.now_ns() - self.format[0][1] * self.physics.period_ns
        self._fresh = False
        endpoint.send(self._encode(batches, after_ns))

    def _restart(self) -> None:
        """The next data packet starts afresh: no samples carried, the stream's start (above) to come."""
        self._acc = _Accumulator()
        self._fresh = True

    # ---------------------------------------------------------------------------------------------- commands
    def _answer(self, packet: mip.MipPacket, now_ns: int) -> bytes:
        fields: list[mip.MipField] = []
        for command in packet.fields:
            self.commands_seen += 1
            code = self._injected_code(packet.descriptor_set, command.descriptor)
            if code is not None:
                fields.append(mip.ack_field(command.descriptor, code))
                continue
            try:
                replies = self._execute(packet.descriptor_set, command, now_ns)
            except _Nack as nack:
                fields.append(mip.ack_field(command.descriptor, nack.code))
                continue
            fields.append(mip.ack_field(command.descriptor, mip.ACK_OK))
            fields.extend(replies)
        return mip.MipPacket(packet.descriptor_set, tuple(fields)).encode()

    def _execute(self, descriptor_set: int, command: mip.MipField, now_ns: int) -> list[mip.MipField]:
        d, data = command.descriptor, command.data
        if descriptor_set == mip.BASE_SET:
            if d == mip.CMD_PING:
                return []
            if d == mip.CMD_SET_IDLE:
                self.idle = True
                self._restart()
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
            if d == mip.CMD_POLL_IMU_MESSAGE:
                self._polled.append(self._poll(data, now_ns))
                return []
            if d == mip.CMD_IMU_BASE_RATE:
                return [mip.MipField(mip.REPLY_IMU_BASE_RATE, self.base_rate_hz.to_bytes(2, "big"))]
            if d == mip.CMD_BASE_RATE:
                if len(data) != 1 or data[0] != mip.IMU_DATA_SET:
                    raise _Nack(mip.NACK_BAD_PARAMETER)
                return [mip.MipField(mip.REPLY_BASE_RATE, bytes((mip.IMU_DATA_SET,)) + self.base_rate_hz.to_bytes(2, "big"))]
            if d == mip.CMD_MESSAGE_FORMAT:
                return self._message_format(data)
            if d == mip.CMD_STREAM_ENABLE:
                return self._stream_enable(data)
            raise _Nack(mip.NACK_UNKNOWN_COMMAND)
        raise _Nack(mip.NACK_UNKNOWN_COMMAND)

    def _stream_enable(self, data: bytes) -> list[mip.MipField]:
        """Control data stream (0x0C/0x11): apply takes the enable byte; read needs none (one is ignored) and
        answers 0x85 with the selector as asked and the stream's enable state (see the module docstring)."""
        if len(data) < 2 or data[1] not in (mip.DEVICE_SELECTOR_IMU, mip.IMU_DATA_SET):
            raise _Nack(mip.NACK_BAD_PARAMETER)
        function = data[0]
        if function == mip.FUNCTION_APPLY and len(data) == 3:
            self.stream_enabled = bool(data[2])
            self._restart()
            return []
        if function == mip.FUNCTION_READ and len(data) in (2, 3):
            return [mip.MipField(mip.REPLY_STREAM_ENABLE, bytes((data[1], int(self.stream_enabled))))]
        raise _Nack(mip.NACK_BAD_PARAMETER)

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
        self._restart()
        return []

    def _poll(self, data: bytes, now_ns: int) -> bytes:
        """The data packet that answers a poll (see the module docstring); _Nack if the poll is refused."""
        if len(data) < 2 or data[0] != mip.POLL_WITH_ACK:
            raise _Nack(mip.NACK_BAD_PARAMETER)
        try:
            entries = mip.parse_message_format_entries(data[1:])
        except mip.MipFrameError:
            raise _Nack(mip.NACK_BAD_PARAMETER) from None
        descriptors = [desc for desc, _ in entries]
        distinct = len(set(descriptors)) == len(descriptors)
        if not descriptors or not distinct or not _SUPPORTED_FIELDS.issuperset(descriptors):
            raise _Nack(mip.NACK_BAD_PARAMETER)
        sample = self._latest
        if sample is None:
            if _WITH_SAMPLE.intersection(descriptors):
                raise _Nack(mip.NACK_FAILED)
            zero = np.zeros((1, 3))
            t_ns = np.array([now_ns], dtype=np.uint64)
            temperature = np.array([float(self.physics.model.sensor_temperature_c)])
            return mip.encode_imu_data_packets(descriptors, t_ns, zero, zero, zero, zero, temperature)
        dtheta, dvel = sample.dtheta[None, :], sample.dvel[None, :]
        return mip.encode_imu_data_packets(descriptors, np.array([sample.t_ns], dtype=np.uint64), dvel / sample.dt_s,
                                           dtheta / sample.dt_s, dtheta, dvel, np.array([sample.temperature_c]))

    # ------------------------------------------------------------------------------------------------ stream
    def _encode(self, batches: list[ImuSampleBatch], after_ns: int | None = None) -> bytes:
        """The data packets of the carried and new samples (those stamped after ``after_ns``, when given)."""
        decimation = self.format[0][1]
        descriptors = [desc for desc, _ in self.format]
        with_temperature = mip.FIELD_TEMPERATURE_STATISTICS in descriptors
        carry = self._acc
        t_ns = np.concatenate([carry.t_ns] + [b.t_ns for b in batches])
        dtheta = np.concatenate([carry.dtheta] + [b.dtheta for b in batches])
        dvel = np.concatenate([carry.dvel] + [b.dvel for b in batches])
        temperature = (np.concatenate([carry.temperature_c] + [b.temperature_c for b in batches])
                       if with_temperature else carry.temperature_c)
        if after_ns is not None:
            keep = t_ns > after_ns
            t_ns, dtheta, dvel = t_ns[keep], dtheta[keep], dvel[keep]
            temperature = temperature[keep] if with_temperature else temperature
        dt = batches[0].dt_s * decimation
        used = (len(t_ns) // decimation) * decimation
        self._acc = _Accumulator(t_ns[used:], dtheta[used:], dvel[used:], temperature[used:])
        if used == 0:
            return b""
        statistics = None
        if with_temperature:  # over each packet's own d samples: (N,) min = max = mean when d = 1
            statistics = temperature[:used]
        if decimation > 1:
            t_ns = t_ns[decimation - 1 : used : decimation]
            dtheta = dtheta[:used].reshape(-1, decimation, 3).sum(axis=1)
            dvel = dvel[:used].reshape(-1, decimation, 3).sum(axis=1)
            if statistics is not None:
                per_packet = statistics.reshape(-1, decimation)
                statistics = np.stack([per_packet.min(axis=1), per_packet.max(axis=1), per_packet.mean(axis=1)], axis=1)
        self.packets_sent += len(t_ns)
        return mip.encode_imu_data_packets(descriptors, t_ns.astype(np.uint64), dvel / dt, dtheta / dt, dtheta, dvel,
                                           statistics)


class _Nack(Exception):
    def __init__(self, code: int) -> None:
        self.code = code
        super().__init__(code)
