"""World holds for pty lines: the world's clock stands still while a request to a device is in flight.

A request is in flight from the moment the host's bytes reach the line until the host has the answer: the
bytes wait on the pty to be read, or the protocol handler is working on them (a wrapper around the handler
marks that), or (``count_output``) the answer waits to be written to the line or to be read by the host. The
last is bounded: output the host leaves unread for ``OUTPUT_HOLD_S`` of wall time (it has closed the port, or
stopped reading) no longer holds the world until the host reads again. For a streaming device this paces the
world to a live reader (the stream never outruns it), while a host that does not read lets the UART overrun.
See World.add_hold.
"""

from __future__ import annotations

import fcntl
import select
import struct
import termios
import time
from collections.abc import Callable

from tiptrack.emulators.pty_endpoint import PtyEndpoint

OUTPUT_HOLD_S = 0.25
# wall time a request seen on the line holds the world at most before it has been answered: the endpoint thread
# that took it may wait that long for a CPU on a loaded machine, and a request is always answered (a wedged
# endpoint is the world's own bound, World.MAX_HOLD_S, which logs its lapse). At OUTPUT_HOLD_S a starved endpoint
# let the world step between a request and its answer, so the answer came a step later than on a quiet machine.
REQUEST_HOLD_S = 10.0


class _RequestTracker:
    """Wraps an endpoint's protocol handler: ``active`` from the moment host bytes are handed to it until the
    endpoint's next tick has run (the answer is then queued for the line)."""

    def __init__(self, handler: object) -> None:
        self.handler = handler
        self.active = False
        self.ticks = 0  # endpoint loop iterations completed (each ends with on_tick)

    def on_bytes(self, data: bytes, endpoint: PtyEndpoint) -> None:
        self.active = True
        self.handler.on_bytes(data, endpoint)  # type: ignore[attr-defined]

    def on_tick(self, endpoint: PtyEndpoint) -> None:
        try:
            self.handler.on_tick(endpoint)  # type: ignore[attr-defined]
        finally:
            self.active = False
            self.ticks += 1

    def __getattr__(self, name: str) -> object:
        return getattr(self.handler, name)


def _unread(fd: int) -> int:
    """Bytes waiting on the host's side of the pty (the slave's input queue). A write to the master reaches
    that queue through the kernel's flip buffer, a work item that runs microseconds to milliseconds later
    (measured here: median 8 us, up to 4 ms), and FIONREAD alone does not see bytes still in it; a poll of the
    slave pushes them through first (n_tty_poll flushes the buffer work), so the count is exact."""
    try:
        select.select([fd], [], [], 0)
        return struct.unpack("i", fcntl.ioctl(fd, termios.FIONREAD, b"\0\0\0\0"))[0]
    except (OSError, ValueError):
        return 0


def line_busy(endpoint: PtyEndpoint, count_output: bool = True) -> Callable[[], bool]:
    """A World hold for one pty line: busy while the host's bytes wait to be read or answered, and (with
    ``count_output``) while output waits to be written to the line or to be read by a host that is reading
    (bounded by OUTPUT_HOLD_S)."""
    tracker = _RequestTracker(endpoint.handler)
    endpoint.handler = tracker  # type: ignore[assignment]
    unread = {"count": 0, "since": 0.0}
    # Bytes seen waiting on the line must be answered before the clock moves on. Between the endpoint's read
    # and its handler, neither the line nor the tracker shows them (the endpoint thread may be waiting for the
    # GIL or a CPU): the hold lasts until two more endpoint iterations have ended, the second of which began
    # after the bytes were seen, so it has read and answered them (bounded by REQUEST_HOLD_S).
    seen = {"until_tick": 0, "at": 0.0}

    def output_waiting() -> bool:
        # the answer not yet on the line, and on the line but not yet read by the host
        count = len(endpoint._pending) + _unread(endpoint._slave)  # noqa: SLF001 - see the report
        now = time.monotonic()
        if count == 0 or count < unread["count"]:  # read (some of it): a live host
            unread["since"] = now
        unread["count"] = count
        return count > 0 and now - unread["since"] < OUTPUT_HOLD_S

    def busy() -> bool:
        thread = endpoint._thread  # noqa: SLF001
        if not endpoint.connected or endpoint.error is not None or thread is None or not thread.is_alive():
            return False
        if tracker.active or endpoint.serving:
            return True
        try:
            readable, _, _ = select.select([endpoint._master], [], [], 0)  # noqa: SLF001
        except (OSError, ValueError):
            return False
        if readable:
            seen["until_tick"], seen["at"] = tracker.ticks + 2, time.monotonic()
            endpoint.wake()  # the endpoint iterates now rather than at its idle timeout
            return True
        if tracker.ticks < seen["until_tick"] and time.monotonic() - seen["at"] < REQUEST_HOLD_S:
            endpoint.wake()
            return True
        return count_output and output_waiting()

    return busy
