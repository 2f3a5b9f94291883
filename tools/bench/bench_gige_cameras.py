#!/usr/bin/env python3
"""The emulated GigE cameras of the thesis rig through Aravis: frame sets per second delivered, counters, and
the marker position error of the acquired frames against the simulation.

The world runs at speed 1 with the tool drifting at 5 mm/s near the workspace centre (the pose source of
rig/tests/test_gige_cameras.py); four ArvGvFakeCameras serve 127.0.0.1..4 in a private network namespace; the
driver (AravisCameraSet) reads frame sets for --seconds of wall time after start-up. Error: the sub-pixel
FrameSetTracker on the acquired images against the projection of the true marker centres at each set's
timestamp through the rig's camera models (tip and shaft marker separately).

Usage (root, for the namespace): PYTHONPATH=build/<dir>/py .venv/bin/python tools/bench/bench_gige_cameras.py
    [--fps 20] [--seconds 10]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from tiptrack import _core
from tiptrack.devices.cameras_aravis import AravisCameraSet, CameraSettings
from tiptrack.emulators.gige_cameras import EmulatedCameraSet
from tiptrack.emulators.sim_clock import SimulatedClock
from tiptrack.emulators.world import World

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "rig" / "tests"))
from test_gige_cameras import slow_tool  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--fps", type=float, default=20.0)
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    world = World(SimulatedClock(speed=1.0), step_ns=25_000_000)
    cameras = EmulatedCameraSet(world, _core.thesis_rig(), fps=args.fps, pose_source=slow_tool, interface="gige")
    endpoints = cameras.start()
    world.start()
    try:
        settings = CameraSettings(fps=args.fps, start_timeout_s=20.0)
        with AravisCameraSet(endpoints["addresses"], netns=endpoints["netns"], settings=settings, clock=world.clock) as d:
            t0 = time.monotonic()
            d.start(fps=args.fps)
            start_s = time.monotonic() - t0
            tracker = _core.FrameSetTracker(4, _core.ranked_marker_options("subpixel", 2))
            errors, times, sets = [], [], 0
            before = d.statistics
            t0 = time.monotonic()
            while time.monotonic() - t0 < args.seconds:
                frames = d.read_frame_set(timeout_s=2.0)
                sets += 1
                times.append(int(frames.t_ns[0]))
                result = tracker.track(frames.images)
                e = np.linalg.norm(result["pixel"] - cameras.marker_pixels(frames.t_ns[0] * 1e-9), axis=-1)
                e[~result["found"]] = np.nan
                errors.append(e)
            wall = time.monotonic() - t0
            after = d.statistics
        errors_px = np.array(errors[3:])
        sim_span = (times[-1] - times[0]) * 1e-9
        print(f"cameras: {len(endpoints['addresses'])} at {endpoints['addresses']} in {endpoints['netns']}")
        print(f"start (configure 4 cameras + streams): {start_s:.2f} s wall")
        print(f"frame sets: {sets} in {wall:.2f} s wall = {sets / wall:.2f} sets/s ({args.fps:g} requested); "
              f"{sim_span:.2f} s simulated, world at speed 1")
        print(f"dropped {np.subtract(after.dropped, before.dropped).tolist()} incomplete "
              f"{np.subtract(after.incomplete, before.incomplete).tolist()} refused_for_skew "
              f"{after.refused_for_skew - before.refused_for_skew} underruns {list(after.underruns)}")
        print(f"feeds: {cameras.truth()['feeds']}")
        for m, name in enumerate(("tip", "shaft")):
            e = errors_px[:, :, m]
            print(f"{name}: RMS {np.sqrt(np.nanmean(e**2)):.3f} px, 95 % {np.nanpercentile(e, 95):.3f} px, "
                  f"max {np.nanmax(e):.3f} px, found {np.isfinite(e).mean() * 100:.0f} % of {e.size}")
    finally:
        world.stop()
        cameras.stop()


if __name__ == "__main__":
    main()
