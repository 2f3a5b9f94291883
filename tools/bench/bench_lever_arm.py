"""What the spins' lever arm does to the production IMU calibration of a unit on the table's axis, and what its
correction costs: the calibration on the emulated station (one unit per seed, on the axis), then the same
recorded windows fitted four ways, each against the emulator's truth:

- as recorded, the fit without a lever arm (the production default on the axis);
- as recorded, with the lever arm's correction fitted per mounting from a zero nominal
  (``Window.lever_arm_free``, imu_calibration_estimation.lever_arm_columns);
- with a proof-mass offset ``--offset-mm`` (IMU axes) put into the spins' accelerometer means, as a unit whose
  accelerometers sit that far from the table's axis reads them ([w x]^2 d on each spin window's mean), fitted
  without the correction and with it.

    .venv/bin/python tools/bench/bench_lever_arm.py [--seeds 1,2] [--offset-mm 5,-8,3] [--json out.json]

Prints per seed and fit the worst scale factor (ppm), misalignment (deg) and bias (mg, deg/s) against truth, the
hold-out accelerometer RMS (mg; its spins carry the offset, which the calibration file does not) and the
estimated lever arm per mounting (mm). Each seed takes two to three minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import copy
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from tiptrack.procedures.imu_calibration import ImuCalibrationConfig, calibrate_windows, run_imu_calibration
from tiptrack.procedures.imu_calibration_estimation import Window, centripetal_operator
from tiptrack.station import load_station, open_station
from tiptrack_testing.imu_calibration_truth import TruthRecorder, compare
from bench_common import parse_seeds  # tools/bench (the script's own folder)

logger = logging.getLogger("bench_lever_arm")


def _windows(windows: list[Window], offset_m: np.ndarray | None, free: bool) -> list[Window]:
    out = [copy.deepcopy(w) for w in windows]
    for w in out:
        if w.kind == "rate":
            if offset_m is not None:
                w.accel = w.accel + centripetal_operator(w.rate) @ offset_m
            w.lever_arm_free = free
    return out


def one_seed(seed: int, offset_m: np.ndarray) -> dict[str, Any]:
    config = ImuCalibrationConfig()
    with open_station(load_station("emulated"), seed=seed) as station:
        physics = station.emulator.bench.imu  # type: ignore[attr-defined]
        truth = TruthRecorder(physics)
        result = run_imu_calibration(station, config)
        average = truth.stop(result.span_ns)
    rows: dict[str, Any] = {}
    for offset in (None, offset_m):
        for free in (False, True):
            fit, validation = calibrate_windows(_windows(result.windows, offset, free),
                                                _windows(result.holdout, offset, free), config)
            worst = compare(fit.calibration, physics, average).worst()
            lever = {n: 1e3 * float(v) for n, v in zip(fit.accel.names, fit.accel.theta_batch) if n.startswith("r")}
            name = f"{'offset' if offset is not None else 'on the axis'}, {'corrected' if free else 'no lever arm'}"
            rows[name] = dict(worst, holdout_accel_rms_mg=float(validation.accel_rms_mg), lever_arm_mm=lever)
            logger.info("seed %d, %-26s accel %5.1f ppm %.4f deg %.3f mg | gyro %5.1f ppm %.4f deg %.4f deg/s | "
                        "hold-out %.3f mg | lever arm mm %s", seed, name + ":", worst["accel_scale_ppm"],
                        worst["accel_misalignment_deg"], worst["accel_bias_mg"], worst["gyro_scale_ppm"],
                        worst["gyro_misalignment_deg"], worst["gyro_bias_dps"], validation.accel_rms_mg,
                        " ".join(f"{k}={v:+.2f}" for k, v in lever.items()) or "-")
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1,2", help="units to calibrate: a list or ranges, e.g. 1-6 or 1,4,9")
    parser.add_argument("--offset-mm", default="5,-8,3", help="the proof masses' offset from the axis, IMU axes, mm")
    parser.add_argument("--json", type=Path, help="also write every seed's figures here")
    args = parser.parse_args()
    try:
        offset = np.array([float(v) for v in args.offset_mm.split(",")]) * 1e-3
        if offset.shape != (3,):
            raise ValueError
    except ValueError:
        parser.error(f"--offset-mm: three comma-separated millimetres, got {args.offset_mm!r}")
    logging.basicConfig(level=logging.WARNING, format="%(message)s")  # the station's own chatter: warnings only
    logger.setLevel(logging.INFO)
    out = {seed: one_seed(seed, offset) for seed in parse_seeds(args.seeds)}
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
