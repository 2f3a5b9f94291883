"""The uncertainty budget of the accuracy reference (GUM style), for one trial run.

The measured figure is the tip RMS over the run, ``RMS_m = RMS_t |p_tracker(t) - p_ref(t)|``. The reference
errs by ``e(t)``; by the triangle inequality of the RMS, ``|RMS_m - RMS_true| <= RMS_t |e(t)|``, whose
expectation squared is the mean over the run of ``tr Cov e(t)``. The budget therefore gives, per source, its
standard uncertainty as the RMS over the run's epochs of that source's 3-D standard deviation of the reference
tip, ``u_c = sqrt(mean_t tr(J_c(t) S_c J_c(t)^T))``, combines them in quadrature (the sources are independent)
and expands by ``k = 2``. The attitude's budget is the same in degrees. The sources:

* **encoder resolution**: each axis' quantization step q, uniform: q / sqrt(12);
* **certificate residuals**: every error term of the stage's calibration certificate (tiptrack.stage_kinematics:
  scale, straightness, squareness, carriage angular errors, rotary index, wobble and axis offsets) at its sigma,
  left after the nominal corrections the reference applies;
* **registration**: the stage-to-world transform and the tool's mount, their joint covariance from the
  registration's fit propagated to each epoch (reference_model.tip_jacobian_registration);
* **time alignment**: the offset's sigma times the tip's speed (the attitude's rate);

Derivatives by central differences where no closed form is used (the certificate terms, the encoder axes).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from tiptrack.procedures.reference_model import (
    Registration,
    attitude_jacobian_registration,
    reference_pose,
    tip_jacobian_registration,
)
from tiptrack.stage_kinematics import StageKinematics

COVERAGE_FACTOR = 2.0


@dataclass(frozen=True)
class BudgetComponent:
    name: str
    tip_m: float  # standard uncertainty of the run's tip RMS from this source
    attitude_deg: float
    detail: str = ""


@dataclass(frozen=True)
class ReferenceBudget:
    components: tuple[BudgetComponent, ...]
    coverage_factor: float = COVERAGE_FACTOR
    epochs: int = 0

    @property
    def combined_tip_m(self) -> float:
        return math.sqrt(sum(c.tip_m**2 for c in self.components))

    @property
    def combined_attitude_deg(self) -> float:
        return math.sqrt(sum(c.attitude_deg**2 for c in self.components))

    @property
    def expanded_tip_m(self) -> float:
        return self.coverage_factor * self.combined_tip_m

    @property
    def expanded_attitude_deg(self) -> float:
        return self.coverage_factor * self.combined_attitude_deg

    def to_record(self, prefix: str) -> list[dict[str, Any]]:
        out = []
        for c in self.components:
            key = c.name.replace(" ", "_")
            out.append(dict(name=f"{prefix}.uncertainty.{key}.tip", value=c.tip_m * 1e3, unit="mm", low=None,
                            high=None, marginal=None))
            out.append(dict(name=f"{prefix}.uncertainty.{key}.attitude", value=c.attitude_deg, unit="deg", low=None,
                            high=None, marginal=None))
        out.append(dict(name=f"{prefix}.uncertainty.expanded.tip", value=self.expanded_tip_m * 1e3, unit="mm",
                        low=None, high=None, marginal=None))
        out.append(dict(name=f"{prefix}.uncertainty.expanded.attitude", value=self.expanded_attitude_deg,
                        unit="deg", low=None, high=None, marginal=None))
        return out

    def to_report(self) -> dict[str, Any]:
        return {"components": [c.name for c in self.components],
                "tip_mm": [c.tip_m * 1e3 for c in self.components],
                "attitude_deg": [c.attitude_deg for c in self.components],
                "detail": [c.detail for c in self.components],
                "combined_tip_mm": self.combined_tip_m * 1e3, "expanded_tip_mm": self.expanded_tip_m * 1e3,
                "combined_attitude_deg": self.combined_attitude_deg,
                "expanded_attitude_deg": self.expanded_attitude_deg, "k": self.coverage_factor}


def _rms_trace(jacobian: np.ndarray, covariance: np.ndarray) -> float:
    """sqrt(mean_t tr(J S J^T)) for J (n, 3, p), S (p, p)."""
    return float(math.sqrt(max(0.0, np.mean(np.einsum("nip,pq,niq->n", jacobian, covariance, jacobian)))))


def _attitude_difference(c_a: np.ndarray, c_b: np.ndarray) -> np.ndarray:
    """The small rotation (n, 3, nav axes) taking c_b to c_a."""
    d = np.einsum("nij,nkj->nik", c_a, c_b)  # C_a C_b^T
    return 0.5 * np.stack([d[:, 2, 1] - d[:, 1, 2], d[:, 0, 2] - d[:, 2, 0], d[:, 1, 0] - d[:, 0, 1]], axis=1)


def reference_budget(kinematics: StageKinematics, positions: Mapping[str, np.ndarray], registration: Registration,
                     encoder_step: Mapping[str, float], time_sigma_s: float, tip_speed_m_s: np.ndarray,
                     attitude_rate_rad_s: np.ndarray) -> ReferenceBudget:
    """The budget over a run's epochs (``positions``: each axis' encoder positions at those epochs; ``encoder_step``:
    each axis' quantization step, SI; ``tip_speed_m_s`` / ``attitude_rate_rad_s``: the reference's speed and
    angular rate at them)."""
    base = reference_pose(kinematics, positions, registration)
    n = base.tip_n.shape[0]
    components = []

    # encoder resolution
    tip2 = np.zeros(n)
    att2 = np.zeros(n)
    for axis, step in encoder_step.items():
        if axis not in positions:
            continue
        h = 1e-6  # m or rad: far above rounding, far below any curvature of the chain
        plus = {**positions, axis: np.asarray(positions[axis]) + h}
        minus = {**positions, axis: np.asarray(positions[axis]) - h}
        p_plus, p_minus = reference_pose(kinematics, plus, registration), reference_pose(kinematics, minus, registration)
        d_tip = (p_plus.tip_n - p_minus.tip_n) / (2 * h)
        d_att = _attitude_difference(p_plus.c_nb, p_minus.c_nb) / (2 * h)
        var = step**2 / 12.0
        tip2 += np.sum(d_tip**2, axis=1) * var
        att2 += np.sum(d_att**2, axis=1) * var
    components.append(BudgetComponent("encoder resolution", math.sqrt(tip2.mean()), math.degrees(math.sqrt(att2.mean())),
                                      ", ".join(f"{a} {s:.3g}" for a, s in encoder_step.items())))

    # certificate residuals
    sigmas = kinematics.error_sigmas
    nominal = kinematics.nominal_errors
    tip2 = np.zeros(n)
    att2 = np.zeros(n)
    largest: list[tuple[float, str]] = []
    for i, (name, sigma) in enumerate(zip(kinematics.error_names, sigmas)):
        if sigma <= 0:
            continue
        h = 1e-3 * sigma
        plus, minus = nominal.copy(), nominal.copy()
        plus[i] += h
        minus[i] -= h
        p_plus = reference_pose(kinematics, positions, registration, plus)
        p_minus = reference_pose(kinematics, positions, registration, minus)
        d_tip = (p_plus.tip_n - p_minus.tip_n) / (2 * h)
        d_att = _attitude_difference(p_plus.c_nb, p_minus.c_nb) / (2 * h)
        term = np.sum(d_tip**2, axis=1) * sigma**2
        tip2 += term
        att2 += np.sum(d_att**2, axis=1) * sigma**2
        largest.append((float(np.sqrt(term.mean())), name))
    largest.sort(reverse=True)
    components.append(BudgetComponent("certificate residuals", math.sqrt(tip2.mean()),
                                      math.degrees(math.sqrt(att2.mean())),
                                      "largest: " + ", ".join(f"{name} {value * 1e3:.4f} mm" for value, name in largest[:3])))

    # registration
    covariance = registration.covariance
    j_tip = tip_jacobian_registration(kinematics, positions, registration)
    j_att = attitude_jacobian_registration(kinematics, positions, registration)
    placement = _rms_trace(j_tip[:, :, :6], covariance[:6, :6])
    mount = _rms_trace(j_tip[:, :, 6:], covariance[6:, 6:])
    components.append(BudgetComponent("registration", _rms_trace(j_tip, covariance),
                                      math.degrees(_rms_trace(j_att, covariance)),
                                      f"stage placement {placement * 1e3:.4f} mm, tool mount {mount * 1e3:.4f} mm"))

    # time alignment
    speed = np.asarray(tip_speed_m_s, dtype=float)
    rate = np.asarray(attitude_rate_rad_s, dtype=float)
    components.append(BudgetComponent(
        "time alignment", time_sigma_s * float(np.sqrt(np.mean(np.sum(np.atleast_2d(speed) ** 2, axis=-1)))),
        math.degrees(time_sigma_s * float(np.sqrt(np.mean(np.sum(np.atleast_2d(rate) ** 2, axis=-1))))),
        f"sigma {time_sigma_s * 1e6:.2f} us"))
    return ReferenceBudget(tuple(components), COVERAGE_FACTOR, n)
