#!/usr/bin/env python3
"""How honest the IMU tip estimate's sigma is: the tip calibration's IMU part on emulated units, against each
unit's true lever arm (the emulator's truth, read here and nowhere in the procedure).

For each seed the emulated station is opened, the stage parks the divot, the emulated operator seats the tool
and pivots it, the IMU streams 62 s through its driver and the estimate is made with the unit's true IMU model
(so that only the tip estimate's own errors remain). Printed per unit: error, sigma and z = error / sigma per
axis; at the end the RMS of z per axis (1 for an honest sigma). The cameras do not acquire here, so a unit takes
a few seconds.

    .venv/bin/python tools/bench/bench_tip_imu.py --seeds 1-8 [--jackknife-blocks 6]
"""

from __future__ import annotations

import argparse

import numpy as np

from tiptrack.procedures.imu_calibration_model import ImuCalibration
from tiptrack.procedures.tip_calibration import _calibrated, _record_imu, park_stage
from tiptrack.procedures.tip_estimation import estimate_tip_from_imu, sensor_delays_s
from tiptrack.station import open_station
from bench_common import parse_seeds  # tools/bench (the script's own folder)

RATE_HZ = 100.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1-8", help="units, e.g. 1-8 or 1,3,5")
    parser.add_argument("--jackknife-blocks", type=int, default=6, help="0: the least-squares sigma alone")
    args = parser.parse_args()
    zs = []
    for seed in parse_seeds(args.seeds):
        with open_station("emulated", seed=seed) as st:
            calibration = ImuCalibration.from_core(st.emulator.bench.imu.parameters)  # the unit's true model
            park_stage(st.stage, (0.15, 0.15, 0.15))
            st.fixture.move_tool("pivot")
            st.fixture.seat_tool("pivot")
            start = st.clock.now_s()
            t_ns, dtheta, dvel = _record_imu(st.imu, start, 62.0, RATE_HZ, lambda f, m: None,
                                             lambda *a, **k: None, "tip/imu")
            dt = 1.0 / RATE_HZ
            static_left = 2.0 - (t_ns[0] * 1e-9 - dt - start)
            dth, dv = _calibrated(calibration, dtheta, dvel, dt)
            estimate = estimate_tip_from_imu(dth, dv, dt, static_left, delays_s=sensor_delays_s("3dm-gx1", RATE_HZ),
                                             jackknife_blocks=args.jackknife_blocks)
            error = estimate.tip_offset_b - st.emulator.tool.geometry.r_b
        z = error / estimate.sigma_m
        zs.append(z)
        print(f"seed {seed}: error {np.round(error * 1e3, 3)} mm, sigma {np.round(estimate.sigma_m * 1e3, 3)} mm, "
              f"z {np.round(z, 2)}", flush=True)
    rms = np.sqrt(np.mean(np.asarray(zs) ** 2, axis=0))
    print(f"RMS of z per axis (x, y, z): {np.round(rms, 2)} over {len(zs)} units")


if __name__ == "__main__":
    main()
