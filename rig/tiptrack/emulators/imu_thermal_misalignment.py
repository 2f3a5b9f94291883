"""The emulated IMU's temperature-dependent misalignment: the angles between each triad's sensing axes change
with the sensor temperature (package stress), which the core's error model does not carry (its misalignment is
fixed). An emulator-side term, applied to the model's output:

    raw += N_T(T) * true,   N_T(T)_ij = k_ij (T - T_ref)   (i != j; the diagonal is 0)

with ``true`` the sample's exact increment and T its sensor temperature (the one the model reports, after both
thermal lags). ``k`` is symmetric (``k_ij = k_ji``): a change of the angle between axes i and j by
``2 k_ij (T - T_ref)``, with no rigid rotation of the triad. Each k_ij is drawn once per unit, N(0, sigma), from
a stream of the unit's seed of its own (the model's noise streams are untouched). The default sigma,
3e-6 rad/degC (0.00017 deg/degC), changes an off-diagonal term by about 0.007 deg 1 sigma between 25 and
60 degC, about the ambient calibration's own limit (0.01 deg): small, but the size a thermal calibration of
misalignment is there for. The sum is clamped to the range and rounded to the LSB again, as the model does.

Off by ``ThermalMisalignmentConfig(enabled=False)`` or the model's ``thermal`` switch; with it off the
increments are the model's, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tiptrack.emulators.imu_output_grid import OutputGrid

PAIRS = ((0, 1), (0, 2), (1, 2))


@dataclass(frozen=True)
class ThermalMisalignmentConfig:
    enabled: bool = True
    sigma_rad_per_c: float = 3.0e-6

    def __post_init__(self) -> None:
        if not (self.sigma_rad_per_c >= 0.0 and math.isfinite(self.sigma_rad_per_c)):
            raise ValueError(f"thermal misalignment: sigma_rad_per_c must be a finite value >= 0, got "
                             f"{self.sigma_rad_per_c!r}")


class ThermalMisalignment:
    """The drawn coefficients of one unit and their application to a batch."""

    def __init__(self, config: ThermalMisalignmentConfig, seed: int, spec: Any, errors: Any) -> None:
        self.config = config
        self.reference_c = float(spec.reference_temperature_c)
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x7E4D]))
        self.coefficients: dict[str, np.ndarray] = {}
        self._grid: dict[str, OutputGrid] = {}
        for name in ("gyro", "accel"):
            k = np.zeros((3, 3))
            for (i, j), value in zip(PAIRS, rng.standard_normal(len(PAIRS)) * config.sigma_rad_per_c):
                k[i, j] = k[j, i] = value
            self.coefficients[name] = k
            self._grid[name] = OutputGrid.of(getattr(spec, name), errors)

    def matrix_at(self, triad: str, temperature_c: float | np.ndarray) -> np.ndarray:
        """N_T at each temperature: (..., 3, 3), rad."""
        d = np.asarray(temperature_c, dtype=float) - self.reference_c
        return d[..., None, None] * self.coefficients[triad]

    def apply(self, dtheta: np.ndarray, dvel: np.ndarray, true_dtheta: np.ndarray, true_dvel: np.ndarray,
              temperature_c: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        d = np.asarray(temperature_c, dtype=float) - self.reference_c
        out = []
        for name, measured, true in (("gyro", dtheta, true_dtheta), ("accel", dvel, true_dvel)):
            extra = d[:, None] * (true @ self.coefficients[name].T)
            out.append(self._grid[name].snap((np.asarray(measured, dtype=float) + extra) / h) * h)
        return out[0], out[1]
