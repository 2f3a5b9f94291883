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
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Protocol

from tiptrack.emulators.sim_clock import SimulatedClock

DEFAULT_STEP_NS = 50_000_000


class Component(Protocol):
    name: str

    def step(self, t_ns: int, dt_ns: int) -> None: ...


class World:
    def __init__(self, clock: SimulatedClock, step_ns: int = DEFAULT_STEP_NS) -> None:
        if step_ns <= 0:
            raise ValueError("physics step must be positive")
        self.clock = clock
        self.step_ns = step_ns
        self.lock = threading.RLock()
        self._components: list[Component] = []
        self._listeners: list[Callable[[int], None]] = []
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

    def step_once(self) -> int:
        with self.lock:
            t = self.clock.now_ns()
            for c in self._components:
                c.step(t, self.step_ns)
            listeners = tuple(self._listeners)
        now = self.clock.advance(self.step_ns)
        for listener in listeners:
            listener(now)
        return now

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
            while not self._stop.is_set():
                self.step_once()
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
