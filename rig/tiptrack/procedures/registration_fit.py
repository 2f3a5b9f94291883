"""The stage-to-world registration and the tool's mount from static poses, by weighted least squares
(procedures/registration.py runs the poses; reference_model.py has the model and its parameters).

At each static pose k the station measures, with their covariances:

* the tip: the mean of the cameras' tip fixes over the pose's frames, ``p_k`` (nav);
* the tool axis: the mean tip -> shaft-marker direction, ``u_k`` (nav, unit);
* gravity: the mean calibrated specific force of the IMU at rest, ``f_k`` (body axes).

and the stage's encoders give the axis positions ``q_k``. The model (reference_model.py):

    p_k = o + R (W0_k + R_SW,k t_W)                  u_k = R R_SW,k R_Wb a_b        f_k = -(R R_SW,k R_Wb)^T g_n

with ``a_b`` the tool axis in body axes and ``g_n = (0, 0, g)`` (NED). The twelve corrections (PARAMETERS) are
found by Gauss-Newton on the whitened residuals (each pose's 3-D tip residual by its covariance, the axis and
gravity residuals in the two directions normal to the measured vector, where a direction carries information).
The covariance of the corrections is (J^T J)^-1 of the whitened Jacobian, multiplied by the reduced chi-square
when that exceeds 1 (the fit's own scatter, where the stated covariances are optimistic).

What each observation fixes: the tip fixes at carriage positions spread over the workspace fix the stage's
origin and rotation (a translation of the carriage shows the stage's axes in nav) and, at wrist angles spread
over the wrist's travel, the tip in wrist axes; the tool axis fixes the mount's rotation but for the turn about
the axis itself, which gravity at tilted wrist angles fixes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from tiptrack.procedures.reference_model import PARAMETERS, SHAFT_AXIS_B, Registration, reference_pose
from tiptrack.stage_kinematics import StageKinematics

GRAVITY_N = np.array([0.0, 0.0, 9.80665])


@dataclass(frozen=True)
class StaticPose:
    """One static pose: the axes' positions (SI) and what the station measured there."""

    positions: Mapping[str, float]
    tip_n: np.ndarray
    tip_covariance: np.ndarray  # (3, 3), of the mean
    axis_n: np.ndarray | None = None  # unit tool axis, tip -> shaft marker
    axis_covariance: np.ndarray | None = None  # (3, 3), of the mean direction
    force_b: np.ndarray | None = None  # mean specific force at rest, body axes (m/s^2)
    force_covariance: np.ndarray | None = None  # (3, 3), of the mean


@dataclass(frozen=True)
class RegistrationFit:
    registration: Registration
    tip_residuals_m: np.ndarray  # (k, 3): measured - model, nav
    axis_residuals_rad: np.ndarray  # (k,): angle between the measured and the model axis
    gravity_residuals_rad: np.ndarray  # (k,)
    reduced_chi2: float
    iterations: int
    dof: int

    @property
    def sigma(self) -> np.ndarray:
        return np.sqrt(np.diag(self.registration.covariance))

    def sigma_of(self, name: str) -> float:
        return float(self.sigma[PARAMETERS.index(name)])


def _normal_basis(v: np.ndarray) -> np.ndarray:
    """Two unit vectors normal to unit v, as rows (2, 3)."""
    a = np.array([1.0, 0.0, 0.0]) if abs(v[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(v, a)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(v, e1)])


def _whitener(covariance: np.ndarray) -> np.ndarray:
    """W with W^T W = C^-1 (for a full-rank C)."""
    return np.linalg.cholesky(np.linalg.inv(covariance)).T


def _residuals(kinematics: StageKinematics, poses: Sequence[StaticPose], registration: Registration,
               gravity_n: np.ndarray) -> np.ndarray:
    positions = {axis: np.array([p.positions.get(axis, 0.0) for p in poses]) for axis in
                 {a for p in poses for a in p.positions}}
    model = reference_pose(kinematics, positions, registration)
    out = []
    for k, pose in enumerate(poses):
        out.append(_whitener(pose.tip_covariance) @ (pose.tip_n - model.tip_n[k]))
        if pose.axis_n is not None and pose.axis_covariance is not None:
            basis = _normal_basis(pose.axis_n)
            predicted = model.c_nb[k] @ SHAFT_AXIS_B
            cov = basis @ pose.axis_covariance @ basis.T
            out.append(_whitener(cov) @ (basis @ (pose.axis_n - predicted)))
        if pose.force_b is not None and pose.force_covariance is not None:
            unit = pose.force_b / np.linalg.norm(pose.force_b)
            basis = _normal_basis(unit)
            predicted = -model.c_nb[k].T @ gravity_n
            cov = basis @ pose.force_covariance @ basis.T
            out.append(_whitener(cov) @ (basis @ (pose.force_b - predicted)))
    return np.concatenate(out)


def _jacobian(kinematics: StageKinematics, poses: Sequence[StaticPose], registration: Registration,
              gravity_n: np.ndarray, size: int, step: float = 1e-7) -> np.ndarray:
    """d whitened residual / d correction, by central differences (the corrections are radians and metres, all
    small: one step fits both)."""
    jac = np.empty((size, len(PARAMETERS)))
    for i in range(len(PARAMETERS)):
        delta = np.zeros(len(PARAMETERS))
        delta[i] = step
        jac[:, i] = (_residuals(kinematics, poses, registration.perturbed(delta), gravity_n)
                     - _residuals(kinematics, poses, registration.perturbed(-delta), gravity_n)) / (2 * step)
    return jac


def fit_registration(kinematics: StageKinematics, poses: Sequence[StaticPose], nominal: Registration,
                     gravity_m_s2: float = 9.80665, iterations: int = 20, tolerance: float = 1e-10
                     ) -> RegistrationFit:
    """Gauss-Newton from ``nominal`` (the station file's stage placement and the tool drawing's mount), with a
    central-difference Jacobian in the twelve corrections."""
    if len(poses) < 4:
        raise ValueError(f"the registration needs at least 4 static poses, got {len(poses)}")
    gravity_n = np.array([0.0, 0.0, gravity_m_s2])
    current = nominal
    steps = 0
    for steps in range(1, iterations + 1):
        r0 = _residuals(kinematics, poses, current, gravity_n)
        jac = _jacobian(kinematics, poses, current, gravity_n, r0.size)
        # the whitened residual r(x + dx) ~ r + J dx is least when J dx = -r
        delta, *_ = np.linalg.lstsq(jac, -r0, rcond=None)
        current = current.perturbed(delta)
        if np.max(np.abs(delta)) < tolerance:
            break
    r = _residuals(kinematics, poses, current, gravity_n)
    jac = _jacobian(kinematics, poses, current, gravity_n, r.size)
    dof = max(1, r.size - len(PARAMETERS))
    chi2 = float(r @ r) / dof
    jtj_inv = np.linalg.pinv(jac.T @ jac)
    covariance = jtj_inv * max(1.0, chi2)
    registration = Registration(current.origin_n, current.r_nav_stage, current.tip_w, current.r_w_b, covariance)
    positions = {axis: np.array([p.positions.get(axis, 0.0) for p in poses]) for axis in
                 {a for p in poses for a in p.positions}}
    model = reference_pose(kinematics, positions, registration)
    tip_residuals = np.array([p.tip_n for p in poses]) - model.tip_n
    axis_res, gravity_res = [], []
    for k, pose in enumerate(poses):
        if pose.axis_n is not None:
            predicted = model.c_nb[k] @ SHAFT_AXIS_B
            axis_res.append(float(np.arccos(np.clip(pose.axis_n @ predicted, -1.0, 1.0))))
        if pose.force_b is not None:
            predicted = -model.c_nb[k].T @ gravity_n
            cosine = pose.force_b @ predicted / (np.linalg.norm(pose.force_b) * np.linalg.norm(predicted))
            gravity_res.append(float(np.arccos(np.clip(cosine, -1.0, 1.0))))
    return RegistrationFit(registration, tip_residuals, np.array(axis_res), np.array(gravity_res), chi2, steps, dof)
