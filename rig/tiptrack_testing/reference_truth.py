"""How good the accuracy reference is, against the emulated world's truth (tests and benchmarks only; the trial
itself is scored against the reference and never reads the truth).

    run = result.runs[0]                          # a TrialRun of the accuracy trial, on an open emulated station
    check = ReferenceCheck.of(station, run)
    static = StaticCheck.of(station, static_result)  # a StaticAccuracyResult

Read the truth soon after the run: the stage keeps a limited history of its motion.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tiptrack.frames import attitude_error_deg, matrix_to_quaternion


@dataclass(frozen=True)
class ReferenceCheck:
    reference_tip_rms_m: float  # the reference's own error against the truth, RMS over the scored epochs
    reference_attitude_rms_deg: float
    tip_rms_against_truth_m: float  # the fused solution's error against the truth
    tip_rms_against_reference_m: float  # ... and against the reference (the trial's figure)
    expanded_uncertainty_m: float  # the trial's U for its tip RMS

    @property
    def covered(self) -> bool:
        """The reference's uncertainty covers the difference the reference makes to the figure."""
        return abs(self.tip_rms_against_reference_m - self.tip_rms_against_truth_m) <= self.expanded_uncertainty_m

    @classmethod
    def of(cls, station: Any, run: Any) -> ReferenceCheck:
        a = run.arrays
        scored = np.asarray(a["scored"], dtype=bool)
        t_abs = np.asarray(a["t_s"], dtype=float) + run.t_start_s
        truth = station.emulator.backdoor.tool_truth(t_abs)
        reference, fused = np.asarray(a["reference_n"]), np.asarray(a["tip_n"])
        tip_truth = np.asarray(truth["tip_n"])
        own = np.linalg.norm(reference - tip_truth, axis=1)[scored]
        against_truth = np.linalg.norm(fused - tip_truth, axis=1)[scored]
        against_reference = np.asarray(a["tip_error_m"])[scored]
        attitude = attitude_error_deg(matrix_to_quaternion(np.asarray(a["reference_c_nb"])), np.asarray(truth["c_nb"]))
        return cls(float(np.sqrt(np.mean(own**2))), float(np.sqrt(np.mean(attitude[scored] ** 2))),
                   float(np.sqrt(np.mean(against_truth**2))), float(np.sqrt(np.mean(against_reference**2))),
                   run.tip_uncertainty_m)


@dataclass(frozen=True)
class StaticCheck:
    """The static-accuracy phase's RMS against the reference (its figure) and against the truth."""

    rms_against_reference_m: float
    rms_against_truth_m: float
    reference_rms_m: float  # the reference's own error against the truth over the visits
    expanded_uncertainty_m: float

    @property
    def covered(self) -> bool:
        return abs(self.rms_against_reference_m - self.rms_against_truth_m) <= self.expanded_uncertainty_m

    @classmethod
    def of(cls, station: Any, result: Any) -> StaticCheck:
        truth = np.asarray(station.emulator.backdoor.tool_truth(np.asarray(result.t_s, dtype=float))["tip_n"])
        tracker = np.asarray(result.reference_n) + np.asarray(result.errors_n)
        against_truth = np.linalg.norm(tracker - truth, axis=1)
        own = np.linalg.norm(np.asarray(result.reference_n) - truth, axis=1)
        return cls(float(np.sqrt(np.mean(result.lengths**2))), float(np.sqrt(np.mean(against_truth**2))),
                   float(np.sqrt(np.mean(own**2))), float(result.budget.expanded_tip_m))
