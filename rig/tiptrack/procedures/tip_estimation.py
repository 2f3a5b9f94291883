"""The two estimators of the tip calibration, as pure functions of recorded data (rig/tiptrack/procedures/tip_calibration.py
runs the station; docs/procedures-trial.md has the derivations in full).

**From the IMU** (thesis §2.2.3, eq. 2.23-2.27). With the tip P fixed in the divot, a_P = 0, and eq. 2.23 solved
for the accelerometer reads, in body axes, with r = r_P/A = -r_A/P the lever arm IMU -> tip,

    f(t) = -C(t)^T g_n - a_t - a_n,   a_t = omega' x r  (eq. 2.24),   a_n = omega x (omega x r)  (eq. 2.25)

i.e. f + C^T g_n = -([omega' x] + [omega x]^2) r: linear in r once the attitude C (to remove gravity), omega and
omega' are known. The thesis expands the same terms in the tool's Euler angles with |r| = L (eq. 2.26-2.27: the
coning and the sculling/rotation parts); here r is a free 3-vector, which the cone plus the roll/pitch swings
and the twist about the axis make observable in all three components.
- omega and f are the interval means dtheta/h and dv/h (calibrated with the tool's IMU model), smoothed and
  differentiated by a Savitzky-Golay filter (thesis: "the data is smoothed before derivation"): without
  smoothing the noise of a differentiated gyro (0.5 rad/s^2 per sample) in the regressor would bias r towards
  zero by ~4 % at 0.5 Hz pivoting (errors in variables); a 0.21 s quartic window cuts the derivative's noise
  ~8-fold (the bias to ~0.05 %) and passes the 0.5-0.9 Hz pivoting with negligible distortion.
- The sensors' bandwidth filters (3DM-GX1: 2nd-order low-pass, gyro 30 Hz, accelerometer 45 Hz) delay each
  signal by its group delay (7.5 vs 5 ms near DC); the tangential and centripetal terms then no longer line up
  with the specific force (a 0.04 m/s^2 residual and ~1 mm error at 1 Hz pivoting). Each signal is advanced by
  its filter's group delay, measured once from the model itself (``sensor_delays_s``).
- C(t): levelled from the static start (roll and pitch from the mean specific force, yaw 0: gravity does not
  see it), gyro bias from the same static mean, then the gyros integrated (exact rotation-vector steps).
- The residual attitude error psi (nav, small) of that integration leaks gravity into the regressand:
  C^T g = C_hat^T g + C_hat^T [g x] psi. It is modelled as psi(t) = psi_0 + G(t) beta with G(t) = int C_hat dt
  (an initial levelling error and a residual gyro bias beta), and an accelerometer bias b_a is added.
- The 3DM-GX1's biases wander within tens of seconds (0.2 mg and 0.02 deg/s at its 15 s Allan floor). Divided by
  the pivot's omega^2 (1-4 rad^2/s^2), a constant-bias fit turns 0.2 mg of wander into ~1 mm of r, and the same
  seed scattered 0.3-1.9 mm from run to run. So b_a is piecewise linear in time (knots every 10 s) and beta
  piecewise constant (5 s segments, G_j integrating C_hat over segment j only): the wander is slow against the
  0.5-0.9 Hz pivoting that carries r, so it separates. On the recorded runs of the production fixture this took
  the error from 0.33 / 0.43 / 1.69 / 1.75 mm to 0.14 / 0.13 / 0.85 / 0.74 mm.
  Unknowns [r (3), b_a knots (3 K), psi_0 x/y (2), beta (3 per segment)] solve one linear least squares; the
  covariance is the residual variance times (A^T A)^-1 (white-residual approximation; the smoothing correlates
  neighbouring rows, so the LS sigma is scaled by the square root of the filter's noise-equivalent number of samples).

**From the cameras** (the standard pivot calibration): the shaft marker moves on a sphere about the pivot,
|m_k - c|^2 = rho^2. The algebraic fit |m|^2 = 2 m.c + (rho^2 - |c|^2) is linear in (c, rho^2 - |c|^2); a few
Gauss-Newton steps on the geometric residual |m_k - c| - rho refine it. c is the pivot point (the tip in the
divot, nav), rho the tip -> shaft-marker distance; the tip marker's mean position checks c directly.
"""

from __future__ import annotations

from collections.abc import Callable

import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter

GRAVITY_M_S2 = 9.80665


def _skew(v: np.ndarray) -> np.ndarray:
    """(n, 3) -> (n, 3, 3) cross-product matrices."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def _rotation(rotvec: np.ndarray) -> np.ndarray:
    """exp([r x]) for rows of r (Rodrigues)."""
    angle = np.linalg.norm(rotvec, axis=-1)
    small = angle < 1e-12
    safe = np.where(small, 1.0, angle)
    k = _skew(rotvec / safe[..., None])
    s = np.where(small, 0.0, np.sin(angle))[..., None, None]
    c = np.where(small, 0.0, 1.0 - np.cos(angle))[..., None, None]
    eye = np.broadcast_to(np.eye(3), k.shape)
    out = eye + s * k + c * (k @ k)
    return np.where(small[..., None, None], eye + _skew(rotvec), out)


def level_attitude(mean_force_b: np.ndarray) -> np.ndarray:
    """C_nb with yaw 0 from the mean specific force at rest (f = -C^T g_n)."""
    f = np.asarray(mean_force_b, dtype=float)
    roll = math.atan2(-f[1], -f[2])
    pitch = math.atan2(f[0], math.hypot(f[1], f[2]))
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return ry @ rx


def integrate_attitude(c0: np.ndarray, dtheta: np.ndarray) -> np.ndarray:
    """C_k = C_{k-1} exp([dtheta_k x]) for every increment; returns (n, 3, 3), C after each increment."""
    steps = _rotation(dtheta)
    out = np.empty_like(steps)
    c = np.asarray(c0, dtype=float)
    for k in range(steps.shape[0]):
        c = c @ steps[k]
        out[k] = c
    # re-orthonormalise once at the end of long runs is unnecessary: each step is an exact rotation
    return out


def _block_jackknife(a: np.ndarray, b: np.ndarray, rows: int, blocks: int) -> np.ndarray | None:
    """The delete-a-block jackknife covariance of r over ``blocks`` contiguous stretches of time (None for fewer
    than 3): it sees the slow, correlated errors the white-noise covariance does not."""
    if blocks < 3:
        return None
    bounds = np.linspace(0, rows, blocks + 1).astype(int)
    replicates = []
    for k in range(blocks):
        keep = np.ones(rows, dtype=bool)
        keep[bounds[k]:bounds[k + 1]] = False
        keep3 = np.repeat(keep, 3)
        a_k = a[keep3]
        used = np.flatnonzero(np.any(a_k != 0.0, axis=0))  # a bias piece wholly in the left-out block drops out
        scale = np.linalg.norm(a_k[:, used], axis=0)
        solution, *_ = np.linalg.lstsq(a_k[:, used] / scale, b[keep3], rcond=None)
        full = np.zeros(a.shape[1])
        full[used] = solution / scale
        replicates.append(full[0:3])
    r = np.asarray(replicates)
    d = r - r.mean(axis=0)
    return (blocks - 1) / blocks * d.T @ d


@dataclass(frozen=True)
class ImuTipEstimate:
    tip_offset_b: np.ndarray  # r, IMU origin -> tip, body axes (m)
    covariance: np.ndarray  # 3x3, m^2
    accel_bias_b: np.ndarray
    residual_rms_m_s2: float
    condition_number: float
    samples: int
    peak_rate_rad_s: float

    @property
    def sigma_m(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance))


def sensor_delays_s(spec_name: str = "3dm-gx1", rate_hz: float | None = None, probe_hz: float = 0.5
                    ) -> tuple[float, float]:
    """Group delays (s) of the gyro and accelerometer bandwidth filters near DC, measured by passing a slow
    sinusoid through the IMU model with only its bandwidth switched on (phase lag / angular frequency)."""
    from tiptrack import _core
    from tiptrack.imu_specs import load_spec

    spec = load_spec(spec_name)
    rate = float(rate_hz or spec.sample_rate_hz)
    h = 1.0 / rate
    off = dict(white_noise=False, bias_drift=False, deterministic=False, thermal=False, quantization=False,
               saturation=False, bandwidth=True)
    model = _core.ImuErrorModel(spec, _core.ImuParameters.ideal(), _core.ErrorSwitches(**off), 0)
    t = np.arange(1, int(20.0 / probe_hz * rate) + 1) * h
    w = 2.0 * math.pi * probe_hz
    # interval means of sin(w t): exact increments
    inc = (np.cos(w * (t - h)) - np.cos(w * t)) / w
    signal = np.stack([inc, inc, inc], axis=1) * 0.1
    out = model.measure(signal, signal * 10.0, np.full(t.shape[0], h), np.full(t.shape[0], 25.0))
    keep = t > 5.0 / probe_hz
    delays = []
    for key, ref in (("dtheta", signal), ("dvel", signal * 10.0)):
        y = np.asarray(out[key])[keep, 0]
        x = ref[keep, 0]
        phase = np.angle(np.sum(y * np.exp(-1j * w * t[keep])) / np.sum(x * np.exp(-1j * w * t[keep])))
        delays.append(-phase / w)
    return float(delays[0]), float(delays[1])


def bandwidth_filter(spec_name: str = "3dm-gx1", rate_hz: float | None = None, sensor: str = "gyro"
                     ) -> Callable[[np.ndarray], np.ndarray]:
    """A triad's bandwidth filter as the IMU's data sheet (its spec) gives it (``sensor``: 'gyro' or 'accel'): a
    function taking increments (n, 3), one per sample from rest, to what the filter makes of them. Its delay
    depends on frequency (a few milliseconds more at the tremor's 10-17 Hz than near DC, for the 3DM-GX1's
    30 Hz gyros), which a single delay cannot stand for when the stage's clock is aligned to the gyros by
    their tremor."""
    from tiptrack import _core
    from tiptrack.imu_specs import load_spec

    if sensor not in ("gyro", "accel"):
        raise ValueError(f"sensor is 'gyro' or 'accel', not {sensor!r}")
    spec = load_spec(spec_name)
    rate = float(rate_hz or spec.sample_rate_hz)
    off = dict(white_noise=False, bias_drift=False, deterministic=False, thermal=False, quantization=False,
               saturation=False, bandwidth=True)

    def apply(increments: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(increments, dtype=float)
        zero = np.zeros_like(x)
        model = _core.ImuErrorModel(spec, _core.ImuParameters.ideal(), _core.ErrorSwitches(**off), 0)
        gyro, accel = (x, zero) if sensor == "gyro" else (zero, x)
        out = model.measure(gyro, accel, np.full(x.shape[0], 1.0 / rate), np.full(x.shape[0], 25.0))
        return np.asarray(out["dtheta" if sensor == "gyro" else "dvel"])

    return apply


def gyro_bandwidth_filter(spec_name: str = "3dm-gx1", rate_hz: float | None = None
                          ) -> Callable[[np.ndarray], np.ndarray]:
    """The gyros' bandwidth filter (bandwidth_filter)."""
    return bandwidth_filter(spec_name, rate_hz, "gyro")


def _advance(signal: np.ndarray, dt_s: float, delay_s: float) -> np.ndarray:
    """signal(t + delay) on the same grid (linear interpolation; the ends hold)."""
    if delay_s == 0.0:
        return signal
    t = np.arange(signal.shape[0]) * dt_s
    return np.stack([np.interp(t + delay_s, t, signal[:, i]) for i in range(signal.shape[1])], axis=1)


def _hat_basis(t_s: np.ndarray, knot_s: float) -> np.ndarray:
    """Piecewise-linear ("hat") basis over t_s with knots every knot_s from t_s[0]: (n, K), rows sum to 1."""
    knots = t_s[0] + knot_s * np.arange(max(2, int(math.ceil((t_s[-1] - t_s[0]) / knot_s)) + 1))
    position = np.clip((t_s - knots[0]) / knot_s, 0.0, knots.size - 1.0)
    lower = np.minimum(np.floor(position).astype(int), knots.size - 2)
    frac = position - lower
    basis = np.zeros((t_s.size, knots.size))
    basis[np.arange(t_s.size), lower] = 1.0 - frac
    basis[np.arange(t_s.size), lower + 1] = frac
    return basis


def estimate_tip_from_imu(dtheta: np.ndarray, dvel: np.ndarray, dt_s: float, static_s: float,
                          window_s: float = 0.21, order: int = 4, gravity_m_s2: float = GRAVITY_M_S2,
                          delays_s: tuple[float, float] = (0.0, 0.0), accel_bias_knot_s: float | None = 10.0,
                          gyro_bias_segment_s: float | None = 5.0, jackknife_blocks: int = 6) -> ImuTipEstimate:
    """r from calibrated increments recorded with the tip in the divot: the first ``static_s`` still (the
    levelling), then pivoting; ``delays_s`` = the (gyro, accelerometer) filter delays to undo. The
    accelerometer bias is piecewise linear with knots every ``accel_bias_knot_s`` and the residual gyro bias
    piecewise constant over ``gyro_bias_segment_s`` (None: constant over the record). See the module text.

    The covariance is the larger of the least-squares one (white residuals, the smoothing's correlation counted)
    and the delete-a-block jackknife's over ``jackknife_blocks`` stretches of time (0: none). The first alone is
    honest across the tool axis but not along it: over eight emulated units its z-scores had an RMS of 3.4 along
    the axis (one unit -8.5, its axial error 0.71 mm against a sigma of 0.084 mm), where the residual's slow
    parts (the accelerometer's bias wander beyond the knots) move the axial length; with six blocks the RMS is
    0.95 / 0.64 / 1.01 per axis (tools/bench/bench_tip_imu.py)."""
    dtheta = _advance(np.asarray(dtheta, dtype=float), dt_s, delays_s[0])
    dvel = _advance(np.asarray(dvel, dtype=float), dt_s, delays_s[1])
    n = dtheta.shape[0]
    static = int(math.floor(static_s / dt_s)) - int(math.ceil(0.2 / dt_s))  # leave the ramp's first instant out
    if static < int(0.5 / dt_s):
        raise ValueError(f"the static start must be at least 0.7 s long, got {static_s!r} s")
    window = int(round(window_s / dt_s)) | 1
    if n < static + 4 * window:
        raise ValueError(f"too few samples ({n}) for a pivot of {static_s} s static plus motion")
    rate = dtheta / dt_s
    force = dvel / dt_s
    gyro_bias = rate[:static].mean(axis=0)
    c0 = level_attitude(force[:static].mean(axis=0))
    # attitude at each interval's midpoint: C_{k-1} exp(dtheta_k / 2)
    corrected = dtheta - gyro_bias * dt_s
    c_end = integrate_attitude(c0, corrected)
    c_start = np.concatenate([c0[None], c_end[:-1]])
    c_mid = c_start @ _rotation(0.5 * corrected)
    omega = savgol_filter(rate - gyro_bias, window, order, axis=0)
    omega_dot = savgol_filter(rate - gyro_bias, window, order, deriv=1, delta=dt_s, axis=0)
    f = savgol_filter(force, window, order, axis=0)
    g_n = np.array([0.0, 0.0, gravity_m_s2])
    # rows used: after the smoothing edge, from the static part's second half on (it anchors b_a and psi_0)
    first = max(window, static // 2)
    last = n - window
    sel = slice(first, last)
    c = c_mid[sel]
    w, wd = omega[sel], omega_dot[sel]
    m = _skew(wd) + _skew(w) @ _skew(w)
    y = f[sel] + np.einsum("nji,j->ni", c, g_n)  # = -M r + b_a - C^T [g x] psi
    g_skew = _skew(g_n[None])[0]
    ct_g = np.einsum("nji,jk->nik", c, g_skew)  # C^T [g x]
    rows = y.shape[0]
    t_rows = np.arange(n)[sel] * dt_s
    bias_basis = _hat_basis(t_rows, accel_bias_knot_s) if accel_bias_knot_s else np.ones((rows, 1))
    # G_j(t) = int over segment j (up to t) of C_hat dt: psi(t) = psi_0 + sum_j G_j(t) beta_j
    t_all = np.arange(n) * dt_s
    segments = (np.floor(t_all / gyro_bias_segment_s).astype(int) if gyro_bias_segment_s
                else np.zeros(n, dtype=int))
    blocks = [-m]
    blocks += [bias_basis[:, j, None, None] * np.eye(3)[None] for j in range(bias_basis.shape[1])]
    blocks.append(-ct_g[:, :, 0:2])
    for j in np.unique(segments):
        integral = np.cumsum(c_mid * (segments == j)[:, None, None], axis=0) * dt_s
        blocks.append(-ct_g @ integral[sel])
    a = np.concatenate(blocks, axis=2)
    unknowns = a.shape[2]
    a = a.reshape(rows * 3, unknowns)
    b = y.reshape(rows * 3)
    scale = np.linalg.norm(a, axis=0)
    scale[scale == 0] = 1.0
    solution, _, _, singular = np.linalg.lstsq(a / scale, b, rcond=None)
    x = solution / scale
    residual = b - a @ x
    dof = max(1, b.shape[0] - unknowns)
    sigma2 = float(residual @ residual) / dof
    # the smoothing makes about `window / (noise-equivalent width)` consecutive rows carry the same noise
    nen = float(1.0 / np.sum(savgol_filter(np.eye(window)[window // 2], window, order) ** 2))
    covariance = sigma2 * nen * np.linalg.inv((a / scale).T @ (a / scale)) / np.outer(scale, scale)
    jackknife = _block_jackknife(a, b, rows, jackknife_blocks)
    return ImuTipEstimate(
        tip_offset_b=x[0:3].copy(),
        covariance=np.maximum(covariance[0:3, 0:3], jackknife) if jackknife is not None else covariance[0:3, 0:3].copy(),
        accel_bias_b=(bias_basis.mean(axis=0) @ x[3:3 + 3 * bias_basis.shape[1]].reshape(-1, 3)).copy(),
        residual_rms_m_s2=math.sqrt(float(residual @ residual) / b.shape[0]),
        condition_number=float(singular[0] / singular[-1]),
        samples=rows,
        peak_rate_rad_s=float(np.max(np.linalg.norm(w, axis=1))),
    )


@dataclass(frozen=True)
class PivotFit:
    pivot_n: np.ndarray  # sphere centre (nav, m)
    radius_m: float  # tip -> shaft marker
    covariance: np.ndarray  # 4x4 over (c, rho)
    residual_rms_m: float
    points: int
    spread_rad: float  # angular spread of the marker about the pivot (conditioning)

    @property
    def pivot_sigma_m(self) -> np.ndarray:
        return np.sqrt(np.diag(self.covariance)[:3])

    @property
    def radius_sigma_m(self) -> float:
        return float(math.sqrt(self.covariance[3, 3]))


def fit_pivot_sphere(points: np.ndarray, iterations: int = 5) -> PivotFit:
    """The standard pivot calibration on marker positions (n, 3): algebraic sphere fit, then Gauss-Newton on
    the geometric residuals."""
    p = np.asarray(points, dtype=float)
    p = p[np.all(np.isfinite(p), axis=1)]
    if p.shape[0] < 10:
        raise ValueError(f"a pivot fit needs at least 10 marker positions, got {p.shape[0]}")
    origin = p.mean(axis=0)
    q = p - origin
    a = np.hstack([2.0 * q, np.ones((q.shape[0], 1))])
    sol, *_ = np.linalg.lstsq(a, np.einsum("ni,ni->n", q, q), rcond=None)
    c = sol[:3]
    rho = math.sqrt(max(sol[3] + c @ c, 0.0))
    for _ in range(iterations):
        d = q - c
        dist = np.linalg.norm(d, axis=1)
        residual = dist - rho
        jac = np.hstack([-d / dist[:, None], -np.ones((q.shape[0], 1))])
        step, *_ = np.linalg.lstsq(jac, -residual, rcond=None)
        c = c + step[:3]
        rho += step[3]
        if np.max(np.abs(step)) < 1e-12:
            break
    d = q - c
    dist = np.linalg.norm(d, axis=1)
    residual = dist - rho
    jac = np.hstack([-d / dist[:, None], -np.ones((q.shape[0], 1))])
    sigma2 = float(residual @ residual) / max(1, q.shape[0] - 4)
    covariance = sigma2 * np.linalg.inv(jac.T @ jac)
    directions = d / dist[:, None]
    mean_direction = directions.mean(axis=0)
    spread = float(np.arccos(np.clip(np.min(directions @ (mean_direction / np.linalg.norm(mean_direction))), -1, 1)))
    return PivotFit(c + origin, float(rho), covariance, math.sqrt(float(residual @ residual) / q.shape[0]),
                    int(q.shape[0]), spread)
