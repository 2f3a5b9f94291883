"""How the emulated GigE cameras are paced (rig/tiptrack/emulators/gige_cameras.py, core/.../emulated_gige_camera.hpp,
docs/cameras.md "Pacing"), and their software trigger, through the Aravis driver on the real transport (GVCP/GVSP on
loopback in the cameras' network namespace).

Wall-clock speed is printed, not asserted (the machine is shared): what is asserted is what the mechanism
guarantees. Under world pacing the fake cameras' own frame-period register holds 1 ms while the host's rate is the
one the world renders at and the one a client reads back, and every frame set arrives, in order, on the host's
grid, ids consecutive; under wall pacing the register holds the host's period, so the sets cannot come faster
than the host's rate in wall time; a paced world cannot run faster than its speed factor; a software-triggered set
is exposed at the trigger's world time.

The host thread is gated, as the emulated station's is (the world steps only while it waits for a device).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from tiptrack import _core
from tiptrack.devices.cameras_aravis import AravisCameraSet, CameraSettings
from tiptrack.emulators.gige_cameras import BACKLOG_FRAMES, EmulatedCameraSet, PoseSource
from tiptrack.emulators.sim_clock import MAX_LAG_S, SimulatedClock
from tiptrack.emulators.world import World
from tiptrack.errors import InputError
from tiptrack.station.config import EmulatorSection, load_station
from tiptrack.station.factory import emulator_spec

pytestmark = pytest.mark.timeout(120)

FPS = 20.0
PERIOD_NS = int(round(1e9 / FPS))
CAN_NETNS = os.geteuid() == 0 and shutil.which("ip") is not None and shutil.which("nsenter") is not None
GVSP_IDS = 65535  # GVSP frame ids run 1..65535 (0 is never used)


def slow_tool(t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pen tilted 20 deg near the thesis rig's workspace centre, drifting at 5 mm/s (nav frame)."""
    t = np.asarray(t_s, dtype=float)
    rig = _core.thesis_rig()
    T_nav_world = np.asarray(rig.T_nav_world)
    a = np.radians(20.0)
    R_world_tool = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    p_world = np.asarray(_core.thesis_workspace_centre())[None] + np.outer(t, [0.005, -0.003, 0.0])
    R_nav = T_nav_world[:3, :3] @ R_world_tool
    p_nav = (T_nav_world[:3, :3] @ p_world.T).T + T_nav_world[:3, 3]
    return np.repeat(R_nav[None], t.shape[0], axis=0), p_nav


@dataclass
class Served:
    world: World
    cameras: EmulatedCameraSet
    endpoints: dict
    driver: AravisCameraSet


@contextmanager
def served(speed: float | None, pacing: str, pose_source: PoseSource = slow_tool) -> Iterator[Served]:
    """The thesis rig's four cameras on GigE in a namespace, the driver open on them, this thread gated."""
    if not CAN_NETNS:
        pytest.skip("needs root and iproute2 for the cameras' network namespace")
    world = World(SimulatedClock(speed=speed), step_ns=50_000_000)
    cameras = EmulatedCameraSet(world, _core.thesis_rig(), fps=FPS, pose_source=pose_source, interface="gige",
                                pacing=pacing)
    endpoints = cameras.start()
    world.clock.gate()
    world.start()
    driver = AravisCameraSet(endpoints["addresses"], netns=endpoints["netns"], settings=CameraSettings(fps=FPS),
                             clock=world.clock)
    try:
        with driver:
            yield Served(world, cameras, endpoints, driver)
    finally:
        world.clock.ungate()
        world.stop()
        cameras.stop()


def client_reads(served: Served, camera: int, *features: str) -> str:
    """What another GenICam client (arv-tool) reads of these features of one camera, while the driver has it."""
    tool = shutil.which("arv-tool-0.8")
    if tool is None:
        pytest.skip("arv-tool-0.8 (Debian aravis-tools-cli) is not installed")
    return subprocess.run(["nsenter", f"--net={served.endpoints['netns']}", tool, "-a",
                           served.endpoints["addresses"][camera], "control", *features],
                          capture_output=True, text=True, timeout=20).stdout


def read_sets(served: Served, count: int, between: float = 0.0) -> tuple[np.ndarray, np.ndarray, float, int]:
    """(t_ns (sets, cameras), frame ids (sets, cameras), wall seconds, the most frames any feed held unsent seen
    after a set); ``between``: wall seconds the host computes (gated: the world stands still) after each set."""
    stamps, ids, most_queued = [], [], 0
    start = time.monotonic()
    for _ in range(count):
        frames = served.driver.read_frame_set(timeout_s=2.0)
        stamps.append(np.asarray(frames.t_ns))
        ids.append(np.asarray(frames.frame_id, dtype=np.int64))
        most_queued = max([most_queued] + [f["published"] - f["emitted"] - f["overruns"] - f["discarded"]
                                           for f in served.cameras.truth()["feeds"]])
        if between:
            time.sleep(between)  # the host computing: no simulated time passes, the fake cameras' fills go empty
    return np.array(stamps), np.array(ids), time.monotonic() - start, most_queued


def assert_every_set_in_order(stamps: np.ndarray, ids: np.ndarray) -> None:
    assert np.all(stamps == stamps[:, :1]), "a set's frames are of one instant"
    assert np.all(stamps[:, 0] % PERIOD_NS == 0), "on the host's 20 fps grid"
    assert np.all(np.diff(stamps[:, 0]) == PERIOD_NS), "every set, none lost"
    assert np.all(np.diff(ids, axis=0) % GVSP_IDS == 1), "frame ids consecutive (an empty slot does not count)"


def test_world_pacing_sends_as_fast_as_the_unpaced_world_renders_with_the_hosts_rate_kept() -> None:
    sets = 200
    with served(speed=None, pacing="world") as s:
        s.driver.start(fps=FPS)
        s.driver.read_frame_set(timeout_s=2.0)
        stamps, ids, wall, most_queued = read_sets(s, sets)
        # the mechanism: the fake cameras' loop comes round every 1 ms; the host's 20 fps is what the world renders
        # at and what a client reads back (the description keeps AcquisitionFramePeriod in a register of its own)
        assert [s.cameras.stream_period_us(i) for i in range(4)] == [1000] * 4
        assert [s.cameras.camera_period_ns(i) for i in range(4)] == [PERIOD_NS] * 4
        readback = client_reads(s, 1, "AcquisitionFrameRate", "AcquisitionFramePeriod")
        stats = s.driver.statistics
        feeds = s.cameras.truth()["feeds"]
    simulated = (stamps[-1, 0] - stamps[0, 0]) * 1e-9 + 1.0 / FPS
    print(f"\nworld pacing, speed None: {sets} sets of 4 frames at {FPS:g} fps ({simulated:.2f} s simulated) in "
          f"{wall:.2f} s of wall time (wall pacing would need {sets / FPS:.1f} s: {sets / FPS / wall:.1f}x)")
    assert "AcquisitionFrameRate = 20 " in readback and "AcquisitionFramePeriod = 50000 " in readback, readback
    assert_every_set_in_order(stamps, ids)
    assert stats.frame_sets == sets + 1 and stats.refused_for_skew == 0 and stats.discarded_frames == 0
    assert sum(stats.dropped) == sum(stats.incomplete) == sum(stats.underruns) == 0
    # the world is held while frames wait to be sent: the feeds never overran and never held more than the hold's
    assert all(feed["overruns"] == 0 for feed in feeds) and most_queued <= BACKLOG_FRAMES


def test_a_host_that_computes_between_sets_loses_nothing_and_the_ids_stay_consecutive() -> None:
    """The host computes 30 ms of wall time after each set (gated: the world stands still), so the fake cameras'
    fills wait in vain (20 ms each under world pacing) and send nothing: those empty slots do not advance the ids,
    and a host command (the stop at the end) is served between them."""
    with served(speed=None, pacing="world") as s:
        s.driver.start(fps=FPS)
        s.driver.read_frame_set(timeout_s=2.0)
        stamps, ids, _, _ = read_sets(s, 12, between=0.03)
        stalls = [feed["stalls"] for feed in s.cameras.truth()["feeds"]]
        start = time.monotonic()
        s.driver.stop()
        stop_s = time.monotonic() - start
        stats = s.driver.statistics
    print(f"\nempty fills per camera {stalls}; stopping 4 cameras took {stop_s * 1e3:.0f} ms of wall time")
    assert all(n > 0 for n in stalls)
    assert_every_set_in_order(stamps, ids)
    assert sum(stats.dropped) == 0 and stats.refused_for_skew == 0


def test_wall_pacing_sends_at_the_hosts_rate_in_wall_time() -> None:
    """``camera_pacing: wall``, the fake camera's own pacing: its period register holds the host's period, so the
    sets cannot come faster than the host's rate in wall time, however fast the world could go."""
    sets = 20
    with served(speed=None, pacing="wall") as s:
        s.driver.start(fps=FPS)
        s.driver.read_frame_set(timeout_s=2.0)
        stamps, ids, wall, _ = read_sets(s, sets)
        assert [s.cameras.stream_period_us(i) for i in range(4)] == [50_000] * 4
        readback = client_reads(s, 0, "AcquisitionFrameRate")
    print(f"\nwall pacing, speed None: {sets} sets in {wall:.2f} s of wall time")
    assert "AcquisitionFrameRate = 20 " in readback, readback
    assert_every_set_in_order(stamps, ids)
    assert wall >= (sets - 1) / FPS * 0.95  # one fake-camera period per set at least (5 % for the clock's grain)


def test_the_pacing_can_change_while_the_host_acquires() -> None:
    with served(speed=None, pacing="wall") as s:
        s.driver.start(fps=5.0)
        s.driver.read_frame_set(timeout_s=2.0)
        assert s.cameras.stream_period_us(0) == 200_000
        s.cameras.pacing = "world"
        stamps, ids, _, _ = read_sets(s, 6)
        assert [s.cameras.stream_period_us(i) for i in range(4)] == [1000] * 4
        s.cameras.pacing = "wall"
        later, _, _, _ = read_sets(s, 2)
        assert [s.cameras.stream_period_us(i) for i in range(4)] == [200_000] * 4
    assert np.all(np.diff(stamps[:, 0]) == 200_000_000) and later[0, 0] - stamps[-1, 0] == 200_000_000
    assert np.all(np.diff(ids, axis=0) % GVSP_IDS == 1)
    with pytest.raises(ValueError, match="pacing"):
        EmulatedCameraSet(World(SimulatedClock(speed=None)), _core.thesis_rig(), pacing="fast")


def test_at_a_speed_factor_world_pacing_follows_it() -> None:
    """At speed 2 the world, paced, publishes 40 frame sets per wall second, and the cameras send them as they come:
    every set arrives, and the paced clock lets no more simulated time pass than twice the wall time (but for the
    clock's catch-up after a stall, MAX_LAG_S)."""
    sets, speed = 40, 2.0
    with served(speed=speed, pacing="world") as s:
        s.driver.start(fps=FPS)
        s.driver.read_frame_set(timeout_s=2.0)
        stamps, ids, wall, _ = read_sets(s, sets)
        assert s.cameras.stream_period_us(0) == 1000
    simulated = (stamps[-1, 0] - stamps[0, 0]) * 1e-9
    print(f"\nworld pacing, speed {speed:g}: {simulated:.2f} s simulated in {wall:.2f} s of wall time "
          f"({simulated / wall:.2f}x)")
    assert_every_set_in_order(stamps, ids)
    assert wall >= simulated / speed - MAX_LAG_S


@pytest.mark.parametrize("pacing", ["world", "wall"])
def test_a_software_trigger_gives_a_set_exposed_at_the_trigger(pacing: str) -> None:
    """After a free run, a software-triggered acquisition: no frame while no trigger comes (nothing is published
    on the free-run grid), then each trigger gives one set of the four cameras, exposed at the world time of the
    trigger (the host is gated: the world stands still from its clock read to its trigger), the very images the
    world rendered for that instant."""
    with served(speed=None, pacing=pacing) as s:
        s.driver.start(fps=FPS)
        for _ in range(3):
            s.driver.read_frame_set(timeout_s=2.0)
        s.driver.start(trigger="software")
        published = [feed["published"] for feed in s.cameras.truth()["feeds"]]
        s.world.clock.sleep(0.35)
        assert [feed["published"] for feed in s.cameras.truth()["feeds"]] == published
        for delay in (0.0, 0.1, 0.0, 0.25):
            s.world.clock.sleep(delay)
            triggered_ns = s.world.clock.now_ns()
            s.driver.software_trigger()
            frames = s.driver.read_frame_set(timeout_s=1.0)
            assert np.all(frames.t_ns == triggered_ns) and frames.skew_ns == 0
            rendered = s.cameras.rendered(triggered_ns)
            assert rendered is not None and all(np.array_equal(a, b) for a, b in zip(frames.images, rendered))
        stats = s.driver.statistics
        s.driver.stop()
    assert stats.refused_for_skew == 0 and sum(stats.dropped) == 0


def test_a_restarted_free_run_sends_nothing_exposed_before_its_start() -> None:
    """Stopped and started again without the world stepping in between (a gated host that does both in one go),
    the cameras discard what their feeds still held: the first set is exposed after the new start."""
    with served(speed=None, pacing="world") as s:
        for _ in range(3):
            s.driver.start(fps=FPS)
            s.driver.read_frame_set(timeout_s=2.0)
            s.driver.stop()
            started_ns = s.world.clock.now_ns()
            s.driver.start(fps=FPS)
            first = s.driver.read_frame_set(timeout_s=2.0)
            assert int(first.t_ns.min()) >= started_ns
            s.driver.stop()


def test_the_station_file_chooses_the_pacing(tmp_path: Path) -> None:
    """``emulator.camera_pacing`` (world by default) reaches the emulated cameras through the factory; a bad value
    is refused naming the file, the field and the value."""
    assert EmulatorSection().camera_pacing == "world"
    with pytest.raises(ValueError):
        EmulatorSection(camera_pacing="fast")
    bad = tmp_path / "station.yaml"
    bad.write_text("name: bad\nemulated: true\nemulator:\n  camera_pacing: fast\n")
    with pytest.raises(InputError) as refused:
        load_station(bad)
    assert str(bad) in str(refused.value) and "emulator.camera_pacing" in str(refused.value)
    assert "'fast'" in str(refused.value) and "'world' or 'wall'" in str(refused.value)
    station = load_station("emulated")
    assert emulator_spec(station).camera_pacing == "world"
    wall = station.model_copy(update={"emulator": station.emulator.model_copy(update={"camera_pacing": "wall"})})
    assert emulator_spec(wall).camera_pacing == "wall"


class FourMsSteps:
    """A stand-in for a drive producing SYNC every 4 ms on a grid 2 ms off the frames' (the trial's stage stream):
    the world's steps end on its SYNCs, which pass over half the 20 fps frame instants."""

    name = "sync"
    period_ns, phase_ns = 4_000_000, 2_000_000

    def __init__(self) -> None:
        self.now_ns = 0

    def step(self, t_ns: int, dt_ns: int) -> None:
        self.now_ns = t_ns + dt_ns

    def max_step_ns(self) -> int:
        return self.period_ns - (self.now_ns - self.phase_ns) % self.period_ns


def test_frame_instants_start_world_steps_under_short_off_grid_steps_so_each_read_ends_on_its_set() -> None:
    """With 4 ms steps off the frame grid the world still starts a step on every frame instant (the cameras cut the
    step there), so a host whose clock has passed a set's instant has that set exposed: every read returns at the
    end of the step that started on its set's instant, never held for a set not exposed yet."""
    with served(speed=None, pacing="world") as s:
        s.world.add(FourMsSteps())
        boundaries: list[int] = []
        s.world.add_listener(boundaries.append)
        s.driver.start(fps=FPS)
        reads = []
        for _ in range(20):
            frames = s.driver.read_frame_set(timeout_s=2.0)
            reads.append((int(frames.t_ns[0]), s.world.clock.now_ns()))
        s.driver.stop()
    instants = np.array([t for t, _ in reads])
    returned = np.array([now for _, now in reads])
    ends = set(boundaries)
    assert np.all(np.diff(instants) == PERIOD_NS), "every set, in order"
    assert all(t in ends for t in instants[1:]), "a step ends (the next starts) on every frame instant"
    first_after = np.array([min(e for e in boundaries if e > t) for t in instants])
    assert np.all(returned[1:] == first_after[1:]), \
        f"reads returned {np.max(returned - first_after) / 1e6:g} ms after the step that delivered their set"


def test_the_receive_buffers_hold_every_set_exposed_while_the_host_reads_the_imu_for_a_pose() -> None:
    """A registration pose takes its first set, reads the IMU for 1 s of run time (its ``imu_static_s``) without
    reading the cameras, then takes the rest: the driver's default receive buffers hold all 20 sets exposed
    meanwhile, and a few steps more (a host a step late there), so none is lost. 24 buffers held 21 sets (Aravis
    keeps some for frames in progress), so one more step there lost a set, and which set depended on the host."""
    imu_read_s, margin_s = 1.0, 0.25
    with served(speed=None, pacing="world") as s:
        s.driver.start(fps=FPS)
        s.driver.read_frame_set(timeout_s=2.0)
        s.world.clock.sleep(imu_read_s + margin_s)  # the host waits for another device: the world steps on
        exposed = int(round((imu_read_s + margin_s) * FPS))
        stamps, ids, _, _ = read_sets(s, exposed)
        stats = s.driver.statistics
    lost = int(np.sum(np.diff(stamps[:, 0]) // PERIOD_NS - 1))
    assert lost == 0, f"{lost} of the {exposed} sets lost ({sum(stats.underruns)} receive-buffer underruns)"
    assert_every_set_in_order(stamps, ids)


class SlowToFinishStep:
    """A world component stepped after the cameras that takes 30 ms of wall time (physics that costs CPU): the
    step's frames would reach the host long before the step ended."""

    name = "slow physics"

    def step(self, t_ns: int, dt_ns: int) -> None:
        time.sleep(0.03)


def test_a_steps_frames_reach_the_host_only_once_the_step_has_ended() -> None:
    """A set exposed at a step's start is the host's at that step's end: every read returns at the instant plus
    one step, never at the instant itself. Handed to the cameras inside the step, a set reached the host while the
    world was still stepping, and the read returned at the step's start or its end by the scheduling (on a loaded
    machine a registration pose then started its settle a step early or late)."""
    with served(speed=None, pacing="world") as s:
        s.world.add(SlowToFinishStep())
        s.driver.start(fps=FPS)
        s.driver.read_frame_set(timeout_s=2.0)
        reads = []
        for _ in range(10):
            frames = s.driver.read_frame_set(timeout_s=2.0)
            reads.append((int(frames.t_ns[0]), s.world.clock.now_ns()))
        s.driver.stop()
    early = [t for t, now in reads if now != t + PERIOD_NS]
    assert not early, f"{len(early)} of {len(reads)} reads returned before their set's step had ended"
