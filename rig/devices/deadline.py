"""A call's deadline: run time on the station's clock, waited for in wall time.

A driver's deadline is stated in run time ("the table answers within 0.5 s"), but a serial read blocks in wall
time. The deadline therefore has two parts, both fixed when the call starts:

* the run-time budget on the station's clock (``Clock.now_ns``), and
* its wall-clock equivalent, ``Clock.wall_timeout(seconds)`` (the bench's wall clock maps it one to one; the
  simulated clock divides by its speed factor, with a floor).

It expires when both have passed. On the bench they coincide. Against the emulators this keeps a deadline
honest when the world falls behind its speed factor (a loaded machine): the device is given its budget in
*simulated* time, which is what the emulator's answers are timed in, and never less than the wall equivalent.
So that a stopped world (a frozen clock) cannot hang a call, the wait also ends after ``HARD_CAP_FACTOR``
times the wall equivalent plus ``HARD_CAP_S`` of wall time.
"""

from __future__ import annotations

import time

from tiptrack.clock import Clock

HARD_CAP_FACTOR = 20.0
HARD_CAP_S = 2.0
_POLL_S = 0.01


class Deadline:
    """The end of one call. ``remaining()`` is the wall time worth waiting now (never negative), ``expired``
    says whether the deadline has passed. ``seconds`` is the run-time budget (for error messages)."""

    __slots__ = ("seconds", "_clock", "_run_end_ns", "_wall_end", "_cap")

    def __init__(self, clock: Clock, seconds: float) -> None:
        if not seconds > 0:
            raise ValueError(f"a deadline must be positive, got {seconds!r}")
        self.seconds = float(seconds)
        self._clock = clock
        now = time.monotonic()
        wall = clock.wall_timeout(self.seconds)
        self._run_end_ns = clock.now_ns() + int(round(self.seconds * 1e9))
        self._wall_end = now + wall
        self._cap = now + HARD_CAP_FACTOR * wall + HARD_CAP_S

    def _run_passed(self) -> bool:
        return self._clock.now_ns() >= self._run_end_ns

    def remaining(self) -> float:
        now = time.monotonic()
        if now < self._wall_end:
            return self._wall_end - now
        if now >= self._cap or self._run_passed():
            return 0.0
        return min(_POLL_S, self._cap - now)

    @property
    def expired(self) -> bool:
        now = time.monotonic()
        if now < self._wall_end:
            return False
        return now >= self._cap or self._run_passed()
