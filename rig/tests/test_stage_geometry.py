"""The true stage's geometry (rig/tiptrack/emulators/stage_geometry.py): with zero sigma it is the nominal chain
(W0 = c + offset, R_S_W = Rx(roll) Ry(pitch)) to 1e-12; one seed draws one stage; the drawn errors are what the
certificate's nominal and sigma allow (chi-square over many seeds); the chain is the shared kinematics
(tiptrack.stage_kinematics) with the drawn errors, and its rates and accelerations are the exact derivatives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tiptrack.emulators.stage_geometry import (
    GEOMETRY_SALT,
    StageGeometry,
    StageGeometrySpec,
    axis_turn,
    small_rotation,
)
from tiptrack.stage_kinematics import certificate_terms

TRAVEL = {"x": (0.0, 0.3), "y": (0.0, 0.3), "z": (0.0, 0.3)}
# the station file's default certificate (SI): 5 ppm, 1 um, 10 urad, 10 urad, 20 ppm, 10 urad, 5 um
SIGMA = {"scale_linear": 5e-6, "straightness": 1e-6, "squareness": 1e-5, "angular": 1e-5, "scale_rotary": 2e-5,
         "wobble": 1e-5, "rotary_offset": 5e-6}


def _rx(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def _ry(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def _positions(n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    q = {a: rng.uniform(0.0, 0.3, n) for a in ("x", "y", "z")}
    q.update({a: rng.uniform(-0.6, 0.6, n) for a in ("roll", "pitch")})
    return q


def _at_rest(q: dict[str, np.ndarray]) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    return {a: (v, np.zeros_like(v), np.zeros_like(v)) for a, v in q.items()}


def test_zero_sigma_is_the_nominal_kinematics() -> None:
    offset = (0.012, -0.034, 0.056)
    geometry = StageGeometry.draw(StageGeometrySpec(wrist_offset_m=offset, seed=9), TRAVEL)
    assert not np.any(geometry.errors)
    q = _positions(200, np.random.default_rng(1))
    motion = geometry.motion(_at_rest(q))
    carriage = np.stack([q["x"], q["y"], q["z"]], axis=1)
    assert np.max(np.abs(motion.w0 - (carriage + np.asarray(offset)))) < 1e-12
    assert np.max(np.abs(motion.rotation.r - _rx(q["roll"]) @ _ry(q["pitch"]))) < 1e-12
    # roll turns about the stage's x axis, pitch about the rolled y axis: the wrist's y axis is Rx(roll) e_y
    assert np.max(np.abs(motion.rotation.r[:, :, 1] - _rx(q["roll"])[:, :, 1])) < 1e-12


def test_one_seed_draws_one_stage() -> None:
    spec = StageGeometrySpec(sigma=SIGMA, seed=17)
    a, b = StageGeometry.draw(spec, TRAVEL), StageGeometry.draw(spec, TRAVEL)
    assert np.array_equal(a.errors, b.errors) and np.any(a.errors)
    other = StageGeometry.draw(StageGeometrySpec(sigma=SIGMA, seed=18), TRAVEL)
    assert not np.any(other.errors == a.errors)
    # its own stream of the seed, the salt's: z = N(0, 1) draws of SeedSequence([seed, salt])
    z = np.random.default_rng(np.random.SeedSequence([17, GEOMETRY_SALT])).standard_normal(a.errors.size)
    assert np.allclose(a.errors, a.kinematics.error_sigmas * z, rtol=1e-15, atol=0.0)


def test_the_drawn_errors_lie_within_what_their_sigma_allows() -> None:
    """Over 400 seeds every term's (error - nominal) / sigma is N(0, 1): the sum of their squares per group of
    terms is chi-square with k = 400 x terms degrees of freedom (mean k, sd sqrt(2 k)); a bound of 5 sd fails by
    chance with probability below 1e-6. A nominal value shifts the draws by itself (the mean of z within 5 /
    sqrt(k) of 0)."""
    names = [t.name for t in certificate_terms(SIGMA)]
    nominal = {name: (1e-6 if name.startswith("angular") else 0.0) for name in names}
    draws = np.array([StageGeometry.draw(StageGeometrySpec(sigma=SIGMA, nominal=nominal, seed=seed), TRAVEL).errors
                      for seed in range(400)])
    terms = certificate_terms(SIGMA, nominal)
    sigma = np.array([t.sigma for t in terms])
    z = (draws - np.array([t.nominal for t in terms])) / sigma
    groups = {}  # the group of each term: the terms a group's sigma alone gives a sigma
    for group, value in SIGMA.items():
        for t in certificate_terms({group: value}):
            if t.sigma:
                groups[t.name] = group
    for group in SIGMA:
        columns = [j for j, name in enumerate(names) if groups.get(name) == group]
        k = z[:, columns].size
        chi2 = float(np.sum(z[:, columns] ** 2))
        assert abs(chi2 - k) < 5 * math.sqrt(2 * k), (group, chi2, k)
        assert abs(float(np.mean(z[:, columns]))) < 5 / math.sqrt(k), group
    k = z.size
    assert abs(float(np.sum(z**2)) - k) < 5 * math.sqrt(2 * k)


def test_the_true_chain_is_the_shared_kinematics_with_the_drawn_errors() -> None:
    geometry = StageGeometry.draw(StageGeometrySpec(sigma={g: 100 * s for g, s in SIGMA.items()}, seed=4,
                                                    wrist_offset_m=(0.01, 0.02, -0.03)), TRAVEL)
    q = _positions(300, np.random.default_rng(2))
    motion = geometry.motion(_at_rest(q))
    w0, r = geometry.kinematics.wrist(q, geometry.errors)
    assert np.max(np.abs(motion.w0 - w0)) < 1e-15 and np.max(np.abs(motion.rotation.r - r)) < 1e-14
    nominal_w0, nominal_r = geometry.kinematics.wrist(q, np.zeros_like(geometry.errors))
    assert np.max(np.abs(w0 - nominal_w0)) > 1e-5  # the (exaggerated) errors do move it


def _rate_from(r: np.ndarray, h: float) -> np.ndarray:
    """omega (body) from R(t - h), R(t), R(t + h): the skew part of R^T dR/dt."""
    rm, r0, rp = r
    m = np.einsum("nji,njk->nik", r0, (rp - rm) / (2 * h))
    return 0.5 * np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], axis=1)


def test_small_rotations_have_exact_rates_on_both_sides_of_the_series() -> None:
    t = np.linspace(0.0, 2.0, 41)
    h = 1e-5
    for scale in (1e-4, 0.05, 0.8):  # the series (below 0.1 rad) and the closed forms

        def phi(tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            w = np.array([1.3, -0.7, 2.1])
            arg = tt[:, None] * w + np.array([0.3, 1.1, -0.4])
            return scale * np.sin(arg), scale * w * np.cos(arg), -scale * w * w * np.sin(arg)

        rotations = [small_rotation(*phi(t + d)) for d in (-h, 0.0, h)]
        middle = rotations[1]
        assert np.max(np.abs(middle.r @ np.swapaxes(middle.r, 1, 2) - np.eye(3))) < 1e-14
        # central differences: rounding eps / h = 2e-11 on R, truncation h^2 times the third derivative
        omega_fd = _rate_from([x.r for x in rotations], h)
        assert np.max(np.abs(omega_fd - middle.omega)) < 1e-10 + 1e-9 * scale
        omega_dot_fd = (rotations[2].omega - rotations[0].omega) / (2 * h)
        assert np.max(np.abs(omega_dot_fd - middle.omega_dot)) < 1e-10 + 1e-8 * scale
        if scale > 0.1:  # beyond first order the rate is not phi': the test sees the Jacobian's terms
            assert np.max(np.abs(middle.omega - phi(t)[1])) > 0.1


def test_the_wrist_motion_is_exact_against_finite_differences() -> None:
    """Smooth axis motions (given with their exact derivatives) through the chain with exaggerated errors (x100,
    so every term shows): the body rate and its derivative, the centre's velocity and acceleration, and a point in
    the wrist's, against central differences of the chain's own values."""
    geometry = StageGeometry.draw(StageGeometrySpec(sigma={g: 100 * s for g, s in SIGMA.items()}, seed=6,
                                                    wrist_offset_m=(0.0, 0.01, 0.05)), TRAVEL)
    amplitude = {"x": 0.1, "y": 0.08, "z": 0.06, "roll": 0.5, "pitch": 0.4}
    rate = {"x": 0.7, "y": 1.1, "z": 0.9, "roll": 2.3, "pitch": 1.7}
    centre = {"x": 0.15, "y": 0.15, "z": 0.15, "roll": 0.0, "pitch": 0.0}

    def tracks(t: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        out = {}
        for a in amplitude:
            w, arg = rate[a], rate[a] * t + 0.3
            out[a] = (centre[a] + amplitude[a] * np.sin(arg), amplitude[a] * w * np.cos(arg),
                      -amplitude[a] * w * w * np.sin(arg))
        return out

    t = np.linspace(0.1, 5.0, 50)
    h = 1e-5
    before, now, after = (geometry.motion(tracks(t + d)) for d in (-h, 0.0, h))
    omega_fd = _rate_from([m.rotation.r for m in (before, now, after)], h)
    assert np.max(np.abs(omega_fd - now.rotation.omega)) < 1e-8
    assert np.max(np.abs((after.rotation.omega - before.rotation.omega) / (2 * h) - now.rotation.omega_dot)) < 1e-7
    assert np.max(np.abs((after.w0 - before.w0) / (2 * h) - now.w0_velocity)) < 1e-9
    assert np.max(np.abs((after.w0_velocity - before.w0_velocity) / (2 * h) - now.w0_acceleration)) < 1e-8
    p_w = np.array([3e-4, -2e-4, 1e-4])
    (pm, vm, _), (p0, v0, a0), (pp, vp, _) = (m.point(p_w) for m in (before, now, after))
    assert np.max(np.abs((pp - pm) / (2 * h) - v0)) < 1e-9
    assert np.max(np.abs((vp - vm) / (2 * h) - a0)) < 1e-8
    assert np.max(np.abs(now.rotation.omega)) > 1.0  # it does turn


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_an_axis_turn_is_the_elementary_rotation(axis: int) -> None:
    q = np.linspace(-1.0, 1.0, 9)
    turn = axis_turn(axis, q, np.full_like(q, 0.5), np.full_like(q, -0.2))
    expected = {0: _rx(q), 1: _ry(q)}.get(axis)
    if expected is not None:
        assert np.max(np.abs(turn.r - expected)) < 1e-15
    assert np.allclose(turn.omega[:, axis], 0.5) and np.allclose(turn.omega_dot[:, axis], -0.2)


def test_the_fast_cross_product_is_numpys_bit_for_bit() -> None:
    from tiptrack.emulators.stage_geometry import cross3

    rng = np.random.default_rng(5)
    a, b = rng.normal(size=(40, 3)) * 1e-5, rng.normal(size=(40, 3)) * 3.0
    np.testing.assert_array_equal(cross3(a, b), np.cross(a, b))
    np.testing.assert_array_equal(cross3(a, b[0]), np.cross(a, b[0]))  # one vector against many
    np.testing.assert_array_equal(cross3(a[0], b), np.cross(a[0], b))


def test_the_small_angle_coefficients_are_those_of_the_mixed_path() -> None:
    from tiptrack.emulators.stage_geometry import _coefficients

    small = np.random.default_rng(6).uniform(0.0, 0.09, 50)
    alone = _coefficients(small)  # every angle under the series' bound: the series alone
    mixed = _coefficients(np.append(small, 0.5))  # one angle over it: np.where over both forms
    for one, other in zip(alone, mixed):
        np.testing.assert_array_equal(one, other[:-1])
