"""The tool as drawn: what a procedure may know of a tool before measuring it (the drawing's nominal values).

The IMU sits at the tool's top end, body z runs along the tool axis towards the tip, the stylus tip is the lever
arm ``tip_offset_b`` from the IMU origin (body axes), the IR tip marker is centred on the tip and the
retro-reflective shaft marker ``shaft_marker_distance_m`` up the axis, on the IMU housing
``imu_to_shaft_marker_m`` from the IMU origin. The tip calibration measures the lever arm of the tool at hand;
the emulated world builds each tool as drawn plus its own manufacturing offsets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ToolDrawing:
    tip_offset_b: tuple[float, float, float] = (0.0, 0.0, 0.15)
    shaft_marker_distance_m: float = 0.12
    imu_to_shaft_marker_m: float = 0.030

    @property
    def r_b(self) -> np.ndarray:
        return np.asarray(self.tip_offset_b, dtype=float)

    @property
    def shaft_axis_b(self) -> np.ndarray:
        """The tool axis from the tip towards the IMU, body axes."""
        return np.array([0.0, 0.0, -1.0])


DRAWING = ToolDrawing()
