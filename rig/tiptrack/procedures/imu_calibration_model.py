"""The calibrated IMU model: what the calibration estimates, in a form that maps exactly onto the core's
``ImuParameters`` (core/include/tiptrack/imu/imu_parameters.hpp) and can be applied to raw increments.

Forward model per triad (the core's, imu_error_model.hpp), for the interval-average reference input x (body
axes; rate for the gyro, specific force for the accelerometer):

    u_i = (M x)_i / M_ii                      the input along sensor axis i (misaligned, before scale)
    y   = M x + a * sign(u) * u + n * u^2 + G f (gyro only) + b(T) + h dT/dt

M is the thesis' M / N of eq. 2.3 in forward form (diagonal = 1 + scale factor, off-diagonal = misalignment
times the diagonal). This is exactly the core's model with ``mounting = 0``, ``scale_factor = diag(M) - 1``,
``non_orthogonality_ij = M_ij / M_ii``: the core's ``u = (I + N_o) x`` is then ``(M x)_i / M_ii``. A core unit
with a mounting rotation C converts exactly too (``from_core``): M = diag(1 + k) (I + N_o) C, with the
asymmetry and quadratic terms rescaled by the diagonal of (I + N_o) C so that a u and n u^2 are unchanged.

Thermal terms (``ThermalCoefficients``): b(T) = b_ref + sum_k c_k (T - T_ref)^k, the scale factor
k(T) = k_ref + sum_k s_k (T - T_ref)^k, and the hysteresis h dT/dt; with no thermal model they are zero and
``b_ref``/``M`` are the values at the calibration temperature.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

THERMAL_ORDER = 3  # the core's kThermalOrder (coefficients of dT^1..dT^3)


def _vec(value: Any) -> np.ndarray:
    return np.asarray(value, dtype=float).reshape(3).copy()


def _mat(value: Any) -> np.ndarray:
    return np.asarray(value, dtype=float).reshape(3, 3).copy()


def rotation_from_rotvec(rotvec: np.ndarray) -> np.ndarray:
    """exp([r x]) (Rodrigues)."""
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-300:
        return np.eye(3)
    k = rotvec / angle
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * kx + (1.0 - np.cos(angle)) * kx @ kx


@dataclass
class ThermalCoefficients:
    """Per axis: bias polynomial (columns dT^1..dT^3, [u]/degC^k), scale-factor polynomial (1/degC^k) and the
    hysteresis coefficient ([u] per degC/s), about ``reference_c``."""

    reference_c: float = 25.0
    bias: np.ndarray = field(default_factory=lambda: np.zeros((3, THERMAL_ORDER)))
    scale: np.ndarray = field(default_factory=lambda: np.zeros((3, THERMAL_ORDER)))
    hysteresis: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def bias_delta(self, temperature_c: np.ndarray) -> np.ndarray:
        """N x 3 bias change from the reference temperature."""
        d = np.asarray(temperature_c, dtype=float)[:, None] - self.reference_c
        powers = np.concatenate([d**k for k in range(1, THERMAL_ORDER + 1)], axis=1)  # N x 3
        return powers @ self.bias.T

    def scale_delta(self, temperature_c: np.ndarray) -> np.ndarray:
        d = np.asarray(temperature_c, dtype=float)[:, None] - self.reference_c
        powers = np.concatenate([d**k for k in range(1, THERMAL_ORDER + 1)], axis=1)
        return powers @ self.scale.T


@dataclass
class TriadCalibration:
    """One triad: forward matrix M (3x3), asymmetry a, quadratic n, bias at the reference (``bias``), and the
    thermal terms. SI: rad/s or m/s^2."""

    matrix: np.ndarray = field(default_factory=lambda: np.eye(3))
    bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    asymmetry: np.ndarray = field(default_factory=lambda: np.zeros(3))
    nonlinearity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    thermal: ThermalCoefficients = field(default_factory=ThermalCoefficients)

    @property
    def scale_factor(self) -> np.ndarray:
        """diag(M) - 1 (the linear scale-factor error at the reference temperature)."""
        return np.diag(self.matrix) - 1.0

    @property
    def misalignment(self) -> np.ndarray:
        """M_ij / M_ii off the diagonal (rad), zero on it."""
        out = self.matrix / np.diag(self.matrix)[:, None]
        np.fill_diagonal(out, 0.0)
        return out

    def matrix_at(self, temperature_c: float) -> np.ndarray:
        """M with its diagonal at a temperature (the thermal scale-factor terms applied)."""
        gain = np.diag(self.matrix) + self.thermal.scale_delta(np.array([temperature_c]))[0]
        return (self.misalignment + np.eye(3)) * gain[:, None]

    def forward(self, x: np.ndarray, temperature_c: np.ndarray | None = None) -> np.ndarray:
        """Sensed value (before bias) for reference inputs x (N x 3)."""
        x = np.atleast_2d(x)
        gain = np.diag(self.matrix)
        if temperature_c is not None:
            gain = gain[None, :] + self.thermal.scale_delta(temperature_c)
        else:
            gain = np.broadcast_to(gain, x.shape)
        u = x @ self.misalignment.T + x  # (I + N_o) x
        return gain * u + self.asymmetry * np.abs(u) + self.nonlinearity * u * u

    def unscale(self, s: np.ndarray, temperature_c: np.ndarray | None) -> np.ndarray:
        """Invert ``forward`` for sensed values s (N x 3): per axis the root of n u^2 + g u - s = 0 nearest s / g
        (the core's unscale), then x = (I + N_o)^-1 u."""
        gain = np.diag(self.matrix)
        gain = gain[None, :] + (self.thermal.scale_delta(temperature_c) if temperature_c is not None else 0.0)
        g = gain + np.where(s >= 0.0, self.asymmetry, -self.asymmetry)
        disc = np.maximum(0.0, g * g + 4.0 * self.nonlinearity * s)
        u = 2.0 * s / (g + np.sqrt(disc))
        return np.linalg.solve(np.eye(3) + self.misalignment, u.T).T

    def bias_at(self, temperature_c: np.ndarray, temperature_rate_c_s: np.ndarray | None = None) -> np.ndarray:
        t = np.asarray(temperature_c, dtype=float)
        out = self.bias[None, :] + self.thermal.bias_delta(t)
        if temperature_rate_c_s is not None:
            out = out + np.asarray(temperature_rate_c_s, dtype=float)[:, None] * self.thermal.hysteresis
        return out

    # --- the core's representation (ImuParameters.to_dict() layout) ---
    def to_core_dict(self) -> dict[str, np.ndarray]:
        return {
            "turn_on_bias": self.bias.copy(),
            "scale_factor": self.scale_factor,
            "asymmetry": self.asymmetry.copy(),
            "nonlinearity": self.nonlinearity.copy(),
            "non_orthogonality": self.misalignment,
            "mounting": np.zeros(3),
            "bias_temperature": self.thermal.bias.copy(),
            "scale_factor_temperature": self.thermal.scale.copy(),
            "bias_hysteresis": self.thermal.hysteresis.copy(),
        }

    @staticmethod
    def from_core_dict(d: dict[str, Any], reference_c: float) -> TriadCalibration:
        axis_map = (np.eye(3) + _mat(d["non_orthogonality"])) @ rotation_from_rotvec(_vec(d["mounting"])).T
        a_ii = np.diag(axis_map)
        matrix = np.diag(1.0 + _vec(d["scale_factor"])) @ axis_map
        thermal = ThermalCoefficients(
            reference_c=reference_c,
            bias=np.asarray(d["bias_temperature"], dtype=float).reshape(3, THERMAL_ORDER).copy(),
            # the core's thermal gain multiplies (A x)_i = A_ii u_i
            scale=np.asarray(d["scale_factor_temperature"], dtype=float).reshape(3, THERMAL_ORDER) * a_ii[:, None],
            hysteresis=_vec(d["bias_hysteresis"]),
        )
        return TriadCalibration(
            matrix=matrix,
            bias=_vec(d["turn_on_bias"]),
            asymmetry=_vec(d["asymmetry"]) * a_ii,
            nonlinearity=_vec(d["nonlinearity"]) * a_ii**2,
            thermal=thermal,
        )


@dataclass
class ImuCalibration:
    """The calibrated IMU model: both triads and the gyro g-sensitivity G ((rad/s)/(m/s^2)).
    ``g_sensitivity_identified`` marks the elements estimated (the rest are zero, not identifiable on the
    table that produced them). ``temperature_c``: the sensor temperature of the calibration."""

    gyro: TriadCalibration = field(default_factory=TriadCalibration)
    accel: TriadCalibration = field(default_factory=TriadCalibration)
    g_sensitivity: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    temperature_c: float = 25.0
    reference_c: float = 25.0

    # ---------------------------------------------------------------------------------------------- apply
    def apply(self, dtheta: np.ndarray, dvel: np.ndarray, dt: float | np.ndarray,
              temperature_c: np.ndarray | float | None = None,
              temperature_rate_c_s: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Corrected increments (N x 3 rad, N x 3 m/s) from raw ones: the inverse of the forward model, as the
        core's ``ImuErrorModel.correct`` does. Without a temperature the calibration temperature is used."""
        dtheta = np.atleast_2d(np.asarray(dtheta, dtype=float))
        dvel = np.atleast_2d(np.asarray(dvel, dtype=float))
        n = dtheta.shape[0]
        dt_arr = np.broadcast_to(np.asarray(dt, dtype=float), (n,))[:, None]
        t = np.full(n, self.temperature_c) if temperature_c is None else np.broadcast_to(
            np.asarray(temperature_c, dtype=float), (n,))
        force_sensed = dvel / dt_arr - self.accel.bias_at(t, temperature_rate_c_s)
        force = self.accel.unscale(force_sensed, t)
        rate_sensed = dtheta / dt_arr - self.gyro.bias_at(t, temperature_rate_c_s) - force @ self.g_sensitivity.T
        rate = self.gyro.unscale(rate_sensed, t)
        return rate * dt_arr, force * dt_arr

    # ------------------------------------------------------------------------------------------- the core
    def to_core_dict(self) -> dict[str, Any]:
        """The layout of ``tiptrack._core.ImuParameters.to_dict()``."""
        return {"gyro": self.gyro.to_core_dict(), "accel": self.accel.to_core_dict(),
                "g_sensitivity": self.g_sensitivity.copy()}

    @staticmethod
    def from_core_dict(d: dict[str, Any], reference_c: float = 25.0, temperature_c: float | None = None
                       ) -> ImuCalibration:
        return ImuCalibration(
            gyro=TriadCalibration.from_core_dict(d["gyro"], reference_c),
            accel=TriadCalibration.from_core_dict(d["accel"], reference_c),
            g_sensitivity=_mat(d["g_sensitivity"]),
            temperature_c=reference_c if temperature_c is None else temperature_c,
            reference_c=reference_c,
        )

    @staticmethod
    def from_core(parameters: Any, reference_c: float = 25.0) -> ImuCalibration:
        """From a ``tiptrack._core.ImuParameters``."""
        return ImuCalibration.from_core_dict(parameters.to_dict(), reference_c)

    def to_core(self) -> Any:
        """A ``tiptrack._core.ImuParameters`` (for ``ImuErrorModel(spec, parameters)``, the filter's calibrated
        model). Needs the binding ``ImuParameters.from_dict`` (the inverse of ``to_dict``)."""
        from tiptrack import _core

        build = getattr(_core.ImuParameters, "from_dict", None)
        if build is None:
            raise NotImplementedError(
                "tiptrack._core.ImuParameters.from_dict is not bound yet: use to_core_dict() / apply() "
                "(see docs/procedures-imu.md)")
        return build(self.to_core_dict())

    # ------------------------------------------------------------------------------------------ serialise
    def to_dict(self) -> dict[str, Any]:
        def tolist(d: dict[str, Any]) -> dict[str, Any]:
            return {k: (tolist(v) if isinstance(v, dict) else np.asarray(v).tolist()) for k, v in d.items()}

        out = tolist(self.to_core_dict())
        out["temperature_c"] = self.temperature_c
        out["reference_temperature_c"] = self.reference_c
        return out

    @staticmethod
    def from_dict(d: dict[str, Any]) -> ImuCalibration:
        return ImuCalibration.from_core_dict(d, float(d.get("reference_temperature_c", 25.0)),
                                             float(d.get("temperature_c", d.get("reference_temperature_c", 25.0))))
