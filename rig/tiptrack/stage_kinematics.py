"""The reference stage's kinematics: from the axes' positions to the wrist's centre and attitude in the stage
frame, with the small geometric errors a stage's calibration certificate states (shared math: the procedures'
reference model evaluates it with the certificate's nominal values, and perturbs it by each term's sigma for the
uncertainty budget).

The chain, stage frame S (x, y, z the linear axes' directions as built):

    c   = x (1+sx) ex + y (1+sy) (ey + g_xy ex) + z (1+sz) (ez + g_xz ex + g_yz ey) + sum_a b_a(a)     (carriage)
    Rc  = exp([ sum_a u_a * (a - mid_a) / span_a ]x)                                                     (carriage tilt)
    W0  = c + w_offset                                                                                   (wrist centre)
    R_SW = Rc  Rx(roll (1+s_roll))  V_roll(roll)  Ry(pitch (1+s_pitch))  V_pitch(pitch)

* ``s_a``: each axis' positioning (scale) error, relative; ``g_xy, g_xz, g_yz``: the squareness of the linear axes
  (rad: the y axis leans g_xy towards x, z leans g_xz towards x and g_yz towards y);
* ``b_a(a) = B_a sin(pi (a - min_a) / span_a)``: each linear axis' straightness, a bow of amplitude ``B_a`` (its
  two transverse components, m) that vanishes at both ends of the travel;
* ``u_a``: each linear carriage's angular error (pitch, yaw and roll: a rotation vector in rad per travel, the
  carriage turning linearly along its travel, zero at mid-travel);
* ``V_r(q) = exp([w_r (cos q, sin q) in the plane normal to the axis]x)``: each rotary axis' wobble, its axis
  tilting by ``w_r`` (two components: amplitude times cosine and sine of its phase) once per revolution; and
  ``o_r``: the offset of the rotary axis' line from the wrist centre (two components normal to the axis, m),
  which moves the points the axis carries by ``(I - R_r) o_r``.

The error vector's terms, their names and the certificate's sigma of each are ``StageKinematics.error_names`` and
``error_sigmas``. With every term zero this is the nominal chain: ``W0 = (x, y, z) + w_offset`` and
``R_SW = Rx(roll) Ry(pitch)`` (roll about the stage's x axis, then pitch about the rolled y axis).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

LINEAR = ("x", "y", "z")
ROTARY = ("roll", "pitch")
_ROTARY_AXIS = {"roll": 0, "pitch": 1}  # about the (rolled) x and y axes


def _skew(v: np.ndarray) -> np.ndarray:
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def rotvec_to_matrix(v: np.ndarray) -> np.ndarray:
    """exp([v]x) for (n, 3) rotation vectors (Rodrigues)."""
    v = np.asarray(v, dtype=float)
    angle = np.linalg.norm(v, axis=-1)[..., None, None]
    k = _skew(v)
    small = angle < 1e-12
    safe = np.where(small, 1.0, angle)
    a = np.where(small, 1.0, np.sin(safe) / safe)
    b = np.where(small, 0.5, (1.0 - np.cos(safe)) / safe**2)
    return np.eye(3) + a * k + b * (k @ k)


def _axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(angle.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out[..., axis, axis] = 1.0
    out[..., i, i], out[..., i, j], out[..., j, i], out[..., j, j] = c, -s, s, c
    return out


@dataclass(frozen=True)
class ErrorTerm:
    name: str
    sigma: float  # the certificate's standard uncertainty (SI: relative, rad or m)
    nominal: float = 0.0


def certificate_terms(sigma: Mapping[str, float], nominal: Mapping[str, float] | None = None) -> tuple[ErrorTerm, ...]:
    """The error vector's terms in order, from per-group sigmas (SI) keyed ``scale_linear``, ``straightness``,
    ``squareness``, ``angular``, ``scale_rotary``, ``wobble``, ``rotary_offset``; ``nominal`` by term name."""
    nominal = nominal or {}
    names: list[tuple[str, str]] = []
    names += [(f"scale_{a}", "scale_linear") for a in LINEAR]
    names += [(f"straightness_{a}_{d}", "straightness") for a in LINEAR for d in LINEAR if d != a]
    names += [(f"squareness_{p}", "squareness") for p in ("xy", "xz", "yz")]
    names += [(f"angular_{a}_{k}", "angular") for a in LINEAR for k in LINEAR]
    names += [(f"scale_{r}", "scale_rotary") for r in ROTARY]
    names += [(f"wobble_{r}_{k}", "wobble") for r in ROTARY for k in ("c", "s")]
    names += [(f"offset_{r}_{k}", "rotary_offset") for r in ROTARY for k in ("a", "b")]
    return tuple(ErrorTerm(name, float(sigma.get(group, 0.0)), float(nominal.get(name, 0.0))) for name, group in names)


@dataclass(frozen=True)
class StageKinematics:
    """The chain of the module text for a stage whose linear axes travel ``travel`` (axis -> (min, max), m), with
    the wrist centre ``wrist_offset_m`` from the carriage point and the certificate's ``terms``."""

    travel: Mapping[str, tuple[float, float]] = field(default_factory=lambda: {a: (0.0, 0.3) for a in LINEAR})
    wrist_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    terms: tuple[ErrorTerm, ...] = field(default_factory=lambda: certificate_terms({}))

    @property
    def error_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.terms)

    @property
    def error_sigmas(self) -> np.ndarray:
        return np.array([t.sigma for t in self.terms])

    @property
    def nominal_errors(self) -> np.ndarray:
        return np.array([t.nominal for t in self.terms])

    def wrist(self, positions: Mapping[str, np.ndarray], errors: np.ndarray | None = None
              ) -> tuple[np.ndarray, np.ndarray]:
        """(W0 (n, 3), R_SW (n, 3, 3)) in the stage frame at the axis positions (linear m, rotary rad; an axis
        the stage lacks is at 0); ``errors``: the error vector (None: the certificate's nominal values)."""
        e = dict(zip(self.error_names, self.nominal_errors if errors is None else np.asarray(errors, dtype=float)))
        n = max(np.atleast_1d(np.asarray(v)).shape[0] for v in positions.values())

        def axis(name: str) -> np.ndarray:
            value = positions.get(name)
            return np.zeros(n) if value is None else np.broadcast_to(np.asarray(value, dtype=float), (n,))

        x, y, z = (axis(a) for a in LINEAR)
        ex, ey, ez = np.eye(3)
        carriage = (x * (1 + e["scale_x"]))[:, None] * ex
        carriage = carriage + (y * (1 + e["scale_y"]))[:, None] * (ey + e["squareness_xy"] * ex)
        carriage = carriage + (z * (1 + e["scale_z"]))[:, None] * (ez + e["squareness_xz"] * ex + e["squareness_yz"] * ey)
        tilt = np.zeros((n, 3))
        for name, value in zip(LINEAR, (x, y, z)):
            low, high = self.travel.get(name, (0.0, 0.3))
            span = max(high - low, 1e-9)
            bow = np.sin(math.pi * np.clip((value - low) / span, 0.0, 1.0))
            for d in LINEAR:
                if d != name:
                    carriage[:, LINEAR.index(d)] += e[f"straightness_{name}_{d}"] * bow
            u = np.array([e[f"angular_{name}_{k}"] for k in LINEAR])
            tilt += np.outer((value - 0.5 * (low + high)) / span, u)
        w0 = carriage + np.asarray(self.wrist_offset_m, dtype=float)
        r = rotvec_to_matrix(tilt)
        points_offset = np.zeros((n, 3))  # where the rotary axes' offsets move the wrist's carried points
        for name in ROTARY:
            index = _ROTARY_AXIS[name]
            q = axis(name) * (1 + e[f"scale_{name}"])
            r_axis = _axis_rotation(index, q)
            normal = [k for k in range(3) if k != index]
            wobble = np.zeros((n, 3))
            wobble[:, normal[0]] = e[f"wobble_{name}_c"] * np.cos(q) - e[f"wobble_{name}_s"] * np.sin(q)
            wobble[:, normal[1]] = e[f"wobble_{name}_c"] * np.sin(q) + e[f"wobble_{name}_s"] * np.cos(q)
            offset = np.zeros(3)
            offset[normal[0]], offset[normal[1]] = e[f"offset_{name}_a"], e[f"offset_{name}_b"]
            step = r_axis @ rotvec_to_matrix(wobble)
            # a point p carried by this axis goes to o + R_step (p - o) = R_step p + (I - R_step) o
            points_offset += np.einsum("nij,nj->ni", r, offset[None] - np.einsum("nij,j->ni", step, offset))
            r = r @ step
        return w0 + points_offset, r
