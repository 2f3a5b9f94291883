"""The two-axis table's geometric errors, an effect beyond the estimators' models: the procedures take the azimuth
axis as the local vertical and the tilt axis as normal to it (imu_calibration_sequence.platform_gravity,
platform_spin), which no real table is exactly.

**Terms** (a station's own, drawn once from its seed; ``TableGeometryConfig``):

- *level*: the azimuth axis' tilt from the local vertical, a small rotation ``e = (e_x, e_y, 0)`` of the table's
  base about the horizontal nav axes. A two-axis table is levelled on its base with a precision level; a
  0.02 mm/m level reads 4 arc-seconds, and the base settles by a few more: ``level_sigma_arcsec = 5`` per axis.
- *orthogonality*: the tilt axis' angle ``d`` out of the plane normal to the azimuth axis (a rotation of the
  tilt axis about the outer frame's y). Two-axis rate tables are sold with axis orthogonality within a few
  arc-seconds: ``orthogonality_sigma_arcsec = 5``.

Both are constant in time, so the encoder angles stay the angles about the true axes; what changes is where those
axes point. With them the procedures' reference gravity and rate directions are off by 5 arc-seconds (2.4e-5
rad): 0.024 mg of gravity across the axis, a misalignment of the order of 0.0014 deg in what the calibration
recovers. The misalignment limit is 0.01 deg.

**Kinematics** (nav: x north, y east, z down; the inner platform's axes as the procedures define them):
platform_from_nav = R(x', th2)^T Rz(th1)^T B with B = exp(-[e x]) the base's level error and x' = (cos d, 0,
sin d) the tilt axis in the outer frame. The platform's angular velocity, in platform axes, is
w = w2 x' + w1 u with u = R(x', th2)^T z (the azimuth axis seen from the platform; x' is its own image under
R(x', th2)), and its derivative w' = a2 x' + a1 u - w1 w2 (x' x u) (du/dt = -w2 x' x u). For e = d = 0 these are
the exact table's rotation columns (imu_physics). The Earth's rate and the magnetic field reach the platform
through the same platform_from_nav.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ARCSEC = math.pi / (180.0 * 3600.0)


@dataclass(frozen=True)
class TableGeometryConfig:
    """How a station's table geometry is drawn; ``enabled`` False: the exact table."""

    enabled: bool = True
    level_sigma_arcsec: float = 5.0
    orthogonality_sigma_arcsec: float = 5.0


@dataclass(frozen=True)
class TableGeometry:
    """One table's errors (rad): the azimuth axis' tilt about nav x and y, the tilt axis' non-orthogonality."""

    level_rad: tuple[float, float] = (0.0, 0.0)
    non_orthogonality_rad: float = 0.0

    @property
    def exact(self) -> bool:
        return not any(self.level_rad) and self.non_orthogonality_rad == 0.0

    @staticmethod
    def drawn(config: TableGeometryConfig, seed: int) -> "TableGeometry":
        """A station's table, from its own stream of the station's ``seed`` (other draws unchanged)."""
        if not config.enabled:
            return TableGeometry()
        rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7AB1E]))
        level = rng.normal(0.0, config.level_sigma_arcsec * ARCSEC, 2)
        skew = rng.normal(0.0, config.orthogonality_sigma_arcsec * ARCSEC)
        return TableGeometry(level_rad=(float(level[0]), float(level[1])), non_orthogonality_rad=float(skew))

    def tilt_axis(self) -> np.ndarray:
        d = self.non_orthogonality_rad
        return np.array([math.cos(d), 0.0, math.sin(d)])

    def base_from_nav(self) -> np.ndarray:
        ex, ey = self.level_rad
        k = np.array([[0.0, 0.0, ey], [0.0, 0.0, -ex], [-ey, ex, 0.0]])  # [e x] for e = (ex, ey, 0)
        angle = math.hypot(ex, ey)
        if angle == 0.0:
            return np.eye(3)
        # exp(-[e x]) by Rodrigues
        return np.eye(3) - math.sin(angle) / angle * k + (1 - math.cos(angle)) / angle**2 * k @ k

    def platform(self, th1: np.ndarray, w1: np.ndarray, a1: np.ndarray, th2: np.ndarray, w2: np.ndarray,
                 a2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """platform_from_nav (n x 3 x 3), the platform's rate and its derivative in platform axes (n x 3), for
        the axes' angles (rad), rates (rad/s) and accelerations (rad/s^2)."""
        n = th1.shape[0]
        x = self.tilt_axis()
        c2, s2 = np.cos(th2), np.sin(th2)

        def turned_back(v: np.ndarray) -> np.ndarray:
            """R(x', th2)^T v for rows v (n x 3): v cos - (x' x v) sin + x' (x'.v)(1 - cos)."""
            return (v * c2[:, None] - np.cross(x, v) * s2[:, None]
                    + np.outer((1.0 - c2) * (v @ x), x))

        c1, s1 = np.cos(th1), np.sin(th1)
        outer_from_base = np.zeros((n, 3, 3))
        outer_from_base[:, 0, 0], outer_from_base[:, 0, 1] = c1, s1
        outer_from_base[:, 1, 0], outer_from_base[:, 1, 1] = -s1, c1
        outer_from_base[:, 2, 2] = 1.0
        outer_from_nav = outer_from_base @ self.base_from_nav()
        # the rows of platform_from_nav: R^T applied to each column of outer_from_nav
        columns = [turned_back(outer_from_nav[:, :, j]) for j in range(3)]
        platform_from_nav = np.stack(columns, axis=2)
        u = turned_back(np.broadcast_to(np.array([0.0, 0.0, 1.0]), (n, 3)))
        omega = w2[:, None] * x + w1[:, None] * u
        omega_dot = a2[:, None] * x + a1[:, None] * u - (w1 * w2)[:, None] * np.cross(x, u)
        return platform_from_nav, omega, omega_dot
