"""A call's deadline: run time on the station's clock, with a wall-time backstop. Every driver uses this one.

A driver's deadline is stated in run time ("the table answers within 0.5 s"): it has passed when the station's
clock (``Clock.now_ns``) has moved ``seconds`` past the start of the call. A serial read blocks in wall time,
so the deadline also says how long to wait (``remaining``): the wall equivalent of the run time left
(``Clock.wall_timeout``: one to one on the bench's wall clock, divided by the speed factor on the simulated
clock, with its floor), in short slices once that is used up, so that a world that has fallen behind its speed
factor is waited for rather than given up on.

Expiry, fixed when the call starts:

* run time: ``seconds`` have passed on the station's clock, *and* at least their wall equivalent has passed
  (the emulated world's simulated clock never runs faster than its speed factor for long; the wall floor
  keeps a call from ending before a reply could physically cross the line). On the bench the two coincide.
* a stopped clock (the emulated world has ended, ``closed``): at once, once the wall equivalent has passed.
* the backstop: ``BACKSTOP_FACTOR`` x the wall equivalent + ``BACKSTOP_S`` of wall time, whatever the clock
  does. It only ends a wait on a clock that has stalled without stopping (a wedged world). A starved but live
  emulator never reaches it: on a machine so loaded that simulated time falls far behind, the call is given its
  budget in simulated time, the time in which the emulator's answers are timed. A dead device (no answer) fails
  at its run-time deadline, which passes in bounded wall time while the world runs.

Against the emulated world a deadline is honest under load: the world's clock stands still while a request is
being answered, so a live emulated device's answer is on the line before the run-time budget can pass, and a
late answer or none (a fault injected through its backdoor, a silent node) is timed in simulated time. Every
blocking call a driver makes on a device sits inside ``Clock.waiting()``: only there may the run's time pass
(docs/architecture.md, "Time: the clock rule").
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import AbstractContextManager

from tiptrack.clock import Clock

BACKSTOP_FACTOR = 20.0
BACKSTOP_S = 10.0
POLL_S = 0.01  # wall slice while waiting for a world that is behind its speed factor


class Deadline:
    """The end of one call. ``remaining()`` is the wall time worth waiting now (never negative), ``expired``
    says whether the deadline has passed, ``run_remaining_s()`` the run time left. ``seconds`` is the run-time
    budget (for error messages)."""

    __slots__ = ("seconds", "_clock", "_run_end_ns", "_wall_min", "_backstop")

    def __init__(self, clock: Clock, seconds: float) -> None:
        if not seconds > 0:
            raise ValueError(f"a deadline must be positive, got {seconds!r}")
        self.seconds = float(seconds)
        self._clock = clock
        now = time.monotonic()
        wall = clock.wall_timeout(self.seconds)
        self._run_end_ns = clock.now_ns() + int(round(self.seconds * 1e9))
        self._wall_min = now + wall
        self._backstop = now + BACKSTOP_FACTOR * wall + BACKSTOP_S

    def _run_passed(self) -> bool:
        return self._clock.now_ns() >= self._run_end_ns or bool(getattr(self._clock, "closed", False))

    def run_remaining_s(self) -> float:
        """Run time left on the station's clock (0 once it has passed)."""
        return max(0.0, (self._run_end_ns - self._clock.now_ns()) * 1e-9)

    def backstop_remaining(self) -> float:
        """Wall time left until the backstop."""
        return max(0.0, self._backstop - time.monotonic())

    @property
    def expired(self) -> bool:
        now = time.monotonic()
        if now >= self._backstop:
            return True
        return now >= self._wall_min and self._run_passed()

    def remaining(self) -> float:
        """Wall time worth waiting now: the wall equivalent of the run time left, then short slices while the
        run time has not passed; 0 once expired."""
        now = time.monotonic()
        if now >= self._backstop:
            return 0.0
        if now < self._wall_min:
            return self._wall_min - now
        if self._run_passed():
            return 0.0
        left = self._clock.wall_timeout(self.run_remaining_s())
        return max(0.0, min(left, POLL_S, self._backstop - now))

    def wait(self) -> None:
        """Let a little wall time pass (at most ``remaining()``), for loops that poll without I/O to block on."""
        pause = min(self.remaining(), POLL_S)
        if pause > 0:
            with self.waiting():
                time.sleep(pause)

    def waiting(self, ready: Callable[[], bool] | None = None) -> AbstractContextManager[None]:
        """Around the blocking call that waits for the device (``Clock.waiting``; ``ready()``: the wait is about
        to end): the run's time passes only there on the emulated station; everywhere else in a driver it
        stands still."""
        return self._clock.waiting(ready)
