"""Simulated time for the emulated world, with a speed factor.

The world advances the clock in fixed physics steps (``advance``); everyone else waits on it (``sleep``,
``wait_until_ns``). With a finite speed factor s the world paces itself so that simulated time runs s times
faster than wall time (``pace``); with ``speed=None`` it runs as fast as it can (pure event time).

A world that falls behind its speed factor by more than ``MAX_LAG_S`` of wall time (the machine was busy) does
not race to catch up: pacing restarts from where it is. Simulated time therefore never runs faster than the
speed factor for longer than that, and a host's deadline in run time always has at least its wall equivalent.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

MAX_LAG_S = 0.2


class SimulatedClock:
    def __init__(self, speed: float | None = 1.0, start_ns: int = 0) -> None:
        if speed is not None and not speed > 0:
            raise ValueError(f"speed factor must be positive or None, got {speed!r}")
        self.speed = speed
        self._now_ns = int(start_ns)
        self._delivered_ns = self._now_ns  # the end of the last step the world has settled (``deliver``)
        self._condition = threading.Condition()
        self._wall_origin = time.monotonic()
        self._sim_origin_ns = self._now_ns
        self._closed = False
        self._waiters: dict[int, int] = {}  # thread id -> the time it waits for
        self._gated: dict[int, threading.Thread] = {}  # threads that hold the world while they run
        self._waiting: dict[int, int] = {}  # thread id -> depth of the waits it is in (see "The host gate")
        self._ready: dict[int, list[Callable[[], bool]]] = {}  # thread id -> its waits' "about to end" tests
        self._awaiting_host = False  # hold the world while no host gates it (await_host)

    # --- the Clock protocol (rig/tiptrack/clock.py) ---
    def now_ns(self) -> int:
        with self._condition:
            return self._now_ns

    def now_s(self) -> float:
        return self.now_ns() * 1e-9

    def sleep(self, seconds: float) -> None:
        self.wait_until_ns(self.now_ns() + int(round(seconds * 1e9)))

    def wall_timeout(self, seconds: float) -> float:
        # Generous: the world may be busy; a deadline in run time never becomes shorter than 50 ms of wall time.
        return max(0.05, seconds / self.speed) if self.speed is not None else max(0.05, seconds)

    # --- for the world ---
    def wait_until_ns(self, target_ns: int, wall_timeout_s: float | None = None) -> bool:
        """Block until simulated time reaches ``target_ns``; False on wall timeout or when the clock is closed."""
        deadline = None if wall_timeout_s is None else time.monotonic() + wall_timeout_s
        me = threading.get_ident()
        with self._condition:
            self._waiters[me] = int(target_ns)
            self._waiting[me] = self._waiting.get(me, 0) + 1
            gated = me in self._gated  # wakes once the step's output is delivered (see "The host gate")
            try:
                while (self._delivered_ns if gated else self._now_ns) < target_ns and not self._closed:
                    remaining = None if deadline is None else deadline - time.monotonic()
                    if remaining is not None and remaining <= 0:
                        return False
                    self._condition.wait(timeout=remaining if remaining is not None else 0.5)
                return (self._delivered_ns if gated else self._now_ns) >= target_ns
            finally:
                del self._waiters[me]
                self._leave_wait(me)

    # --- the host gate (see the module docstring) ---
    def gate(self, thread: threading.Thread | None = None) -> None:
        """Hold the world while ``thread`` (default: the calling thread) runs outside a wait."""
        thread = thread or threading.current_thread()
        assert thread.ident is not None, "gate a started thread"
        with self._condition:
            self._gated[thread.ident] = thread

    def await_host(self) -> None:
        """Hold the world while no host gates it: at its start until the first host gates it, and again after
        the last one has gone (an emulator served to hosts in other processes: a run starts where the last one
        left the world, and no simulated time passes between runs)."""
        with self._condition:
            self._awaiting_host = True

    def ungate(self, thread: threading.Thread | None = None) -> None:
        thread = thread or threading.current_thread()
        with self._condition:
            self._gated.pop(thread.ident or 0, None)

    @contextmanager
    def waiting(self, ready: Callable[[], bool] | None = None) -> Iterator[None]:
        """The calling thread waits for a device: simulated time may pass meanwhile (a gated thread's world
        holds otherwise). ``ready()`` True says the wait is about to end (its descriptor is readable, its answer
        queued): the thread then counts as running, so that the world does not step between the data's arrival
        and the thread's wake-up. Re-entrant; free for threads that are not gated."""
        me = threading.get_ident()
        self.enter_wait(ready)
        try:
            yield
        finally:
            self.leave_wait(ready is not None)
            assert threading.get_ident() == me

    def enter_wait(self, ready: Callable[[], bool] | None = None) -> None:
        """``waiting()`` entered by hand, for a thread that waits on behalf of a host in another process (the
        backdoor's clock ops): pair it with ``leave_wait``."""
        me = threading.get_ident()
        with self._condition:
            self._waiting[me] = self._waiting.get(me, 0) + 1
            if ready is not None:
                self._ready.setdefault(me, []).append(ready)

    def leave_wait(self, had_ready: bool = False) -> None:
        me = threading.get_ident()
        with self._condition:
            if me not in self._waiting:
                return
            self._leave_wait(me)
            if had_ready:
                stack = self._ready[me]
                stack.pop()
                if not stack:
                    del self._ready[me]

    def leave_all_waits(self) -> None:
        """The calling thread is in no wait any more (its remote host has gone)."""
        me = threading.get_ident()
        with self._condition:
            self._waiting.pop(me, None)
            self._ready.pop(me, None)

    def _leave_wait(self, me: int) -> None:
        depth = self._waiting[me] - 1
        if depth:
            self._waiting[me] = depth
        else:
            del self._waiting[me]

    def host_running(self) -> bool:
        """A gated thread is running (not in a wait), or the world awaits its first host: the world holds (World: a
        hold from the start)."""
        with self._condition:
            if self._host_absent():
                return True
            for ident, thread in self._gated.items():
                if not thread.is_alive():
                    continue
                if ident not in self._waiting or any(ready() for ready in self._ready.get(ident, ())):
                    return True
            return False

    def host_absent(self) -> bool:
        """The world awaits a host (await_host) and none is there: it holds, however long."""
        with self._condition:
            return self._host_absent()

    def _host_absent(self) -> bool:
        return self._awaiting_host and not any(thread.is_alive() for thread in self._gated.values())

    def waiter_overdue(self) -> bool:
        """A thread's wait has ended in simulated time but the thread has not resumed yet (it waits for a CPU or
        the interpreter). The world holds on this (World: a hold from the start), so that a host that sleeps
        wakes at its time, not after the world has run on while it was starved."""
        with self._condition:
            return any(target <= (self._delivered_ns if ident in self._gated else self._now_ns)
                       for ident, target in self._waiters.items())

    def host_attentive(self) -> bool:
        """A gated thread would notice what a step delivers: it waits for a device, or its sleep has ended.
        (A gated thread asleep until later sees nothing before then: the world need not settle its steps.)"""
        with self._condition:
            for ident in self._gated:
                if ident in self._waiting and (ident not in self._waiters or self._waiters[ident] <= self._now_ns):
                    return True
            return False

    def deliver(self, now_ns: int) -> None:
        """The world has settled the step that ended at ``now_ns`` (its output is on the lines and taken by the
        host's receiving threads): gated sleepers due by then may wake."""
        with self._condition:
            if now_ns > self._delivered_ns:
                self._delivered_ns = now_ns
                self._condition.notify_all()

    def advance(self, step_ns: int) -> int:
        """Move simulated time forward by one physics step and wake the waiters. Returns the new time."""
        if step_ns <= 0:
            raise ValueError("a step must move time forward")
        with self._condition:
            self._now_ns += int(step_ns)
            self._condition.notify_all()
            return self._now_ns

    def pace(self) -> None:
        """Sleep (wall time) until wall time has caught up with simulated time at the speed factor."""
        if self.speed is None:
            return
        now_ns = self.now_ns()
        target_wall = self._wall_origin + (now_ns - self._sim_origin_ns) * 1e-9 / self.speed
        delay = target_wall - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        elif delay < -MAX_LAG_S:  # behind: go on at the speed factor from here, do not race
            self._wall_origin, self._sim_origin_ns = time.monotonic(), now_ns

    @property
    def closed(self) -> bool:
        """The world has stopped: simulated time will not move again."""
        return self._closed

    def close(self) -> None:
        with self._condition:
            self._closed = True
            self._condition.notify_all()
