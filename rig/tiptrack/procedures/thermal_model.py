"""Temperature models of bias and scale factor (thesis §2.1.3): per axis a polynomial in the sensor temperature
about the reference, plus a dT/dt term for hysteresis, fitted to the per-step (soak) or per-slice (ramp)
estimates.

    value(T, dT/dt) = c0 + c1 (T - T_ref) + ... + c_p (T - T_ref)^p + h dT/dt

The order p (1..``max_order``, at most the core's 3) is chosen by cross-validation: the points are cut into
contiguous folds in temperature order (leave-one-out for few points), each fold is predicted from a fit to
the others, and the order with the least RMS prediction error wins (ties to the lower order within 2 %).
The hysteresis term is fitted only when the data's dT/dt spreads enough to tell it from the polynomial
(``min_rate_spread_c_per_min``; a soak, at dT/dt ~ 0, does not), and is otherwise fixed at zero and reported so.
A model is refused (``ThermalModelError``) when the temperature span is below ``min_span_c``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tiptrack.errors import TipTrackError
from tiptrack.procedures.imu_calibration_model import THERMAL_ORDER, ImuCalibration, ThermalCoefficients


class ThermalModelError(TipTrackError):
    """The data cannot support a temperature model (the message says why and what to change)."""


@dataclass(frozen=True)
class ThermalModelConfig:
    reference_c: float = 25.0
    max_order: int = THERMAL_ORDER
    min_span_c: float = 30.0
    folds: int = 6
    min_rate_spread_c_per_min: float = 0.2
    # Nuisance terms of the bias in time (polynomial of this order in hours, fitted jointly and left out of the
    # model): the unit's in-run drift over a soak of hours (the 3DM-GX1's rate random walk alone reaches
    # ~0.06 deg/s over 6 h). Identifiable when time and temperature are not correlated (the soak's interleaved
    # steps); 0 for the ramp, whose temperature and rate are functions of time.
    drift_order: int = 0


@dataclass
class AxisModel:
    coefficients: np.ndarray  # c0..c_p about the reference
    hysteresis: float  # per degC/s
    order: int
    cv_rms: dict[int, float]
    hysteresis_fitted: bool
    reference_c: float
    # covariance of [c0..c_p, h (when fitted)] from the fit: (A^T W A)^-1 times the residuals' reduced chi^2
    # (the points' scatter, wander included, measured by the fit itself) and their autocorrelation's inflation
    # (points in time order); None: not known
    covariance: np.ndarray | None = None

    def sigma_at(self, temperature_c: np.ndarray, rate_c_s: np.ndarray | None = None) -> np.ndarray:
        """Standard uncertainty of the model's value at each temperature (and rate), from ``covariance``."""
        if self.covariance is None:
            raise ThermalModelError("the thermal model carries no covariance (fitted before it was recorded)")
        d = np.atleast_1d(np.asarray(temperature_c, dtype=float)) - self.reference_c
        columns = [d**k for k in range(self.order + 1)]
        if self.hysteresis_fitted:
            columns.append(np.zeros_like(d) if rate_c_s is None else np.broadcast_to(rate_c_s, d.shape))
        g = np.stack(columns, axis=1)
        return np.sqrt(np.maximum(np.einsum("ki,ij,kj->k", g, self.covariance, g), 0.0))

    def __call__(self, temperature_c: np.ndarray, rate_c_s: np.ndarray | None = None) -> np.ndarray:
        d = np.asarray(temperature_c, dtype=float) - self.reference_c
        out = np.polynomial.polynomial.polyval(d, self.coefficients)
        if rate_c_s is not None:
            out = out + self.hysteresis * np.asarray(rate_c_s, dtype=float)
        return out


def _design(d: np.ndarray, rate: np.ndarray, order: int, hysteresis: bool, drift: np.ndarray | None = None
            ) -> np.ndarray:
    """Columns: d^0..d^order, then the rate (hysteresis), then the drift columns (nuisance, time)."""
    columns = [d**k for k in range(order + 1)]
    if hysteresis:
        columns.append(rate)
    if drift is not None:
        columns.extend(drift.T)
    return np.stack(columns, axis=1)


def _fit(d: np.ndarray, rate: np.ndarray, y: np.ndarray, w: np.ndarray, order: int, hysteresis: bool,
         drift: np.ndarray | None = None) -> np.ndarray:
    a = _design(d, rate, order, hysteresis, drift) * np.sqrt(w)[:, None]
    return np.linalg.lstsq(a, y * np.sqrt(w), rcond=None)[0]


def _drift_columns(time_s: np.ndarray | None, order: int) -> np.ndarray | None:
    if time_s is None or order <= 0:
        return None
    hours = (np.asarray(time_s, dtype=float) - float(np.mean(time_s))) / 3600.0
    return np.stack([hours**k for k in range(1, order + 1)], axis=1)


def fit_axis(temperature_c: np.ndarray, rate_c_s: np.ndarray, value: np.ndarray, weight: np.ndarray | None,
             config: ThermalModelConfig, what: str, time_s: np.ndarray | None = None) -> AxisModel:
    """The order by cross-validation (folds = stretches of the test in time); with ``time_s`` and
    ``config.drift_order`` the drift terms are fitted alongside and left out of the model."""
    t = np.asarray(temperature_c, dtype=float)
    rate = np.asarray(rate_c_s, dtype=float)
    y = np.asarray(value, dtype=float)
    w = np.ones_like(y) if weight is None else np.asarray(weight, dtype=float)
    span = float(np.ptp(t)) if t.size else 0.0
    if span < config.min_span_c:
        raise ThermalModelError(
            f"{what}: the temperature span {span:.1f} degC ({t.min() if t.size else float('nan'):.1f} to "
            f"{t.max() if t.size else float('nan'):.1f} degC) is below the {config.min_span_c:g} degC a temperature "
            f"model needs; extend the steps or the ramp")
    d = t - config.reference_c
    hysteresis = bool(np.ptp(rate) * 60.0 >= config.min_rate_spread_c_per_min)
    drift = _drift_columns(time_s, config.drift_order)
    extra = (1 if hysteresis else 0) + (0 if drift is None else drift.shape[1])
    order_max = min(config.max_order, THERMAL_ORDER)
    order_max = max(1, min(order_max, t.size - 2 - extra))
    by_t = np.argsort(t, kind="stable")
    folds = min(config.folds, t.size)
    # contiguous runs of the points in time order, so that a fold is a stretch of the test (its drift with it)
    fold_of = np.empty(t.size, dtype=int)
    fold_of[np.arange(t.size)] = (np.arange(t.size) * folds) // t.size
    if t.size <= config.folds:
        fold_of[by_t] = np.arange(t.size)
    cv: dict[int, float] = {}
    for order in range(1, order_max + 1):
        errors = []
        for f in range(folds):
            test = fold_of == f
            train = ~test
            if train.sum() < order + 1 + extra + 1:
                continue
            part = None if drift is None else drift[train]
            beta = _fit(d[train], rate[train], y[train], w[train], order, hysteresis, part)
            pred = _design(d[test], rate[test], order, hysteresis, None if drift is None else drift[test]) @ beta
            errors.append((y[test] - pred) ** 2)
        cv[order] = float(np.sqrt(np.mean(np.concatenate(errors)))) if errors else float("inf")
    best = min(cv.values())
    order = min(o for o, e in cv.items() if e <= 1.02 * best)
    beta = _fit(d, rate, y, w, order, hysteresis, drift)
    coefficients = beta[: order + 1]
    return AxisModel(coefficients=coefficients, hysteresis=float(beta[order + 1]) if hysteresis else 0.0, order=order,
                     cv_rms=cv, hysteresis_fitted=hysteresis, reference_c=config.reference_c,
                     covariance=_covariance(d, rate, y, w, order, hysteresis, drift, beta))


def _covariance(d: np.ndarray, rate: np.ndarray, y: np.ndarray, w: np.ndarray, order: int, hysteresis: bool,
                drift: np.ndarray | None, beta: np.ndarray) -> np.ndarray:
    """Covariance of the model's terms (the polynomial and the rate term; the drift terms marginalised): the
    weighted normal matrix' inverse scaled by the residuals' reduced chi^2 (for the default unit weights: their
    variance), so the points' own scatter sets it."""
    a = _design(d, rate, order, hysteresis, drift)
    aw = a * np.sqrt(w)[:, None]
    residual = (y - a @ beta) * np.sqrt(w)
    dof = max(1, y.size - a.shape[1])
    inverse = np.linalg.pinv(aw.T @ aw)
    keep = order + 1 + (1 if hysteresis else 0)
    # neighbours in time share the unit's wander (minutes), so the points are fewer independent ones than they
    # look: the variance is inflated by the residuals' lag-1 autocorrelation rho (points in time order), the
    # AR(1) factor (1 + rho) / (1 - rho), rho clipped to [0, 0.9]
    rho = float(residual[1:] @ residual[:-1] / (residual @ residual)) if residual.size > 2 and residual.any() else 0.0
    rho = min(max(rho, 0.0), 0.9)
    return inverse[:keep, :keep] * float(residual @ residual) / dof * (1.0 + rho) / (1.0 - rho)


@dataclass
class TriadThermalModel:
    bias: list[AxisModel]
    scale: list[AxisModel]

    def bias_at(self, temperature_c: np.ndarray, rate_c_s: np.ndarray | None = None) -> np.ndarray:
        return np.stack([m(temperature_c, rate_c_s) for m in self.bias], axis=-1)

    def scale_at(self, temperature_c: np.ndarray) -> np.ndarray:
        return np.stack([m(temperature_c) for m in self.scale], axis=-1)


@dataclass
class ThermalModel:
    gyro: TriadThermalModel
    accel: TriadThermalModel
    reference_c: float = 25.0
    notes: list[str] = field(default_factory=list)

    def applied_to(self, calibration: ImuCalibration) -> ImuCalibration:
        """The calibration with this temperature model: bias and scale at the reference from the model's c0,
        the thermal coefficients from c1..c3 (the core's bias_temperature / scale_factor_temperature /
        bias_hysteresis), the misalignment, asymmetry, quadratic and g-sensitivity kept."""
        out = ImuCalibration.from_dict(calibration.to_dict())
        out.reference_c = self.reference_c
        for triad, model in (("gyro", self.gyro), ("accel", self.accel)):
            cal = getattr(out, triad)
            thermal = ThermalCoefficients(reference_c=self.reference_c)
            bias0 = np.zeros(3)
            scale0 = np.zeros(3)
            for i in range(3):
                b = model.bias[i]
                bias0[i] = b.coefficients[0]
                thermal.bias[i, : b.order] = b.coefficients[1:]
                thermal.hysteresis[i] = b.hysteresis
                s = model.scale[i]
                scale0[i] = s.coefficients[0]
                thermal.scale[i, : s.order] = s.coefficients[1:]
            ratio = cal.matrix / np.diag(cal.matrix)[:, None]
            cal.matrix = ratio * (1.0 + scale0)[:, None]
            cal.bias = bias0
            cal.thermal = thermal
        return out


def fit_thermal(temperature_c: np.ndarray, rate_c_s: np.ndarray, gyro_bias: np.ndarray, accel_bias: np.ndarray,
                gyro_scale: np.ndarray, accel_scale: np.ndarray, config: ThermalModelConfig,
                weights: dict[str, np.ndarray] | None = None, time_s: np.ndarray | None = None) -> ThermalModel:
    """Per-step arrays (N, and N x 3 for the estimates; scale = diag(M) - 1) -> the model. ``time_s``: the
    steps' times, for the bias' drift terms (``config.drift_order``)."""
    weights = weights or {}
    models = {}
    for triad, bias, scale in (("gyro", gyro_bias, gyro_scale), ("accel", accel_bias, accel_scale)):
        b = [fit_axis(temperature_c, rate_c_s, bias[:, i], None, config, f"{triad} bias {'xyz'[i]}", time_s)
             for i in range(3)]
        zero = np.zeros_like(temperature_c)
        s = [fit_axis(temperature_c, zero, scale[:, i], None, config, f"{triad} scale factor {'xyz'[i]}")
             for i in range(3)]
        models[triad] = TriadThermalModel(bias=b, scale=s)
    notes = []
    if not models["gyro"].bias[0].hysteresis_fitted:
        notes.append("dT/dt term not identifiable (temperature rate too uniform): fixed at zero")
    return ThermalModel(gyro=models["gyro"], accel=models["accel"], reference_c=config.reference_c, notes=notes)
