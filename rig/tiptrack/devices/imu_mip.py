"""IMU driver for MicroStrain MIP devices over a serial line (an :class:`~tiptrack.devices.interfaces.ImuSource`).

Every command is one MIP packet answered by an ACK/NACK in the same descriptor set within the call's deadline.
A NACK raises DeviceRejected with the device's code; a NACK 2 (the device received a corrupt packet) or a
corrupt reply in the command's descriptor set is answered by resending the command, up to ``retries`` times.
Data packets that arrive while a command waits for its reply are kept for ``read``.

``read`` returns the next samples of the stream in device time (the 0xD5 reference time, when the message
carries it): a gap in that time counts as missing samples, a time that does not increase as out of order
(the sample is dropped); corrupt or malformed packets are counted and skipped by the parser, never decoded.
The default message is delta theta, delta velocity, temperature statistics and reference time (0x07, 0x08,
0x14, 0xD5); each sample's ``temperature_c`` is the mean its packet's 0x14 field reported.

``temperature_c`` is the sensor's temperature through the unit's own field 0x14 (its mean, degC). While
streaming it is the one the last packet received carried (what has arrived is taken in first; DeviceRejected
if the configured fields lack 0x14). Idle, it is asked for by Poll IMU Message (0x0C/0x01) with field 0x14:
the ACK and then the data packet, both within the call's deadline; the polled packet is returned, not stored
as a stream sample. What span the mean covers depends on the unit's firmware (docs/serial-devices.md).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from tiptrack.clock import Clock
from tiptrack.devices import mip_codec as mip
from tiptrack.devices.deadline import Deadline
from tiptrack.devices.errors import DeviceError, DeviceLimitError, DeviceProtocolError, DeviceRejected, DeviceTimeout
from tiptrack.devices.interfaces import DeviceIdentity, ImuBatch, SafeOnExit, StreamStatistics
from tiptrack.devices.serial_port import SerialPort, SerialSettings

DEFAULT_FIELDS = (mip.FIELD_DELTA_THETA, mip.FIELD_DELTA_VELOCITY, mip.FIELD_TEMPERATURE_STATISTICS,
                  mip.FIELD_REFERENCE_TIME)


@dataclass(frozen=True)
class MipImuConfig:
    port: str
    baudrate: int = 115200
    timeout_s: float = 1.0  # run time allowed for one command's reply
    retries: int = 2  # resends after a corrupt exchange
    fields: tuple[int, ...] = DEFAULT_FIELDS
    name: str = "imu"

    def __post_init__(self) -> None:
        if not self.timeout_s > 0:
            raise ValueError(f"MIP IMU: timeout_s must be positive, got {self.timeout_s!r}")
        if self.retries < 0:
            raise ValueError(f"MIP IMU: retries must not be negative, got {self.retries!r}")
        unknown = [f for f in self.fields if f not in mip.IMU_DATA_FIELDS]
        if unknown or not self.fields:
            raise ValueError(f"MIP IMU: fields must be a non-empty subset of {mip.IMU_DATA_FIELDS}, got {self.fields}")


class MipImu(SafeOnExit):
    def __init__(self, config: MipImuConfig, clock: Clock) -> None:
        self.config = config
        self.clock = clock
        self.device = f"{config.name} {config.port}"
        self._port = SerialPort(SerialSettings(config.port, config.baudrate), self.device)
        self._parser = mip.MipStreamParser(keep_corrupt=True)
        self._blocks: deque[mip.ImuDataBlock] = deque()
        self._stored = 0
        self._statistics = StreamStatistics()
        self._decimation = 1
        self._base_rate_hz = 0
        self._rate_hz = 0.0
        self._last_t_ns: int | None = None
        self._streaming = False
        self._last_temperature_c: float | None = None  # the stream's latest 0x14 mean
        self._poll_fields: tuple[int, ...] | None = None  # a poll waits for a data packet with these fields
        self._polled: list[mip.MipPacket] = []
        self._info: mip.MipDeviceInfo | None = None
        self.resends = 0

    # ------------------------------------------------------------------------------------------ life cycle
    def open(self) -> DeviceIdentity:
        """Quiet the device (idle), check it answers, and read its identity and base rate (so that a stream rate
        the unit cannot give is refused later before anything is sent)."""
        self._port.discard_input()
        self.transact(mip.set_idle())
        self._port.discard_input()
        self._parser.clear()
        self.ping()
        identity = self.identity()
        self.base_rate_hz()
        return identity

    def close(self) -> None:
        self._port.close()

    # --------------------------------------------------------------------------------------------- commands
    def _receive(self, deadline: Deadline | None) -> list[mip.MipPacket]:
        """Take in what arrives (waiting up to the deadline; without one, only what is there): data packets are
        stored for ``read`` (or, while a poll waits, the one with its fields is kept for the poll); the other
        packets are returned."""
        chunk = self._port.read_available(deadline)
        if not chunk:
            return []
        replies = []
        for packet in self._parser.feed(chunk):
            if isinstance(packet, mip.ImuDataBlock):
                self._keep(packet)
            elif packet.descriptor_set == mip.IMU_DATA_SET:
                if self._poll_fields is not None and tuple(f.descriptor for f in packet.fields) == self._poll_fields:
                    self._polled.append(packet)
                else:
                    self._keep_record(packet)
            else:
                replies.append(packet)
        return replies

    def transact(self, packet: mip.MipPacket, timeout_s: float | None = None) -> mip.MipPacket:
        """Send a one-command packet and return the reply that ACKs it."""
        return self._transact(packet, timeout_s)[0]

    def _transact(self, packet: mip.MipPacket, timeout_s: float | None) -> tuple[mip.MipPacket, Deadline]:
        """``transact``, and the deadline of the attempt that was ACKed (a poll waits for its data on it)."""
        command = packet.fields[0].descriptor
        encoded = packet.encode()
        for attempt in range(self.config.retries + 1):
            deadline = Deadline(self.clock, timeout_s or self.config.timeout_s)
            self._parser.corrupt_frames.clear()
            self._port.write(encoded, deadline)
            resend = False
            while not resend:
                for reply in self._receive(deadline):
                    if reply.descriptor_set != packet.descriptor_set:
                        continue
                    code = mip.ack_code(reply, command)
                    if code is None:
                        continue
                    if code == mip.ACK_OK:
                        return reply, deadline
                    if code == mip.NACK_BAD_CHECKSUM and attempt < self.config.retries:
                        resend = True
                        break
                    raise DeviceRejected(
                        self.device,
                        f"command 0x{packet.descriptor_set:02X}/0x{command:02X} refused: "
                        f"{mip.NACK_NAMES.get(code, 'unknown code')}",
                        code=code,
                    )
                if not resend and any(
                    len(f) > 2 and f[2] == packet.descriptor_set for f in self._parser.corrupt_frames
                ):
                    if attempt < self.config.retries:
                        resend = True
                    else:
                        raise DeviceProtocolError(
                            self.device, f"corrupt reply to 0x{packet.descriptor_set:02X}/0x{command:02X}"
                        )
                if not resend and deadline.expired:
                    raise DeviceTimeout(
                        self.device,
                        f"no reply to 0x{packet.descriptor_set:02X}/0x{command:02X} within {deadline.seconds:g} s",
                    )
            self.resends += 1
            self._parser.corrupt_frames.clear()
        raise AssertionError("unreachable")  # pragma: no cover

    def ping(self, timeout_s: float | None = None) -> None:
        self.transact(mip.ping(), timeout_s)

    def idle(self, timeout_s: float | None = None) -> None:
        self.transact(mip.set_idle(), timeout_s)
        self._streaming = False

    def resume(self, timeout_s: float | None = None) -> None:
        self.transact(mip.resume(), timeout_s)

    def device_info(self, timeout_s: float | None = None) -> mip.MipDeviceInfo:
        reply = self.transact(mip.get_device_info(), timeout_s)
        info_field = reply.field(mip.REPLY_DEVICE_INFO)
        if info_field is None:
            raise DeviceProtocolError(self.device, "device information reply without its 0x81 field")
        try:
            self._info = mip.MipDeviceInfo.decode_field(info_field.data)
        except mip.MipFrameError as error:
            raise DeviceProtocolError(self.device, str(error)) from None
        return self._info

    def base_rate_hz(self, timeout_s: float | None = None) -> int:
        reply = self.transact(mip.get_base_rate(mip.IMU_DATA_SET), timeout_s)
        rate_field = reply.field(mip.REPLY_BASE_RATE)
        if rate_field is None or len(rate_field.data) != 3:
            raise DeviceProtocolError(self.device, "base rate reply without a valid 0x8E field")
        self._base_rate_hz = int.from_bytes(rate_field.data[1:3], "big")
        if self._base_rate_hz <= 0:
            raise DeviceProtocolError(self.device, f"base rate {self._base_rate_hz} Hz")
        return self._base_rate_hz

    def poll(self, descriptors: Sequence[int], timeout_s: float | None = None) -> mip.ImuDataRecord:
        """One IMU data packet with ``descriptors`` for the present instant (Poll IMU Message, 0x0C/0x01): the ACK,
        then the data packet, both within one deadline; a corrupt data packet is answered by polling again, up
        to ``retries`` times. A NACK raises DeviceRejected with the device's code (3: a descriptor it does not
        know). The packet is returned, not stored for ``read``. Meant for an idle unit: while the stream runs,
        a stream packet that has exactly the polled fields would be taken for the answer."""
        fields = tuple(descriptors)
        command = mip.poll_imu_message(fields)
        name = f"poll 0x0C/0x01 of {', '.join(f'0x{f:02X}' for f in fields)}"
        layout = self._parser.layout
        self._parser.expect_imu_layout(None)  # the bulk path would take a packet of the stream's layout for a sample
        self._poll_fields = fields
        try:
            for attempt in range(self.config.retries + 1):
                self._polled.clear()
                _, deadline = self._transact(command, timeout_s)
                while not self._polled:
                    if any(len(f) > 2 and f[2] == mip.IMU_DATA_SET for f in self._parser.corrupt_frames):
                        break
                    if deadline.expired:
                        raise DeviceTimeout(self.device, f"{name}: ACKed, no data packet within {deadline.seconds:g} s")
                    self._receive(deadline)
                if self._polled:
                    try:
                        return mip.decode_imu_data(self._polled[0])
                    except mip.MipFrameError as error:
                        raise DeviceProtocolError(self.device, f"{name}: {error}") from None
                if attempt == self.config.retries:
                    raise DeviceProtocolError(self.device, f"{name}: corrupt data packet")
                self.resends += 1
        finally:
            self._poll_fields = None
            self._polled.clear()
            self._parser.expect_imu_layout(layout)
        raise AssertionError("unreachable")  # pragma: no cover

    def temperature_c(self, timeout_s: float | None = None) -> float:
        """The sensor temperature the unit reports in its field 0x14 (the mean, degC): streaming, the last one
        the stream carried; idle, by one poll (see the module docstring)."""
        if not self._streaming:
            record = self.poll((mip.FIELD_TEMPERATURE_STATISTICS,), timeout_s)
            if record.temperature_c is None:
                raise DeviceProtocolError(self.device, "polled data packet without its 0x14 field")
            return float(record.temperature_c)
        if mip.FIELD_TEMPERATURE_STATISTICS not in self.config.fields:
            raise DeviceRejected(
                self.device,
                "the stream's message has no temperature field 0x14 (configured fields "
                f"{', '.join(f'0x{f:02X}' for f in self.config.fields)}): add 0x14, or stop the stream to poll it",
            )
        self._receive(None)  # what has arrived so far
        if self._last_temperature_c is None:
            deadline = Deadline(self.clock, timeout_s or self.config.timeout_s)
            while self._last_temperature_c is None:
                if deadline.expired:
                    raise DeviceTimeout(self.device, f"no streamed temperature within {deadline.seconds:g} s")
                self._receive(deadline)
        return self._last_temperature_c

    def identity(self) -> DeviceIdentity:
        info = self._info or self.device_info()
        version = f"{info.firmware_version // 1000}.{(info.firmware_version // 100) % 10}.{info.firmware_version % 100:02d}"
        return DeviceIdentity("imu", f"{info.model_name} {info.model_number}".strip(), version, info.serial_number,
                              self.config.port)

    # ----------------------------------------------------------------------------------------------- stream
    def start_stream(self, rate_hz: float, timeout_s: float | None = None) -> None:
        base = self._base_rate_hz or self.base_rate_hz(timeout_s)
        decimation = base / rate_hz if rate_hz > 0 else 0.0
        if rate_hz <= 0 or abs(decimation - round(decimation)) > 1e-9 or round(decimation) < 1:
            raise DeviceLimitError(self.device, f"{rate_hz:g} Hz is not the base rate {base} Hz over a whole number")
        self._decimation = int(round(decimation))
        self._rate_hz = base / self._decimation
        entries = [(f, self._decimation) for f in self.config.fields]
        self.transact(mip.message_format(entries), timeout_s)
        self._parser.expect_imu_layout(mip.ImuPacketLayout(self.config.fields))
        self.transact(mip.stream_enable(True), timeout_s)
        self.transact(mip.resume(), timeout_s)
        self._last_t_ns = None
        self._last_temperature_c = None
        self._streaming = True

    def stop_stream(self, timeout_s: float | None = None) -> None:
        self.transact(mip.stream_enable(False), timeout_s)
        self._streaming = False
        self._clear_samples()

    @property
    def statistics(self) -> StreamStatistics:
        counters = self._parser.counters
        self._statistics.rejected_frames = counters.rejected
        self._statistics.skipped_bytes = counters.skipped_bytes
        return self._statistics

    def _clear_samples(self) -> None:
        self._blocks.clear()
        self._stored = 0
        self._last_temperature_c = None

    def _keep_record(self, packet: mip.MipPacket) -> None:
        try:
            record = mip.decode_imu_data(packet)
        except mip.MipFrameError:
            self._parser.counters.malformed += 1
            return

        def one(value: tuple[float, float, float] | None) -> np.ndarray | None:
            return None if value is None else np.asarray([value], dtype=float)

        t_ns = None if record.t_ns is None else np.asarray([record.t_ns], dtype=np.int64)
        temperature = None if record.temperature_c is None else np.asarray([record.temperature_c], dtype=float)
        self._keep(mip.ImuDataBlock(t_ns, one(record.accel), one(record.gyro), one(record.dtheta), one(record.dvel),
                                    temperature))

    def _keep(self, block: mip.ImuDataBlock) -> None:
        """Check the device times of new samples (drop those out of order, count gaps) and store them."""
        t = block.t_ns
        if t is not None and self._rate_hz and len(t):
            previous = -np.inf if self._last_t_ns is None else float(self._last_t_ns)
            running = np.maximum.accumulate(np.concatenate([[previous], t.astype(float)]))
            keep = t > running[:-1]
            if not keep.all():
                self._statistics.out_of_order += int((~keep).sum())
                block = block.select(keep)
                t = block.t_ns
            if len(t) == 0:  # type: ignore[arg-type]
                return
            step = 1e9 / self._rate_hz
            stamps = t.astype(float) if self._last_t_ns is None else np.concatenate([[previous], t.astype(float)])
            missing = np.rint(np.diff(stamps) / step) - 1
            self._statistics.missing_samples += int(missing[missing > 0].sum())
            self._last_t_ns = int(t[-1])  # type: ignore[index]
        if block.temperature_c is not None and len(block.temperature_c):
            self._last_temperature_c = float(block.temperature_c[-1])
        self._blocks.append(block)
        self._stored += len(block)

    def read(self, count: int, timeout_s: float | None = None) -> ImuBatch:
        if count < 1:
            raise ValueError(f"read: count must be at least 1, got {count}")
        if not self._rate_hz:
            raise DeviceError(self.device, "read before start_stream")
        # the samples' own duration, 10 % for clock and buffering slack, and one exchange's deadline
        budget = timeout_s if timeout_s is not None else 1.1 * count / self._rate_hz + self.config.timeout_s
        deadline = Deadline(self.clock, budget)
        while self._stored < count:
            self._receive(deadline)
            if self._stored < count and deadline.expired:
                raise DeviceTimeout(self.device, f"{self._stored} of {count} samples within {deadline.seconds:g} s")
        taken: list[mip.ImuDataBlock] = []
        needed = count
        while needed:
            block = self._blocks.popleft()
            if len(block) > needed:
                self._blocks.appendleft(block.select(slice(needed, None)))
                block = block.select(slice(None, needed))
            taken.append(block)
            needed -= len(block)
        self._stored -= count
        self._statistics.samples += count
        return self._batch(taken)

    def _batch(self, blocks: list[mip.ImuDataBlock]) -> ImuBatch:
        def column(name: str) -> np.ndarray | None:
            values = [getattr(b, name) for b in blocks]
            if any(v is None for v in values):
                return None
            return np.concatenate(values)

        t_ns = column("t_ns")
        if t_ns is None:
            t_ns = np.full(sum(len(b) for b in blocks), self.clock.now_ns(), dtype=np.int64)
        return ImuBatch(t_ns=t_ns.astype(np.int64), dtheta=column("dtheta"), dvel=column("dvel"), gyro=column("gyro"),
                        accel=column("accel"), temperature_c=column("temperature_c"))

    # ------------------------------------------------------------------------------------------------- safe
    def safe(self) -> None:
        """Stream off, then idle; both are tried even if the first fails."""
        failures: list[DeviceError] = []
        for step in (lambda: self.transact(mip.stream_enable(False)), self.idle):
            try:
                step()
            except DeviceError as error:
                failures.append(error)
        self._streaming = False
        self._clear_samples()
        if failures:
            raise failures[0]
