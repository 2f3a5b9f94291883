"""Estimation of the calibrated IMU model from averaged windows: the thesis' MIMO recursive least squares
(Parnian 2008, eq. 2.5-2.9) and a batch least-squares cross-check with covariance and condition number.

**Windows.** A window is a stretch of samples in which the reference input is constant and known: the table at
rest in one orientation (rate 0 plus the Earth rate when configured; specific force = gravity in IMU axes), or
the table spinning at a constant rate. Its observation is the mean output of each triad over the window.

**Model** (per triad, forward, imu_calibration_model.py): y = M x + a |u| + n u^2 (+ G f for the gyro) + b,
u_i = (M x)_i / M_ii. The parameters enter linearly once u is known; u depends on M only through the small
terms a |u| and n u^2, so u is taken from the previous pass (first pass: u = x) and the fit repeated
(``passes``; the change after the second pass is below 1e-9 relative).

**Eq. 2.8-2.9.** The thesis writes Y = beta U with one regressor U = [v; 1] shared by every output row. Here
the rows have their own diagonal terms (a_i |u_i|, n_i u_i^2), so the observation is written Y_k = H_k theta
with theta = the stacked rows of [M | a | n | G | b] and H_k (3 x p) the per-row regressors; with a common U
this is exactly eq. 2.9 (H_k = I_3 kron U_k^T). The recursion is eq. 2.9 verbatim:

    K_k = P_{k-1} H_k^T (R_k + H_k P_{k-1} H_k^T)^-1
    theta_k = theta_{k-1} + K_k (Y_k - H_k theta_{k-1})
    P_k = P_{k-1} - K_k H_k P_{k-1}

with R_k the window mean's noise covariance (sample variance / count, per axis). The batch solution
theta = (H^T W H)^-1 H^T W Y of the same stacked system is the cross-check; its covariance (H^T W H)^-1 is
scaled by the reduced chi-square when that exceeds 1 (bias wander makes the windows' scatter larger than white
noise alone), and its condition number is that of the column-equilibrated normal matrix.

**Bias wander.** The bias is a constant (eq. 2.5-2.9 as written), a random walk between windows (``_solve``),
or the unit class' own bias process from its spec (``_solve_process``: generalised least squares for the batch
and the same problem in Kalman form for the recursion; imu_bias_process.py). The production calibration uses
the last (ImuCalibrationConfig.bias_model_spec).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tiptrack.procedures.imu_bias_process import BiasProcess
from tiptrack.procedures.imu_calibration_model import ImuCalibration, TriadCalibration


@dataclass
class Window:
    """One averaged window. ``rate``/``force``: reference input in IMU axes (rad/s, m/s^2); ``gyro``/``accel``:
    mean outputs; ``gyro_var``/``accel_var``: variance of the mean (per axis); ``temperature_c``: mean sensor
    temperature (NaN if unknown); ``kind``: 'static' or 'rate'; ``label``: position name for diagnostics."""

    label: str
    kind: str
    rate: np.ndarray
    force: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    gyro_var: np.ndarray
    accel_var: np.ndarray
    duration_s: float
    t_start_ns: int = 0
    temperature_c: float = float("nan")
    temperature_rate_c_s: float = 0.0
    mount: str = ""
    # a spin off the table's axis: ``force`` carries the centripetal force w x (w x r) of the IMU's nominal lever
    # arm r, and the accelerometer's fit estimates that lever arm's correction per mounting (lever_arm_columns)
    lever_arm_free: bool = False


@dataclass
class LinearFit:
    """One triad's fit: parameter vector, names, covariance, condition number, residuals per window."""

    names: list[str]
    theta_rls: np.ndarray
    theta_batch: np.ndarray
    covariance: np.ndarray
    condition_number: float
    reduced_chi2: float
    residuals: np.ndarray  # windows x 3, observation - model (batch)
    rls_vs_batch_sigma: float  # max |theta_rls - theta_batch| / sigma_batch

    def sigma(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance))


# the off-diagonal terms (output axis, input axis) ``TriadOptions.free_misalignment`` fits
FREE_PAIRS = ((0, 1), (1, 2), (2, 0))


@dataclass
class TriadOptions:
    """Which terms are estimated. ``g_sensitivity``: gyro only. ``fixed_matrix``: estimate only the diagonal
    (scale) of M with the off-diagonal fixed to this matrix's (the thermal steps, where the misalignment is
    taken from the full calibration)."""

    asymmetry: bool = True
    nonlinearity: bool = True
    g_sensitivity: bool = False
    fixed_matrix: np.ndarray | None = None
    # with ``fixed_matrix``: also a change of the off-diagonal terms xy, yz, zx (output axis, input axis) from the
    # fixed matrix's, fitted (the thermal cycle: in the one skew mounting the table excites a plane of inputs,
    # and the diagonal with these three is what that plane determines, six terms of the nine)
    free_misalignment: bool = False
    # the windows' noise pooled over the windows of one kind and rate (pooled_variances); False: each window's own
    pool_noise: bool = True


def _rows(x: np.ndarray, u: np.ndarray, f: np.ndarray, options: TriadOptions) -> tuple[np.ndarray, list[str]]:
    """H for one window (3 x p) and the parameter names. Parameter order: M (9 or 3 diagonal), a (3), n (3),
    G (9), b (3)."""
    blocks: list[np.ndarray] = []
    names: list[str] = []
    axes = "xyz"
    if options.fixed_matrix is None:
        blocks.append(np.kron(np.eye(3), x[None, :]))  # row i: x in columns 3i..3i+2
        names += [f"M{axes[i]}{axes[j]}" for i in range(3) for j in range(3)]
    else:
        # y_i = M_ii (x_i + sum_j N_ij x_j) with N fixed: regressor u_fixed_i
        n_fixed = options.fixed_matrix / np.diag(options.fixed_matrix)[:, None]
        np.fill_diagonal(n_fixed, 0.0)
        blocks.append(np.diag(x + n_fixed @ x))
        names += [f"M{a}{a}" for a in axes]
        if options.free_misalignment:
            block = np.zeros((3, 3))
            for k, (i, j) in enumerate(FREE_PAIRS):
                block[i, k] = x[j]
            blocks.append(block)
            names += [f"dM{axes[i]}{axes[j]}" for i, j in FREE_PAIRS]
    if options.asymmetry:
        blocks.append(np.diag(np.abs(u)))
        names += [f"a{a}" for a in axes]
    if options.nonlinearity:
        blocks.append(np.diag(u * u))
        names += [f"n{a}" for a in axes]
    if options.g_sensitivity:
        blocks.append(np.kron(np.eye(3), f[None, :]))
        names += [f"G{axes[i]}{axes[j]}" for i in range(3) for j in range(3)]
    blocks.append(np.eye(3))
    names += [f"b{a}" for a in axes]
    return np.concatenate(blocks, axis=1), names


def centripetal_operator(rate: np.ndarray) -> np.ndarray:
    """[w x]^2: the centripetal specific force w x (w x r) of a point at r on a body turning at w (IMU axes)."""
    wx = np.array([[0.0, -rate[2], rate[1]], [rate[2], 0.0, -rate[0]], [-rate[1], rate[0], 0.0]])
    return wx @ wx


def lever_arm_columns(windows: list[Window]) -> tuple[np.ndarray, list[str]]:
    """The accelerometer's regressor for a correction dr of the spin windows' nominal lever arm, one per
    mounting (K x 3 x q, and the names).

    **Derivation.** A point at r on the inner platform turning at a constant w reads, besides gravity, the
    centripetal specific force w x (w x r) = [w x]^2 r (no tangential term at a constant rate). With the nominal r0
    in the window's reference force x, the model y = M x + ... + b misses M [w x]^2 dr, linear in dr once M is
    known: fit_triad takes M from its previous pass (first the fixed matrix, or I), as it does for u. (Taking
    [w x]^2 alone leaves (M - I)[w x]^2 dr, 1e-3 of a term of ~22 mg per mm at 270 deg/s: 0.013 mg for 2 mm at a
    scale error of 3e-3, six sigmas of a quiet test's window mean.) The mounting turns the unit on its fixture, so the
    correction is one vector per mounting, in IMU axes (dr_imu = mount^T dr_platform for a fixed position).

    **Observability.** [w x]^2 annihilates the component of dr along w; a mounting spun about several directions
    determines all of dr, one spun about a single direction only the plane normal to it. The columns are the
    eigenvectors of sum_k ([w_k x]^2)^T [w_k x]^2 that the mounting's spins excite (eigenvalue above 1e-6 of the
    largest), named ``r<mount><axis>`` when all three are (metres, IMU axes) and ``r<mount>_<i>`` otherwise."""
    spins = [k for k, w in enumerate(windows) if w.lever_arm_free and w.kind == "rate"]
    mounts = list(dict.fromkeys(windows[k].mount for k in spins))
    blocks: list[np.ndarray] = []
    names: list[str] = []
    for mount in mounts:
        members = [k for k in spins if windows[k].mount == mount]
        operators = {k: centripetal_operator(windows[k].rate) for k in members}
        gram = sum(c.T @ c for c in operators.values())
        values, vectors = np.linalg.eigh(gram)
        kept = values > 1e-6 * values.max()
        basis = np.eye(3) if kept.all() else vectors[:, kept]
        block = np.zeros((len(windows), 3, basis.shape[1]))
        for k, c in operators.items():
            block[k] = c @ basis
        blocks.append(block)
        names += [f"r{mount}{a}" for a in "xyz"] if kept.all() else [f"r{mount}_{i}" for i in range(basis.shape[1])]
    if not blocks:
        return np.zeros((len(windows), 3, 0)), []
    return np.concatenate(blocks, axis=2), names


def mimo_rls(h_rows: list[np.ndarray], y_rows: list[np.ndarray], r_rows: list[np.ndarray],
             prior_variance: float | np.ndarray = 1e8) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 2.9 over the observations in order: H_k (m x p), Y_k (m), R_k (m x m). Returns theta, P.
    ``prior_variance``: P_0 (diagonal; one value or one per parameter)."""
    p = h_rows[0].shape[1]
    theta = np.zeros(p)
    cov = np.diag(np.broadcast_to(np.asarray(prior_variance, dtype=float), (p,)).copy())
    for h, y, r in zip(h_rows, y_rows, r_rows):
        theta, cov = _joseph_update(theta, cov, h, y, r)
    return theta, cov


def _joseph_update(theta: np.ndarray, cov: np.ndarray, h: np.ndarray, y: np.ndarray, r: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """One step of eq. 2.9: K = P H^T (R + H P H^T)^-1, theta += K (y - H theta), and P_k = P_{k-1} - K H P_{k-1}
    evaluated in the Joseph form (the same value, but it stays symmetric and positive in floating point when R
    is many decades below the prior)."""
    s = r + h @ cov @ h.T
    gain = np.linalg.solve(s.T, (cov @ h.T).T).T  # P H^T S^-1
    a = np.eye(theta.size) - gain @ h
    return theta + gain @ (y - h @ theta), a @ cov @ a.T + gain @ r @ gain.T


def _column_scale(h: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(h, axis=0)
    return np.where(norms > 0, norms, 1.0)


@dataclass
class _Solution:
    theta: np.ndarray  # static parameters then the bias (the test average when the bias walks)
    theta_rls: np.ndarray
    covariance: np.ndarray
    condition: float
    chi2: float
    bias_track: np.ndarray  # K x 3, the bias at each window (constant when it does not walk)


def _observable(normal: np.ndarray, names: list[str], p0: int, p: int, triad: str
                ) -> tuple[np.ndarray, np.ndarray]:
    """The normal matrix' diagonal scale and its equilibrated form, or UnobservableError naming the terms."""
    diag = np.sqrt(np.diag(normal))
    unexcited = [names[i] for i in range(min(p0, len(names))) if not diag[i] > 0]
    if unexcited:
        raise UnobservableError(
            f"{triad}: the windows do not determine {', '.join(unexcited)} (never excited); add orientations "
            f"or rates that excite them (another mounting of the IMU on its fixture)")
    equilibrated = normal / np.outer(diag, diag)
    rank = np.linalg.matrix_rank(equilibrated, tol=1e-11 * p)
    if rank < p:
        null = np.linalg.svd(equilibrated)[2][rank:]
        worst = [names[int(np.argmax(np.abs(v[: len(names)])))] for v in null if np.abs(v[: len(names)]).max() > 0.1]
        raise UnobservableError(
            f"{triad}: the windows do not determine {', '.join(sorted(set(worst))) or 'the bias track'} "
            f"(rank {rank} of {p}); add orientations or rates that excite them")
    return diag, equilibrated


def _solve(h_static: np.ndarray, y: np.ndarray, var: np.ndarray, times_s: np.ndarray, durations_s: np.ndarray,
           walk: float, names: list[str], triad: str) -> tuple[_Solution, float]:
    """Stacked fit of y_k = H_k theta + b_k + e_k (k windows, 3 rows each). ``walk`` = 0: b_k = b, one constant
    (eq. 2.5-2.9 as written). ``walk`` > 0: b_k is a random walk of that variance rate per second (eq. 2.4,
    db/dt = eta), which the batch solves with the prior (b_k - b_(k-1)) ~ N(0, walk dt) and the recursion as
    a time update P_bb += walk dt between windows. The reported bias is the windows' duration-weighted mean."""
    k_count, _, p0 = h_static.shape
    # unit-norm regressor columns: the scaled terms are O(1) and the recursion's prior (1e8) is diffuse for them
    scale = _column_scale(h_static.reshape(-1, p0))
    hs = h_static / scale
    w = 1.0 / var
    if walk <= 0.0:
        h_full = np.concatenate([hs, np.broadcast_to(np.eye(3), (k_count, 3, 3))], axis=2)
        p = p0 + 3
        normal = np.einsum("kip,ki,kiq->pq", h_full, w, h_full)
        rhs = np.einsum("kip,ki,ki->p", h_full, w, y)
    else:
        p = p0 + 3 * k_count
        h_full = np.zeros((k_count, 3, p))
        h_full[:, :, :p0] = hs
        for k in range(k_count):
            h_full[k, :, p0 + 3 * k: p0 + 3 * k + 3] = np.eye(3)
        normal = np.einsum("kip,ki,kiq->pq", h_full, w, h_full)
        rhs = np.einsum("kip,ki,ki->p", h_full, w, y)
        for k in range(1, k_count):
            dt = max(1e-3, times_s[k] - times_s[k - 1])
            weight = 1.0 / (walk * dt)
            i, j = p0 + 3 * (k - 1), p0 + 3 * k
            for axis in range(3):
                normal[i + axis, i + axis] += weight
                normal[j + axis, j + axis] += weight
                normal[i + axis, j + axis] -= weight
                normal[j + axis, i + axis] -= weight
    diag, equilibrated = _observable(normal, names, p0, p, triad)
    # solve in the equilibrated form (the walk's priors and the data weights differ by many decades)
    cov_eq = np.linalg.inv(equilibrated)
    theta_full = np.linalg.solve(equilibrated, rhs / diag) / diag
    cov_full = cov_eq / np.outer(diag, diag)
    # recursion (eq. 2.9), windows in time order; the bias block gets the walk's time update. P_0: diffuse,
    # but scaled to the problem: (1e3 x the parameter's size)^2 + 1e6 x its final variance, so the zero-mean
    # prior moves an estimate by under 1e-6 of its size and of its sigma. A single huge P_0 (1e8) against
    # window variances of 1e-10 loses ~18 of double's 16 digits in the covariance update, and the recursion
    # then disagreed with the batch by a few hundredths of a sigma from run to run.
    prior = (1e3 * theta_full) ** 2 + 1e6 * np.diag(cov_full)
    if walk <= 0.0:
        theta_r, _ = mimo_rls(list(h_full), list(y), [np.diag(v) for v in var], prior)
        bias_r = theta_r[p0:]
        static_r = theta_r[:p0]
    else:
        state = np.zeros(p0 + 3)
        cov = np.diag(prior[: p0 + 3])  # the statics and the first window's bias
        for k in range(k_count):
            if k:
                cov[p0:, p0:] += np.eye(3) * walk * max(1e-3, times_s[k] - times_s[k - 1])
            state, cov = _joseph_update(state, cov, np.concatenate([hs[k], np.eye(3)], axis=1), y[k],
                                        np.diag(var[k]))
        static_r, bias_r = state[:p0], state[p0:]
    static = theta_full[:p0]
    if walk <= 0.0:
        track = np.broadcast_to(theta_full[p0:], (k_count, 3)).copy()
        bias = theta_full[p0:]
        bias_cov = cov_full[p0:, p0:]
        cross = cov_full[:p0, p0:]
        last = bias
    else:
        track = theta_full[p0:].reshape(k_count, 3)
        # the mean over the test's time span: each window stands for the time to half-way to its neighbours
        # (the walk's best estimate across an unobserved gap is the line between the windows either side)
        ends = times_s + durations_s
        edges = np.concatenate([[times_s[0]], 0.5 * (ends[:-1] + times_s[1:]), [ends[-1]]])
        weights = np.diff(edges)
        weights = weights / weights.sum()
        averaging = np.zeros((3, p - p0))
        for k in range(k_count):
            averaging[:, 3 * k: 3 * k + 3] = np.eye(3) * weights[k]
        bias = averaging @ theta_full[p0:]
        bias_cov = averaging @ cov_full[p0:, p0:] @ averaging.T
        cross = cov_full[:p0, p0:] @ averaging.T
        last = track[-1]
    residual = y - np.einsum("kip,p->ki", hs, static) - track
    dof = max(1, y.size - p0 - (3 if walk <= 0 else 0))
    chi2 = float(np.sum(residual**2 * w) / dof)
    return _assemble(scale, normal, cov_full[:p0, :p0], cross, bias_cov, static, bias, static_r, bias_r, last,
                     chi2, track)


def _assemble(scale: np.ndarray, normal: np.ndarray, cov_static: np.ndarray, cross: np.ndarray,
              bias_cov: np.ndarray, static: np.ndarray, bias: np.ndarray, static_r: np.ndarray, bias_r: np.ndarray,
              bias_last: np.ndarray, chi2: float, track: np.ndarray) -> tuple[_Solution, float]:
    """Both solvers' common end: the parameters back in their units (the static ones were column-scaled), the
    covariance of [static, bias], the condition number of the static block and the recursion's agreement with
    the batch, compared where both estimate the same thing (the bias at the last window)."""
    p0 = static.size
    cov_theta = np.block([[cov_static, cross], [cross.T, bias_cov]])
    unscale = np.concatenate([scale, np.ones(3)])
    cov_theta = cov_theta / np.outer(unscale, unscale)
    block = normal[:p0, :p0]
    d = np.sqrt(np.diag(block))
    condition = float(np.linalg.cond(block / np.outer(d, d)))
    theta = np.concatenate([static / scale, bias])
    theta_rls = np.concatenate([static_r / scale, bias_r])
    theta_batch_last = np.concatenate([static / scale, bias_last])
    sigma = np.sqrt(np.diag(cov_theta))
    agreement = np.abs(theta_rls - theta_batch_last) / np.where(sigma > 0, sigma, 1.0)
    return _Solution(theta=theta, theta_rls=theta_rls, covariance=cov_theta, condition=condition, chi2=chi2,
                     bias_track=track), float(agreement.max())


def _solve_process(h_static: np.ndarray, y: np.ndarray, var: np.ndarray, mid_s: np.ndarray, span_s: float,
                   process: BiasProcess, names: list[str], triad: str) -> tuple[_Solution, float]:
    """Stacked fit of y_k = H_k theta + c + b(t_k) + e_k with b the unit class' bias process (imu_bias_process.py:
    Gauss-Markov bank plus rate random walk, zero at the start) and c a constant bias; t_k = window mid-times
    from the test's start, span_s its length.

    Batch: generalised least squares with the process marginalised, per axis C = diag(var) + K_b (the axes'
    rows are independent), theta = (sum H_i^T C^-1 H_i)^-1 sum H_i^T C^-1 y_i; the reported bias is the best
    linear estimate of c + the process' mean over the span (universal kriging: c + kbar^T C^-1 (y - H theta)),
    its variance kbarbar - kbar^T C^-1 kbar + m^T V m with m = e_c - H^T C^-1 kbar, and its covariance with theta
    V m. Recursion: eq. 2.9 with the state augmented by the process (per axis J Gauss-Markov states and the
    walk), its exact discrete time update between windows, and the measurement H_k theta + sum of those
    states: the Kalman form of the same least-squares problem, so its final theta equals the batch's."""
    k_count, _, p0 = h_static.shape
    scale = _column_scale(h_static.reshape(-1, p0))
    hs = h_static / scale
    p = p0 + 3
    h_full = np.concatenate([hs, np.broadcast_to(np.eye(3), (k_count, 3, 3))], axis=2)
    k_b = process.covariance(mid_s)
    kbar = process.mean_covariance(mid_s, span_s)
    normal = np.zeros((p, p))
    rhs = np.zeros(p)
    c_inv_h, c_inv_y, c_inv_k = [], [], []
    for axis in range(3):
        c = k_b + np.diag(var[:, axis])
        solved = np.linalg.solve(c, np.column_stack([h_full[:, axis, :], y[:, axis], kbar]))
        c_inv_h.append(solved[:, :p])
        c_inv_y.append(solved[:, p])
        c_inv_k.append(solved[:, p + 1])
        normal += h_full[:, axis, :].T @ solved[:, :p]
        rhs += h_full[:, axis, :].T @ solved[:, p]
    normal = 0.5 * (normal + normal.T)
    diag, equilibrated = _observable(normal, names, p0, p, triad)
    cov_full = np.linalg.inv(equilibrated) / np.outer(diag, diag)
    theta_full = np.linalg.solve(equilibrated, rhs / diag) / diag
    track = np.zeros((k_count, 3))
    bias = np.zeros(3)
    m = np.zeros((p, 3))
    chi2_sum = 0.0
    for axis in range(3):
        e = y[:, axis] - h_full[:, axis, :] @ theta_full
        alpha = c_inv_y[axis] - c_inv_h[axis] @ theta_full  # C^-1 e
        chi2_sum += float(e @ alpha)
        track[:, axis] = theta_full[p0 + axis] + k_b @ alpha
        bias[axis] = theta_full[p0 + axis] + kbar @ alpha
        m[:, axis] = -h_full[:, axis, :].T @ c_inv_k[axis]
        m[p0 + axis, axis] += 1.0
    bias_cov = m.T @ cov_full @ m + np.diag([process.mean_variance(span_s) - kbar @ c_inv_k[a] for a in range(3)])
    cross = (cov_full @ m)[:p0]
    chi2 = chi2_sum / max(1, y.size - p)
    # the recursion
    prior = (1e3 * theta_full) ** 2 + 1e6 * np.diag(cov_full)
    n_proc = process.states
    n = p + 3 * n_proc
    state = np.zeros(n)
    cov = np.zeros((n, n))
    cov[:p, :p] = np.diag(prior)
    cov[p:, p:] = np.diag(np.tile(process.initial_variance(), 3))
    h_process = np.kron(np.eye(3), np.ones((1, n_proc)))  # each axis' bias = the sum of its process states
    for k in range(k_count):
        if k:
            phi, q = process.transition(max(1e-3, mid_s[k] - mid_s[k - 1]))
            f = np.concatenate([np.ones(p), np.tile(phi, 3)])
            state = f * state
            cov = cov * np.outer(f, f)
            cov[p:, p:] += np.diag(np.tile(q, 3))
        state, cov = _joseph_update(state, cov, np.concatenate([h_full[k], h_process], axis=1), y[k],
                                    np.diag(var[k]))
    static_r = state[:p0]
    bias_r = state[p0:p] + (h_process @ state[p:])  # the bias at the last window
    return _assemble(scale, normal, cov_full[:p0, :p0], cross, bias_cov, theta_full[:p0], bias, static_r, bias_r,
                     track[-1], chi2, track)


OUTLIER_VARIANCE_RATIO = 3.0  # a window whose own noise is this much above its group's median keeps its own


def _noise_group(window: Window) -> tuple[str, int]:
    """Windows whose white noise is the same: one kind (static, rate) at one table rate (deg/s, rounded)."""
    return window.kind, int(round(math.degrees(float(np.linalg.norm(window.rate)))))


def pooled_variances(variances: np.ndarray, durations: np.ndarray, groups: list[tuple[str, int]],
                     min_windows: int = 3) -> np.ndarray:
    """Each window's variance of its mean, K x 3, from its group's pooled noise instead of its own estimate.

    A window's own estimate comes from the scatter of its block means (imu_calibration_sequence._variance_of_mean):
    a handful of degrees of freedom nu (the emulated 3DM-GX1's 6 s windows scatter by 40 % about their group's
    mean, nu ~ 12). Weighting by 1/s^2 with s^2 that noisy is optimistic twice over: E[1/s^2] = sigma^-2 nu/(nu - 2),
    so the fit's covariance (H^T W H)^-1 is about 20 % too small in variance, and the weights' own scatter adds
    variance to the estimate that the covariance does not carry. Run to run this showed as estimates of one seed
    differing by more than their reported sigmas allow. The white noise is the unit's, the same in every window
    of one kind at one rate, so its density (variance of the mean times duration) is pooled over the group, the
    mean of unbiased estimates, and each window gets density / duration. A window whose own estimate exceeds its
    group's median by ``OUTLIER_VARIANCE_RATIO`` (beyond the 99.9 % point of F(12, many) = 2.7: a disturbed
    window) keeps its own and is left out of the pool. Groups with fewer than ``min_windows`` keep theirs."""
    out = np.array(variances, dtype=float, copy=True)
    durations = np.asarray(durations, dtype=float)
    for group in set(groups):
        members = np.array([i for i, g in enumerate(groups) if g == group])
        if members.size < min_windows:
            continue
        density = out[members] * durations[members, None]
        quiet = density <= OUTLIER_VARIANCE_RATIO * np.median(density, axis=0)  # the disturbed ones do not pool
        pooled_density = np.sum(density * quiet, axis=0) / np.maximum(quiet.sum(axis=0), 1)
        out[members] = np.where(quiet, pooled_density / durations[members, None], out[members])
    return out


def fit_triad(windows: list[Window], triad: str, options: TriadOptions, passes: int = 3,
              bias_walk: float = 0.0, bias_process: BiasProcess | None = None
              ) -> tuple[TriadCalibration, np.ndarray, LinearFit]:
    """Fit one triad ('gyro' or 'accel'). Returns the calibration (bias = the test's mean, at the windows'
    temperature; no thermal terms), the g-sensitivity (zeros for the accel or when not estimated) and the fit.
    ``bias_process``: the unit class' bias wander (imu_bias_process.py), which the fit then carries as
    correlated noise; else ``bias_walk``: a random walk of that variance rate ([u]^2/s), 0 = a constant bias."""
    if not windows:
        raise ValueError(f"{triad}: no windows to fit")
    order = np.argsort([w.t_start_ns for w in windows], kind="stable")
    windows = [windows[i] for i in order]
    inputs = np.array([w.rate if triad == "gyro" else w.force for w in windows])
    forces = np.array([w.force for w in windows])
    outputs = np.array([w.gyro if triad == "gyro" else w.accel for w in windows])
    variances = np.maximum(np.array([w.gyro_var if triad == "gyro" else w.accel_var for w in windows]), 1e-30)
    times = np.array([w.t_start_ns * 1e-9 for w in windows])
    durations = np.array([w.duration_s for w in windows])
    if options.pool_noise:
        variances = pooled_variances(variances, durations, [_noise_group(w) for w in windows])
    lever, lever_names = lever_arm_columns(windows) if triad == "accel" else (np.zeros((len(windows), 3, 0)), [])
    u = inputs.copy()
    # the lever arm's correction is felt through M (lever_arm_columns): the previous pass' M, first the fixed one
    matrix = np.eye(3) if options.fixed_matrix is None else np.asarray(options.fixed_matrix, dtype=float)
    calibration = TriadCalibration()
    g_sens = np.zeros((3, 3))
    fit: LinearFit | None = None
    for _ in range(max(1, passes)):
        h_list = []
        names: list[str] = []
        for k in range(len(windows)):
            h, names = _rows(inputs[k], u[k], forces[k], options)
            h_list.append(np.concatenate([h[:, :-3], matrix @ lever[k]], axis=1))
        names = names[:-3] + lever_names + names[-3:]
        if bias_process is not None:
            solution, agreement = _solve_process(np.array(h_list), outputs, variances,
                                                 times + 0.5 * durations - times[0],
                                                 float((times + durations).max() - times[0]), bias_process,
                                                 names[:-3], triad)
        else:
            solution, agreement = _solve(np.array(h_list), outputs, variances, times, durations, bias_walk,
                                         names[:-3], triad)
        theta = solution.theta
        calibration, g_sens = _unpack(theta, names, options)
        h_all = np.array(h_list)
        residual = outputs - np.einsum("kip,p->ki", h_all, theta[:-3]) - theta[-3:]
        fit = LinearFit(names=names, theta_rls=solution.theta_rls, theta_batch=theta,
                        covariance=solution.covariance, condition_number=solution.condition,
                        reduced_chi2=solution.chi2, residuals=residual, rls_vs_batch_sigma=agreement)
        m = calibration.matrix
        u = (inputs @ m.T) / np.diag(m)
        matrix = m
    assert fit is not None
    return calibration, g_sens, fit


class UnobservableError(ValueError):
    """The windows leave parameters undetermined (the message names them)."""


def _unpack(theta: np.ndarray, names: list[str], options: TriadOptions) -> tuple[TriadCalibration, np.ndarray]:
    value = dict(zip(names, theta))
    axes = "xyz"
    if options.fixed_matrix is None:
        matrix = np.array([[value[f"M{axes[i]}{axes[j]}"] for j in range(3)] for i in range(3)])
    else:
        ratio = options.fixed_matrix / np.diag(options.fixed_matrix)[:, None]
        diag = np.array([value[f"M{a}{a}"] for a in axes])
        matrix = ratio * diag[:, None]
        for i, j in FREE_PAIRS if options.free_misalignment else ():
            matrix[i, j] += value[f"dM{axes[i]}{axes[j]}"]
    cal = TriadCalibration(
        matrix=matrix,
        bias=np.array([value[f"b{a}"] for a in axes]),
        asymmetry=np.array([value.get(f"a{a}", 0.0) for a in axes]),
        nonlinearity=np.array([value.get(f"n{a}", 0.0) for a in axes]),
    )
    g = np.zeros((3, 3))
    if options.g_sensitivity:
        g = np.array([[value[f"G{axes[i]}{axes[j]}"] for j in range(3)] for i in range(3)])
    return cal, g


@dataclass
class CalibrationFit:
    calibration: ImuCalibration
    gyro: LinearFit
    accel: LinearFit
    g_sensitivity_identified: np.ndarray = field(default_factory=lambda: np.zeros((3, 3), dtype=bool))


def accel_windows(windows: list[Window], accel_from_spins: bool) -> list[Window]:
    """The windows the accelerometer is fitted from: all, or the statics alone unless ``accel_from_spins`` (a spin
    off the table's axis carries w^2 r of centripetal force: valid when its window's force has the nominal lever
    arm's and the fit its correction, ``Window.lever_arm_free``)."""
    return windows if accel_from_spins else [w for w in windows if w.kind == "static"]


def fit_imu(windows: list[Window], reference_c: float = 25.0, g_sensitivity: bool = True,
            gyro_bias_walk: float = 0.0, accel_bias_walk: float = 0.0, accel_from_spins: bool = True,
            gyro_process: BiasProcess | None = None, accel_process: BiasProcess | None = None
            ) -> CalibrationFit:
    """Both triads from the same windows. Bias walks in [u]^2/s, or the unit class' bias processes (which take
    precedence). The accelerometer uses the static windows, and the spin windows too when ``accel_from_spins``
    (``accel_windows``)."""
    accel_cal, _, accel_fit = fit_triad(accel_windows(windows, accel_from_spins), "accel", TriadOptions(),
                                        bias_walk=accel_bias_walk, bias_process=accel_process)
    gyro_cal, g_sens, gyro_fit = fit_triad(windows, "gyro", TriadOptions(g_sensitivity=g_sensitivity),
                                           bias_walk=gyro_bias_walk, bias_process=gyro_process)
    temps = np.array([w.temperature_c for w in windows], dtype=float)
    temperature = float(np.nanmean(temps)) if np.isfinite(temps).any() else reference_c
    calibration = ImuCalibration(gyro=gyro_cal, accel=accel_cal, g_sensitivity=g_sens,
                                 temperature_c=temperature, reference_c=reference_c)
    identified = np.full((3, 3), g_sensitivity)
    return CalibrationFit(calibration=calibration, gyro=gyro_fit, accel=accel_fit,
                          g_sensitivity_identified=identified)


def predict(calibration: ImuCalibration, window: Window) -> tuple[np.ndarray, np.ndarray]:
    """Model outputs (gyro, accel means) for a window's reference input, at the calibration's own bias."""
    accel = calibration.accel.forward(window.force[None, :])[0] + calibration.accel.bias
    gyro = (calibration.gyro.forward(window.rate[None, :])[0] + calibration.g_sensitivity @ window.force
            + calibration.gyro.bias)
    return gyro, accel
