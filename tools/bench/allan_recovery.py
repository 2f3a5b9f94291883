#!/usr/bin/env python3
"""Allan read-outs on 3 h of static 100 Hz output of the 3dm-gx1 model, against the configured values.

Truth: no rotation (earth rate off), specific force [0, 0, -g] (level, NED); the full error model on
(noise, drift, deterministic, thermal at constant 25 °C, quantization, saturation, bandwidth). Prints recovered
vs configured with % error per axis and the acceptance limits (ARW/VRW 10 %, bias instability 25 %).

Usage: PYTHONPATH=build/<dir>/py .venv/bin/python tools/bench/allan_recovery.py [--hours 3] [--seed 1]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from tiptrack import _core
from tiptrack.imu_specs import load_spec

G = 9.80665
DEG = math.pi / 180.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=3.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--spec", default="3dm-gx1")
    args = parser.parse_args()

    spec = load_spec(args.spec)
    rate = spec.sample_rate_hz
    n = int(round(args.hours * 3600.0 * rate))
    dt = np.full(n, 1.0 / rate)
    dtheta = np.zeros((n, 3))
    dvel = np.zeros((n, 3))
    dvel[:, 2] = -G / rate
    model = _core.ImuErrorModel(spec, _core.ImuParameters.draw(spec, args.seed), _core.ErrorSwitches(), args.seed)
    start = time.perf_counter()
    out = model.measure(dtheta, dvel, dt, np.full(n, 25.0))
    synth = time.perf_counter() - start
    start = time.perf_counter()
    gyro = _core.overlapping_allan_deviation(out["dtheta"] * rate, rate)
    accel = _core.overlapping_allan_deviation(out["dvel"] * rate, rate)
    allan = time.perf_counter() - start
    print(f"{args.spec}: {args.hours:g} h static at {rate:g} Hz, seed {args.seed}: {n} samples "
          f"(model {synth:.2f} s, Allan {allan:.2f} s)")

    rows = [
        ("gyro ARW [deg/sqrt(h)]", gyro, "white_noise_density", spec.gyro.white_noise_density, 60.0 / DEG, 10.0),
        ("gyro bias instability [deg/s]", gyro, "bias_instability", spec.gyro.bias_instability, 1.0 / DEG, 25.0),
        ("accel VRW [mg/sqrt(Hz)]", accel, "white_noise_density", spec.accel.white_noise_density, 1e3 / G, 10.0),
        ("accel bias instability [mg]", accel, "bias_instability", spec.accel.bias_instability, 1e3 / G, 25.0),
        ("gyro RRW [deg/s/sqrt(s)]", gyro, "rate_random_walk", spec.gyro.rate_random_walk, 1.0 / DEG, None),
        ("accel RRW [mg/sqrt(s)]", accel, "rate_random_walk", spec.accel.rate_random_walk, 1e3 / G, None),
    ]
    worst_ok = True
    print(f"{'quantity':32s} {'configured':>11s}  {'x':>11s} {'y':>11s} {'z':>11s}  {'max |err|':>9s} limit")
    for label, result, key, configured, to_eng, limit in rows:
        values = [r[key] for r in result["readouts"]]
        if any(v is None for v in values):
            cells = " ".join(f"{'n/r' if v is None else f'{v * to_eng:.4g}':>11s}" for v in values)
            print(f"{label:32s} {configured * to_eng:11.4g}  {cells}  (not resolved on some axes)")
            continue
        errors = [100.0 * (v / configured - 1.0) for v in values]
        cells = " ".join(f"{v * to_eng:7.4g}{e:+4.0f}%" for v, e in zip(values, errors))
        worst = max(abs(e) for e in errors)
        verdict = "" if limit is None else (f"{limit:g}% " + ("ok" if worst <= limit else "FAIL"))
        worst_ok &= limit is None or worst <= limit
        print(f"{label:32s} {configured * to_eng:11.4g}  {cells}  {worst:8.1f}% {verdict}")
    taus = [f"{r['bias_instability_tau']:.0f}" for r in gyro["readouts"] + accel["readouts"]]
    print(f"tau at the ADEV minimum (gyro x,y,z, accel x,y,z) [s]: {', '.join(taus)}")
    print("acceptance:", "PASS" if worst_ok else "FAIL")


if __name__ == "__main__":
    main()
