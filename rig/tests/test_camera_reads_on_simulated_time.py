"""The camera driver's reads on the emulated station's simulated clock (rig/tiptrack/devices/cameras_aravis.py,
docs/cameras.md "The host's reads on simulated time"): the run's time at which ``read_frame_set`` returns is the
world step that delivered its set, whatever the host's scheduling. Without that, two runs of one seed part at the
first read during which the world happened to step once more (the registration's and the trial's figures
differed from run to run).

The driver reads a stand-in for the core's camera set whose reads take wall time as a loaded host's do: a set
already in the receive buffers takes 20 ms to come out, a set that arrives while the host waits takes 20 ms
to wake it, and (``transit_s``) a published set may take longer than a read slice to reach the buffers, as its
packets do when Aravis' stream thread waits for a CPU. The world is the emulated station's (World on a SimulatedClock, 50 ms steps, this thread gated), its
one component publishing a set at every 20 fps frame instant.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest

from tiptrack.devices import cameras_aravis
from tiptrack.devices.cameras_aravis import AravisCameraSet, CameraSettings
from tiptrack.emulators.sim_clock import SimulatedClock
from tiptrack.emulators.world import World

pytestmark = pytest.mark.timeout(60)

PERIOD_NS = 50_000_000  # 20 fps, the world's step
LATENCY_S = 0.02  # wall time a set takes to come out of the stand-in, or to wake the host


class SlowCoreSet:
    """What AravisCameraSet uses of the core's CameraSet, with a loaded host's wall-time latencies."""

    def __init__(self) -> None:
        self.sets: deque[int] = deque()  # the instants of the sets in the receive buffers
        self.arrived = threading.Condition()
        self.publishing = False
        self.transit_s = 0.0  # wall time a published set takes to reach the receive buffers
        self.incomplete = 0  # frames that came with packets missing (the host knows those sets are lost)
        self.underruns = 0  # frames that found no free receive buffer (known lost too)

    def start(self, **settings: Any) -> None:
        self.publishing = True

    def stop(self) -> None:
        self.publishing = False

    def counters(self) -> dict[str, Any]:
        return {"cameras": [{"incomplete": self.incomplete, "dropped": 0, "underruns": self.underruns}],
                "refused_for_skew": 0,
                "discarded_frames": 0}

    def put(self, t_ns: int) -> None:
        if self.transit_s > 0:
            threading.Timer(self.transit_s, self._arrive, args=(t_ns,)).start()
        else:
            self._arrive(t_ns)

    def _arrive(self, t_ns: int) -> None:
        with self.arrived:
            self.sets.append(t_ns)
            self.arrived.notify_all()

    def read_frame_set(self, timeout_s: float) -> dict[str, Any] | None:
        with self.arrived:
            there = bool(self.sets)
            if not there and not self.arrived.wait_for(lambda: bool(self.sets), timeout=timeout_s):
                return None
            t_ns = self.sets.popleft()
        time.sleep(LATENCY_S)  # the copy out of the buffers, or the host thread's wake-up
        return {"images": np.zeros((1, 2, 2), np.uint8), "t_ns": [t_ns], "frame_id": [1], "skew_ns": 0}


class Publisher:
    """World component: a set at every frame instant (the world renders an instant at the step that starts on it,
    and its frames are the host's once that step has ended)."""

    name = "cameras"

    def __init__(self, core: SlowCoreSet) -> None:
        self.core = core

    def step(self, t_ns: int, dt_ns: int) -> None:
        if self.core.publishing and t_ns % PERIOD_NS == 0:
            self.core.put(t_ns)


@contextmanager
def gated_driver() -> Iterator[tuple[AravisCameraSet, SlowCoreSet, SimulatedClock]]:
    clock = SimulatedClock(speed=None)
    world = World(clock, step_ns=PERIOD_NS)
    core = SlowCoreSet()
    world.add(Publisher(core))
    driver = AravisCameraSet(["stand-in"], settings=CameraSettings(fps=20.0), clock=clock)
    driver._set = core  # type: ignore[assignment]  # the driver on the stand-in instead of the core's set
    clock.gate()
    world.start()
    try:
        yield driver, core, clock
    finally:
        clock.ungate()
        world.stop()


def test_a_set_already_received_is_read_without_simulated_time_passing() -> None:
    with gated_driver() as (driver, core, clock):
        driver.start(fps=20.0)
        clock.sleep(0.5)  # the host does something else while 10 sets arrive
        core.publishing = False
        before_ns = clock.now_ns()
        instants = [driver.read_frame_set().t_ns[0] for _ in range(len(core.sets))]
        after_ns = clock.now_ns()
    assert len(instants) >= 10
    assert after_ns == before_ns, f"{(after_ns - before_ns) / PERIOD_NS:g} world steps while reading buffered sets"


def read_and_time(driver: AravisCameraSet, clock: SimulatedClock, count: int) -> list[tuple[int, int]]:
    """``count`` sets read: each set's instant and the run's time the read returned at."""
    reads = []
    for _ in range(count):
        frames = driver.read_frame_set()
        reads.append((int(frames.t_ns[0]), clock.now_ns()))
    return reads


def assert_each_read_ends_at_the_step_that_delivered_its_set(reads: list[tuple[int, int]]) -> None:
    instants = np.array([t for t, _ in reads])
    returned = np.array([now for _, now in reads])
    assert np.all(np.diff(instants) == PERIOD_NS), "every set, in order"
    late = returned - (instants + PERIOD_NS)
    assert np.all(late == 0), f"reads returned {late.max() / PERIOD_NS:g} world steps after their set's step"


def test_a_read_that_waits_ends_at_the_step_that_delivered_its_set() -> None:
    with gated_driver() as (driver, core, clock):
        driver.start(fps=20.0)
        reads = read_and_time(driver, clock, 20)
    assert_each_read_ends_at_the_step_that_delivered_its_set(reads)


def test_a_set_slower_than_a_read_slice_to_arrive_still_ends_the_read_at_the_step_that_delivered_it() -> None:
    """A loaded host: each set reaches the buffers 0.3 s of wall time after its step, six read slices. The read
    holds the world for it instead of counting it lost and letting the world step on (which put every later
    exchange of the run one step later, depending on the load)."""
    with gated_driver() as (driver, core, clock):
        driver.start(fps=20.0)
        driver.read_frame_set()
        core.transit_s = 0.3
        reads = read_and_time(driver, clock, 5)
    assert_each_read_ends_at_the_step_that_delivered_its_set(reads)


@pytest.mark.parametrize("loss", ["incomplete", "underruns"])
def test_a_set_the_host_knows_lost_does_not_hold_the_world(loss: str) -> None:
    """A frame that came incomplete, or found every receive buffer full: its set will not come, so the read moves
    on to the next set at once (well inside the bound a set in transit is given)."""
    with gated_driver() as (driver, core, clock):
        driver.start(fps=20.0)
        first = driver.read_frame_set().t_ns[0]
        core.publishing = False  # the next set does not come ...

        def lost_frame() -> None:  # ... its frame is lost where the host sees it, while the host waits for it
            setattr(core, loss, getattr(core, loss) + 1)
            core.publishing = True

        threading.Timer(0.1, lost_frame).start()
        start = time.monotonic()
        frames = driver.read_frame_set()
        wall = time.monotonic() - start
    assert frames.t_ns[0] > first + PERIOD_NS
    assert wall < cameras_aravis._DUE_SET_WAIT_S, f"the read waited {wall:.2f} s for a set known lost"


def test_a_set_that_never_comes_holds_the_world_for_the_bound_then_the_world_steps_on(
        caplog: pytest.LogCaptureFixture) -> None:
    """Frames lost without a trace on the host (every packet of them lost on the way): the read holds the world for the
    due-set bound, then waits for the next set to be exposed, and the run's time goes on; the sets after it in the
    same read wait one slice each."""
    with gated_driver() as (driver, core, clock), caplog.at_level("INFO", logger="tiptrack.devices.cameras_aravis"):
        driver.start(fps=20.0)
        first = driver.read_frame_set().t_ns[0]
        core.publishing = False
        clock.sleep(0.3)  # six sets exposed and lost: the stand-in never holds them
        with core.arrived:
            core.sets.clear()
        core.publishing = True
        start = time.monotonic()
        frames = driver.read_frame_set()
        wall = time.monotonic() - start
        returned = clock.now_ns()
    assert frames.t_ns[0] > first + 6 * PERIOD_NS
    assert returned == frames.t_ns[0] + PERIOD_NS
    assert "did not come within" in caplog.text  # a loss the host only knows by the bound is logged
    assert "after the read had counted it lost" not in caplog.text  # lost for good: no set came late
    print(f"\nthe read after the lost sets took {wall * 1e3:.0f} ms of wall time")


def test_a_set_later_than_the_bound_is_returned_and_the_run_time_it_cost_is_warned_about(
        caplog: pytest.LogCaptureFixture) -> None:
    """A set that takes longer than the due-set bound to arrive (a host starved of CPU for over a second) is counted
    lost and the world steps on; when it comes after all, the read returns it and warns: the run's time went on
    without it, so a same-seed run on a quieter host may differ from there."""
    with gated_driver() as (driver, core, clock), caplog.at_level("WARNING", logger="tiptrack.devices.cameras_aravis"):
        driver.start(fps=20.0)
        first = driver.read_frame_set().t_ns[0]
        core.transit_s = cameras_aravis._DUE_SET_WAIT_S + 0.5
        late = driver.read_frame_set(timeout_s=5.0).t_ns[0]
    assert late == first + PERIOD_NS, "the late set itself, not a later one"
    assert "after the read had counted it lost" in caplog.text
