"""The one physics world of the emulated station: components stepped on a simulated clock.

A component is anything with ``step(t_ns, dt_ns)`` (advance its physics from t_ns to t_ns + dt_ns) and a
``name``. The world thread steps every component with a fixed physics step, then advances the clock, then tells
its listeners (protocol endpoints waiting for new data), then paces to the speed factor. Protocol endpoints
(pseudo-terminal servers, the slcan adapter, cameras) run in their own threads and read/command the components
under ``world.lock``.

The step is coarse by default (50 ms): components that need finer time resolve it themselves inside a step,
analytically (the rate table's motion profiles) or in sub-steps (the stage's servo), and the IMU generates the
samples that fall inside a step as one batch. A long soak therefore costs a few Python calls per step, not per
sample. Commands that endpoints apply between steps take effect at the current clock time, i.e. on the step
boundary.

**Shorter steps when a component's next event comes sooner.** A limit between 0 and the fine step (exclusive)
is the time to that component's next event, e.g. a CANopen drive that produces SYNC (the time to its next SYNC)
or streams set-points (to the next multiple of its interpolation period), or a MIP stream released per sample
(the time to its next data packet; serial_bench): the step is then the shortest such limit, exactly, paced or
not, whatever the long step. While the stage streams at 200 Hz the world therefore steps every 5 ms, on the
SYNCs (a component without ``max_step_ns`` gets these short steps too); once nobody asks for them, the steps are
the fine or long ones again.

**Longer steps when nothing needs the fine one.** With ``quiet_step_ns`` set (the emulated station: 1 s),
and the clock unpaced (``speed=None``; a paced world keeps the fine step), each step is as long as every
component and activity allows: ``max_step_ns()`` on a component, or a callable
given to ``add_activity``, returns None (no limit), 0 (the fine step) or a length; a component without
``max_step_ns`` always gets the fine step. The step is then rounded down to a multiple of the fine step and
ends on a multiple of itself. Who asks for what: the stage, a tool in motion and cameras rendering need the
fine step; the rate table in motion and an IMU stream sent in bursts take ``STREAM_STEP_NS`` (the table is
analytic, the IMU generates each sample at its own instant inside any step, and such a stream goes out in bursts
of up to 25 samples, each with its own timestamp: the 3DM-GX1's, and the MIP unit's in the serial bench's
"step" release); a MIP stream released per packet asks for the time to its next packet (a shorter step, above;
serial_bench, ``mip_release``); the chamber (it sub-steps itself) and everything at rest take the long
step. A thermal soak's dwell thus costs a few calls per simulated second instead of twenty steps, each waking
every endpoint, and a table calibration a fifth of the host/world hand-overs. What a longer step changes: a
command takes effect on a step boundary (the harness' ``clock.sleep`` wakes there), and a CANopen drive at rest
sends its heartbeat once per long step rather than at its producer period.

Nor while a sleeper is due: a thread whose ``clock.sleep`` has ended in simulated time holds the world until it
has resumed (SimulatedClock.waiter_overdue), so a starved host's poll loop does not see the world run on between
two polls. That hold is the host's own, bounded as a running host is (``MAX_HOST_HOLD_S``), not as a device's.
Time does not pass while a request is in flight. Before each step the world thread waits (in wall time, at most
``MAX_HOLD_S`` per step) while any hold (``add_hold``: a predicate, e.g. "the turntable's line has bytes the
endpoint has not answered yet") says busy. A device answers its host in the simulated time at which the request
arrived, however little CPU the endpoint threads get on a loaded machine; a host's deadline in run time is then
never used up by the emulator's own scheduling delays. A hold that stays busy (a wedged endpoint) only slows the
world down, to one step per ``MAX_HOLD_S``; each such lapse is logged and counted (``hold_lapses``), since a run of
the same seed on a quieter host would not have stepped there.

Nor while the host computes: a thread the clock gates (the procedures' thread on the emulated station) holds the
world while it runs outside a wait (SimulatedClock, "The host gate"), for at most ``MAX_HOST_HOLD_S`` per step;
the holds' ``MAX_HOLD_S`` then counts from the last time the host ran. While the gated host waits for a device,
the world steps only after two quiet polls, and after a step it settles (``_settle``: the holds quiet again, the
step's output taken) before the clock lets a gated sleeper wake (``SimulatedClock.deliver``). When the settling's
own two quiet polls found the host and its sleepers quiet as well, the next step needs one more quiet poll, not
two: it does not wait a poll interval to see again what it has just seen (a streaming IMU's step: one poll
interval less per step).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Protocol

from tiptrack.emulators.sim_clock import SimulatedClock

logger = logging.getLogger(__name__)

DEFAULT_STEP_NS = 50_000_000
QUIET_STEP_NS = 1_000_000_000  # the emulated station's long step (see "Longer steps")
STREAM_STEP_NS = 250_000_000  # the longest step while the table moves or the IMU streams
MAX_HOLD_S = 2.0  # wall time one step waits at most for the holds
# wall time one step waits at most for a gated host to wait (see "The host gate"). A host computes for long
# stretches without a device call (the accuracy trial scores a path's 60 s of data before it moves to the next:
# over 10 s of wall on a loaded machine), and a lapse lets the world take a step that a host on a quiet machine
# does not see: at 10 s, one same-seed run's second trial path started 52 ms later than another's (one 50 ms step,
# then the SYNC grid), its figures with it. A lapse is logged (a driver that waits outside Clock.waiting(), a bug,
# or a host far slower than this bound).
MAX_HOST_HOLD_S = 300.0
_HOLD_POLL_S = 0.0005
QUIET_POLLS = 2  # the world steps once its holds and the host gate are quiet on this many polls in a row


class Component(Protocol):
    name: str

    def step(self, t_ns: int, dt_ns: int) -> None: ...


class World:
    def __init__(self, clock: SimulatedClock, step_ns: int = DEFAULT_STEP_NS, quiet_step_ns: int | None = None
                 ) -> None:
        if step_ns <= 0:
            raise ValueError("physics step must be positive")
        if quiet_step_ns is not None and (quiet_step_ns < step_ns or quiet_step_ns % step_ns):
            raise ValueError(f"the long (quiet) step must be a multiple of the physics step {step_ns} ns, "
                             f"got {quiet_step_ns}")
        self.clock = clock
        self.step_ns = step_ns
        self.quiet_step_ns = quiet_step_ns
        self.long_steps = 0  # diagnostics: how many long steps were taken
        self.short_steps = 0  # diagnostics: how many steps shorter than the fine one (see "Shorter steps")
        self._activities: list[Callable[[], bool]] = []
        self.lock = threading.RLock()
        self._components: list[Component] = []
        self._listeners: list[Callable[[int], None]] = []
        self._holds: list[Callable[[], bool]] = []  # the devices' holds (add_hold); the clock's are checked apart
        self.held_s = 0.0  # wall time spent waiting for holds (diagnostics)
        self.host_lapses = 0  # steps taken while a gated host ran for MAX_HOST_HOLD_S without a wait (diagnostics)
        self.hold_lapses = 0  # steps and settlings that ended on MAX_HOLD_S with a device's hold busy (diagnostics)
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._error: BaseException | None = None

    def add(self, component: Component) -> Component:
        with self.lock:
            self._components.append(component)
        return component

    def component(self, name: str) -> Component:
        with self.lock:
            for c in self._components:
                if c.name == name:
                    return c
        raise KeyError(f"no component named {name!r}")

    def add_listener(self, listener: Callable[[int], None]) -> None:
        """``listener(now_ns)`` is called after every step, outside the lock; it must return at once (an
        endpoint's ``wake``)."""
        with self.lock:
            self._listeners.append(listener)

    def remove_listener(self, listener: Callable[[int], None]) -> None:
        with self.lock:
            if listener in self._listeners:
                self._listeners.remove(listener)

    def add_hold(self, busy: Callable[[], bool]) -> None:
        """``busy()`` True keeps the world thread from starting the next step (see the module docstring). It
        is called from the world thread, outside the lock, and must return at once."""
        with self.lock:
            self._holds.append(busy)

    def remove_hold(self, busy: Callable[[], bool]) -> None:
        with self.lock:
            if busy in self._holds:
                self._holds.remove(busy)

    def add_activity(self, max_step_ns: Callable[[], int | None]) -> None:
        """``max_step_ns()`` limits the step like a component's (None: no limit, 0: the fine step), e.g. for a
        stream that a protocol server sends. Called from the world thread under the lock; returns at once."""
        with self.lock:
            self._activities.append(max_step_ns)

    def remove_activity(self, max_step_ns: Callable[[], int | None]) -> None:
        with self.lock:
            if max_step_ns in self._activities:
                self._activities.remove(max_step_ns)

    def _step_size_ns(self, t_ns: int) -> int:
        """The longest step every component and activity allows now (see "Longer steps" and "Shorter steps";
        lock held)."""
        fine, longest = self.step_ns, self.quiet_step_ns
        limits = [getattr(c, "max_step_ns", None) for c in self._components]
        values = [None if limit is None else limit() for limit in (*limits, *self._activities)]
        shorter = [value for value in values if value is not None and 0 < value < fine]
        if shorter:  # a component's next event comes before the fine step would end: the step ends on it
            return min(shorter)
        if longest is None or longest == fine or self.clock.speed is not None:
            # paced to a speed factor the world gains nothing from long steps, and a jump of a whole long step
            # takes up to its wall equivalent off a host's run-time deadline (stage SDO writes timed out at 10x)
            return fine
        allowed = longest
        for limit, value in zip((*limits, *self._activities), values):
            if limit is None:
                return fine
            if value is not None:
                allowed = min(allowed, value)
                if allowed <= fine:
                    return fine
        allowed -= allowed % fine
        return allowed - t_ns % allowed

    def _host_about_to_run(self) -> bool:
        """A gated host runs, or a sleeper's time has come and it has not resumed yet (it waits for a CPU or the
        interpreter): either holds under the host's bound, not the devices'. Under the devices' 2 s, a sleeper
        starved longer than that on a loaded machine would wake a step late, and everything it reads of the run's
        time after it with it."""
        return self.clock.host_running() or self.clock.waiter_overdue()

    def _wait_for_holds(self, primed: bool = False) -> None:
        """Wait (wall time) until no gated host runs and no hold is busy. The host is checked first, the holds
        after it: a host that stops running because it has just sent a request has put it on a line by then.
        The holds lapse after MAX_HOLD_S of their own (the clock restarts whenever the host runs: a host that
        spent seconds on exchanges that needed no step must not use up the next request's hold); the gate
        after MAX_HOST_HOLD_S of the host running without a wait (a host may compute for seconds, a fit; a lapse
        means a driver waits outside Clock.waiting(), a bug: counted, and the world goes on one step).

        ``primed``: the last step's settling ended on QUIET_POLLS polls, a poll apart, that found the host, its
        sleepers and the holds all quiet (``_settle``); one more quiet poll then suffices, as a poll after those
        two, so that the step does not wait a poll interval to see again what the settling has just seen."""
        with self.lock:
            holds = tuple(self._holds)
        start = hold_since = time.monotonic()
        host_since: float | None = None
        lapse_logged = False
        quiet = QUIET_POLLS - 1 if primed else 0  # consecutive polls that found nothing busy
        while not self._stop.is_set():
            now = time.monotonic()
            if self.clock.host_absent():  # an emulator served to other processes, between its hosts' runs
                hold_since, host_since = now, None
                time.sleep(_HOLD_POLL_S)
                continue
            running = self._host_about_to_run()
            if running:
                hold_since = now
                host_since = now if host_since is None else host_since
                if now - host_since >= MAX_HOST_HOLD_S:
                    self.host_lapses += 1
                    logger.warning("emulated world: the station's host ran %.0f s of wall time without waiting for a "
                                   "device; the world steps on at %.3f s of run time (a run of this seed on a "
                                   "quieter host may not take this step)", now - host_since,
                                   self.clock.now_ns() * 1e-9)
                    break
            else:
                host_since = None
            # every hold is polled every time, also while the host runs: they track their lines between polls
            # (how long an answer has been unread, a request seen on the line)
            busy_now = any([busy() for busy in holds])  # each, not the first busy
            held = busy_now and now - hold_since < MAX_HOLD_S
            if busy_now and not held and not lapse_logged:
                lapse_logged = True
                self.hold_lapses += 1
                logger.warning("emulated world: a device's hold stayed busy for %.0f s of wall time; the world steps on "
                               "at %.3f s of run time without it (a run of this seed on a quieter host may not step "
                               "here)", MAX_HOLD_S, self.clock.now_ns() * 1e-9)
            if running or held:
                quiet = 0
            elif self._host_about_to_run() or (now - hold_since < MAX_HOLD_S and any([busy() for busy in holds])):
                quiet = 0  # it ran meanwhile, and stopped because it has just sent a request
            else:
                # Quiet twice, a poll apart, while the host waits for a device: a thread between two of the
                # states the checks see (bytes just taken off a line by a receiving thread, not yet handed to the
                # waiting one) shows the second time
                quiet += 1
                if quiet >= QUIET_POLLS or not self.clock.host_attentive():
                    break
            time.sleep(_HOLD_POLL_S)
        self.held_s += time.monotonic() - start

    def step_once(self) -> int:
        return self._step_once()[0]

    def _step_once(self) -> tuple[int, bool]:
        """One step; returns the new time and whether its settling ended quiet on every check (``_settle``)."""
        with self.lock:
            t = self.clock.now_ns()
            dt = self._step_size_ns(t)
            for c in self._components:
                c.step(t, dt)
            listeners = tuple(self._listeners)
        if dt > self.step_ns:
            self.long_steps += 1  # any step longer than the fine one
        elif dt < self.step_ns:
            self.short_steps += 1
        now = self.clock.advance(dt)
        for listener in listeners:
            listener(now)
        settled_quiet = self._settle()
        self.clock.deliver(now)
        return now, settled_quiet

    def _settle(self) -> bool:
        """Before a gated host may see the step (SimulatedClock.deliver): wait (wall time, at most MAX_HOLD_S)
        until the devices' holds are quiet on QUIET_POLLS polls in a row (the step's output written to the lines
        and taken by the host's receiving threads). Nothing to wait for while no gated thread would notice.

        Returns True when those polls also found no gated host running and no sleeper overdue: what the next
        step's ``_wait_for_holds`` looks for, which then needs one more quiet poll, not two (``primed``)."""
        if not self._holds or not self.clock.host_attentive():
            return False
        with self.lock:
            holds = tuple(self._holds)
        start = time.monotonic()
        quiet = 0
        all_quiet = 0  # of those quiet polls, the consecutive ones that found the host and its sleepers quiet too
        settled = False
        while not self._stop.is_set() and time.monotonic() - start < MAX_HOLD_S:
            if any([busy() for busy in holds]):
                quiet = all_quiet = 0
            else:
                quiet += 1
                all_quiet = 0 if self.clock.host_running() or self.clock.waiter_overdue() else all_quiet + 1
                if quiet >= QUIET_POLLS:
                    settled = all_quiet >= QUIET_POLLS
                    break
            time.sleep(_HOLD_POLL_S)
        else:
            if not self._stop.is_set():
                self.hold_lapses += 1
                logger.warning("emulated world: a device's hold stayed busy for %.0f s of wall time after the step to "
                               "%.3f s of run time; the host sees the step before its output has settled (a run of "
                               "this seed on a quieter host may differ here)", MAX_HOLD_S, self.clock.now_ns() * 1e-9)
        self.held_s += time.monotonic() - start
        return settled

    def run_for(self, seconds: float) -> None:
        """Step synchronously (no thread) for a span of simulated time; for tests and batch runs."""
        end = self.clock.now_ns() + int(round(seconds * 1e9))
        while self.clock.now_ns() < end:
            self.step_once()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def error(self) -> BaseException | None:
        """The exception that stopped the world thread, if one did."""
        return self._error

    def start(self) -> None:
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="tiptrack-world", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        try:
            primed = False
            while not self._stop.is_set():
                self._wait_for_holds(primed)
                _, primed = self._step_once()
                self.clock.pace()
                # Hand the interpreter to the endpoint and driver threads after every step: a world that is
                # behind its speed factor never sleeps in pace(), and would otherwise keep the GIL for whole
                # switch intervals (5 ms) while a pseudo-terminal's 4 KB buffer waits to be written and read.
                time.sleep(0)
        except BaseException as error:  # noqa: BLE001 - kept for error(); waiters see the clock closed
            self._error = error
            self.clock.close()
            raise

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self.clock.close()
