"""A serial port for the drivers: pyserial opens and configures it (baud rate, framing, raw mode; a bench
port or an emulator's pseudo-terminal alike), and every read or write here waits at most until a Deadline.

Transport failures become typed errors: a port that cannot be opened, reports hang-up, or fails a read or
write raises DeviceDisconnected; nothing (enough) within the deadline raises DeviceTimeout (logged at WARNING
here). The port keeps the bytes read past a terminator for the next call.

Wire trace (tiptrack.logs.ByteTrace, at DEBUG on ``tiptrack.wire.<device name>``): every write and the reads
that answer it, in hex; a stream of reads no write asked for (an IMU's data) summarised once a second. A driver
that traces its exchanges itself, in its protocol's terms, opens the port with ``trace=False``.
"""

from __future__ import annotations

import logging
import os
import select
from collections.abc import Callable
from dataclasses import dataclass

import serial

from tiptrack.clock import Clock
from tiptrack.devices.deadline import Deadline
from tiptrack.devices.errors import DeviceDisconnected, DeviceTimeout
from tiptrack.logs import ByteTrace, format_bytes, logged, wire_logger

logger = logging.getLogger(__name__)


def _ready(fd: int, for_write: bool, timeout_s: float) -> bool:
    """``select`` on one descriptor: readable (or writable) within ``timeout_s``."""
    if for_write:
        return bool(select.select([], [fd], [], timeout_s)[1])
    return bool(select.select([fd], [], [], timeout_s)[0])


def _ready_now(fd: int, for_write: bool) -> bool:
    """Clock.waiting's ``ready``, asked from the emulated world's thread: the wait is about to end."""
    try:
        return _ready(fd, for_write, 0.0)
    except (OSError, ValueError):
        return True  # closed: the wait ends with an error


def _wait_ready(fd: int, deadline: Deadline, for_write: bool = False) -> bool:
    """Readable (or writable) now, or else within the deadline's ``remaining()``. Only a wait that blocks is a
    wait for the device (Clock.waiting: on the emulated station the run's time passes there and nowhere else)."""
    if _ready(fd, for_write, 0.0):
        return True
    with deadline.waiting(lambda: _ready_now(fd, for_write)):
        return _ready(fd, for_write, deadline.remaining())


@dataclass(frozen=True)
class SerialSettings:
    port: str
    baudrate: int = 115200
    bytesize: int = 8
    parity: str = "N"
    stopbits: float = 1

    def __post_init__(self) -> None:
        if not self.port:
            raise ValueError("serial port: a device path is required")
        if self.baudrate <= 0:
            raise ValueError(f"serial port {self.port}: baud rate must be positive, got {self.baudrate!r}")


class SerialPort:
    """One open serial line. ``device`` names it in errors ('turntable /dev/pts/3'); its first word names the
    wire logger (``tiptrack.wire.turntable``). ``trace``: the bytes written and read go to the wire trace."""

    def __init__(self, settings: SerialSettings, device: str, trace: bool = True) -> None:
        self.settings = settings
        self.device = device
        self.wire = wire_logger(device)
        self._trace = ByteTrace(self.wire) if trace else None
        self._buffer = bytearray()
        try:
            self._serial = serial.Serial(
                settings.port,
                baudrate=settings.baudrate,
                bytesize=settings.bytesize,
                parity=settings.parity,
                stopbits=settings.stopbits,
                timeout=0,
                write_timeout=0,
            )
        except (serial.SerialException, OSError, ValueError) as error:
            raise logged(logger, DeviceDisconnected(device, f"cannot open {settings.port}: {error}")) from None
        self._fd = self._serial.fileno()
        self.wire.debug("open %s at %d baud, %d%s%g", settings.port, settings.baudrate, settings.bytesize,
                        settings.parity, settings.stopbits)

    # ------------------------------------------------------------------------------------------------ life cycle
    def close(self) -> None:
        if self._trace is not None:
            self._trace.flush()
        try:
            self._serial.close()
        except (serial.SerialException, OSError):
            pass
        self.wire.debug("closed %s", self.settings.port)

    @property
    def is_open(self) -> bool:
        return bool(self._serial.is_open)

    def __enter__(self) -> SerialPort:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------------------------------------------ I/O
    def _lost(self, error: BaseException) -> DeviceDisconnected:
        return logged(logger, DeviceDisconnected(self.device, f"{self.settings.port}: {error}"))

    def _timeout(self, message: str, partial: bytes = b"") -> DeviceTimeout:
        if partial and self._trace is not None:
            self._trace.event("rx (incomplete) %s", format_bytes(partial))
        return logged(logger, DeviceTimeout(self.device, message))

    def _received(self, data: bytes) -> bytes:
        if self._trace is not None:
            self._trace.rx(data)
        return data

    def write(self, data: bytes, deadline: Deadline) -> None:
        if self._trace is not None:
            self._trace.tx(data)
        view = memoryview(data)
        while view:
            try:
                if not _wait_ready(self._fd, deadline, for_write=True):
                    raise self._timeout(f"could not send {len(view)} bytes within {deadline.seconds:g} s")
                written = os.write(self._fd, view)
            except BlockingIOError:
                continue
            except (OSError, ValueError) as error:
                raise self._lost(error) from None
            view = view[written:]

    def _fill(self, deadline: Deadline | None) -> bool:
        """Wait (up to the deadline; not at all without one) for bytes and append them to the buffer."""
        try:
            readable = _ready(self._fd, False, 0.0) if deadline is None else _wait_ready(self._fd, deadline)
            if not readable:
                return False
            chunk = os.read(self._fd, 65536)
        except BlockingIOError:
            return False
        except (OSError, ValueError) as error:
            raise self._lost(error) from None
        if not chunk:
            raise self._lost(EOFError("the line reports data but delivers none (hang-up)"))
        self._buffer += chunk
        return True

    def read_available(self, deadline: Deadline | None = None) -> bytes:
        """Whatever is buffered or arrives first (waiting up to the deadline); b'' if nothing came."""
        if not self._buffer:
            self._fill(deadline)
        while self._fill(None):  # take what else is already there without waiting
            pass
        data = bytes(self._buffer)
        self._buffer.clear()
        return self._received(data)

    def read_exact(self, count: int, deadline: Deadline) -> bytes:
        while len(self._buffer) < count:
            if not self._fill(deadline) and deadline.expired:
                raise self._timeout(f"{len(self._buffer)} of {count} bytes within {deadline.seconds:g} s",
                                    bytes(self._buffer))
        data = bytes(self._buffer[:count])
        del self._buffer[:count]
        return self._received(data)

    def read_until(self, terminator: bytes, deadline: Deadline) -> bytes:
        """Bytes up to and including ``terminator``."""
        while True:
            index = self._buffer.find(terminator)
            if index >= 0:
                end = index + len(terminator)
                data = bytes(self._buffer[:end])
                del self._buffer[:end]
                return self._received(data)
            if not self._fill(deadline) and deadline.expired:
                partial = bytes(self._buffer)
                raise self._timeout(f"no complete reply within {deadline.seconds:g} s (got {partial[:40]!r})",
                                    partial)

    def discard_input(self) -> int:
        """Drop what is buffered and waiting (stale replies after a timeout); returns the count dropped. A
        discard is traced with the count and the first bytes dropped."""
        first = bytes(self._buffer[:16])
        dropped = len(self._buffer)
        self._buffer.clear()
        while True:
            try:
                readable, _, _ = select.select([self._fd], [], [], 0)
                if not readable:
                    break
                chunk = os.read(self._fd, 65536)
            except BlockingIOError:
                break
            except (OSError, ValueError) as error:
                raise self._lost(error) from None
            if not chunk:
                raise self._lost(EOFError("hang-up"))
            first = first or chunk[:16]
            dropped += len(chunk)
        if dropped and self._trace is not None:
            self._trace.event("rx discarded %d B: %s", dropped, format_bytes(first, 16))
        return dropped


class ClockedSerial(serial.Serial):
    """A pyserial port whose ``read`` and ``write`` wait until a Deadline on the station's clock (run-time
    budget ``budget_s``), for third-party protocol masters that only know pyserial (minimalmodbus): they keep
    their framing and checks, the waits follow the station's clock like every other driver call. A write that
    cannot be completed in time raises serial.SerialTimeoutException. ``trace`` (the driver's wire trace) is
    given each write before it is sent (``"tx"``) and each read once it ends (``"rx"``, b'' if nothing came)."""

    def __init__(self, port: str, clock: Clock, budget_s: float,
                 trace: Callable[[str, bytes], None] | None = None, **settings: object) -> None:
        self.clock = clock
        self.budget_s = budget_s
        self.trace = trace
        super().__init__(port, timeout=0, write_timeout=0, **settings)  # type: ignore[arg-type]

    def write(self, data: bytes) -> int:  # type: ignore[override]
        deadline = Deadline(self.clock, self.budget_s)
        if self.trace is not None:
            self.trace("tx", bytes(data))
        view = memoryview(bytes(data))
        total = len(view)
        while view:
            if _wait_ready(self.fileno(), deadline, for_write=True):
                try:
                    written = os.write(self.fileno(), view)
                except BlockingIOError:
                    continue
                view = view[written:]
            elif deadline.expired:
                raise serial.SerialTimeoutException(f"Write timeout: {len(view)} of {total} bytes unsent "
                                                    f"within {deadline.seconds:g} s")
        return total

    def read(self, size: int = 1) -> bytes:
        deadline = Deadline(self.clock, self.budget_s)
        out = bytearray()
        while len(out) < size:
            if _wait_ready(self.fileno(), deadline):
                out += super().read(size - len(out))
            elif deadline.expired:
                break
        if self.trace is not None:
            self.trace("rx", bytes(out))
        return bytes(out)
