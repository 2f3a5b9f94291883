#!/usr/bin/env python3
"""How good the stage's encoders are as the accuracy reference, over many emulated stations: per seed the
registration phase, then accuracy-trial runs at each camera rate, each scored against the reference (as the
trial always is) and, here only, also against the emulator's truth.

Per run it prints: the reference's own tip error against the truth (RMS over the scored epochs), the time offset
it recovered against the truth's, the tip RMS against the reference and against the truth, the difference the
reference makes and the expanded uncertainty U the trial judged with, and whether U covers that difference. At
the end: how many runs were covered (an honest U covers about 19 in 20), the largest reference error and U.

The IMU calibration is each unit's true model and the tip offset its true lever arm, so that the trial's own
errors are the tracker's, not a calibration's.

    .venv/bin/python tools/bench/bench_reference.py --seeds 1-20 [--duration 20] [--rates 20,5] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import logging
from dataclasses import asdict, dataclass, replace

import numpy as np

from tiptrack.procedures.accuracy_trial import AccuracyTrialConfig, run_accuracy_trial
from tiptrack.procedures.imu_calibration_model import ImuCalibration
from tiptrack.procedures.registration import RegistrationConfig, run_registration
from tiptrack.station import open_station
from tiptrack_testing.reference_truth import ReferenceCheck
from bench_common import parse_seeds  # tools/bench (the script's own folder)


@dataclass
class Row:
    seed: int
    run: str
    reference_tip_rms_mm: float
    reference_attitude_rms_deg: float
    time_offset_ms: float
    time_offset_truth_ms: float
    time_offset_sigma_ms: float
    rms_against_reference_mm: float
    rms_against_truth_mm: float
    expanded_uncertainty_mm: float
    covered: bool
    rejected_poses: int
    tracker_term_mm: float
    missing_pdos: int
    late_setpoints: int
    passed: bool


def bench_seed(seed: int, duration_s: float, rates: tuple[float, ...], path: str) -> list[Row]:
    rows = []
    with open_station("emulated", seed=seed) as st:
        calibration = ImuCalibration.from_core(st.emulator.bench.imu.parameters)
        registration = run_registration(st, RegistrationConfig(imu_calibration=calibration), lambda f, m: None)
        config = AccuracyTrialConfig(paths=(path,), camera_rates_fps=rates, duration_s=duration_s,
                                     imu_calibration=calibration,
                                     tip_offset_b=tuple(np.asarray(st.emulator.tool.geometry.r_b)),
                                     registration=registration.fit.registration)
        for rate in rates:  # one run at a time: the truth is read while the stage still holds its history
            result = run_accuracy_trial(st, replace(config, camera_rates_fps=(rate,)), lambda f, m: None)
            run = result.runs[0]
            check = ReferenceCheck.of(st, run)
            latency = float(st.truth()["stage"].get("encoder_latency_s", 0.0))
            rows.append(Row(seed, run.label, check.reference_tip_rms_m * 1e3, check.reference_attitude_rms_deg,
                            run.time_offset_s * 1e3, latency * 1e3, run.time_offset_sigma_s * 1e3,
                            check.tip_rms_against_reference_m * 1e3, check.tip_rms_against_truth_m * 1e3,
                            check.expanded_uncertainty_m * 1e3, check.covered, len(registration.fit.rejected),
                            registration.fit.tracker_tip_sigma_m * 1e3, run.stage_missing, run.setpoints_late,
                            result.passed))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="1-20", help="stations, e.g. 1-20 or 1,3,5")
    parser.add_argument("--duration", type=float, default=20.0, help="seconds of motion per trial run")
    parser.add_argument("--rates", default="20,5", help="camera rates (frames per second), one run each")
    parser.add_argument("--path", default="planar", choices=("planar", "3d"))
    parser.add_argument("--json", help="write every row here")
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    rates = tuple(float(r) for r in args.rates.split(","))
    rows: list[Row] = []
    print("seed run            ref-err[mm] dt[ms] (truth, sigma)   RMS ref/truth [mm]  |diff|   U [mm]  covered")
    for seed in parse_seeds(args.seeds):
        for r in bench_seed(seed, args.duration, rates, args.path):
            rows.append(r)
            print(f"{r.seed:4d} {r.run:14s} {r.reference_tip_rms_mm:8.4f}  {r.time_offset_ms:7.4f} "
                  f"({r.time_offset_truth_ms:.3f}, {r.time_offset_sigma_ms:.4f})  {r.rms_against_reference_mm:.4f}/"
                  f"{r.rms_against_truth_mm:.4f}  {abs(r.rms_against_reference_mm - r.rms_against_truth_mm):.4f}"
                  f"  {r.expanded_uncertainty_mm:.4f}  {'yes' if r.covered else 'NO'}", flush=True)
    covered = sum(r.covered for r in rows)
    print(f"\ncovered: {covered} of {len(rows)} runs; reference error RMS max "
          f"{max(r.reference_tip_rms_mm for r in rows):.4f} mm; U median {np.median([r.expanded_uncertainty_mm for r in rows]):.4f}"
          f" mm, max {max(r.expanded_uncertainty_mm for r in rows):.4f} mm; time offset error max "
          f"{max(abs(r.time_offset_ms - r.time_offset_truth_ms) for r in rows):.4f} ms; "
          f"trial PASS {sum(r.passed for r in rows)} of {len(rows)}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump([asdict(r) for r in rows], f, indent=1)


if __name__ == "__main__":
    main()
