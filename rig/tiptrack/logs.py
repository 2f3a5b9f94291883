"""Logging for the package: the run log (a file in the run's folder), the console, and the wire trace.

Every module that logs has its own logger (``logging.getLogger(__name__)``), so everything the package logs is
under the ``tiptrack`` logger. The drivers trace every exchange with their device at DEBUG on the device's wire
logger, ``tiptrack.wire.<device name>`` (``tiptrack.wire.turntable``, ``tiptrack.wire.imu``), so that a reader can
follow one device; the errors they raise are logged at WARNING where they are raised, retries at INFO.

A run log line (``run_log``) is UTC wall time with milliseconds, level, logger name and message::

    2025-06-01T12:34:56.789Z DEBUG tiptrack.wire.turntable 1MD? -> 0

A message holding line breaks (a traceback) keeps to one line: they are written ``\\n``.

Size bounds of the trace (a production run polls and streams for hours): ``ExchangeTrace`` writes a run of
identical poll exchanges (the same request, the same answer) once and then one line with the count, when the
answer changes or at the latest every ``quiet_s`` of wall time; ``ByteTrace`` writes the reads that answer a
write in full and summarises a stream nobody asked for (an IMU's data) in one line per ``summary_s`` of wall time.
Nothing is formatted unless the logger is enabled for DEBUG (``logger.isEnabledFor``).
"""

from __future__ import annotations

import contextlib
import logging
import re
import sys
import threading
import time
from collections.abc import Hashable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO, TypeVar

ROOT = "tiptrack"
WIRE = "tiptrack.wire"
CONSOLE_HANDLER = "tiptrack.console"
LINE_FORMAT = "%(asctime)s %(levelname)s %(name)s %(message)s"
# one run-log line: time, level, logger name, message
LINE = re.compile(r"^(?P<time>\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d{3}Z) (?P<level>[A-Z]+) (?P<name>\S+) (?P<message>.*)$")

E = TypeVar("E", bound=BaseException)


# ------------------------------------------------------------------------------------------------- run log
class LineFormatter(logging.Formatter):
    """``LINE_FORMAT`` with UTC ISO time and milliseconds; line breaks in a message written as ``\\n``."""

    def __init__(self) -> None:
        super().__init__(LINE_FORMAT)

    def formatTime(self, record: logging.LogRecord, datefmt: str | None = None) -> str:  # noqa: N802
        return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created)) + f".{int(record.msecs):03d}Z"

    def format(self, record: logging.LogRecord) -> str:
        return super().format(record).replace("\r", "\\r").replace("\n", "\\n")


@contextlib.contextmanager
def run_log(path: Path, level: int = logging.DEBUG) -> Iterator[Path]:
    """While active, everything logged under ``tiptrack`` at ``level`` and above is appended to ``path`` (created
    with its folder; a resumed run continues the same file), one line per record (``LINE``). On exit, even on an
    exception, the handler is removed and closed and the ``tiptrack`` logger's level restored. Nested uses restore
    in order; the file handler is the logging module's, thread-safe."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(path, mode="a", encoding="utf-8")
    handler.setLevel(level)
    handler.setFormatter(LineFormatter())
    logger = logging.getLogger(ROOT)
    previous = logger.level
    if logger.getEffectiveLevel() > level:
        logger.setLevel(level)
    logger.addHandler(handler)
    try:
        yield path
    finally:
        logger.removeHandler(handler)
        logger.setLevel(previous)
        handler.close()


class _Stderr(logging.StreamHandler):  # type: ignore[type-arg]
    """A stream handler on whatever ``sys.stderr`` is when a record is written (the CLI's test runner swaps it)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property  # type: ignore[override]
    def stream(self) -> TextIO:
        return sys.stderr

    @stream.setter
    def stream(self, value: TextIO) -> None:
        pass


def console_logging(level: int = logging.WARNING) -> logging.Handler:
    """For the command line: records at ``level`` and above (WARNING by default) on stderr, compactly
    (``WARNING tiptrack.devices.esp300: turntable /dev/ttyUSB0: ...``). A second call changes the level of the
    handler the first one installed."""
    logger = logging.getLogger(ROOT)
    for existing in logger.handlers:
        if existing.get_name() == CONSOLE_HANDLER:
            existing.setLevel(level)
            handler = existing
            break
    else:
        handler = _Stderr()
        handler.set_name(CONSOLE_HANDLER)
        handler.setLevel(level)
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        logger.addHandler(handler)
    if logger.getEffectiveLevel() > level:
        logger.setLevel(level)
    return handler


def logged(logger: logging.Logger, error: E, level: int = logging.WARNING) -> E:
    """Log ``error`` (at WARNING) and return it, where a driver raises it: ``raise logged(log, DeviceTimeout(...))``.

    The record holds the error's text, not the error: a handler that keeps records (pytest's capture, a memory
    handler) would otherwise keep the raised error's traceback and every frame's locals alive with it (a camera
    set held that way stopped answering the next configuration)."""
    logger.log(level, "%s", str(error))
    return error


# ---------------------------------------------------------------------------------------------- wire trace
def device_name(device: str) -> str:
    """A driver's device string ('turntable /dev/pts/3') -> the name its wire logger is under ('turntable')."""
    words = device.split()
    return words[0].replace(".", "_") if words else "device"


def wire_logger(device: str) -> logging.Logger:
    """``tiptrack.wire.<name>``: the wire trace of one device (``device`` as in device_name)."""
    return logging.getLogger(f"{WIRE}.{device_name(device)}")


def format_bytes(data: bytes | bytearray | memoryview, limit: int = 64, group: int = 2) -> str:
    """Hex in groups of ``group`` bytes ('7565 0c02 0206 f0f7'); beyond ``limit`` bytes, cut with the total."""
    shown = bytes(data[:limit]).hex(" ", -group) if group > 0 else bytes(data[:limit]).hex()
    return shown if len(data) <= limit else f"{shown} ... ({len(data)} B)"


def trace_bytes(logger: logging.Logger, direction: str, data: bytes | bytearray | memoryview, limit: int = 64,
                group: int = 2) -> None:
    """``tx 7565 0c02 0206 f0f7`` at DEBUG; nothing is formatted unless the logger is enabled for DEBUG."""
    if logger.isEnabledFor(logging.DEBUG):
        logger.debug("%s %s", direction, format_bytes(data, limit, group))


def text_line(data: bytes | str) -> str:
    """A text protocol's line for the trace: terminators dropped, other control bytes escaped."""
    text = data.decode("ascii", "backslashreplace") if isinstance(data, (bytes, bytearray)) else data
    return text.rstrip("\r\n").encode("unicode_escape").decode("ascii")


@dataclass(slots=True)
class _Run:
    line: str
    since: float  # wall time (monotonic) of the last line written for this run
    repeats: int = 0  # identical exchanges since then, not yet written


class ExchangeTrace:
    """One device's request/reply exchanges on its wire logger, one line each: ``request -> reply``.

    ``poll=True`` marks a request that only reads: a run of identical poll exchanges (the same request, the same
    answer) is written once; its repeats are counted and written as one line (``1MD? -> 0 (57 more times)``) when
    the answer changes, when anything that is not a poll is traced (``poll=False``, ``event``, ``flush``), or at
    the latest every ``quiet_s`` of wall time while they go on, so that a long wait shows in the log. Commands
    (``poll=False``) are always written. Thread-safe."""

    def __init__(self, device: str, quiet_s: float = 60.0) -> None:
        self.logger = wire_logger(device)
        self.quiet_s = quiet_s
        self._lock = threading.Lock()
        self._runs: dict[Hashable, _Run] = {}

    def enabled(self) -> bool:
        if self.logger.isEnabledFor(logging.DEBUG):
            return True
        if self._runs:  # the trace was switched off: a run pending from before must not swallow the next line
            with self._lock:
                self._runs.clear()
        return False

    def _repeated(self, line: str, repeats: int) -> None:
        self.logger.debug("%s (%d more time%s)", line, repeats, "" if repeats == 1 else "s")

    def _flush_locked(self) -> None:
        for run in self._runs.values():
            if run.repeats:
                self._repeated(run.line, run.repeats)
        self._runs.clear()

    def exchange(self, request: str, reply: str, poll: bool = False) -> None:
        if not self.enabled():
            return
        line = f"{request} -> {reply}"
        with self._lock:
            if not poll:
                self._flush_locked()
                self.logger.debug("%s", line)
                return
            now = time.monotonic()
            run = self._runs.get(request)
            if run is not None and run.line == line:
                run.repeats += 1
                if now - run.since >= self.quiet_s:
                    self._repeated(line, run.repeats)
                    run.repeats, run.since = 0, now
                return
            if run is not None and run.repeats:
                self._repeated(run.line, run.repeats)
            self._runs[request] = _Run(line, now)
            self.logger.debug("%s", line)

    def event(self, message: str, *args: object) -> None:
        """A line that is not an exchange (an NMT command, an EMCY frame, a discard); ends the pending runs."""
        if not self.enabled():
            return
        with self._lock:
            self._flush_locked()
            self.logger.debug(message, *args)

    def flush(self) -> None:
        """Write the counts of the pending runs (on close)."""
        if not self.enabled():
            return
        with self._lock:
            self._flush_locked()


class ByteTrace:
    """A serial line's bytes on its device's wire logger, hex: every write (``tx``) and each of the first
    ``answer_reads`` reads after it (``rx``, the answer), up to ``limit`` bytes each; reads past those, a stream no
    request asked for (an IMU's data), summarised in one line per ``summary_s`` of wall time with the read count,
    the byte count and the first ``stream_limit`` bytes of the period's first read::

        rx stream: 98 reads, 4508 B in 1.00 s; first 7565 802a 0e04 3f7f ... (46 B)

    A pending summary is written before the next write and on ``flush``. Empty reads are not traced. Thread-safe."""

    def __init__(self, logger: logging.Logger, limit: int = 64, answer_reads: int = 8, summary_s: float = 1.0,
                 stream_limit: int = 16) -> None:
        self.logger = logger
        self.limit = limit
        self.answer_reads = answer_reads
        self.summary_s = summary_s
        self.stream_limit = stream_limit
        self._lock = threading.Lock()
        self._answers_left = answer_reads
        self._reads = 0
        self._bytes = 0
        self._since = 0.0
        self._first = ""

    def _summary_locked(self, now: float) -> None:
        if self._reads:
            self.logger.debug("rx stream: %d reads, %d B in %.2f s; first %s", self._reads, self._bytes,
                              now - self._since, self._first)
            self._reads = self._bytes = 0

    def tx(self, data: bytes | bytearray | memoryview) -> None:
        if not self.logger.isEnabledFor(logging.DEBUG):
            return
        with self._lock:
            self._summary_locked(time.monotonic())
            self._answers_left = self.answer_reads
            self.logger.debug("tx %s", format_bytes(data, self.limit))

    def rx(self, data: bytes | bytearray | memoryview) -> None:
        if not self.logger.isEnabledFor(logging.DEBUG):
            self._reads = 0  # a period pending from before the trace was switched off is not summarised later
            return
        if not data:
            return
        with self._lock:
            if self._answers_left > 0:
                self._answers_left -= 1
                self.logger.debug("rx %s", format_bytes(data, self.limit))
                return
            now = time.monotonic()
            if not self._reads:
                self._since, self._first = now, format_bytes(data, self.stream_limit)
            self._reads += 1
            self._bytes += len(data)
            if now - self._since >= self.summary_s:
                self._summary_locked(now)

    def event(self, message: str, *args: object) -> None:
        if not self.logger.isEnabledFor(logging.DEBUG):
            return
        with self._lock:
            self._summary_locked(time.monotonic())
            self.logger.debug(message, *args)

    def flush(self) -> None:
        if not self.logger.isEnabledFor(logging.DEBUG):
            return
        with self._lock:
            self._summary_locked(time.monotonic())
