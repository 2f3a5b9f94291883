"""Frames and rotations shared by the procedures and the emulated world: Euler angles (z-y-x), rotation
matrices to quaternions, the attitude error between two attitudes, and where the reference stage sits in the
navigation frame.

Conventions (docs/architecture.md): the navigation frame is local-level NED fixed to the workspace; quaternions
are Hamilton ``[w, x, y, z]``; ``C_nb`` maps body to nav.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def euler_zyx_matrix(euler: np.ndarray) -> np.ndarray:
    """C = Rz(psi) Ry(theta) Rx(phi) for rows (phi, theta, psi); (n, 3) -> (n, 3, 3)."""
    phi, theta, psi = euler[:, 0], euler[:, 1], euler[:, 2]
    sf, cf, st, ct, sp, cp = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta), np.sin(psi), np.cos(psi)
    out = np.empty((euler.shape[0], 3, 3))
    out[:, 0, 0] = cp * ct
    out[:, 0, 1] = cp * st * sf - sp * cf
    out[:, 0, 2] = cp * st * cf + sp * sf
    out[:, 1, 0] = sp * ct
    out[:, 1, 1] = sp * st * sf + cp * cf
    out[:, 1, 2] = sp * st * cf - cp * sf
    out[:, 2, 0] = -st
    out[:, 2, 1] = ct * sf
    out[:, 2, 2] = ct * cf
    return out


def matrix_to_quaternion(c: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices -> (n, 4) quaternions [w, x, y, z] with w >= 0."""
    m = np.asarray(c, dtype=float).reshape(-1, 3, 3)
    trace = np.einsum("nii->n", m)
    q = np.empty((m.shape[0], 4))
    # Shepperd: the largest of 4w^2, 4x^2, 4y^2, 4z^2 gives the best-conditioned branch.
    branch = np.argmax(np.stack([trace, 2 * m[:, 0, 0] - trace, 2 * m[:, 1, 1] - trace, 2 * m[:, 2, 2] - trace],
                                axis=1), axis=1)
    for b in range(4):
        sel = branch == b
        if not sel.any():
            continue
        r = m[sel]
        if b == 0:
            s = np.sqrt(1.0 + np.einsum("nii->n", r)) * 2.0
            q[sel] = np.stack([0.25 * s, (r[:, 2, 1] - r[:, 1, 2]) / s, (r[:, 0, 2] - r[:, 2, 0]) / s,
                               (r[:, 1, 0] - r[:, 0, 1]) / s], axis=1)
        elif b == 1:
            s = np.sqrt(1.0 + r[:, 0, 0] - r[:, 1, 1] - r[:, 2, 2]) * 2.0
            q[sel] = np.stack([(r[:, 2, 1] - r[:, 1, 2]) / s, 0.25 * s, (r[:, 0, 1] + r[:, 1, 0]) / s,
                               (r[:, 0, 2] + r[:, 2, 0]) / s], axis=1)
        elif b == 2:
            s = np.sqrt(1.0 + r[:, 1, 1] - r[:, 0, 0] - r[:, 2, 2]) * 2.0
            q[sel] = np.stack([(r[:, 0, 2] - r[:, 2, 0]) / s, (r[:, 0, 1] + r[:, 1, 0]) / s, 0.25 * s,
                               (r[:, 1, 2] + r[:, 2, 1]) / s], axis=1)
        else:
            s = np.sqrt(1.0 + r[:, 2, 2] - r[:, 0, 0] - r[:, 1, 1]) * 2.0
            q[sel] = np.stack([(r[:, 1, 0] - r[:, 0, 1]) / s, (r[:, 0, 2] + r[:, 2, 0]) / s,
                               (r[:, 1, 2] + r[:, 2, 1]) / s, 0.25 * s], axis=1)
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def attitude_error_deg(q_est: np.ndarray, c_true: np.ndarray) -> np.ndarray:
    """The angle (deg) of the rotation between estimated attitudes ``q_est`` (n, 4: [w, x, y, z], body to nav)
    and reference attitudes ``c_true`` (n, 3, 3)."""
    w, x, y, z = np.asarray(q_est, dtype=float).T
    c_est = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], 1)
    rel = np.einsum("nji,njk->nik", c_est, c_true)
    return np.degrees(np.arccos(np.clip((np.einsum("nii->n", rel) - 1.0) / 2.0, -1.0, 1.0)))


@dataclass(frozen=True)
class StagePlacement:
    """Where the stage sits in the navigation frame: nav = origin_n + R_nav_stage * carriage. The default
    stage frame has the rig world's axes (x, y on the board, z up towards the cameras: R = diag(1, -1, -1) from
    NED nav) and puts the travel's centre (0.15, 0.15, 0.15) m on the thesis rig's workspace centre
    (0.136, 0.600, -0.239) m in nav (thesis_rig.hpp)."""

    origin_n: tuple[float, float, float] = (-0.014, 0.750, -0.089)
    r_nav_stage: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0))

    def to_nav(self, carriage: np.ndarray) -> np.ndarray:
        return np.asarray(self.origin_n) + carriage @ np.asarray(self.r_nav_stage).T

    def vector_to_nav(self, carriage: np.ndarray) -> np.ndarray:
        return carriage @ np.asarray(self.r_nav_stage).T

    def to_stage(self, nav: np.ndarray) -> np.ndarray:
        return (np.asarray(nav) - np.asarray(self.origin_n)) @ np.asarray(self.r_nav_stage)
