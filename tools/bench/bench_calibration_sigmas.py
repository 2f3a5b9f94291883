"""Are the IMU calibration's reported sigmas honest? The production IMU calibration on the emulated station for
several units (seeds), each term's error against the emulator's truth over the sigma the calibration reports:
z = (estimate - truth) / sigma. Honest sigmas give z ~ N(0, 1): an RMS near 1 and about 4.6 % of the terms
beyond 2.

    .venv/bin/python tools/bench/bench_calibration_sigmas.py [--seeds 1-6] [--json out.json]

Truth (tiptrack_testing.imu_calibration_truth): the unit's matrix terms at the test's mean temperature, and the
bias as the emulator's bias averaged over the test's span. Each seed takes two to three minutes on 2 cores.
Prints the RMS of z per term class (scale factor, misalignment, bias per triad) with the 95 % band of an honest
RMS for that many terms, and the count beyond 2 against its expectation.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from tiptrack.procedures.imu_calibration import ImuCalibrationConfig, run_imu_calibration
from tiptrack.station import load_station, open_station
from tiptrack_testing.imu_calibration_truth import TruthRecorder, compare
from bench_common import parse_seeds  # tools/bench (the script's own folder)

logger = logging.getLogger("bench_calibration_sigmas")
G = 9.80665


def z_scores(seed: int) -> dict[str, float]:
    """Every scale factor, misalignment and bias of one unit's calibration: error over reported sigma."""
    with open_station(load_station("emulated"), seed=seed) as station:
        physics = station.emulator.bench.imu  # type: ignore[attr-defined]
        truth = TruthRecorder(physics)
        result = run_imu_calibration(station, ImuCalibrationConfig())
        average = truth.stop(result.span_ns)
    errors = compare(result.calibration, physics, average)
    z: dict[str, float] = {}
    for triad, bias_errors, bias_unit in (("accel", errors.accel_bias_mg, 1e-3 * G),
                                          ("gyro", errors.gyro_bias_dps, math.pi / 180.0)):
        fit = getattr(result.fit, triad)
        sigma = dict(zip(fit.names, fit.sigma()))
        scale = getattr(errors, f"{triad}_scale_ppm")
        misalignment = getattr(errors, f"{triad}_misalignment_deg")
        for i, a in enumerate("xyz"):
            z[f"{triad}.scale_factor.{a}"] = float(scale[i] / (sigma[f"M{a}{a}"] * 1e6))
            z[f"{triad}.bias.{a}"] = float(bias_errors[i] / (sigma[f"b{a}"] / bias_unit))
            for j, b in enumerate("xyz"):
                if i != j:
                    z[f"{triad}.misalignment.{a}{b}"] = float(misalignment[i, j] / math.degrees(sigma[f"M{a}{b}"]))
    return z


def summary(per_seed: dict[int, dict[str, float]]) -> list[dict[str, Any]]:
    classes: dict[str, list[float]] = {}
    for z in per_seed.values():
        for name, value in z.items():
            triad, kind = name.split(".")[:2]
            classes.setdefault(f"{triad}.{kind}", []).append(value)
            classes.setdefault("all", []).append(value)
    rows = []
    for name, values in sorted(classes.items(), key=lambda kv: (kv[0] == "all", kv[0])):
        v = np.asarray(values)
        n = v.size
        rows.append({"terms": name, "n": n, "rms": float(np.sqrt(np.mean(v**2))), "mean": float(v.mean()),
                     "max_abs": float(np.abs(v).max()), "beyond_2": int(np.sum(np.abs(v) > 2.0)),
                     "expected_beyond_2": 0.0455 * n,
                     "rms_band_95": (math.sqrt(max(0.0, 1 - 1.96 * math.sqrt(2 / n))),
                                     math.sqrt(1 + 1.96 * math.sqrt(2 / n)))})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1-6", help="units to calibrate: a list or ranges, e.g. 1-6 or 1,4,9")
    parser.add_argument("--json", type=Path, help="also write every seed's z-scores and the summary here")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(message)s")  # the station's own chatter: warnings only
    logger.setLevel(logging.INFO)
    per_seed: dict[int, dict[str, float]] = {}
    for seed in parse_seeds(args.seeds):
        per_seed[seed] = z_scores(seed)
        worst = max(per_seed[seed].items(), key=lambda kv: abs(kv[1]))
        logger.info("seed %d: %d terms, worst %s at %+.2f", seed, len(per_seed[seed]), worst[0], worst[1])
    rows = summary(per_seed)
    logger.info("%-20s %4s %6s %7s %7s %9s %14s", "terms", "n", "rms", "mean", "max|z|", "beyond 2",
                "honest rms 95%")
    for r in rows:
        low, high = r["rms_band_95"]
        logger.info("%-20s %4d %6.2f %+7.2f %7.2f %4d (%4.1f) %7.2f-%.2f", r["terms"], r["n"], r["rms"], r["mean"],
                    r["max_abs"], r["beyond_2"], r["expected_beyond_2"], low, high)
    if args.json:
        args.json.write_text(json.dumps({"seeds": per_seed, "summary": rows}, indent=1))


if __name__ == "__main__":
    main()
