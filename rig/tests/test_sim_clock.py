"""Simulated clock and world stepping (rig/tiptrack/emulators/sim_clock.py, world.py) and the wall clock."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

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


class Limited(Counter):
    """A component that states the longest step it tolerates (None: no limit, 0: the fine step)."""

    def __init__(self, limit: int | None) -> None:
        super().__init__()
        self.limit = limit

    def max_step_ns(self) -> int | None:
        return self.limit


def test_world_takes_the_longest_step_every_component_and_activity_allows() -> None:
    fine, long = 50_000_000, 1_000_000_000
    world = World(SimulatedClock(speed=None), step_ns=fine, quiet_step_ns=long)
    quiet = world.add(Limited(None))
    world.run_for(2.0)
    assert [dt for _, dt in quiet.steps] == [long, long]  # at rest: long steps on multiples of 1 s
    quiet.limit = 250_000_000  # e.g. the table in motion
    world.run_for(0.5)
    assert [dt for _, dt in quiet.steps[2:]] == [250_000_000, 250_000_000]
    quiet.limit = None
    stream = {"step": 0}
    world.add_activity(lambda: stream["step"])  # an activity asking for the fine step (a stream)
    world.run_for(0.1)
    assert [dt for _, dt in quiet.steps[4:]] == [fine, fine]
    stream["step"] = None
    world.step_once()  # from 2.6 s the long step first ends on the next whole second
    assert quiet.steps[-1] == (2_600_000_000, 400_000_000)
    world.add(Counter())  # a component that says nothing gets the fine step
    world.step_once()
    assert quiet.steps[-1][1] == fine
    assert world.long_steps == 5


def test_a_long_step_that_is_not_a_multiple_of_the_step_is_refused() -> None:
    with pytest.raises(ValueError, match="multiple"):
        World(SimulatedClock(speed=None), step_ns=50_000_000, quiet_step_ns=120_000_000)


def test_a_sleeper_whose_time_has_come_holds_the_world_until_it_resumes() -> None:
    clock = SimulatedClock(speed=None)
    sleeper = threading.Thread(target=lambda: clock.wait_until_ns(1_000_000_000))
    sleeper.start()
    deadline = time.monotonic() + 10
    while not clock._waiters and time.monotonic() < deadline:  # noqa: SLF001 - until it waits
        time.sleep(0.001)
    assert not clock.waiter_overdue()
    with clock._condition:  # noqa: SLF001 - the sleeper is woken but cannot resume while this holds the clock
        clock.advance(2_000_000_000)
        assert clock.waiter_overdue()
    sleeper.join(timeout=10)
    assert not clock.waiter_overdue()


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


# ----------------------------------------------------------------------------- deadlines (rig/tiptrack/devices/deadline.py)
def test_a_deadline_never_passes_before_its_run_time() -> None:
    from tiptrack.devices.deadline import Deadline

    clock = SimulatedClock(speed=20.0)  # a world that does not advance: far behind its speed factor
    deadline = Deadline(clock, 0.5)  # wall equivalent 0.025 s, floored at 0.05 s
    time.sleep(0.1)
    assert not deadline.expired and 0 < deadline.remaining() <= 0.01  # waited for in short slices
    clock.advance(400_000_000)
    assert not deadline.expired and deadline.run_remaining_s() == pytest.approx(0.1)
    clock.advance(100_000_000)
    assert deadline.expired and deadline.remaining() == 0.0


def test_a_deadline_has_at_least_its_wall_equivalent() -> None:
    from tiptrack.devices.deadline import Deadline

    clock = SimulatedClock(speed=20.0)
    started = time.monotonic()
    deadline = Deadline(clock, 0.5)
    clock.advance(10**9)  # the run time passed at once (faster than the speed factor)
    while not deadline.expired:
        assert deadline.remaining() > 0
        deadline.wait()
    assert deadline.remaining() == 0.0
    assert time.monotonic() - started >= 0.05  # it lasted its wall floor


def test_a_stopped_world_ends_a_deadline_without_its_run_time() -> None:
    from tiptrack.devices.deadline import Deadline

    clock = SimulatedClock(speed=1.0)
    deadline = Deadline(clock, 3600.0)
    clock.close()  # the world stopped: its time will not move again
    assert not deadline.expired  # the wall equivalent (1 h) has not passed
    short = Deadline(clock, 0.01)
    time.sleep(0.06)
    assert short.expired


def test_a_deadline_on_the_wall_clock_is_its_budget() -> None:
    from tiptrack.devices.deadline import Deadline

    deadline = Deadline(WallClock(), 0.05)
    assert 0 < deadline.remaining() <= 0.05 and not deadline.expired
    time.sleep(0.06)
    assert deadline.expired and deadline.remaining() == 0.0
    with pytest.raises(ValueError):
        Deadline(WallClock(), 0.0)


# ------------------------------------------------------------------------------------------ world holds, pacing
def test_the_world_holds_while_a_request_is_in_flight() -> None:
    clock = SimulatedClock(speed=None)
    world = World(clock, step_ns=1_000_000)
    busy = threading.Event()
    busy.set()
    world.add_hold(busy.is_set)
    world.start()
    try:
        time.sleep(0.2)
        held_at = clock.now_ns()
        assert held_at <= world.step_ns  # at most the step that had begun
        busy.clear()
        assert clock.wait_until_ns(held_at + 100 * world.step_ns, wall_timeout_s=30.0)
    finally:
        world.stop()
    assert world.held_s >= 0.15


def test_a_gated_host_computes_in_no_simulated_time_and_time_passes_only_while_it_waits() -> None:
    """The host gate: while the gated thread runs outside a wait the world (unpaced, speed None) does not step;
    a sleep passes exactly its time; inside waiting() time passes, unless ready() says the wait is ending."""
    clock = SimulatedClock(speed=None)
    world = World(clock, step_ns=1_000_000)
    counter = world.add(Counter())
    clock.gate()
    world.start()
    try:
        start = clock.now_ns()
        end = time.monotonic() + 0.2
        while time.monotonic() < end:  # computing: an ungated world would run ~10^5 steps meanwhile
            pass
        assert clock.now_ns() - start <= world.step_ns  # at most the step that had begun before the gate shut
        before = clock.now_ns()
        clock.sleep(0.25)
        assert clock.now_ns() == before + 250_000_000  # woke at its time, and the world waited for it since
        held = clock.now_ns()
        end = time.monotonic() + 0.1
        while time.monotonic() < end:
            pass
        assert clock.now_ns() == held
        with clock.waiting():  # a driver blocked on a device: the world runs
            assert clock.wait_until_ns(held + 50 * world.step_ns, wall_timeout_s=30.0)
        data_there = threading.Event()
        data_there.set()
        with clock.waiting(ready=data_there.is_set):  # the device's answer is there: the wait is ending
            at = clock.now_ns()
            time.sleep(0.1)
            assert clock.now_ns() - at <= world.step_ns
    finally:
        clock.ungate()
        world.stop()
    assert world.host_lapses == 0 and len(counter.steps) > 50


def test_an_ungated_thread_does_not_hold_the_world() -> None:
    clock = SimulatedClock(speed=None)
    world = World(clock, step_ns=1_000_000)
    world.start()
    try:  # nobody is gated: the world runs as fast as it can while this thread computes
        assert clock.wait_until_ns(100 * world.step_ns, wall_timeout_s=30.0)
        assert not clock.host_running()
    finally:
        world.stop()


def test_a_world_behind_its_speed_does_not_race_to_catch_up() -> None:
    clock = SimulatedClock(speed=10.0)
    world = World(clock, step_ns=10_000_000)
    world.start()
    try:
        assert clock.wait_until_ns(100_000_000, wall_timeout_s=30.0)
        with world.lock:  # the world thread stalls for 0.5 s of wall time (a busy machine)
            time.sleep(0.5)
            stalled_at = clock.now_ns()
        time.sleep(0.1)
        caught_up = (clock.now_ns() - stalled_at) * 1e-9
    finally:
        world.stop()
    # at its speed 0.1 s of wall time is 1 s of run time; racing would first make up the 5 s it lost
    assert caught_up < 3.0


@contextmanager
def gated_running_world() -> Iterator[tuple[SimulatedClock, World]]:
    """A world of 1 ms steps started with this thread gated, a few steps run while it waited; stopped after."""
    clock = SimulatedClock(speed=None)
    world = World(clock, step_ns=1_000_000)
    clock.gate()
    world.start()
    try:
        with clock.waiting():
            assert clock.wait_until_ns(clock.now_ns() + 5 * world.step_ns, wall_timeout_s=30.0)
        yield clock, world
    finally:
        clock.ungate()
        world.stop()


def test_a_host_computing_past_the_old_ten_second_bound_still_holds_the_world() -> None:
    """A host that computes for 12 s of wall time without a device call (the trial's scoring of a path on a loaded
    machine) sees no simulated time pass: with the bound at 10 s the world took a step there, and a same-seed run
    on a quieter host did not."""
    with gated_running_world() as (clock, world):
        start = clock.now_ns()
        time.sleep(12.0)  # computing, as far as the world can tell: outside every wait
        held = clock.now_ns()
    assert held - start <= world.step_ns, f"{(held - start) / world.step_ns:g} steps while the host computed"
    assert world.host_lapses == 0


def test_a_host_past_the_bound_lets_the_world_step_once_and_the_lapse_is_logged(
        monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.setattr("tiptrack.emulators.world.MAX_HOST_HOLD_S", 0.3)
    with gated_running_world() as (clock, world), caplog.at_level("WARNING", logger="tiptrack.emulators.world"):
        time.sleep(1.0)  # over three bounds: a step after each
    assert world.host_lapses >= 1
    assert "without waiting for a device" in caplog.text


class StarvedSleeperClock(SimulatedClock):
    """A clock whose sleeper, its time come, is kept from resuming (no CPU, no interpreter) until ``starved_until``
    (wall time): what a loaded machine does to the host's thread."""

    starved_until = 0.0

    def waiter_overdue(self) -> bool:
        return time.monotonic() < self.starved_until or super().waiter_overdue()


def test_a_sleeper_starved_past_the_devices_hold_bound_still_wakes_at_its_time(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A host whose sleep has ended but which waits longer than the devices' hold bound for a CPU holds the world as
    a running host does: with the devices' bound, the world stepped on and the host woke a step late, and a
    registration pose taken from its time on waking used other frames than on a quiet machine."""
    monkeypatch.setattr("tiptrack.emulators.world.MAX_HOLD_S", 0.05)
    clock = StarvedSleeperClock(speed=None)
    world = World(clock, step_ns=1_000_000)
    world.start()
    try:
        assert clock.wait_until_ns(5 * world.step_ns, wall_timeout_s=30.0)
        clock.starved_until = time.monotonic() + 0.6
        start = clock.now_ns()
        time.sleep(0.5)  # ten device-hold bounds
        held = clock.now_ns()
    finally:
        world.stop()
    assert held - start <= world.step_ns, f"{(held - start) / world.step_ns:g} steps while the sleeper was starved"
    assert world.hold_lapses == 0 and world.host_lapses == 0


def test_a_device_hold_past_its_bound_lets_the_world_step_and_the_lapse_is_logged(
        monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.setattr("tiptrack.emulators.world.MAX_HOLD_S", 0.05)
    clock = SimulatedClock(speed=None)
    world = World(clock, step_ns=1_000_000)
    world.add_hold(lambda: True)  # a wedged endpoint
    with caplog.at_level("WARNING", logger="tiptrack.emulators.world"):
        world.start()
        try:
            assert clock.wait_until_ns(3 * world.step_ns, wall_timeout_s=30.0)
        finally:
            world.stop()
    assert world.hold_lapses >= 1
    assert "hold stayed busy" in caplog.text
