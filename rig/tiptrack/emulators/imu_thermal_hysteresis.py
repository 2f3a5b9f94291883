"""The emulated IMU's thermal hysteresis loop: a bias that depends on the sensor temperature's history, not on its
value and rate alone (package stress that relaxes with play), which neither the core's error model (its
``h dT/dt`` term is proportional to the rate) nor the thermal fits carry. An emulator-side term, added to the
model's output:

    raw += H * clamp((T - s) / (w / 2), -1, 1) * dt,   s = play(T): s follows T with a backlash of width w

``play`` is the backlash (play) operator: s stays where it is while T moves within ``w / 2`` of it and is
dragged along beyond that, so that on a long heating leg T - s = +w/2 and on a cooling one -w/2. The bias is
then ``+H`` while heating, ``-H`` while cooling, and moves between the two over ``w`` of temperature after each
turn: a loop of height 2H and width w, whatever the rate (an ``h dT/dt`` term changes with the rate; a fit of it
to the cycle's two rates, 4.5 and 3 degC/min, cannot match both). ``H`` is drawn per unit and axis, N(0, sigma)
from a stream of the unit's seed of its own; ``w`` is the configured width.

Sizes ([chosen]: the 3DM-GX1 sheet gives no hysteresis figure): ``gyro_sigma_dps`` = 0.005 deg/s and
``accel_sigma_mg`` = 0.05 mg, about a sixth of the unit class' bias instability (0.030 deg/s, 0.30 mg) and 1 %
of its bias change over the span (0.5-0.9 deg/s; several mg): small against the thermal limit (10 % of the
spread), the size a balanced heat-and-cool cycle is there to average; ``width_c`` = 4 degC.

The play state advances once per sample batch (a world step's few samples, whose temperature moves by
thousandths of a degree against the 4 degC width) from the batch's first sample's temperature, the output of each
sample from its own. The sum is clamped to the range and rounded to the LSB again, as the model does. Off by
``ThermalHysteresisConfig(enabled=False)`` or the model's ``thermal`` switch; off, the increments are the
model's, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from tiptrack.emulators.imu_output_grid import OutputGrid

DPS = math.pi / 180.0
MG = 9.80665e-3


@dataclass(frozen=True)
class ThermalHysteresisConfig:
    enabled: bool = True
    gyro_sigma_dps: float = 0.005
    accel_sigma_mg: float = 0.05
    width_c: float = 4.0

    def __post_init__(self) -> None:
        for name in ("gyro_sigma_dps", "accel_sigma_mg"):
            value = getattr(self, name)
            if not (value >= 0.0 and math.isfinite(value)):
                raise ValueError(f"thermal hysteresis: {name} must be a finite value >= 0, got {value!r}")
        if not (self.width_c > 0.0 and math.isfinite(self.width_c)):
            raise ValueError(f"thermal hysteresis: width_c must be positive, got {self.width_c!r}")


class ThermalHysteresis:
    """One unit's loop heights and its play state, applied to each batch in time order."""

    def __init__(self, config: ThermalHysteresisConfig, seed: int, spec: Any, errors: Any) -> None:
        self.config = config
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x4E57]))
        self.heights = {"gyro": rng.standard_normal(3) * config.gyro_sigma_dps * DPS,
                        "accel": rng.standard_normal(3) * config.accel_sigma_mg * MG}
        self.state_c: float | None = None
        self._grid = {name: OutputGrid.of(getattr(spec, name), errors) for name in ("gyro", "accel")}

    def play(self, temperature_c: float) -> float:
        """Advance the play state to ``temperature_c`` and return it."""
        half = 0.5 * self.config.width_c
        if self.state_c is None:
            self.state_c = temperature_c
        self.state_c = min(max(self.state_c, temperature_c - half), temperature_c + half)
        return self.state_c

    def fraction(self, temperature_c: np.ndarray, state_c: float) -> np.ndarray:
        """The loop's position per sample, -1 (cooling) .. +1 (heating)."""
        return np.clip((np.asarray(temperature_c, dtype=float) - state_c) / (0.5 * self.config.width_c), -1.0, 1.0)

    def apply(self, dtheta: np.ndarray, dvel: np.ndarray, temperature_c: np.ndarray, h: float
              ) -> tuple[np.ndarray, np.ndarray]:
        temperature_c = np.asarray(temperature_c, dtype=float)
        side = self.fraction(temperature_c, self.play(float(temperature_c[0])))
        out = []
        for name, measured in (("gyro", dtheta), ("accel", dvel)):
            rate = np.asarray(measured, dtype=float) / h + side[:, None] * self.heights[name]
            out.append(self._grid[name].snap(rate) * h)
        return out[0], out[1]
