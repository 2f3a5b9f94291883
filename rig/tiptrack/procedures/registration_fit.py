"""The stage-to-world registration and the tool's mount from static poses, by weighted least squares
(procedures/registration.py runs the poses; reference_model.py has the model and its parameters).

At each static pose k the station measures, with their covariances:

* the tip: the mean of the cameras' tip fixes over the pose's frames, ``p_k`` (nav);
* the tool axis: the mean tip -> shaft-marker direction, ``u_k`` (nav, unit);
* gravity: the mean calibrated specific force of the IMU at rest, ``f_k`` (body axes).

and the stage's encoders give the axis positions ``q_k``. The model (reference_model.py):

    p_k = o + R (W0_k + R_SW,k t_W)           u_k = R R_SW,k R_Wb a_b        f_k = -(R R_SW,k R_Wb)^T g_n + b_a

with ``a_b`` the tool axis in body axes, ``g_n = (0, 0, g)`` (NED) and ``b_a`` the accelerometers' bias left
after the tool's calibration: a nuisance parameter, but not a small one. A milli-g of bias tilts the gravity the
IMU sees by a milliradian, which a fit without it would put into the mount's rotation (0.06 deg, several times
that rotation's sigma); over wrist angles tens of degrees apart the bias and the rotation separate, as in a
multi-position accelerometer calibration. The twelve corrections (PARAMETERS) and the bias are found by
Gauss-Newton on the whitened residuals (each pose's 3-D tip residual by its covariance, the axis and
gravity residuals in the two directions normal to the measured vector, where a direction carries information).
The covariance of the corrections is (J^T J)^-1 of the whitened Jacobian, multiplied by the reduced chi-square
when that exceeds 1 (the fit's own scatter, where the stated covariances are optimistic).

The tracker itself has a static error that varies smoothly over its workspace (its cameras' calibration): tens
of micrometres, far above the noise of a pose's mean, and the same for the poses at one carriage point (their tips
are within a millimetre of each other). A fit weighted by the noise alone would call every pose an outlier and
report a registration sigma that the scatter of its residuals contradicts. So the fit carries a **tracker term**:
a variance s^2 per axis shared by the tips of the poses at one carriage point (a random effect: their stacked
covariance is the noise's block diagonal plus s^2 (1 1^T) x I), and s_a^2 added to every axis direction; both by
the method of moments from the residuals (s^2 from the carriage points' mean residuals, over 3G - 6 degrees of
freedom for G points: the placement takes six). A pose whose tip residual is an outlier against C + s^2 I
(chi-square, 3 dof, beyond its 0.999 point; the first round's s from the median, so that one bad pose cannot hide
behind the scale it inflates) is left out and named: a pose at which the cameras saw a marker badly (merged with
another, grazing) says nothing about the stage. Fit, term and inliers are iterated until the inliers settle.

What each observation fixes: the tip fixes at carriage positions spread over the workspace fix the stage's
origin and rotation (a translation of the carriage shows the stage's axes in nav) and, at wrist angles spread
over the wrist's travel, the tip in wrist axes; the tool axis fixes the mount's rotation but for the turn about
the axis itself, which gravity at tilted wrist angles fixes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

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
    tip_residuals_m: np.ndarray  # (k, 3): measured - model, nav (every pose, rejected ones too)
    axis_residuals_rad: np.ndarray  # (k,): angle between the measured and the model axis
    gravity_residuals_rad: np.ndarray  # (k,)
    reduced_chi2: float
    iterations: int
    dof: int
    rejected: tuple[int, ...] = ()  # poses left out as outliers (indices into the poses given)
    accel_bias_b: np.ndarray = field(default_factory=lambda: np.zeros(3))  # the nuisance bias (m/s^2)
    accel_bias_sigma_b: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tracker_tip_sigma_m: float = 0.0  # the tracker term s (per axis) the fit found
    tracker_axis_sigma_rad: float = 0.0

    @property
    def inliers(self) -> np.ndarray:
        keep = np.ones(self.tip_residuals_m.shape[0], dtype=bool)
        keep[list(self.rejected)] = False
        return keep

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


@dataclass(frozen=True)
class TrackerTerm:
    """The tracker's static error in the fit (the module's text): ``tip_var`` (m^2 per axis, shared by the poses of
    one cluster), ``axis_var`` (rad^2 per direction normal to the axis), ``clusters`` (the poses' indices per
    carriage point)."""

    tip_var: float = 0.0
    axis_var: float = 0.0
    clusters: tuple[tuple[int, ...], ...] = ()


def carriage_clusters(poses: Sequence[StaticPose], resolution_m: float = 1e-4) -> tuple[tuple[int, ...], ...]:
    """The poses grouped by their carriage point (x, y, z to ``resolution_m``), in order of first appearance."""
    groups: dict[tuple[int, ...], list[int]] = {}
    for k, pose in enumerate(poses):
        key = tuple(int(round(pose.positions.get(a, 0.0) / resolution_m)) for a in ("x", "y", "z"))
        groups.setdefault(key, []).append(k)
    return tuple(tuple(g) for g in groups.values())


@dataclass(frozen=True)
class _Weights:
    """The whitening of every observation (they depend on the measurements and the tracker term, not on the
    registration: computed once per fit)."""

    clusters: tuple[tuple[int, ...], ...]
    tip: tuple[np.ndarray, ...]  # per cluster (3m, 3m)
    axis: tuple[tuple[int, np.ndarray, np.ndarray], ...]  # (pose, basis (2, 3), whitener (2, 2))
    force: tuple[tuple[int, np.ndarray, np.ndarray], ...]


def _weights(poses: Sequence[StaticPose], term: TrackerTerm | None) -> _Weights:
    term = term or TrackerTerm(clusters=tuple((k,) for k in range(len(poses))))
    tip = []
    for cluster in term.clusters:  # the tips, a cluster at a time (their shared tracker error)
        m = len(cluster)
        covariance = np.kron(np.ones((m, m)), term.tip_var * np.eye(3))
        for i, k in enumerate(cluster):
            covariance[3 * i:3 * i + 3, 3 * i:3 * i + 3] += poses[k].tip_covariance
        tip.append(_whitener(covariance))
    axis, force = [], []
    for k, pose in enumerate(poses):
        if pose.axis_n is not None and pose.axis_covariance is not None:
            basis = _normal_basis(pose.axis_n)
            axis.append((k, basis, _whitener(basis @ pose.axis_covariance @ basis.T + term.axis_var * np.eye(2))))
        if pose.force_b is not None and pose.force_covariance is not None:
            basis = _normal_basis(pose.force_b / np.linalg.norm(pose.force_b))
            force.append((k, basis, _whitener(basis @ pose.force_covariance @ basis.T)))
    return _Weights(term.clusters, tuple(tip), tuple(axis), tuple(force))


def _residuals(kinematics: StageKinematics, poses: Sequence[StaticPose], registration: Registration,
               bias_b: np.ndarray, gravity_n: np.ndarray, weights: _Weights) -> np.ndarray:
    positions = {axis: np.array([p.positions.get(axis, 0.0) for p in poses]) for axis in
                 {a for p in poses for a in p.positions}}
    model = reference_pose(kinematics, positions, registration)
    out = [w @ np.concatenate([poses[k].tip_n - model.tip_n[k] for k in cluster])
           for cluster, w in zip(weights.clusters, weights.tip)]
    out += [w @ (basis @ (poses[k].axis_n - model.c_nb[k] @ SHAFT_AXIS_B)) for k, basis, w in weights.axis]
    out += [w @ (basis @ (poses[k].force_b + model.c_nb[k].T @ gravity_n - bias_b)) for k, basis, w in weights.force]
    return np.concatenate(out)


N_STATE = len(PARAMETERS) + 3  # the twelve corrections and the accelerometers' bias


def _jacobian(kinematics: StageKinematics, poses: Sequence[StaticPose], registration: Registration,
              bias_b: np.ndarray, gravity_n: np.ndarray, size: int, weights: _Weights, step: float = 1e-7
              ) -> np.ndarray:
    """d whitened residual / d state (the twelve corrections, then the bias), by central differences (the
    corrections are radians and metres, all small: one step fits them; the bias is linear)."""
    jac = np.empty((size, N_STATE))
    for i in range(N_STATE):
        delta = np.zeros(N_STATE)
        delta[i] = step
        plus = _residuals(kinematics, poses, registration.perturbed(delta[:12]), bias_b + delta[12:], gravity_n,
                          weights)
        minus = _residuals(kinematics, poses, registration.perturbed(-delta[:12]), bias_b - delta[12:], gravity_n,
                           weights)
        jac[:, i] = (plus - minus) / (2 * step)
    return jac


CHI2_3DOF_999 = 16.27  # the 0.999 point of chi-square with 3 degrees of freedom
CHI2_3DOF_MEDIAN = 2.366


def _axis_angles(model_c_nb: np.ndarray, poses: Sequence[StaticPose]) -> np.ndarray:
    out = np.full(len(poses), np.nan)
    for k, pose in enumerate(poses):
        if pose.axis_n is not None:
            out[k] = float(np.arccos(np.clip(pose.axis_n @ (model_c_nb[k] @ SHAFT_AXIS_B), -1.0, 1.0)))
    return out


def fit_registration(kinematics: StageKinematics, poses: Sequence[StaticPose], nominal: Registration,
                     gravity_m_s2: float = 9.80665, iterations: int = 20, tolerance: float = 1e-10,
                     robust: bool = True, rounds: int = 6) -> RegistrationFit:
    """The registration from ``poses``: Gauss-Newton from ``nominal`` (the station file's stage placement and the
    tool drawing's mount); with ``robust``, the tracker term and the outlier poses of the module's text (at least
    six poses are kept)."""
    if len(poses) < 4:
        raise ValueError(f"the registration needs at least 4 static poses, got {len(poses)}")
    gravity_n = np.array([0.0, 0.0, gravity_m_s2])
    fit = _gauss_newton(kinematics, poses, nominal, np.zeros(3), gravity_n, iterations, tolerance)
    if not robust:
        return fit
    keep = np.ones(len(poses), dtype=bool)
    tip_var = axis_var = 0.0
    noise = np.array([np.trace(p.tip_covariance) for p in poses])
    axis_noise = np.array([np.trace(p.axis_covariance) if p.axis_covariance is not None else np.nan for p in poses])
    for round_ in range(rounds):
        e = fit.tip_residuals_m
        if round_ == 0:  # a start one bad pose cannot move: the median's moment, pose by pose
            tip_var = max(0.0, float(np.median(np.sum(e**2, axis=1))) / CHI2_3DOF_MEDIAN
                          - float(np.median(noise)) / 3.0)
        else:  # the inliers' carriage points' mean residuals
            clusters = carriage_clusters([p for p, k in zip(poses, keep) if k])
            index = np.flatnonzero(keep)
            excess = [float(np.sum(e[index[list(g)]].mean(axis=0) ** 2)) - float(noise[index[list(g)]].sum())
                      / len(g) ** 2 for g in clusters]
            tip_var = max(0.0, float(np.sum(excess)) / max(3, 3 * len(clusters) - 6))
        angles = fit.axis_residuals_rad if fit.axis_residuals_rad.size == len(poses) else np.full(len(poses), np.nan)
        good_axes = keep & np.isfinite(angles) & np.isfinite(axis_noise)
        if good_axes.any():
            axis_var = max(0.0, float(np.mean(angles[good_axes] ** 2) - np.mean(axis_noise[good_axes])) / 2.0)
        statistic = np.array([r @ np.linalg.solve(p.tip_covariance + tip_var * np.eye(3), r)
                              for r, p in zip(e, poses)])
        new_keep = statistic <= CHI2_3DOF_999
        if new_keep.sum() < 6:  # too few left to judge by: keep the six that fit best
            new_keep = np.zeros(len(poses), dtype=bool)
            new_keep[np.argsort(statistic)[:6]] = True
        inliers = [p for p, k in zip(poses, new_keep) if k]
        term = TrackerTerm(tip_var, axis_var, carriage_clusters(inliers))
        refit = _gauss_newton(kinematics, inliers, fit.registration, fit.accel_bias_b, gravity_n, iterations,
                              tolerance, term)
        fit = _complete(kinematics, poses, refit, gravity_n, new_keep, tip_var, axis_var)
        if round_ > 0 and np.array_equal(new_keep, keep):
            break
        keep = new_keep
    return fit


def _complete(kinematics: StageKinematics, poses: Sequence[StaticPose], inlier_fit: RegistrationFit,
              gravity_n: np.ndarray, keep: np.ndarray, tip_var: float, axis_var: float) -> RegistrationFit:
    """The inliers' fit with the residuals of every pose, the rejected ones named."""
    registration = inlier_fit.registration
    positions = {axis: np.array([p.positions.get(axis, 0.0) for p in poses]) for axis in
                 {a for p in poses for a in p.positions}}
    model = reference_pose(kinematics, positions, registration)
    tip_residuals = np.array([p.tip_n for p in poses]) - model.tip_n
    axis_res = _axis_angles(model.c_nb, poses)
    return replace(inlier_fit, tip_residuals_m=tip_residuals, axis_residuals_rad=axis_res[np.isfinite(axis_res)],
                   gravity_residuals_rad=_gravity_angles(model.c_nb, poses, gravity_n, inlier_fit.accel_bias_b),
                   rejected=tuple(int(i) for i in np.flatnonzero(~keep)), tracker_tip_sigma_m=float(np.sqrt(tip_var)),
                   tracker_axis_sigma_rad=float(np.sqrt(axis_var)))


def _gravity_angles(model_c_nb: np.ndarray, poses: Sequence[StaticPose], gravity_n: np.ndarray,
                    bias_b: np.ndarray) -> np.ndarray:
    out = []
    for k, pose in enumerate(poses):
        if pose.force_b is not None:
            predicted = -model_c_nb[k].T @ gravity_n + bias_b
            cosine = pose.force_b @ predicted / (np.linalg.norm(pose.force_b) * np.linalg.norm(predicted))
            out.append(float(np.arccos(np.clip(cosine, -1.0, 1.0))))
    return np.array(out)


def _gauss_newton(kinematics: StageKinematics, poses: Sequence[StaticPose], start: Registration,
                  start_bias_b: np.ndarray, gravity_n: np.ndarray, iterations: int, tolerance: float,
                  term: TrackerTerm | None = None) -> RegistrationFit:
    """Gauss-Newton from ``start`` (and the bias from ``start_bias_b``), with a central-difference Jacobian; the
    covariance (J^T J)^-1, scaled by the reduced chi-square where that exceeds 1; the registration's is its
    twelve corrections' block (the bias marginalized)."""
    current, bias = start, np.asarray(start_bias_b, dtype=float).copy()
    steps = 0
    weights = _weights(poses, term)
    with_force = bool(weights.force)
    for steps in range(1, iterations + 1):
        r0 = _residuals(kinematics, poses, current, bias, gravity_n, weights)
        jac = _jacobian(kinematics, poses, current, bias, gravity_n, r0.size, weights)
        if not with_force:
            jac[:, 12:] = 0.0
        # the whitened residual r(x + dx) ~ r + J dx is least when J dx = -r
        delta, *_ = np.linalg.lstsq(jac, -r0, rcond=None)
        current = current.perturbed(delta[:12])
        bias = bias + delta[12:]
        if np.max(np.abs(delta)) < tolerance:
            break
    r = _residuals(kinematics, poses, current, bias, gravity_n, weights)
    jac = _jacobian(kinematics, poses, current, bias, gravity_n, r.size, weights)
    unknowns = N_STATE if with_force else len(PARAMETERS)
    if not with_force:
        jac = jac[:, :12]
    dof = max(1, r.size - unknowns)
    chi2 = float(r @ r) / dof
    covariance = np.linalg.pinv(jac.T @ jac) * max(1.0, chi2)
    registration = Registration(current.origin_n, current.r_nav_stage, current.tip_w, current.r_w_b,
                                covariance[:12, :12])
    bias_sigma = np.sqrt(np.diag(covariance)[12:]) if with_force else np.zeros(3)
    positions = {axis: np.array([p.positions.get(axis, 0.0) for p in poses]) for axis in
                 {a for p in poses for a in p.positions}}
    model = reference_pose(kinematics, positions, registration)
    tip_residuals = np.array([p.tip_n for p in poses]) - model.tip_n
    axis_res = _axis_angles(model.c_nb, poses)
    return RegistrationFit(registration, tip_residuals, axis_res[np.isfinite(axis_res)],
                           _gravity_angles(model.c_nb, poses, gravity_n, bias), chi2, steps, dof,
                           accel_bias_b=bias, accel_bias_sigma_b=bias_sigma)
