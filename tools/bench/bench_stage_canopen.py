#!/usr/bin/env python3
"""The emulated CANopen stage over its slcan pty: SDO round trip, move time against the ideal profile, world cost.

* SDO round trip: expedited uploads of the statusword (0x6041) through python-can's slcan interface and the
  ``canopen`` SDO client, on wall time (emulator at speed 1): median and 95th percentile.
* Move: the driver moves every axis 50 mm at 20 mm/s and 0.2 m/s^2 (ideal trapezoid 2.6 s of run time) and
  waits for target reached; prints run time, wall time, the overrun on the ideal profile (servo settling into
  the 2 um position window, statusword polling) and the final error against the truth.
* World cost: wall time per simulated hour of the idle stage (as it sits through a soak), free-running, against
  the empty world.

Usage: PYTHONPATH=build/<dir>/py .venv/bin/python tools/bench/bench_stage_canopen.py [--reads 300] [--speed 5]
"""

from __future__ import annotations

import argparse
import logging
import statistics
import time

from tiptrack.devices.stage_canopen import CanopenStage, CanopenStageSettings
from tiptrack.emulators.emulated_stage import EmulatedStage
from tiptrack.emulators.sim_clock import SimulatedClock
from tiptrack.emulators.world import DEFAULT_STEP_NS, World


def _rig(speed: float | None) -> tuple[SimulatedClock, World, EmulatedStage, CanopenStage]:
    clock = SimulatedClock(speed=speed)
    world = World(clock)  # the station's default physics step
    stage = EmulatedStage(world)
    endpoint = stage.start()
    world.start()
    return clock, world, stage, CanopenStage(CanopenStageSettings(port=endpoint["port"]), clock)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reads", type=int, default=300)
    parser.add_argument("--speed", type=float, default=5.0, help="speed factor for the move")
    args = parser.parse_args()
    logging.getLogger("canopen").setLevel(logging.ERROR)

    clock, world, stage, driver = _rig(1.0)
    samples = []
    for _ in range(args.reads):
        start = time.perf_counter()
        driver.statusword("x")
        samples.append(time.perf_counter() - start)
    samples.sort()
    median_ms = statistics.median(samples) * 1e3
    print(f"SDO expedited upload round trip (wall, {args.reads} reads): median {median_ms:.2f} ms, "
          f"p95 {samples[int(0.95 * len(samples))] * 1e3:.2f} ms")
    driver.close()
    world.stop()
    stage.stop()

    clock, world, stage, driver = _rig(args.speed)
    for axis in driver.axes:
        driver.enable(axis)
    start_ns, wall = clock.now_ns(), time.perf_counter()
    for axis in driver.axes:
        driver.move_to(axis, 0.05)
    for axis in driver.axes:
        driver.wait_reached(axis, timeout_s=10.0)
    run_s, wall_s = (clock.now_ns() - start_ns) * 1e-9, time.perf_counter() - wall
    ideal = 0.05 / 0.02 + 0.02 / 0.2
    truth = stage.truth_m()
    worst = max(abs(truth[a] - 0.05) for a in driver.axes)
    readback = max(abs(driver.position_m(a) - 0.05) for a in driver.axes)
    print(f"3-axis move 50 mm (speed {args.speed:g}): run {run_s:.3f} s (ideal profile {ideal:.3f} s, overrun "
          f"{run_s - ideal:+.3f} s), wall {wall_s:.3f} s; final error truth {worst * 1e6:.2f} um, "
          f"read-back {readback * 1e6:.2f} um; {driver.statistics.sdo_requests} SDO requests in all")
    driver.close()
    world.stop()
    stage.stop()

    costs = []
    for with_stage in (False, True):
        idle = World(SimulatedClock(speed=None))
        if with_stage:
            EmulatedStage(idle)
        wall = time.perf_counter()
        idle.run_for(3600.0)
        costs.append(time.perf_counter() - wall)
    print(f"idle world, {DEFAULT_STEP_NS / 1e6:g} ms steps: {costs[0]:.2f} s wall per simulated hour empty, "
          f"{costs[1]:.2f} s with the stage (the stage's share {costs[1] - costs[0]:.2f} s)")

if __name__ == "__main__":
    main()
