"""The true geometry of the emulated reference stage: its geometric errors, drawn per station within the station
file's certificate, and its forward kinematics with exact time derivatives.

**The model** is the shared one (tiptrack.stage_kinematics, whose module text states the chain and names every
term): the procedures' reference evaluates it with the certificate's *nominal* values, the emulated stage *is* it
with the errors drawn here, so what the reference leaves out is exactly the certificate's residual. Each term is
drawn as ``nominal + sigma * N(0, 1)`` (the certificate's k = 1 values, SI) from a generator seeded with the
world's seed and ``GEOMETRY_SALT``: one seed, one stage. With every sigma zero and no nominal the errors are zero
and the chain is the nominal one,

    W0 = (x, y, z) + w_offset,        R_S_W = Rx(roll) Ry(pitch)

(roll about the stage's x axis, then pitch about the rolled y axis). The errors enter only the true pose of what
the wrist carries; the drives' encoders read the joint coordinates.

**The chain with its derivatives** (``StageGeometry.motion``). Every factor of

    R_S_W = Rc · Rx(q_r) V_r · Ry(q_p) V_p,      q_r = roll (1 + s_roll),  q_p = pitch (1 + s_pitch)

is either a turn about a fixed axis ``e`` by an angle ``q(t)`` (body rate ``e q'``, its derivative ``e q''``) or the
exponential of a small rotation vector ``phi(t)`` (the carriage tilt ``Rc``: ``phi = sum_a u_a (a - mid_a) /
span_a``; the wobble ``V``: ``phi = w`` turned by ``q`` in the plane normal to the axis). For ``R = exp([phi]x)``
the body rate is ``omega = J_r(phi) phi'`` with the right Jacobian

    J_r = I - alpha [phi]x + beta [phi]x^2,   alpha = (1 - cos t) / t^2,  beta = (t - sin t) / t^3,  t = |phi|

and its derivative, differentiating each factor (``t' = phi . phi' / t``),

    omega' = J_r phi'' + (-alpha' t' [phi]x - alpha [phi']x + beta' t' [phi]x^2
                          + beta ([phi']x [phi]x + [phi]x [phi']x)) phi'

with ``alpha' / t`` and ``beta' / t`` (smooth at 0) from their series below |phi| = 0.1. Two factors ``A`` and
``B`` (body rates ``omega_A``, ``omega_B``) compose as ``R_AB = R_A R_B``,

    omega_AB = R_B^T omega_A + omega_B,     omega_AB' = R_B^T omega_A' - [omega_B]x R_B^T omega_A + omega_B'

(``d/dt R_B^T = -[omega_B]x R_B^T``). The wobble's vector ``w(q) = (c cos q - s sin q, c sin q + s cos q)`` in the
normal plane's two axes has ``dw/dt = q' (-w_2, w_1)`` and ``d2w/dt2 = q'' (-w_2, w_1) - q'^2 w``. The wrist
centre moves with the carriage (``c(x, y, z)``: scale and squareness linear in the axes, each straightness bow
``B sin(pi s)``, ``s = (a - min) / span``, with ``d/da = B pi / span cos(pi s)`` and ``d2/da2 = -B (pi /
span)^2 sin(pi s)``) and with the rotary axes' line offsets, which carry it by
``Rc (I - S_r) o_r + Rc S_r (I - S_p) o_p`` (``S = R_axis V``): rotations applied to constant vectors, whose
derivatives are ``M (omega_M x v)`` and ``M (omega_M' x v + omega_M x (omega_M x v))``. A point ``p_W`` fixed in
the wrist is then at ``W0' + R_S_W p_W`` with velocity ``W0'' + R_S_W (omega x p_W)`` and acceleration
``W0''' + R_S_W (omega' x p_W + omega x (omega x p_W))`` (``StageGeometry.point``). The axes' positions come
from the stage's exact piecewise-quadratic tracks, so all of it is exact at any instant, to rounding.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from tiptrack.stage_kinematics import LINEAR, ROTARY, ErrorTerm, StageKinematics, certificate_terms

GEOMETRY_SALT = 0x57A6E  # a fixed salt: the stage's errors draw from their own stream of the world's seed
_ROTARY_AXIS = {"roll": 0, "pitch": 1}  # about the (rolled) x and y axes, as tiptrack.stage_kinematics
_SERIES_BELOW = 0.1  # rad: alpha, beta and their derivatives from their series below this angle


@dataclass(frozen=True)
class StageGeometrySpec:
    """What the true stage is drawn from: the certificate's sigma of each group of terms (SI, keyed as
    tiptrack.stage_kinematics.certificate_terms takes them: ``scale_linear``, ``straightness``, ``squareness``,
    ``angular``, ``scale_rotary``, ``wobble``, ``rotary_offset``; a group left out is exact), the nominal of each
    term (SI, by term name; left out: 0), the wrist centre's offset from the carriage point (m, stage axes) and
    the world's seed."""

    sigma: Mapping[str, float] = field(default_factory=dict)
    nominal: Mapping[str, float] = field(default_factory=dict)
    wrist_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    seed: int = 1


@dataclass(frozen=True)
class Rotation:
    """A rotation at n instants with its body rate and the rate's derivative: ``r`` (n, 3, 3), ``omega`` and
    ``omega_dot`` (n, 3), in the rotated frame's axes."""

    r: np.ndarray
    omega: np.ndarray
    omega_dot: np.ndarray

    def then(self, other: Rotation) -> Rotation:
        """``self · other`` (the module text's composition rule)."""
        rb_t = np.swapaxes(other.r, 1, 2)
        carried = np.einsum("nij,nj->ni", rb_t, self.omega)
        omega = carried + other.omega
        omega_dot = np.einsum("nij,nj->ni", rb_t, self.omega_dot) - cross3(other.omega, carried) + other.omega_dot
        return Rotation(self.r @ other.r, omega, omega_dot)

    def apply(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``R v`` for a constant vector v (3,), with its first and second time derivatives (n, 3) each."""
        n = self.r.shape[0]
        vv = np.broadcast_to(np.asarray(v, dtype=float), (n, 3))
        wv = cross3(self.omega, vv)
        second = cross3(self.omega_dot, vv) + cross3(self.omega, wv)
        rot = lambda a: np.einsum("nij,nj->ni", self.r, a)  # noqa: E731
        return rot(vv), rot(wv), rot(second)


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of 3-vectors along the last axis (either may be one vector), with numpy's own products and
    differences in its order, so bit for bit the same; without its axis bookkeeping, which cost 0.1 ms a call, most
    of a wrist pose at the IMU's 20 quadrature nodes."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def _skew(v: np.ndarray) -> np.ndarray:
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def axis_turn(axis: int, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> Rotation:
    """A turn about the fixed axis ``axis`` (0 x, 1 y, 2 z) by ``q(t)``: body rate ``e q'``, derivative ``e q''``."""
    c, s = np.cos(q), np.sin(q)
    r = np.zeros(q.shape + (3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r[..., axis, axis] = 1.0
    r[..., i, i], r[..., i, j], r[..., j, i], r[..., j, j] = c, -s, s, c
    omega = np.zeros(q.shape + (3,))
    omega_dot = np.zeros(q.shape + (3,))
    omega[..., axis], omega_dot[..., axis] = qd, qdd
    return Rotation(r, omega, omega_dot)


def _coefficients(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """alpha, beta, alpha'/t, beta'/t of the module text at the angles t (>= 0)."""
    t2 = t * t
    series = t < _SERIES_BELOW
    if series.all():  # the stage's small rotations (1e-5 rad): the series alone, as np.where would pick them
        return (0.5 - t2 / 24.0 + t2 * t2 / 720.0 - t2**3 / 40320.0,
                1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0 - t2**3 / 362880.0,
                -1.0 / 12.0 + t2 / 180.0 - t2 * t2 / 6720.0 + t2**3 / 453600.0,
                -1.0 / 60.0 + t2 / 1260.0 - t2 * t2 / 60480.0 + t2**3 / 4989600.0)
    safe = np.where(series, 1.0, t)
    s, c = np.sin(safe), np.cos(safe)
    alpha = np.where(series, 0.5 - t2 / 24.0 + t2 * t2 / 720.0 - t2**3 / 40320.0, (1.0 - c) / safe**2)
    beta = np.where(series, 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0 - t2**3 / 362880.0, (safe - s) / safe**3)
    alpha_t = np.where(series, -1.0 / 12.0 + t2 / 180.0 - t2 * t2 / 6720.0 + t2**3 / 453600.0,
                       (safe * s - 2.0 * (1.0 - c)) / safe**4)
    beta_t = np.where(series, -1.0 / 60.0 + t2 / 1260.0 - t2 * t2 / 60480.0 + t2**3 / 4989600.0,
                      (safe * (1.0 - c) - 3.0 * (safe - s)) / safe**5)
    return alpha, beta, alpha_t, beta_t


def small_rotation(phi: np.ndarray, phid: np.ndarray, phidd: np.ndarray) -> Rotation:
    """``exp([phi]x)`` for a rotation vector phi(t) (n, 3), with the body rate and its derivative (module text)."""
    t = np.linalg.norm(phi, axis=-1)
    alpha, beta, alpha_t, beta_t = _coefficients(t)
    k = _skew(phi)
    k2 = k @ k
    # Rodrigues with the same coefficients: sin t / t = 1 - t^2 beta, (1 - cos t) / t^2 = alpha
    r = np.eye(3) + (1.0 - t * t * beta)[:, None, None] * k + alpha[:, None, None] * k2
    j_r = np.eye(3) - alpha[:, None, None] * k + beta[:, None, None] * k2
    omega = np.einsum("nij,nj->ni", j_r, phid)
    dot = np.einsum("ni,ni->n", phi, phid)  # t t'
    kd = _skew(phid)
    j_dot = (-(alpha_t * dot)[:, None, None] * k - alpha[:, None, None] * kd
             + (beta_t * dot)[:, None, None] * k2 + beta[:, None, None] * (kd @ k + k @ kd))
    omega_dot = np.einsum("nij,nj->ni", j_r, phidd) + np.einsum("nij,nj->ni", j_dot, phid)
    return Rotation(r, omega, omega_dot)


@dataclass(frozen=True)
class WristMotion:
    """The true wrist at n instants, stage frame: its centre ``w0`` (where the rotary axes carry the point at
    wrist coordinates 0) with velocity and acceleration, and its attitude ``rotation`` (R_S_W, body rate in wrist
    axes)."""

    w0: np.ndarray
    w0_velocity: np.ndarray
    w0_acceleration: np.ndarray
    rotation: Rotation

    def point(self, p_w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration (stage frame, (n, 3) each) of the point ``p_w`` fixed in the wrist."""
        p, v, a = self.rotation.apply(p_w)
        return self.w0 + p, self.w0_velocity + v, self.w0_acceleration + a


Tracks = Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]]  # axis -> (position, velocity, acceleration)


class StageGeometry:
    """One true stage: the drawn error vector (``errors``, in ``kinematics.error_names`` order) on the shared
    kinematics (``kinematics``: the travel, the wrist offset and the certificate's terms)."""

    def __init__(self, kinematics: StageKinematics, errors: np.ndarray) -> None:
        self.kinematics = kinematics
        self.errors = np.asarray(errors, dtype=float)
        if self.errors.shape != (len(kinematics.terms),):
            raise ValueError(f"{len(kinematics.terms)} error terms expected, got {self.errors.shape}")
        self._e = dict(zip(kinematics.error_names, self.errors.tolist()))

    @classmethod
    def draw(cls, spec: StageGeometrySpec, travel: Mapping[str, tuple[float, float]] | None = None
             ) -> StageGeometry:
        """The stage the certificate allows for ``spec.seed``: each term ``nominal + sigma * N(0, 1)``."""
        terms: tuple[ErrorTerm, ...] = certificate_terms(dict(spec.sigma), dict(spec.nominal))
        kinematics = StageKinematics(travel=dict(travel) if travel else {a: (0.0, 0.3) for a in LINEAR},
                                     wrist_offset_m=tuple(float(v) for v in spec.wrist_offset_m),  # type: ignore[arg-type]
                                     terms=terms)
        rng = np.random.default_rng(np.random.SeedSequence([int(spec.seed), GEOMETRY_SALT]))
        z = rng.standard_normal(len(terms))
        return cls(kinematics, kinematics.nominal_errors + kinematics.error_sigmas * z)

    def errors_by_name(self) -> dict[str, float]:
        return dict(self._e)

    def wrist(self, positions: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """(W0 (n, 3), R_S_W (n, 3, 3)) at the axes' positions, through the shared kinematics with the drawn
        errors (``motion`` is the same with derivatives)."""
        return self.kinematics.wrist(positions, self.errors)

    @functools.cached_property
    def _linear_constants(self) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Each linear axis' direction (its scale and squareness) and its angular-error vector ``u``: the same
        for every pose, so made once (a wrist pose is asked for at every IMU sample and camera frame)."""
        e = self._e
        ex, ey, ez = np.eye(3)
        directions = {"x": (1 + e["scale_x"]) * ex,
                      "y": (1 + e["scale_y"]) * (ey + e["squareness_xy"] * ex),
                      "z": (1 + e["scale_z"]) * (ez + e["squareness_xz"] * ex + e["squareness_yz"] * ey)}
        angular = {name: np.array([e[f"angular_{name}_{k_}"] for k_ in LINEAR]) for name in LINEAR}
        return directions, angular

    def motion(self, tracks: Tracks) -> WristMotion:
        """The true wrist from every axis' (position, velocity, acceleration) at n instants (an axis the stage
        lacks is at rest at 0); see the module text."""
        e = self._e
        n = max(np.atleast_1d(np.asarray(value[0])).shape[0] for value in tracks.values()) if tracks else 1

        def axis(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            value = tracks.get(name)
            if value is None:
                zero = np.zeros(n)
                return zero, zero, zero
            arrays = [np.asarray(v, dtype=float) for v in value]
            return tuple(a if a.shape == (n,) else np.broadcast_to(a, (n,)) for a in arrays)  # type: ignore[return-value]

        linear = {name: axis(name) for name in LINEAR}
        directions, angular = self._linear_constants
        c, cd, cdd = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        phi, phid, phidd = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))
        for name in LINEAR:
            q, qd, qdd = linear[name]
            c += q[:, None] * directions[name]
            cd += qd[:, None] * directions[name]
            cdd += qdd[:, None] * directions[name]
            low, high = self.kinematics.travel.get(name, (0.0, 0.3))
            span = max(high - low, 1e-9)
            s = (q - low) / span
            inside = (s > 0.0) & (s < 1.0)
            k = math.pi / span
            bow = np.sin(math.pi * np.clip(s, 0.0, 1.0))
            bow_d = np.where(inside, k * np.cos(math.pi * s), 0.0)
            bow_dd = np.where(inside, -k * k * np.sin(math.pi * s), 0.0)
            for d in LINEAR:
                if d != name:
                    b = e[f"straightness_{name}_{d}"]
                    j = LINEAR.index(d)
                    c[:, j] += b * bow
                    cd[:, j] += b * bow_d * qd
                    cdd[:, j] += b * (bow_dd * qd * qd + bow_d * qdd)
            u = angular[name]
            phi += np.outer((q - 0.5 * (low + high)) / span, u)
            phid += np.outer(qd / span, u)
            phidd += np.outer(qdd / span, u)
        offset_w = np.asarray(self.kinematics.wrist_offset_m, dtype=float)
        w0, w0d, w0dd = c + offset_w, cd, cdd
        rotation = small_rotation(phi, phid, phidd)  # the carriage tilt Rc
        for name in ROTARY:
            index = _ROTARY_AXIS[name]
            raw, rawd, rawdd = axis(name)
            scale = 1 + e[f"scale_{name}"]
            q, qd, qdd = raw * scale, rawd * scale, rawdd * scale
            normal = [k_ for k_ in range(3) if k_ != index]
            wc, ws = e[f"wobble_{name}_c"], e[f"wobble_{name}_s"]
            w = np.zeros((n, 3))
            w1, w2 = wc * np.cos(q) - ws * np.sin(q), wc * np.sin(q) + ws * np.cos(q)
            w[:, normal[0]], w[:, normal[1]] = w1, w2
            wd, wdd = np.zeros((n, 3)), np.zeros((n, 3))
            wd[:, normal[0]], wd[:, normal[1]] = -w2 * qd, w1 * qd
            wdd[:, normal[0]] = -w2 * qdd - w1 * qd * qd
            wdd[:, normal[1]] = w1 * qdd - w2 * qd * qd
            step = axis_turn(index, q, qd, qdd).then(small_rotation(w, wd, wdd))
            offset = np.zeros(3)
            offset[normal[0]], offset[normal[1]] = e[f"offset_{name}_a"], e[f"offset_{name}_b"]
            if np.any(offset):  # the axis' line off the centre carries it by R_before (I - S) o
                before = rotation.apply(offset)
                rotation = rotation.then(step)
                after = rotation.apply(offset)
                w0, w0d, w0dd = w0 + before[0] - after[0], w0d + before[1] - after[1], w0dd + before[2] - after[2]
            else:
                rotation = rotation.then(step)
        return WristMotion(w0, w0d, w0dd, rotation)

    def describe(self) -> dict[str, object]:
        """The drawn errors (SI, by term name), with their nominal and sigma, and the wrist offset (for the
        backdoor's truth)."""
        terms = self.kinematics.terms
        return {"errors": {t.name: float(v) for t, v in zip(terms, self.errors)},
                "nominal": {t.name: t.nominal for t in terms},
                "sigma": {t.name: t.sigma for t in terms},
                "wrist_offset_m": list(self.kinematics.wrist_offset_m)}
