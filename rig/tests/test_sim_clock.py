"""Simulated clock and world stepping (rig/emulators/sim_clock.py, world.py) and the wall clock."""

from __future__ import annotations

import threading

import pytest

from tiptrack.clock import WallClock
from tiptrack.emulators.sim_clock import SimulatedClock
from tiptrack.emulators.world import World


class Counter:
    name = "counter"

    def __init__(self) -> None:
        self.steps: list[tuple[int, int]] = []

    def step(self, t_ns: int, dt_ns: int) -> None:
        self.steps.append((t_ns, dt_ns))


def test_world_steps_components_in_time_order() -> None:
    world = World(SimulatedClock(speed=None), step_ns=10_000_000)
    counter = world.add(Counter())
    world.run_for(0.05)
    assert [t for t, _ in counter.steps] == [0, 10_000_000, 20_000_000, 30_000_000, 40_000_000]
    assert world.clock.now_ns() == 50_000_000
    assert world.component("counter") is counter
    with pytest.raises(KeyError):
        world.component("absent")


def test_sleep_waits_for_the_world_thread() -> None:
    clock = SimulatedClock(speed=None)
    world = World(clock, step_ns=1_000_000)
    woke: list[int] = []
    sleeper = threading.Thread(target=lambda: (clock.sleep(0.5), woke.append(clock.now_ns())))
    sleeper.start()
    world.start()
    sleeper.join(timeout=30)
    world.stop()
    assert woke and woke[0] >= 500_000_000


def test_wait_until_times_out_in_wall_time_when_nothing_advances() -> None:
    clock = SimulatedClock(speed=1.0)
    assert clock.wait_until_ns(10**9, wall_timeout_s=0.01) is False


def test_bad_speed_and_step_are_refused() -> None:
    with pytest.raises(ValueError):
        SimulatedClock(speed=0)
    with pytest.raises(ValueError):
        SimulatedClock().advance(0)


def test_wall_clock_is_monotonic() -> None:
    clock = WallClock()
    first = clock.now_ns()
    clock.sleep(0.001)
    assert clock.now_ns() > first
