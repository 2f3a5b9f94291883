"""A device's serial line as a pseudo-terminal, served by one thread.

The endpoint opens a pty pair, puts it in raw mode and publishes the slave's path (``/dev/pts/N``): the host
opens that path with pyserial (or any terminal program) as it would a real port. The endpoint thread waits on
the master side and on a wake-up pipe; it hands received bytes to the device's protocol handler, calls the
handler's ``on_tick`` whenever it wakes (the world wakes it after every physics step, so a streaming device
sends its new samples), and writes what the handler sends.

Every byte passes through the endpoint's :class:`~tiptrack.emulators.faults.ByteFaults`. Output the host does
not read is buffered up to ``max_pending`` bytes; beyond that the oldest bytes are lost and counted
(``overrun_bytes``), as a UART's receive buffer overruns. The emulator keeps its own slave descriptor open, so a
host closing and re-opening the port never hangs up the device; ``disconnect()`` (the Disconnect fault) closes
both sides, and the host sees a hang-up.

``trace_output()`` makes the endpoint note every write to the line (the simulated and the wall time, and how
many bytes), for tests that check when a device's output reaches its host.
"""

from __future__ import annotations

import os
import select
import threading
import time
import tty
from collections import deque
from typing import Protocol

from tiptrack.emulators.faults import ByteFaults
from tiptrack.emulators.sim_clock import SimulatedClock


class ProtocolHandler(Protocol):
    def on_bytes(self, data: bytes, endpoint: PtyEndpoint) -> None:
        """Bytes from the host (after faults); answer with ``endpoint.send``."""

    def on_tick(self, endpoint: PtyEndpoint) -> None:
        """Called whenever the endpoint wakes (after each world step, and at least every ``idle_wait_s``)."""


class PtyEndpoint:
    def __init__(
        self,
        name: str,
        clock: SimulatedClock,
        handler: ProtocolHandler,
        idle_wait_s: float = 0.05,
        max_pending: int = 1 << 20,
    ) -> None:
        self.name = name
        self.clock = clock
        self.handler = handler
        self.faults = ByteFaults()
        self.idle_wait_s = idle_wait_s
        self.max_pending = max_pending
        self.overrun_bytes = 0
        self.bytes_in = 0
        self.bytes_out = 0
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.path = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._pending = bytearray()
        self._stop = threading.Event()
        self._closed = False
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        # what the world's holds see of the endpoint thread's work (tiptrack.emulators.line_hold): wake-ups asked
        # for and served, and bytes taken from the line whose handling has not ended
        self._wake_lock = threading.Lock()
        self._wakes_asked = 0
        self._wakes_served = 0
        self._servicing = False
        self.output_trace: deque[tuple[int, float, int]] | None = None  # see trace_output

    # ------------------------------------------------------------------------------------------------ control
    def start(self) -> PtyEndpoint:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"tiptrack-{self.name}", daemon=True)
            self._thread.start()
        return self

    def wake(self) -> None:
        """Thread-safe: make the endpoint thread run ``on_tick`` soon."""
        with self._wake_lock:
            self._wakes_asked += 1
        try:
            os.write(self._wake_w, b"\0")
        except (BlockingIOError, OSError):
            pass  # already signalled (pipe full) or closed

    def stop(self) -> None:
        self._stop.set()
        self.wake()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        self._close_fds()
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass

    def trace_output(self, max_writes: int = 100_000) -> deque[tuple[int, float, int]]:
        """From now on note each write to the line as (simulated ns, ``time.monotonic()`` s, bytes written), the
        last ``max_writes`` of them; returns the record."""
        self.output_trace = deque(maxlen=max_writes)
        return self.output_trace

    def disconnect(self) -> None:
        """The device goes away: close the pseudo-terminal (from any thread)."""
        self.faults._disconnect = True  # noqa: SLF001 - the endpoint owns its fault state
        self.wake()

    @property
    def serving(self) -> bool:
        """The endpoint thread has work in hand: a wake-up not yet served (its ``on_tick`` and the write of what
        that sent), or host bytes it has taken from the line and not finished answering."""
        with self._wake_lock:
            return self._servicing or self._wakes_served < self._wakes_asked

    @property
    def connected(self) -> bool:
        return not self._closed

    @property
    def error(self) -> BaseException | None:
        """An exception that ended the endpoint thread (None while healthy)."""
        return self._error

    def _close_fds(self) -> None:
        if self._closed:
            return
        self._closed = True
        for fd in (self._master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass

    # ---------------------------------------------------------------------------------------------------- I/O
    def send(self, data: bytes) -> None:
        """Queue bytes for the host (called from the endpoint thread, by the handler)."""
        if not data or self._closed:
            return
        data = self.faults.outgoing(data, self.clock.now_ns())
        self._queue(data)

    def _queue(self, data: bytes) -> None:
        if not data:
            return
        self._pending += data
        excess = len(self._pending) - self.max_pending
        if excess > 0:
            del self._pending[:excess]
            self.overrun_bytes += excess

    def _flush(self) -> None:
        while self._pending:
            try:
                written = os.write(self._master, self._pending)
            except BlockingIOError:
                return
            except OSError:
                self._pending.clear()
                return
            self.bytes_out += written
            del self._pending[:written]
            if self.output_trace is not None:
                self.output_trace.append((self.clock.now_ns(), time.monotonic(), written))

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                if self.faults.disconnect_requested:
                    self._pending.clear()
                    self._close_fds()
                    return
                timeout = 0.002 if self.faults.holding else self.idle_wait_s
                writers = [self._master] if self._pending else []
                readable, _, _ = select.select([self._master, self._wake_r], writers, [], timeout)
                with self._wake_lock:  # served by this iteration: every wake-up asked for until now
                    asked = self._wakes_asked
                    self._servicing = self._master in readable
                if self._wake_r in readable:
                    try:
                        while os.read(self._wake_r, 4096):
                            pass
                    except BlockingIOError:
                        pass
                if self._master in readable:
                    try:
                        data = os.read(self._master, 4096)
                    except BlockingIOError:
                        data = b""
                    except OSError:
                        data = b""
                    if data:
                        self.bytes_in += len(data)
                        data = self.faults.incoming(data)
                        if data:
                            self.handler.on_bytes(data, self)
                self.handler.on_tick(self)
                self._queue(self.faults.release(self.clock.now_ns()))
                self._flush()
                with self._wake_lock:
                    self._wakes_served = asked
                    self._servicing = False
        except BaseException as error:  # noqa: BLE001 - recorded for the backdoor and the tests
            self._error = error
            raise
