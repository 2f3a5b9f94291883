"""MIP packet timing: when the emulated unit's 100 Hz data packets reach a raw client, per release of the serial
bench (docs/serial-devices.md, "MIP IMU: when the packets leave"; "step" is how every packet went out before the
per-sample release).

    .venv/bin/python tools/bench/bench_mip_packet_timing.py [--speed 1] [--seconds 3] [--json out.json]

A pyserial client streams delta theta, delta velocity, temperature statistics and the reference time (0xD5) and
reads the raw line. Per release it prints, after the stream's first half second, the arrival minus the reference
time on the simulated clock (from the endpoint's note of each write), the same on the client's wall clock when
paced (times the speed factor, relative to the first packet, so the spread is what counts), and how many data
packets each of the client's reads carried.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import serial

from tiptrack.devices import mip_codec as mip
from tiptrack.emulators.serial_bench import SerialBench, SerialBenchConfig

SETTLE_NS = 500_000_000  # the stream's first half second is left out


def measure(speed: float | None, seconds: float, release: str) -> dict[str, object]:
    config = SerialBenchConfig(speed=speed, serve_gx1=False, mip_release=release)
    with SerialBench(config) as bench:
        trace = bench.ports["imu"].trace_output()
        fields = [(mip.FIELD_DELTA_THETA, 1), (mip.FIELD_DELTA_VELOCITY, 1), (mip.FIELD_TEMPERATURE_STATISTICS, 1),
                  (mip.FIELD_REFERENCE_TIME, 1)]
        parser = mip.MipStreamParser()
        rows: list[tuple[int, float, int, int]] = []  # reference ns, client wall s, end offset, read index
        received = 0
        with serial.Serial(bench.endpoints()["imu"], 115200, timeout=0.05) as port:
            for packet in (mip.set_idle(), mip.message_format(fields), mip.stream_enable(True), mip.resume()):
                port.write(packet.encode())
            wall_end = time.monotonic() + 120.0
            reads = 0
            while time.monotonic() < wall_end and (not rows or rows[-1][0] - rows[0][0] < SETTLE_NS + seconds * 1e9):
                data = port.read(max(1, port.in_waiting))
                if not data:
                    continue
                wall = time.monotonic()
                received += len(data)
                reads += 1
                for packet in parser.feed(data):
                    if isinstance(packet, mip.MipPacket) and packet.descriptor_set == mip.IMU_DATA_SET:
                        rows.append((int(mip.decode_imu_data(packet).t_ns), wall, received, reads))
            port.write(mip.stream_enable(False).encode())
        writes = list(trace)
    ends = np.cumsum([count for _, _, count in writes])
    rows = [r for r in rows if r[0] - rows[0][0] >= SETTLE_NS]  # past the start (the pacing may catch up there)
    reference = np.array([r[0] for r in rows], dtype=np.int64)
    # a packet ends at or before the bytes received by then; the write that carried its last byte
    last_byte = np.array([r[2] for r in rows]) - 1
    sim = np.array([writes[int(np.searchsorted(ends, offset, side="right"))][0] for offset in last_byte])
    sim_lag_ms = (sim - reference) * 1e-6
    # in simulated ms: the wall time since the first packet times the speed factor, minus the reference's
    wall_s = np.array([r[1] for r in rows]) - rows[0][1]
    wall_lag_ms = wall_s * 1e3 * (speed or 1.0) - (reference - reference[0]) * 1e-6
    _, per_read = np.unique([r[3] for r in rows], return_counts=True)
    return {
        "release": release, "speed": speed, "packets": len(rows),
        "sim_arrival_minus_reference_ms": [float(sim_lag_ms.min()), float(sim_lag_ms.max())],
        "wall_arrival_minus_reference_spread_ms": float(np.ptp(wall_lag_ms)),
        "wall_arrival_minus_reference_p5_p95_ms": [float(np.percentile(wall_lag_ms, 5)),
                                                   float(np.percentile(wall_lag_ms, 95))],
        "packets_per_read": {"mean": float(per_read.mean()), "max": int(per_read.max())},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed", type=float, default=1.0, help="speed factor; 0: unpaced")
    parser.add_argument("--seconds", type=float, default=3.0, help="simulated seconds of stream per release")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    speed = None if args.speed == 0 else args.speed
    results = [measure(speed, args.seconds, release) for release in ("step", "sample")]
    for r in results:
        sim, (p5, p95) = r["sim_arrival_minus_reference_ms"], r["wall_arrival_minus_reference_p5_p95_ms"]
        wall = (f"; on the wall clock a spread of {r['wall_arrival_minus_reference_spread_ms']:.1f} ms (p5 {p5:.1f}, "
                f"p95 {p95:.1f})") if speed is not None else ""
        print(f"{r['release']:>6}: {r['packets']} packets; arrival - reference on the simulated clock "
              f"{sim[0]:.1f} to {sim[1]:.1f} ms{wall}; packets per read {r['packets_per_read']['mean']:.2f} "
              f"(at most {r['packets_per_read']['max']})")
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
