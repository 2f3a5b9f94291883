"""Soak benchmark: a 2-hour simulated soak with the chamber at 60 degC and the IMU
streaming at 100 Hz through the MIP driver, on the emulated serial bench. It reports the wall time and
checks that no sample was lost or out of order.

    .venv/bin/python tools/bench/bench_soak.py [--hours 2] [--speed 200] [--step-ms 100] [--json out.json]

The speed factor must leave the host (driver decoding in Python) able to keep up with the stream: beyond
that, output the host does not read overruns the emulated UART buffer and is lost, as on a real line.
Exit status 0 when the soak is clean.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from tiptrack.devices.imu_mip import MipImu, MipImuConfig
from tiptrack.devices.watlow_f4 import WatlowF4Chamber, WatlowF4Config
from tiptrack.emulators.imu_physics import ImuPhysicsConfig
from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig


def run(hours: float, speed: float, step_ms: float, chunk: int) -> dict[str, object]:
    config = SerialBenchConfig(speed=speed, step_ns=int(step_ms * 1e6), serve_gx1=False,
                               imu=ImuPhysicsConfig(seed=1))
    wall_start = time.monotonic()
    with SerialBench(config) as bench:
        endpoints = bench.endpoints()
        chamber = WatlowF4Chamber(WatlowF4Config(endpoints["chamber"]), bench.clock)
        imu = MipImu(MipImuConfig(endpoints["imu"]), bench.clock)
        chamber.open()
        imu.open()
        chamber.set_setpoint_c(60.0)
        imu.start_stream(100.0)
        total = int(round(hours * 3600 * 100))
        received = 0
        first = last = None
        steps_ok = True
        while received < total:
            n = min(chunk, total - received)
            t_ns = imu.read(n).t_ns
            if last is not None and t_ns[0] - last != 10_000_000:
                steps_ok = False
            steps_ok = steps_ok and bool(np.all(np.diff(t_ns) == 10_000_000))
            first = int(t_ns[0]) if first is None else first
            last = int(t_ns[-1])
            received += n
        truth = bench.backdoor.truth()
        imu.safe()
        chamber.safe()
        statistics = imu.statistics
        wall = time.monotonic() - wall_start
    return {
        "simulated_hours": hours,
        "speed_factor": speed,
        "world_step_ms": step_ms,
        "samples": received,
        "span_s": (last - first) * 1e-9 + 0.01 if first is not None and last is not None else 0.0,
        "wall_s": wall,
        "missing_samples": statistics.missing_samples,
        "out_of_order": statistics.out_of_order,
        "rejected_frames": statistics.rejected_frames,
        "uniform_10ms_steps": steps_ok,
        "uart_overrun_bytes": truth["endpoints"]["imu"]["overrun_bytes"],
        "chamber_air_c": truth["chamber"]["air_c"],
        "imu_sensor_c": truth["imu"]["sensor_temperature_c"],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=2.0)
    parser.add_argument("--speed", type=float, default=200.0)
    parser.add_argument("--step-ms", type=float, default=100.0)
    parser.add_argument("--chunk", type=int, default=5000)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    result = run(args.hours, args.speed, args.step_ms, args.chunk)
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    clean = (result["missing_samples"], result["out_of_order"], result["rejected_frames"],
             result["uart_overrun_bytes"]) == (0, 0, 0, 0) and result["uniform_10ms_steps"]
    return 0 if clean else 1


if __name__ == "__main__":
    sys.exit(main())
