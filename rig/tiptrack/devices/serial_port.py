"""A serial port for the drivers: pyserial opens and configures it (baud rate, framing, raw mode; a bench
port or an emulator's pseudo-terminal alike), and every read or write here waits at most until a Deadline.

Transport failures become typed errors: a port that cannot be opened, reports hang-up, or fails a read or
write raises DeviceDisconnected; nothing (enough) within the deadline raises DeviceTimeout. The port keeps
the bytes read past a terminator for the next call.
"""

from __future__ import annotations

import os
import select
from dataclasses import dataclass

import serial

from tiptrack.clock import Clock
from tiptrack.devices.deadline import Deadline
from tiptrack.devices.errors import DeviceDisconnected, DeviceTimeout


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
    """One open serial line. ``device`` names it in errors ('turntable /dev/pts/3')."""

    def __init__(self, settings: SerialSettings, device: str) -> None:
        self.settings = settings
        self.device = device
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
            raise DeviceDisconnected(device, f"cannot open {settings.port}: {error}") from None
        self._fd = self._serial.fileno()

    # ------------------------------------------------------------------------------------------------ life cycle
    def close(self) -> None:
        try:
            self._serial.close()
        except (serial.SerialException, OSError):
            pass

    @property
    def is_open(self) -> bool:
        return bool(self._serial.is_open)

    def __enter__(self) -> SerialPort:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------------------------------------------ I/O
    def _lost(self, error: BaseException) -> DeviceDisconnected:
        return DeviceDisconnected(self.device, f"{self.settings.port}: {error}")

    def write(self, data: bytes, deadline: Deadline) -> None:
        view = memoryview(data)
        while view:
            try:
                if not _wait_ready(self._fd, deadline, for_write=True):
                    raise DeviceTimeout(self.device, f"could not send {len(view)} bytes within {deadline.seconds:g} s")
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
        return data

    def read_exact(self, count: int, deadline: Deadline) -> bytes:
        while len(self._buffer) < count:
            if not self._fill(deadline) and deadline.expired:
                raise DeviceTimeout(
                    self.device, f"{len(self._buffer)} of {count} bytes within {deadline.seconds:g} s"
                )
        data = bytes(self._buffer[:count])
        del self._buffer[:count]
        return data

    def read_until(self, terminator: bytes, deadline: Deadline) -> bytes:
        """Bytes up to and including ``terminator``."""
        while True:
            index = self._buffer.find(terminator)
            if index >= 0:
                end = index + len(terminator)
                data = bytes(self._buffer[:end])
                del self._buffer[:end]
                return data
            if not self._fill(deadline) and deadline.expired:
                partial = bytes(self._buffer)
                raise DeviceTimeout(
                    self.device, f"no complete reply within {deadline.seconds:g} s (got {partial[:40]!r})"
                )

    def discard_input(self) -> int:
        """Drop what is buffered and waiting (stale replies after a timeout); returns the count dropped."""
        dropped = len(self._buffer)
        self._buffer.clear()
        while True:
            try:
                readable, _, _ = select.select([self._fd], [], [], 0)
                if not readable:
                    return dropped
                chunk = os.read(self._fd, 65536)
            except BlockingIOError:
                return dropped
            except (OSError, ValueError) as error:
                raise self._lost(error) from None
            if not chunk:
                raise self._lost(EOFError("hang-up"))
            dropped += len(chunk)


class ClockedSerial(serial.Serial):
    """A pyserial port whose ``read`` and ``write`` wait until a Deadline on the station's clock (run-time
    budget ``budget_s``), for third-party protocol masters that only know pyserial (minimalmodbus): they keep
    their framing and checks, the waits follow the station's clock like every other driver call. A write that
    cannot be completed in time raises serial.SerialTimeoutException."""

    def __init__(self, port: str, clock: Clock, budget_s: float, **settings: object) -> None:
        self.clock = clock
        self.budget_s = budget_s
        super().__init__(port, timeout=0, write_timeout=0, **settings)  # type: ignore[arg-type]

    def write(self, data: bytes) -> int:  # type: ignore[override]
        deadline = Deadline(self.clock, self.budget_s)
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
        return bytes(out)
