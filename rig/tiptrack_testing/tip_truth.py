"""How close a tip calibration came to the emulated tool's truth (tests and benchmarks only; the record's verdict
comes from what the station measures, tiptrack.procedures.tip_calibration).

    truth = TipTruth.of(station)               # the emulated tool as built, and the divot where it is now
    errors = truth.errors(result)              # TipErrors: IMU lever arm, vision pivot, tip-shaft distance
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class TipErrors:
    imu_m: float  # |r_IMU - r|
    vision_pivot_m: float | None  # the tip marker's pivot against the divot
    sphere_pivot_m: float | None  # the sphere fit's centre against the divot
    vision_rho_m: float | None  # the tip -> shaft-marker distance against the tool's


@dataclass(frozen=True)
class TipTruth:
    tip_offset_b: np.ndarray
    shaft_marker_distance_m: float
    divot_n: np.ndarray | None

    @classmethod
    def of(cls, station: Any) -> TipTruth:
        """From an open emulated station (``open_station``) after its tip calibration (the tool still at the
        pivot, so the divot is where it pivoted)."""
        truth = station.emulator.backdoor.tool_truth(np.array([station.clock.now_s()]))
        divot = truth["divot_n"]
        return cls(np.asarray(truth["tip_offset_b"], dtype=float), float(truth["shaft_marker_distance_m"]),
                   None if divot is None else np.asarray(divot, dtype=float))

    def errors(self, result: Any) -> TipErrors:
        imu = float(np.linalg.norm(result.imu.tip_offset_b - self.tip_offset_b))
        pivot = sphere = rho = None
        if self.divot_n is not None and result.tip_marker_pivot_n is not None:
            pivot = float(np.linalg.norm(result.tip_marker_pivot_n - self.divot_n))
        if self.divot_n is not None and result.vision is not None:
            sphere = float(np.linalg.norm(result.vision.pivot_n - self.divot_n))
        if result.vision_rho_m is not None:
            rho = abs(result.vision_rho_m - self.shaft_marker_distance_m)
        return TipErrors(imu, pivot, sphere, rho)
