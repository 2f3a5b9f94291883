"""The emulated GigE cameras (rig/tiptrack/emulators/gige_cameras.py) through Aravis: discovery by arv-tool-0.8, the
acquired frames against the simulation's truth, and the dropped-frame and lost-packet faults through the
driver (rig/tiptrack/devices/cameras_aravis.py)."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from tiptrack import _core
from tiptrack.devices.cameras_aravis import AravisCameraSet, CameraSettings
from tiptrack.devices.errors import DeviceProtocolError, DeviceRejected, DeviceTimeout
from tiptrack.devices.interfaces import CameraSet
from tiptrack.emulators.gige_cameras import (
    ClearCameraFaults,
    DropFrames,
    EmulatedCameraSet,
    LosePackets,
    PoseSource,
)
from tiptrack.emulators.sim_clock import SimulatedClock
from tiptrack.emulators.world import World

pytestmark = pytest.mark.timeout(60)

FPS = 20.0
CAN_NETNS = os.geteuid() == 0 and shutil.which("ip") is not None and shutil.which("nsenter") is not None


def slow_tool(t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pen tilted 20 deg, near the thesis rig's workspace centre, drifting at 5 mm/s (nav frame, NED)."""
    t = np.asarray(t_s, dtype=float)
    rig = _core.thesis_rig()
    centre_world = np.asarray(_core.thesis_workspace_centre())
    T_nav_world = np.asarray(rig.T_nav_world)
    a = np.radians(20.0)
    R_world_tool = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    p_world = centre_world[None] + np.outer(t, [0.005, -0.003, 0.0])
    R_nav = T_nav_world[:3, :3] @ R_world_tool
    p_nav = (T_nav_world[:3, :3] @ p_world.T).T + T_nav_world[:3, 3]
    return np.repeat(R_nav[None], t.shape[0], axis=0), p_nav


@contextmanager
def served_cameras(pose_source: PoseSource) -> Iterator[tuple[World, EmulatedCameraSet, dict]]:
    """The thesis rig's four cameras on GigE in a namespace, rendering pose_source, on a world at speed 1."""
    if not CAN_NETNS:
        pytest.skip("needs root and iproute2 for the cameras' network namespace")
    world = World(SimulatedClock(speed=1.0), step_ns=25_000_000)
    cameras = EmulatedCameraSet(world, _core.thesis_rig(), fps=FPS, pose_source=pose_source, interface="gige")
    endpoints = cameras.start()
    world.start()
    try:
        yield world, cameras, endpoints
    finally:
        world.stop()
        cameras.stop()


@pytest.fixture
def station() -> Iterator[tuple[World, EmulatedCameraSet, dict]]:
    with served_cameras(slow_tool) as served:
        yield served


def still_tool(t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pen of slow_tool held still at its t = 0 pose."""
    return slow_tool(np.zeros_like(np.asarray(t_s, dtype=float)))


@pytest.fixture
def still_station() -> Iterator[tuple[World, EmulatedCameraSet, dict]]:
    with served_cameras(still_tool) as served:
        yield served


def driver_for(world: World, endpoints: dict) -> AravisCameraSet:
    return AravisCameraSet(
        endpoints["addresses"], netns=endpoints["netns"], settings=CameraSettings(fps=FPS), clock=world.clock
    )


def test_arv_tool_lists_every_emulated_camera(station: tuple[World, EmulatedCameraSet, dict]) -> None:
    _, cameras, endpoints = station
    assert endpoints["interface"] == "gige" and endpoints["netns"].startswith("/run/netns/tiptrack-")
    tool = shutil.which("arv-tool-0.8")
    if tool is None:
        pytest.skip("arv-tool-0.8 (Debian aravis-tools-cli) is not installed")
    listing = subprocess.run(
        ["nsenter", f"--net={endpoints['netns']}", tool], capture_output=True, text=True, timeout=20
    ).stdout
    for serial, address in zip(cameras.serials, endpoints["addresses"]):
        assert f"Aravis-Fake-{serial} ({address})" in listing, listing
    # The same through our binding of Aravis' discovery.
    found = {d["address"] for d in _core.list_aravis_devices(endpoints["netns"])}
    assert set(endpoints["addresses"]) <= found
    # One camera's register through arv-tool: the thesis rig's image size.
    control = subprocess.run(
        ["nsenter", f"--net={endpoints['netns']}", tool, "-a", endpoints["addresses"][2], "control", "Width", "Height"],
        capture_output=True, text=True, timeout=20,
    ).stdout
    assert "Width = 320" in control and "Height = 240" in control


def test_frames_through_aravis_show_the_markers_where_the_simulation_puts_them(
    station: tuple[World, EmulatedCameraSet, dict],
) -> None:
    world, cameras, endpoints = station
    with driver_for(world, endpoints) as driver:
        assert isinstance(driver, CameraSet)
        identities = driver.identities()
        assert [i.serial_number for i in identities] == cameras.serials
        assert driver.image_size() == (320, 240)
        assert driver.has_trigger_line(0, "Line0")
        driver.start(fps=FPS)
        tracker = _core.FrameSetTracker(4, _core.ranked_marker_options("subpixel", 2))
        errors, sets, identical = [], 0, 0
        previous_t = None
        for _ in range(16):
            frames = driver.read_frame_set(timeout_s=1.0)
            sets += 1
            assert frames.images.shape == (4, 240, 320) and frames.images.dtype == np.uint8
            assert frames.skew_ns == 0 and np.all(frames.t_ns == frames.t_ns[0])  # one simulated instant
            t_ns = int(frames.t_ns[0])
            assert t_ns % int(round(1e9 / FPS)) == 0  # a camera frame instant of the simulated clock
            if previous_t is not None:
                assert t_ns > previous_t
            previous_t = t_ns
            rendered = cameras.rendered(t_ns)
            if rendered is not None:
                identical += all(np.array_equal(a, b) for a, b in zip(frames.images, rendered))
            result = tracker.track(frames.images)
            truth = cameras.marker_pixels(t_ns * 1e-9)  # (4 cameras, 2 markers, 2)
            error = np.linalg.norm(result["pixel"] - truth, axis=-1)
            error[~result["found"]] = np.nan
            errors.append(error)
        stats = driver.statistics
    errors_px = np.array(errors[2:])  # (sets, cameras, markers), after the trackers have acquired
    tip, shaft = errors_px[:, :, 0], errors_px[:, :, 1]
    assert np.isfinite(tip).mean() > 0.9 and np.isfinite(shaft).mean() > 0.8
    tip_rms = float(np.sqrt(np.nanmean(tip**2)))
    shaft_rms = float(np.sqrt(np.nanmean(shaft**2)))
    print(
        f"marker error through Aravis: tip RMS {tip_rms:.3f} px (95 % {np.nanpercentile(tip, 95):.3f}, max "
        f"{np.nanmax(tip):.3f}); shaft RMS {shaft_rms:.3f} px (max {np.nanmax(shaft):.3f}); {sets} sets"
    )
    # The tip (the IR-lit marker the fusion uses) within 0.1 px; the dim retro-reflective shaft marker
    # (50 DN on 20 DN) is noise-limited at ~0.15 px RMS by the detector, not by the transport:
    assert tip_rms < 0.1 and np.nanpercentile(tip, 95) < 0.1
    assert shaft_rms < 0.3
    # The transport itself is exact: the acquired images are the rendered ones, byte for byte.
    assert identical >= sets - 2
    assert stats.frame_sets >= sets and sum(stats.incomplete) == 0


def test_both_markers_sit_where_the_simulation_puts_them_once_the_sensor_noise_is_averaged(
    still_station: tuple[World, EmulatedCameraSet, dict],
) -> None:
    """Each frame carries the sensor's shot and read noise, which the detector turns into ~0.05 px (tip) and
    ~0.15 px (the dim shaft marker) per frame. Where the frames put the markers is their mean over frames of a
    still tool: with 50 frame sets its standard error is <= 0.15 / sqrt(50) = 0.02 px, so 0.1 px is 5 sigma and
    anything the transport or the geometry got wrong (a flipped axis, a shifted or mirrored image) shows; the
    timing (the right frame for the instant) is the moving test's byte-for-byte check above."""
    world, cameras, endpoints = still_station
    with driver_for(world, endpoints) as driver:
        driver.start(fps=FPS)
        tracker = _core.FrameSetTracker(4, _core.ranked_marker_options("subpixel", 2))
        pixels, truth = [], None
        for _ in range(54):
            frames = driver.read_frame_set(timeout_s=1.0)
            result = tracker.track(frames.images)
            p = np.array(result["pixel"], dtype=float)
            p[~result["found"]] = np.nan
            pixels.append(p)
            truth = cameras.marker_pixels(int(frames.t_ns[0]) * 1e-9)
    pixels_px = np.array(pixels[4:])  # (sets, cameras, markers, 2), after the trackers have acquired
    assert np.isfinite(pixels_px).all(axis=-1).mean() > 0.9
    mean_error = np.linalg.norm(np.nanmean(pixels_px, axis=0) - truth, axis=-1)  # (cameras, markers)
    print(f"mean marker position over {pixels_px.shape[0]} sets, error per camera: tip "
          f"{np.round(mean_error[:, 0], 3).tolist()} px, shaft {np.round(mean_error[:, 1], 3).tolist()} px")
    assert np.all(mean_error < 0.1), mean_error


def test_a_killed_emulators_namespace_is_removed_by_the_next_one() -> None:
    if not CAN_NETNS:
        pytest.skip("needs root and iproute2 for the cameras' network namespace")
    from tiptrack.emulators.gige_cameras import remove_orphaned_netns

    pid_max = int(Path("/proc/sys/kernel/pid_max").read_text())
    dead = next(p for p in range(pid_max, 1, -1) if not Path(f"/proc/{p}").exists())
    live = f"tiptrack-{os.getpid()}-49"
    for name in (f"tiptrack-{dead}", live):
        subprocess.run(["ip", "netns", "add", name], check=True, capture_output=True)
    try:
        assert f"tiptrack-{dead}" in remove_orphaned_netns()
        assert not Path(f"/run/netns/tiptrack-{dead}").exists()
        assert Path(f"/run/netns/{live}").exists()  # this process is alive: its namespace stays
    finally:
        for name in (f"tiptrack-{dead}", live):
            subprocess.run(["ip", "netns", "del", name], capture_output=True)


def test_dropped_frames_are_counted_and_the_set_realigns(station: tuple[World, EmulatedCameraSet, dict]) -> None:
    world, cameras, endpoints = station
    with driver_for(world, endpoints) as driver:
        driver.start(fps=FPS)
        for _ in range(3):
            driver.read_frame_set(timeout_s=1.0)
        before = driver.statistics
        cameras.inject(DropFrames(count=2, camera=1))
        times = [int(driver.read_frame_set(timeout_s=1.0).t_ns[0]) for _ in range(6)]
        after = driver.statistics
    assert after.dropped[1] - before.dropped[1] >= 2
    assert after.refused_for_skew > before.refused_for_skew  # camera 1's gap: its partners were discarded
    assert np.all(np.diff(times) > 0)
    assert cameras.truth()["feeds"][1]["fault_dropped"] == 2


def test_lost_packets_give_incomplete_frames_then_recover_or_raise_within_the_deadline(
    station: tuple[World, EmulatedCameraSet, dict],
) -> None:
    world, cameras, endpoints = station
    with driver_for(world, endpoints) as driver:
        driver.start(fps=FPS)
        driver.read_frame_set(timeout_s=1.0)
        before = driver.statistics
        # A burst: 3 frames of camera 0 lose 30 % of their packets; the driver counts them and carries on.
        cameras.inject(LosePackets(ratio=0.3, frames=3, camera=0))
        for _ in range(5):
            frames = driver.read_frame_set(timeout_s=1.5)
            assert frames.skew_ns == 0
        burst = driver.statistics
        assert burst.incomplete[0] - before.incomplete[0] >= 2
        # Persistent loss on every camera: no complete set, DeviceProtocolError within the deadline.
        cameras.inject(LosePackets(ratio=0.5, frames=-1))
        start = time.monotonic()
        with pytest.raises(DeviceProtocolError):
            driver.read_frame_set(timeout_s=0.6)
        assert time.monotonic() - start < 0.6 * 20 + 2.0  # the deadline's hard cap
        cameras.inject(ClearCameraFaults())
        recovered = driver.read_frame_set(timeout_s=1.5)
        assert len(recovered) == 4


def test_no_frames_raises_device_timeout_and_safe_stops() -> None:
    """A world with no tool renders nothing: the driver raises DeviceTimeout within its deadline, safe() stops."""
    world = World(SimulatedClock(speed=1.0), step_ns=25_000_000)
    cameras = EmulatedCameraSet(world, _core.thesis_rig(), fps=FPS, pose_source=None, interface="fake")
    endpoints = cameras.start()
    world.start()
    try:
        assert endpoints["interface"] == "fake" and endpoints["netns"] is None
        driver = driver_for(world, endpoints).open()
        try:
            driver.start(fps=FPS)
            start = time.monotonic()
            with pytest.raises(DeviceTimeout):
                driver.read_frame_set(timeout_s=0.3)
            assert time.monotonic() - start < 0.3 * 20 + 2.0  # within the deadline's hard cap
            driver.safe()
            assert not driver._camera_set().acquiring
        finally:
            driver.close()
    finally:
        world.stop()
        cameras.stop()


def test_in_process_fallback_delivers_the_rendered_frames() -> None:
    world = World(SimulatedClock(speed=1.0), step_ns=25_000_000)
    cameras = EmulatedCameraSet(world, _core.thesis_rig(), fps=FPS, pose_source=slow_tool, interface="fake")
    endpoints = cameras.start()
    world.start()
    try:
        with driver_for(world, endpoints) as driver:
            assert driver.identities()[0].model.endswith("Fake")
            driver.start(fps=FPS)
            frames = driver.read_frame_set(timeout_s=1.0)
            assert frames.skew_ns == 0
            rendered = cameras.rendered(int(frames.t_ns[0]))
            assert rendered is not None and all(np.array_equal(a, b) for a, b in zip(frames.images, rendered))
            cameras.inject(DropFrames(count=1, camera=0))
            for _ in range(3):
                driver.read_frame_set(timeout_s=1.0)
            assert driver.statistics.dropped[0] >= 1
            with pytest.raises(ValueError):
                cameras.inject(LosePackets(ratio=0.1))
    finally:
        world.stop()
        cameras.stop()


@pytest.mark.skipif("TIPTRACK_V4L2_DEVICE" not in os.environ, reason="set TIPTRACK_V4L2_DEVICE=/dev/videoN to run")
def test_v4l2_camera_delivers_timestamped_frames() -> None:
    device = os.environ["TIPTRACK_V4L2_DEVICE"]
    with AravisCameraSet([device], backend="v4l2", settings=CameraSettings(fps=15.0, timeout_s=3.0)) as driver:
        assert driver.identities()[0].port == device
        driver.start(fps=15.0)
        first = driver.read_frame_set()
        second = driver.read_frame_set()
        assert first.images.ndim == 3 and first.images.dtype == np.uint8
        assert second.t_ns[0] > first.t_ns[0]
        assert driver.statistics.frames[0] >= 2


def test_software_trigger_gives_one_frame_per_trigger_and_the_hardware_line_is_configured() -> None:
    if not CAN_NETNS:
        pytest.skip("needs root and iproute2 for the cameras' network namespace")
    world = World(SimulatedClock(speed=1.0), step_ns=25_000_000)
    rig = _core.thesis_rig()
    single = _core.CameraRig([rig.model(0)], [rig.T_world_cam(0)], rig.T_nav_world)
    cameras = EmulatedCameraSet(world, single, fps=FPS, pose_source=slow_tool, interface="gige", netns=True)
    endpoints = cameras.start()
    world.start()
    try:
        with driver_for(world, endpoints) as driver:
            driver.start(trigger="software")
            with pytest.raises(DeviceTimeout):  # no trigger, no frame
                driver.read_frame_set(timeout_s=0.3)
            times = []
            for _ in range(3):
                driver.software_trigger()
                times.append(int(driver.read_frame_set(timeout_s=1.0).t_ns[0]))
            assert np.all(np.diff(times) > 0) and driver.statistics.frames[0] == 3
            # The hardware line: configured where the camera has it (Aravis' fake camera lists Line0 but does not
            # emit on it); a line it does not have is refused before acquisition.
            driver.start(trigger="hardware")
            tool = shutil.which("arv-tool-0.8")
            if tool is not None:
                control = subprocess.run(
                    ["nsenter", f"--net={endpoints['netns']}", tool, "-a", endpoints["addresses"][0], "control",
                     "TriggerMode", "TriggerSource"],
                    capture_output=True, text=True, timeout=20,
                ).stdout
                assert "TriggerMode = On" in control and "TriggerSource = Line0" in control
            driver.stop()
        bad = AravisCameraSet(
            endpoints["addresses"], netns=endpoints["netns"], clock=world.clock,
            settings=CameraSettings(trigger_line="Line7"),
        )
        with bad:
            with pytest.raises(DeviceRejected):
                bad.start(trigger="hardware")
    finally:
        world.stop()
        cameras.stop()


def _frame_set_spacings(driver: AravisCameraSet, fps: float, sets: int) -> np.ndarray:
    driver.start(fps=fps)
    try:
        times = np.array([int(driver.read_frame_set(timeout_s=2.0).t_ns[0]) for _ in range(sets)])
    finally:
        driver.stop()
    return times


@pytest.mark.parametrize("interface", ["gige", "fake"])
def test_the_cameras_render_at_the_frame_rate_the_host_sets(interface: str) -> None:
    """The host's AcquisitionFrameRate, not the emulator's default, sets the frame instants: 5 fps gives every
    set on the 200 ms grid and none missing, and back at 20 fps the 50 ms grid again."""
    if interface == "gige" and not CAN_NETNS:
        pytest.skip("needs root and iproute2 for the cameras' network namespace")
    world = World(SimulatedClock(speed=1.0), step_ns=25_000_000)
    cameras = EmulatedCameraSet(world, _core.thesis_rig(), fps=FPS, pose_source=slow_tool, interface=interface)
    endpoints = cameras.start()
    world.start()
    try:
        with driver_for(world, endpoints) as driver:
            slow = _frame_set_spacings(driver, 5.0, 6)
            assert [cameras.camera_period_ns(i) for i in range(4)] == [200_000_000] * 4
            fast = _frame_set_spacings(driver, FPS, 6)
        assert np.all(slow % 200_000_000 == 0), slow
        assert np.all(np.diff(slow) == 200_000_000), np.diff(slow)  # every set, none lost at the lower rate
        assert np.all(fast % 50_000_000 == 0)
        assert np.all(np.diff(fast) == 50_000_000), np.diff(fast)
        # nothing is published while the host is not acquiring, so nothing queued up to overrun the feeds
        assert all(feed["overruns"] == 0 for feed in cameras.truth()["feeds"])
    finally:
        world.stop()
        cameras.stop()


@pytest.mark.parametrize("pacing", ["wall", "world"])
def test_an_unpaced_world_waits_for_the_cameras_instead_of_overrunning_them(pacing: str) -> None:
    """At speed None the world runs as fast as it can, but the fake cameras send when their threads come round (in
    wall time at the host's rate under wall pacing; every millisecond, for what the world has published, under
    world pacing): the world is held while a camera has frames waiting, so every set arrives, none is overrun."""
    if not CAN_NETNS:
        pytest.skip("needs root and iproute2 for the cameras' network namespace")
    world = World(SimulatedClock(speed=None), step_ns=25_000_000)
    cameras = EmulatedCameraSet(world, _core.thesis_rig(), fps=FPS, pose_source=slow_tool, interface="gige",
                                pacing=pacing)
    endpoints = cameras.start()
    world.start()
    try:
        with driver_for(world, endpoints) as driver:
            times = _frame_set_spacings(driver, 5.0, 12)
        assert np.all(np.diff(times) == 200_000_000), np.diff(times)
        assert all(feed["overruns"] == 0 for feed in cameras.truth()["feeds"])
    finally:
        world.stop()
        cameras.stop()
