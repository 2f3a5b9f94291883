"""The accuracy reference: where the tool's tip is and how the tool is turned, from the stage's encoders alone.

    tip_n = o + R (W0(q) + R_SW(q) t_W)        C_nb = R R_SW(q) R_Wb

``q`` are the stage's axis positions (the encoders: x, y, z in metres and the wrist's roll and pitch in radians),
``W0(q)`` and ``R_SW(q)`` the wrist centre and the wrist's attitude in the stage frame through the stage's
kinematics (tiptrack.stage_kinematics: the nominal chain with the calibration certificate's nominal
corrections), ``o`` and ``R`` the stage frame in the navigation frame, ``t_W`` the tip in wrist axes and ``R_Wb``
the tool's body (IMU) frame in wrist axes. ``o, R`` are the stage-to-world registration and ``t_W, R_Wb`` the
tool's mount; the registration phase estimates all four (procedures/registration.py) and this module evaluates
the reference with them, with their Jacobians for the uncertainty budget (procedures/reference_budget.py).

The registration's twelve parameters are small corrections to nominal values: ``R = R0 exp([dtheta]x)``,
``o = o0 + do``, ``t_W = t0 + dt``, ``R_Wb = R_Wb0 exp([dphi]x)``, in that order in every parameter vector here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from tiptrack.stage_kinematics import StageKinematics

PARAMETERS = ("dtheta_x", "dtheta_y", "dtheta_z", "do_x", "do_y", "do_z", "dt_x", "dt_y", "dt_z",
              "dphi_x", "dphi_y", "dphi_z")
SHAFT_AXIS_B = np.array([0.0, 0.0, -1.0])  # the tool axis from the tip towards the shaft marker, body axes


def skew(v: np.ndarray) -> np.ndarray:
    """[v x] for (3,) or (n, 3)."""
    v = np.asarray(v, dtype=float)
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def rotation(v: np.ndarray) -> np.ndarray:
    """exp([v x]) (Rodrigues), for (3,)."""
    v = np.asarray(v, dtype=float)
    angle = float(np.linalg.norm(v))
    k = skew(v)
    if angle < 1e-12:
        return np.eye(3) + k
    return np.eye(3) + np.sin(angle) / angle * k + (1.0 - np.cos(angle)) / angle**2 * (k @ k)


@dataclass(frozen=True)
class Registration:
    """The stage frame in nav (``origin_n``, ``r_nav_stage``) and the tool's mount (``tip_w``, ``r_w_b``), with
    the covariance of the twelve corrections (PARAMETERS order) they were estimated with."""

    origin_n: np.ndarray
    r_nav_stage: np.ndarray
    tip_w: np.ndarray
    r_w_b: np.ndarray
    covariance: np.ndarray

    def perturbed(self, delta: np.ndarray) -> Registration:
        """The registration moved by a correction vector (PARAMETERS order)."""
        d = np.asarray(delta, dtype=float)
        return Registration(self.origin_n + d[3:6], self.r_nav_stage @ rotation(d[0:3]), self.tip_w + d[6:9],
                            self.r_w_b @ rotation(d[9:12]), self.covariance)

    def to_dict(self) -> dict[str, object]:
        return {"origin_n_m": self.origin_n.tolist(), "r_nav_stage": self.r_nav_stage.tolist(),
                "tip_w_m": self.tip_w.tolist(), "r_w_b": self.r_w_b.tolist(), "covariance": self.covariance.tolist(),
                "parameters": list(PARAMETERS)}

    @classmethod
    def from_dict(cls, data: Mapping[str, object]) -> Registration:
        return cls(np.asarray(data["origin_n_m"], dtype=float), np.asarray(data["r_nav_stage"], dtype=float),
                   np.asarray(data["tip_w_m"], dtype=float), np.asarray(data["r_w_b"], dtype=float),
                   np.asarray(data["covariance"], dtype=float))


@dataclass(frozen=True)
class ReferencePose:
    """The reference at n instants: tip (n, 3) in nav, attitude C_nb (n, 3, 3)."""

    tip_n: np.ndarray
    c_nb: np.ndarray


def reference_pose(kinematics: StageKinematics, positions: Mapping[str, np.ndarray], registration: Registration,
                   errors: np.ndarray | None = None) -> ReferencePose:
    """The tip and the tool's attitude from the encoder positions (``errors``: a perturbation of the stage's
    certificate terms, for the budget; None: the nominal corrections)."""
    w0, r_sw = kinematics.wrist(positions, errors)
    r = registration.r_nav_stage
    tip = registration.origin_n + (w0 + np.einsum("nij,j->ni", r_sw, registration.tip_w)) @ r.T
    c_nb = np.einsum("ij,njk,kl->nil", r, r_sw, registration.r_w_b)
    return ReferencePose(tip, c_nb)


def tip_jacobian_registration(kinematics: StageKinematics, positions: Mapping[str, np.ndarray],
                              registration: Registration) -> np.ndarray:
    """d tip_n / d correction (n, 3, 12), analytic: d(R x)/d dtheta = -R [x]x for R exp([dtheta]x); the mount's
    rotation does not move the tip."""
    w0, r_sw = kinematics.wrist(positions)
    r = registration.r_nav_stage
    local = w0 + np.einsum("nij,j->ni", r_sw, registration.tip_w)  # tip in the stage frame
    n = local.shape[0]
    jac = np.zeros((n, 3, 12))
    jac[:, :, 0:3] = -np.einsum("ij,njk->nik", r, skew(local))
    jac[:, :, 3:6] = np.eye(3)[None]
    jac[:, :, 6:9] = np.einsum("ij,njk->nik", r, r_sw)
    return jac


def attitude_jacobian_registration(kinematics: StageKinematics, positions: Mapping[str, np.ndarray],
                                   registration: Registration) -> np.ndarray:
    """d(attitude error, nav axes) / d correction (n, 3, 12): C = R R_SW R_Wb; a rotation dtheta of R turns the
    attitude by R dtheta in nav, a rotation dphi of R_Wb by C dphi."""
    _, r_sw = kinematics.wrist(positions)
    r = registration.r_nav_stage
    c_nb = np.einsum("ij,njk,kl->nil", r, r_sw, registration.r_w_b)
    n = r_sw.shape[0]
    jac = np.zeros((n, 3, 12))
    jac[:, :, 0:3] = r[None]
    jac[:, :, 9:12] = c_nb
    return jac
