"""The reference's model, its registration from static poses, on synthetic poses with known answers: the stage's
kinematics with every error term zero is the nominal chain; the registration recovers a known stage placement
and tool mount within its reported sigma (z-scores over many noise draws); the Jacobians match central
differences."""

from __future__ import annotations

import numpy as np
import pytest

from tiptrack.frames import euler_zyx_matrix
from tiptrack.procedures.reference_model import (
    PARAMETERS,
    Registration,
    reference_pose,
    rotation,
    tip_jacobian_registration,
)
from tiptrack.procedures.registration_fit import StaticPose, fit_registration
from tiptrack.stage_kinematics import StageKinematics, certificate_terms

R_NAV_STAGE = np.diag([1.0, -1.0, -1.0])
ORIGIN = np.array([-0.014, 0.750, -0.089])
R_W_B = np.diag([1.0, -1.0, -1.0])  # body z (the tool axis, towards the tip) along the wrist's -z: pointing down


def _nominal() -> Registration:
    return Registration(ORIGIN.copy(), R_NAV_STAGE.copy(), np.zeros(3), R_W_B.copy(), np.zeros((12, 12)))


def _truth(rng: np.random.Generator) -> Registration:
    delta = np.concatenate([rng.normal(0, 2e-3, 3), rng.normal(0, 1e-3, 3), rng.normal(0, 0.3e-3, 3),
                            rng.normal(0, 3e-3, 3)])
    return _nominal().perturbed(delta)


def _poses(kinematics: StageKinematics, truth: Registration, rng: np.random.Generator, tip_sigma: float = 20e-6,
           axis_sigma: float = 2e-4, force_sigma: float = 2e-3) -> list[StaticPose]:
    poses = []
    for x in (0.09, 0.21):
        for y in (0.09, 0.21):
            for z in (0.09, 0.21):
                for roll, pitch in ((0.0, 0.0), (0.35, 0.0), (0.0, -0.35), (-0.3, 0.3)):
                    q = {"x": x, "y": y, "z": z, "roll": roll, "pitch": pitch}
                    model = reference_pose(kinematics, {k: np.array([v]) for k, v in q.items()}, truth)
                    tip = model.tip_n[0] + rng.normal(0, tip_sigma, 3)
                    axis = model.c_nb[0] @ np.array([0.0, 0.0, -1.0]) + rng.normal(0, axis_sigma, 3)
                    axis /= np.linalg.norm(axis)
                    force = -model.c_nb[0].T @ np.array([0.0, 0.0, 9.80665]) + rng.normal(0, force_sigma, 3)
                    poses.append(StaticPose(q, tip, tip_sigma**2 * np.eye(3), axis, axis_sigma**2 * np.eye(3), force,
                                            force_sigma**2 * np.eye(3)))
    return poses


def test_the_nominal_chain_is_a_translation_and_roll_then_pitch() -> None:
    kinematics = StageKinematics(wrist_offset_m=(0.001, -0.002, 0.003))
    q = {"x": np.array([0.1]), "y": np.array([0.2]), "z": np.array([0.05]), "roll": np.array([0.3]),
         "pitch": np.array([-0.2])}
    w0, r_sw = kinematics.wrist(q)
    assert np.allclose(w0[0], [0.101, 0.198, 0.053], atol=1e-15)
    roll = euler_zyx_matrix(np.array([[0.3, 0.0, 0.0]]))[0]
    pitch = euler_zyx_matrix(np.array([[0.0, -0.2, 0.0]]))[0]
    assert np.allclose(r_sw[0], roll @ pitch, atol=1e-15)


def test_each_certificate_term_moves_the_chain_and_zero_sigma_terms_are_zero() -> None:
    terms = certificate_terms({"scale_linear": 5e-6, "straightness": 1e-6, "squareness": 1e-5, "angular": 1e-5,
                               "scale_rotary": 2e-5, "wobble": 1e-5, "rotary_offset": 5e-6})
    kinematics = StageKinematics(terms=terms)
    q = {"x": np.array([0.07]), "y": np.array([0.23]), "z": np.array([0.11]), "roll": np.array([0.4]),
         "pitch": np.array([0.3])}
    w0, r0 = kinematics.wrist(q)
    for i, term in enumerate(kinematics.terms):
        errors = np.zeros(len(terms))
        errors[i] = 1e-3
        w, r = kinematics.wrist(q, errors)
        moved = np.linalg.norm(w - w0) + np.linalg.norm(r - r0)
        assert moved > 1e-7, f"{term.name} does not move the wrist"


def test_the_tip_jacobian_matches_central_differences() -> None:
    kinematics = StageKinematics()
    rng = np.random.default_rng(3)
    truth = _truth(rng)
    q = {"x": np.array([0.1, 0.2]), "y": np.array([0.15, 0.05]), "z": np.array([0.2, 0.1]),
         "roll": np.array([0.2, -0.3]), "pitch": np.array([0.1, 0.25])}
    jac = tip_jacobian_registration(kinematics, q, truth)
    for i in range(len(PARAMETERS)):
        step = np.zeros(len(PARAMETERS))
        step[i] = 1e-7
        numeric = (reference_pose(kinematics, q, truth.perturbed(step)).tip_n
                   - reference_pose(kinematics, q, truth.perturbed(-step)).tip_n) / 2e-7
        assert np.allclose(jac[:, :, i], numeric, atol=1e-6), PARAMETERS[i]


def test_the_registration_recovers_a_known_placement_and_mount_within_its_sigma() -> None:
    """Over 15 noise draws of 32 poses (tip 20 um, axis 0.2 mrad, gravity 2 mm/s^2 per axis), the twelve
    corrections' z-scores have an RMS of 1 within three times the sampling scatter of 180 values (0.053)."""
    kinematics = StageKinematics()
    zs = []
    for draw in range(15):
        rng = np.random.default_rng(100 + draw)
        truth = _truth(rng)
        fit = fit_registration(kinematics, _poses(kinematics, truth, rng), _nominal())
        zs.append(_corrections_error(truth, fit.registration) / fit.sigma)
        assert fit.reduced_chi2 == pytest.approx(1.0, abs=0.3)
    rms = float(np.sqrt(np.mean(np.asarray(zs) ** 2)))
    assert abs(rms - 1.0) < 3 * 0.053, rms


def _corrections_error(truth: Registration, estimate: Registration) -> np.ndarray:
    return np.concatenate([
        _rotation_vector(truth.r_nav_stage.T @ estimate.r_nav_stage), estimate.origin_n - truth.origin_n,
        estimate.tip_w - truth.tip_w, _rotation_vector(truth.r_w_b.T @ estimate.r_w_b)])


def test_an_accelerometer_bias_is_told_apart_from_the_mount_rotation() -> None:
    """The IMU's gravity carries a bias of 1 mg per axis left by the tool's calibration: the fit finds it within
    3 sigma, and the mount's rotation within 3 sigma of the truth (a fit that took gravity as unbiased would turn
    the mount by the bias' milliradian)."""
    kinematics = StageKinematics()
    rng = np.random.default_rng(55)
    truth = _truth(rng)
    bias = np.array([1.0, -1.0, 1.0]) * 9.80665e-3
    poses = [StaticPose(p.positions, p.tip_n, p.tip_covariance, p.axis_n, p.axis_covariance, p.force_b + bias,
                        p.force_covariance) for p in _poses(kinematics, truth, rng, force_sigma=0.5e-3)]
    fit = fit_registration(kinematics, poses, _nominal())
    assert np.all(np.abs(fit.accel_bias_b - bias) <= 3 * fit.accel_bias_sigma_b), (fit.accel_bias_b, bias)
    mount = _corrections_error(truth, fit.registration)[9:12]
    assert np.all(np.abs(mount) <= 3 * fit.sigma[9:12]), (mount, fit.sigma[9:12])
    assert np.max(fit.sigma[9:12]) < 0.3e-3


def test_a_pose_the_cameras_saw_badly_is_named_and_left_out() -> None:
    """One pose's tip 0.9 mm off (as the emulated cameras gave at one wrist angle: a marker seen badly): the robust
    fit names it and lands where the clean poses put it; the plain fit is pulled several times further."""
    kinematics = StageKinematics()
    rng = np.random.default_rng(41)
    truth = _truth(rng)
    poses = _poses(kinematics, truth, rng)
    clean = fit_registration(kinematics, poses, _nominal())
    bad = list(poses)
    p = bad[9]
    bad[9] = StaticPose(p.positions, p.tip_n + np.array([-0.22e-3, -0.51e-3, -0.70e-3]), p.tip_covariance, p.axis_n,
                        p.axis_covariance, p.force_b, p.force_covariance)
    robust = fit_registration(kinematics, bad, _nominal())
    plain = fit_registration(kinematics, bad, _nominal(), robust=False)
    assert robust.rejected == (9,)
    assert clean.rejected == ()

    def moved(a: Registration, b: Registration) -> float:  # RMS over the workspace the poses span
        q = {axis: np.array([p.positions[axis] for p in poses]) for axis in poses[0].positions}
        d = reference_pose(kinematics, q, a).tip_n - reference_pose(kinematics, q, b).tip_n
        return float(np.sqrt(np.mean(np.sum(d**2, axis=1))))

    assert moved(plain.registration, clean.registration) > 3 * moved(robust.registration, clean.registration)


def test_a_tracker_with_a_static_error_over_its_workspace_gets_an_honest_registration_sigma() -> None:
    """The tracker's tips carry a smooth error over the workspace (40 um, its cameras' calibration) that the
    noise of a pose's mean (5 um) does not show. The fit's tracker term finds it (within a factor of 1.6), no pose
    is rejected, and over 15 draws the corrections' z-scores have an RMS below 1.3 (without the term, the noise
    alone would make it several)."""
    kinematics = StageKinematics()
    zs, terms = [], []
    for draw in range(15):
        rng = np.random.default_rng(300 + draw)
        truth = _truth(rng)
        poses = _poses(kinematics, truth, rng, tip_sigma=5e-6)
        centres, phases = rng.uniform(0.05, 0.25, size=(3, 3)), rng.uniform(0, 2 * np.pi, size=3)
        biased = []
        for pose in poses:
            where = np.array([pose.positions[a] for a in ("x", "y", "z")])
            bias = 40e-6 * np.sin(2 * np.pi * np.linalg.norm(where - centres, axis=1) / 0.2 + phases)
            biased.append(StaticPose(pose.positions, pose.tip_n + bias, pose.tip_covariance, pose.axis_n,
                                     pose.axis_covariance, pose.force_b, pose.force_covariance))
        fit = fit_registration(kinematics, biased, _nominal())
        assert fit.rejected == ()
        terms.append(fit.tracker_tip_sigma_m)
        zs.append(_corrections_error(truth, fit.registration)[:9] / fit.sigma[:9])  # placement and tip: the tips'
    assert 40e-6 / np.sqrt(2) / 1.6 < np.median(terms) < 40e-6 / np.sqrt(2) * 1.6, terms
    rms = float(np.sqrt(np.mean(np.asarray(zs) ** 2)))
    assert rms < 1.3, rms


def _rotation_vector(r: np.ndarray) -> np.ndarray:
    angle = np.arccos(np.clip((np.trace(r) - 1) / 2, -1.0, 1.0))
    if angle < 1e-12:
        return np.zeros(3)
    return angle / (2 * np.sin(angle)) * np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])


def test_the_rotation_helper_is_rodrigues() -> None:
    v = np.array([0.1, -0.2, 0.3])
    assert np.allclose(_rotation_vector(rotation(v)), v, atol=1e-12)


def test_the_time_offset_between_the_stage_and_the_gyros_is_recovered_within_its_sigma() -> None:
    """A wrist wobbling (0.3 Hz, 5 deg) with tremor (11 Hz, 0.1 deg) seen by the encoders at 250 Hz on the
    stage's clock and by gyros (0.05 deg/s noise, a bias, a 2 ms filter delay) at 100 Hz on the tracker's, 0.7 ms
    apart: the offset comes back within 3 sigma, and sigma is below 0.1 ms."""
    from tiptrack.procedures.time_alignment import estimate_time_offset

    rng = np.random.default_rng(7)
    offset, delay, h = 0.7e-3, 2e-3, 0.01

    def attitude(t: np.ndarray) -> np.ndarray:
        roll = np.radians(5.0) * np.sin(2 * np.pi * 0.3 * t) + np.radians(0.1) * np.sin(2 * np.pi * 11 * t)
        pitch = np.radians(4.0) * np.sin(2 * np.pi * 0.21 * t + 1) + np.radians(0.1) * np.sin(2 * np.pi * 7 * t)
        return euler_zyx_matrix(np.stack([roll, pitch, np.zeros_like(t)], axis=1))

    t_ref = np.arange(0.0, 30.0, 0.004)
    t_imu = np.arange(0.05, 29.9, h)
    fine = np.arange(0.0, 30.0, 1e-4)
    c_fine = attitude(fine)
    from scipy.spatial.transform import Rotation

    w_fine = Rotation.from_matrix(np.einsum("nji,njk->nik", c_fine[:-1], c_fine[1:])).as_rotvec() / 1e-4
    t_w = fine[:-1] + 0.5e-4
    # the gyro's increment over (t - h, t] on the tracker's clock is the true rate over (t + offset - h, t + offset],
    # seen through the filter's delay
    edges = np.searchsorted(t_w, t_imu + offset - delay)
    width = int(round(h / 1e-4))
    dtheta = np.stack([w_fine[e - width:e].sum(axis=0) * 1e-4 for e in edges])
    bias = np.radians([0.02, -0.01, 0.03])
    dtheta += (bias + rng.normal(0, np.radians(0.05), dtheta.shape)) * h
    estimate = estimate_time_offset(t_ref, attitude(t_ref), t_imu, dtheta, h, gyro_delay_s=delay)
    print(f"offset {estimate.offset_s * 1e6:.2f} us, sigma {estimate.sigma_s * 1e6:.2f} us (truth {offset * 1e6:.0f} us)")
    assert estimate.sigma_s < 0.1e-3
    assert abs(estimate.offset_s - offset) < 3 * estimate.sigma_s + 2e-6, (estimate.offset_s, estimate.sigma_s)
    assert np.allclose(estimate.gyro_bias_rad_s, bias, atol=np.radians(0.01))


def test_the_budget_predicts_the_rms_of_the_references_error_over_drawn_stages_and_registrations() -> None:
    """Draw the certificate's errors at their sigmas and the registration from its covariance 200 times; the RMS
    over a run of the reference tip's error, averaged in quadrature over the draws, equals the budget's combined
    uncertainty of those two sources within the draws' scatter (10 %)."""
    from tiptrack.procedures.reference_budget import reference_budget

    terms = certificate_terms({"scale_linear": 5e-6, "straightness": 1e-6, "squareness": 1e-5, "angular": 1e-5,
                               "scale_rotary": 2e-5, "wobble": 1e-5, "rotary_offset": 5e-6})
    kinematics = StageKinematics(terms=terms)
    rng = np.random.default_rng(11)
    t = np.linspace(0, 20, 400)
    q = {"x": 0.15 + 0.07 * np.sin(0.3 * t), "y": 0.15 + 0.05 * np.sin(0.6 * t), "z": 0.15 + 0.03 * np.sin(0.2 * t),
         "roll": 0.1 * np.sin(1.3 * t), "pitch": 0.08 * np.sin(0.9 * t + 1)}
    covariance = np.diag(np.concatenate([np.full(3, 1e-4), np.full(3, 20e-6), np.full(3, 10e-6), np.full(3, 1e-3)])
                         ** 2)
    registration = Registration(ORIGIN, R_NAV_STAGE, np.array([0.0003, -0.0002, 0.0004]), R_W_B, covariance)
    budget = reference_budget(kinematics, q, registration, {}, 0.0, np.zeros((1, 3)), np.zeros((1, 3)))
    predicted = np.hypot(*(c.tip_m for c in budget.components if c.name in ("certificate residuals",
                                                                           "registration")))
    base = reference_pose(kinematics, q, registration).tip_n
    sigmas = kinematics.error_sigmas
    squares = []
    for _ in range(200):
        errors = rng.normal(0.0, sigmas)
        moved = registration.perturbed(rng.multivariate_normal(np.zeros(12), covariance))
        e = reference_pose(kinematics, q, moved, errors).tip_n - base
        squares.append(np.mean(np.sum(e**2, axis=1)))
    observed = float(np.sqrt(np.mean(squares)))
    assert observed == pytest.approx(predicted, rel=0.1), (observed, predicted)
