"""The one physics world of the emulated station: components stepped on a simulated clock.

A component is anything with ``step(t_ns, dt_ns)`` (advance its physics from t_ns to t_ns + dt_ns) and a
``name``. The world thread steps every component with a fixed physics step, then advances the clock, then paces
to the speed factor. Protocol endpoints (pseudo-terminal servers, the slcan adapter, cameras) run in their own
threads and read/command the components under ``world.lock``.
"""

from __future__ import annotations

import threading
from typing import Protocol

from tiptrack.emulators.sim_clock import SimulatedClock


class Component(Protocol):
    name: str

    def step(self, t_ns: int, dt_ns: int) -> None: ...


class World:
    def __init__(self, clock: SimulatedClock, step_ns: int = 1_000_000) -> None:
        if step_ns <= 0:
            raise ValueError("physics step must be positive")
        self.clock = clock
        self.step_ns = step_ns
        self.lock = threading.RLock()
        self._components: list[Component] = []
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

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

    def step_once(self) -> int:
        with self.lock:
            t = self.clock.now_ns()
            for c in self._components:
                c.step(t, self.step_ns)
        return self.clock.advance(self.step_ns)

    def run_for(self, seconds: float) -> None:
        """Step synchronously (no thread) for a span of simulated time; for tests and batch runs."""
        end = self.clock.now_ns() + int(round(seconds * 1e9))
        while self.clock.now_ns() < end:
            self.step_once()

    def start(self) -> None:
        if self._thread is not None:
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="tiptrack-world", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            self.step_once()
            self.clock.pace()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None
        self.clock.close()
