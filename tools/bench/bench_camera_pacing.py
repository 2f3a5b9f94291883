#!/usr/bin/env python3
"""Wall time of camera-bound work on the emulated station, with the cameras paced by the world ("world", the
default) and in wall time at the host's frame rate ("wall", the fake cameras' own pacing; the behaviour before
world pacing), docs/cameras.md "Pacing".

For each pacing, on the built-in emulated station at speed None (the production run's), seed 1:

* the phases (default ``self_check,tip_calibration``) through the runner, as ``tiptrack run --phases`` runs them:
  the run's wall time, each phase's own where its record has one (``tip.wall_time``, ``trial.wall_time``), the
  frame sets the run's cameras delivered and the gaps between them (from the run log's wire trace), and the tip
  estimates: the world waits for the host, so these differ between the pacings only through sets lost on the
  way (receive buffers full while the procedure waits for the IMU);
* a plain acquisition through the station's AravisCameraSet: --seconds of simulated time at --fps with the tool
  in the divot, every set read as it comes: wall time, sets, dropped and refused.

The pacing is set on the emulated camera set right after the station opens, before anything acquires (as the
station file's ``emulator.camera_pacing`` would set it).

Usage (root, for the cameras' network namespace):
    .venv/bin/python tools/bench/bench_camera_pacing.py [--phases self_check,tip_calibration] [--seconds 60]
        [--fps 20] [--pacings wall,world] [--skip-run] [--skip-acquisition] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import re
import tempfile
import time
from pathlib import Path
from typing import Any

from tiptrack.run.registry import default_registry
from tiptrack.run.runner import RunSettings, SilentUi, run_production
from tiptrack.station.factory import open_station

TIP_ESTIMATES = ("tip.imu.offset_x", "tip.imu.offset_y", "tip.imu.offset_z", "tip.vision.pivot_x",
                 "tip.vision.pivot_y", "tip.vision.pivot_z", "tip.vision.sphere_radius")


def paced_opener(pacing: str) -> Any:
    def opener(config: Any, **kwargs: Any) -> Any:
        station = open_station(config, **kwargs)
        if station.emulator is not None and station.emulator.cameras is not None:
            station.emulator.cameras.pacing = pacing
        return station

    return opener


def run_phases(pacing: str, phases: tuple[str, ...], keep: Path | None) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix=f"bench-pacing-{pacing}-") as scratch:
        out = keep / pacing if keep is not None else Path(scratch)
        settings = RunSettings(tool_serial="TT-000001", out=out, seed=1, phases=phases)
        start = time.monotonic()
        outcome = run_production(settings, default_registry(), paced_opener(pacing), SilentUi())
        wall = time.monotonic() - start
        run = out / "TT-000001"
        record = json.loads((run / "record.json").read_text())
        sets, gaps = frame_set_gaps(run / "run.log")
    values = {m["name"]: m["value"] for m in record["measurements"]}
    return {"wall_s": wall, "outcome": outcome.outcome, "reason": outcome.reason, "sets": sets, "gaps": gaps,
            "phase_wall_s": {name.split(".")[0]: value for name, value in values.items()
                             if name.endswith(".wall_time")},
            "estimates": {name: values.get(name) for name in TIP_ESTIMATES}}


def frame_set_gaps(log: Path) -> tuple[int, int]:
    """Frame sets the run's cameras delivered and the gaps between them (frame ids not consecutive: frames lost on
    the way, e.g. receive buffers full while the host waited for another device), from the run log's wire trace."""
    ids = [int(m.group(1)) for m in re.finditer(r"frame set ids (\d+) ", log.read_text()
                                                  if log.exists() else "")]
    return len(ids), sum(1 for a, b in zip(ids, ids[1:]) if (b - a) % 65535 != 1)


def plain_acquisition(pacing: str, seconds: float, fps: float) -> dict[str, Any]:
    with open_station("emulated", seed=1) as station:
        assert station.emulator is not None and station.cameras is not None, "the emulated station serves no cameras"
        station.emulator.backdoor.operator("move_tool", {"place": "pivot"})
        station.emulator.cameras.pacing = pacing
        cameras = station.cameras
        cameras.start(fps=fps)
        first = int(cameras.read_frame_set(timeout_s=2.0).t_ns[0])
        end_ns = first + int(round(seconds * 1e9))
        sets, last = 0, first
        start = time.monotonic()
        while last < end_ns:
            last = int(cameras.read_frame_set(timeout_s=2.0).t_ns[0])
            sets += 1
        wall = time.monotonic() - start
        stats = cameras.statistics
        cameras.safe()
    return {"wall_s": wall, "simulated_s": (last - first) * 1e-9, "sets": sets, "dropped": sum(stats.dropped),
            "refused": stats.refused_for_skew}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--phases", default="self_check,tip_calibration")
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated seconds of the plain acquisition")
    parser.add_argument("--fps", type=float, default=20.0)
    parser.add_argument("--pacings", default="wall,world")
    parser.add_argument("--skip-run", action="store_true")
    parser.add_argument("--skip-acquisition", action="store_true")
    parser.add_argument("--out", type=Path, default=None, help="keep each run's folder in OUT/PACING")
    args = parser.parse_args()
    phases = tuple(p.strip() for p in args.phases.split(",") if p.strip())
    results: dict[str, dict[str, Any]] = {}
    for pacing in [p.strip() for p in args.pacings.split(",") if p.strip()]:
        result: dict[str, Any] = {}
        if not args.skip_run:
            result["run"] = run_phases(pacing, phases, args.out)
            r = result["run"]
            phase = "".join(f", {name} {seconds:.1f} s" for name, seconds in r["phase_wall_s"].items())
            reason = f" ({r['reason']})" if r["reason"] else ""
            print(f"{pacing:5s} run {','.join(phases)}: {r['outcome']}{reason} in {r['wall_s']:.1f} s of wall time"
                  f"{phase}; {r['sets']} frame sets, {r['gaps']} gaps", flush=True)
        if not args.skip_acquisition:
            result["acquisition"] = plain_acquisition(pacing, args.seconds, args.fps)
            a = result["acquisition"]
            print(f"{pacing:5s} acquisition: {a['sets']} sets at {args.fps:g} fps, {a['simulated_s']:.1f} s simulated "
                  f"in {a['wall_s']:.1f} s of wall time ({a['simulated_s'] / a['wall_s']:.1f}x), "
                  f"{a['dropped']} dropped, {a['refused']} refused", flush=True)
        results[pacing] = result
    runs = [r["run"]["estimates"] for r in results.values() if "run" in r]
    if len(runs) == 2:
        differ = {k: (runs[0][k], runs[1][k]) for k in TIP_ESTIMATES if runs[0][k] != runs[1][k]}
        print("tip estimates identical under both pacings" if not differ else f"tip estimates differ: {differ}")


if __name__ == "__main__":
    main()
