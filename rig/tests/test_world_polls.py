"""The world's hold polls (World._wait_for_holds, World._settle): a step whose settling found the holds, the host
and its sleepers quiet on its two polls needs one more quiet poll before the next step, not two; anything busy
still holds it."""

from __future__ import annotations

import threading
import time

from tiptrack.emulators.sim_clock import SimulatedClock
from tiptrack.emulators.world import World


class _Counting:
    name = "counting"

    def __init__(self) -> None:
        self.steps = 0

    def step(self, t_ns: int, dt_ns: int) -> None:
        self.steps += 1


class _Bench:
    """A world with a counting component, a counting hold (busy while ``blocked`` is set) and a gated host that waits
    for a device throughout (attentive, so every step settles)."""

    def __init__(self) -> None:
        self.clock = SimulatedClock(speed=None)
        self.world = World(self.clock)
        self.component = self.world.add(_Counting())
        self.polls = 0
        self.blocked = threading.Event()
        self._release = threading.Event()
        self.world.add_hold(self._hold)
        gated = threading.Event()

        def host() -> None:
            self.clock.gate()
            gated.set()
            with self.clock.waiting():
                self._release.wait(30.0)

        self._thread = threading.Thread(target=host, daemon=True)
        self._thread.start()
        gated.wait(5.0)

    def _hold(self) -> bool:
        self.polls += 1
        return self.blocked.is_set()

    def run_until(self, steps: int, timeout_s: float = 30.0) -> int:
        deadline = time.monotonic() + timeout_s
        while self.component.steps < steps and time.monotonic() < deadline:
            time.sleep(0.005)
        return self.component.steps

    def __enter__(self) -> _Bench:
        self.world.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._release.set()
        self.world.stop()
        self._thread.join(5.0)


def test_a_step_after_a_quiet_settling_polls_its_holds_once_more_not_twice() -> None:
    with _Bench() as bench:
        bench.run_until(5)
        polls0, steps0 = bench.polls, bench.component.steps
        bench.run_until(steps0 + 40)
        polls, steps = bench.polls - polls0, bench.component.steps - steps0
    assert steps >= 40
    # per step: the settling's 2 polls and the hold wait's one quiet poll (checked twice: the poll and its
    # re-check); unprimed it is 2 + 2 x 2 = 6
    assert polls / steps < 4.5


def test_a_busy_hold_still_holds_the_world_after_a_quiet_settling() -> None:
    with _Bench() as bench:
        bench.run_until(5)
        bench.blocked.set()
        time.sleep(0.05)  # a step in flight ends
        held_at = bench.component.steps
        time.sleep(0.5)  # within MAX_HOLD_S
        assert bench.component.steps == held_at
        bench.blocked.clear()
        assert bench.run_until(held_at + 5) >= held_at + 5
