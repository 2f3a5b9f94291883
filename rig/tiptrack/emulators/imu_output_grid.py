"""The emulated IMU's output grid: a term added on the emulator's side, after the core's model has clamped the
output to the range and rounded it to the LSB, is clamped and rounded again the same way, so that the sum is a
value the unit can report (the core model's saturation and quantization switches decide whether there is a range
and an LSB)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class OutputGrid:
    limit: float  # the range (rate units); inf without saturation
    lsb: float  # the quantum; 0 without quantization

    @staticmethod
    def of(triad: Any, errors: Any) -> "OutputGrid":
        """A spec triad's grid (its ``range`` and ``resolution_bits``) under the model's error switches."""
        bits = int(triad.resolution_bits)
        return OutputGrid(float(triad.range) if errors.saturation else math.inf,
                          2.0 * float(triad.range) / 2.0**bits if errors.quantization and bits > 0 else 0.0)

    def snap(self, rate: np.ndarray) -> np.ndarray:
        """Rates clamped to the range and rounded to the LSB."""
        y = np.clip(rate, -self.limit, self.limit)
        return np.round(y / self.lsb) * self.lsb if self.lsb > 0 else y
