"""The run's one clock. Procedures and drivers take their time from the station's clock and never call
``time.sleep`` themselves, so that the same code runs at wall speed on the bench and on simulated time (with a
speed factor) against the emulators.

Times are int64 nanoseconds on one monotonic clock per run (``now_ns``); intervals in float seconds.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from typing import Protocol


class Clock(Protocol):
    def now_ns(self) -> int:
        """Monotonic time of the run, ns."""

    def sleep(self, seconds: float) -> None:
        """Let ``seconds`` of the run's time pass."""

    def wall_timeout(self, seconds: float) -> float:
        """The wall-clock time in which ``seconds`` of run time pass (for I/O deadlines: a driver's deadline is
        run time, a serial read waits in wall time)."""

    def waiting(self, ready: Callable[[], bool] | None = None) -> AbstractContextManager[None]:
        """Around a driver's wait for a device: the run's time may pass meanwhile. On the emulated station the
        world holds while the procedure's thread runs outside such a wait (so a busy host costs no simulated
        time), and while ``ready()`` says the wait is about to end (the data is there); on the bench time passes
        anyway."""

    def gate(self) -> None:
        """The calling thread answers devices and holds the emulated world while it runs (a driver's receiving
        thread that sends a set-point on every SYNC, say); it waits inside ``waiting()``. On the bench: nothing."""


class WallClock:
    """Real time: the bench."""

    def __init__(self) -> None:
        self._origin = time.monotonic_ns()

    def now_ns(self) -> int:
        return time.monotonic_ns() - self._origin

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)

    def wall_timeout(self, seconds: float) -> float:
        return max(0.0, seconds)

    def waiting(self, ready: Callable[[], bool] | None = None) -> AbstractContextManager[None]:
        return nullcontext()

    def gate(self) -> None:
        return None

    def now_s(self) -> float:
        return self.now_ns() * 1e-9
