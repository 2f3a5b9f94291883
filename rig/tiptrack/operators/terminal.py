"""A person at the terminal: each prompt is printed with its picture, and answered by a line on the input (Enter
for done, ``abort`` to abort; a barcode scanner types the serial and presses Enter).

The default operator on a hardware station. On the emulated station (``--operator terminal``) the emulated world
waits while the person reads and answers: the procedure's thread is running, not waiting for a device, so the
world's clock holds (docs/architecture.md, "The host gate"); the prompt's timeout runs in the wall time its run
time takes on the station's clock.
"""

from __future__ import annotations

import logging
import os
import select
import sys
import time
from typing import IO

from tiptrack.clock import Clock, WallClock
from tiptrack.devices.errors import OperatorAborted, OperatorTimeout
from tiptrack.devices.interfaces import Answer, Prompt

logger = logging.getLogger(__name__)
ABORT_WORDS = ("abort", "a", "q", "quit")


class TerminalOperator:
    def __init__(self, clock: Clock | None = None, stdin: IO[str] | None = None, stdout: IO[str] | None = None,
                 person: str = "") -> None:
        self.clock = clock or WallClock()
        self.stdin = stdin or sys.stdin
        self.stdout = stdout or sys.stdout
        self.person = person
        self.prompts = 0

    @property
    def name(self) -> str:
        return "terminal"

    def prompt(self, prompt: Prompt) -> Answer:
        self.prompts += 1
        out = self.stdout
        rule = "-" * 78
        out.write(f"\n{rule}\nOPERATOR [{prompt.action}] {prompt.text}\n")
        if prompt.picture:
            out.write(f"\n{prompt.picture}\n")
        hint = "type or scan it, then Enter" if prompt.expects_text else "Enter when done"
        out.write(f"\n({hint}; 'abort' to abort; {prompt.timeout_s:.0f} s)\n> ")
        out.flush()
        line = self._read_line(self.clock.wall_timeout(prompt.timeout_s))
        if line is None:
            out.write("\n(no answer: the prompt timed out)\n")
            out.flush()
            raise OperatorTimeout(prompt.action, f"no answer to the operator prompt {prompt.action!r} within "
                                                 f"{prompt.timeout_s:g} s")
        value = line.strip()
        if value.lower() in ABORT_WORDS:
            raise OperatorAborted(prompt.action, f"the operator aborted at the prompt {prompt.action!r}")
        if prompt.expects_text and not value:
            return self.prompt(prompt)  # nothing scanned: ask again
        return Answer(value=value if prompt.expects_text else "done", by=self.person or "terminal")

    def _read_line(self, timeout_s: float) -> str | None:
        """One line from the input within ``timeout_s`` of wall time; None on timeout or end of input."""
        try:
            fd = self.stdin.fileno()
        except (AttributeError, OSError, ValueError):
            fd = None
        if fd is None:  # a stream without a descriptor (a test's StringIO): read at once
            line = self.stdin.readline()
            return line if line else None
        end = time.monotonic() + timeout_s
        buffer = b""
        while True:
            remaining = end - time.monotonic()
            if remaining <= 0:
                return None
            readable, _, _ = select.select([fd], [], [], min(remaining, 0.5))
            if not readable:
                continue
            chunk = os.read(fd, 1024)
            if not chunk:
                return buffer.decode(errors="replace") if buffer else None
            buffer += chunk
            if b"\n" in buffer or b"\r" in buffer:
                return buffer.replace(b"\r", b"\n").split(b"\n", 1)[0].decode(errors="replace")

    def close(self) -> None:
        return None
