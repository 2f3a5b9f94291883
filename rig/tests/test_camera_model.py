"""CameraModel matches cv2.projectPoints to 1e-9 px and unprojection inverts it to 1e-9."""

from __future__ import annotations

import numpy as np
import pytest

from tiptrack import _core

cv2 = pytest.importorskip("cv2")


def random_camera(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    K = np.array([[rng.uniform(200, 1500), 0, rng.uniform(100, 700)], [0, rng.uniform(200, 1500), rng.uniform(100, 500)], [0, 0, 1.0]])
    D = np.array([rng.uniform(-0.4, 0.1), rng.uniform(-0.1, 0.2), rng.uniform(-0.005, 0.005), rng.uniform(-0.005, 0.005), rng.uniform(-0.02, 0.02)])
    return K, D


def test_projection_matches_cv2_project_points() -> None:
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(50):
        K, D = random_camera(rng)
        model = _core.CameraModel.from_opencv(K, D, 800, 600)
        # Points in front of the camera within about ±40° of its axis (|x/z|, |y/z| <= 0.84), where every drawn
        # lens is still monotonic; expressed in a random world frame to exercise the pose.
        depth = rng.uniform(0.6, 3.0, 200)
        points_cam = np.column_stack([rng.uniform(-0.84, 0.84, (200, 2)) * depth[:, None], depth])
        rvec, tvec = rng.normal(0, 0.3, 3), rng.normal(0, 0.2, 3)
        R, _ = cv2.Rodrigues(rvec)
        points = (points_cam - tvec) @ R  # P_w = Rᵀ (P_c − t)
        reference, _ = cv2.projectPoints(points, rvec, tvec, K, D)
        T_cam_world = np.eye(4)
        T_cam_world[:3, :3], T_cam_world[:3, 3] = R, tvec
        ours = model.project_world(points, np.linalg.inv(T_cam_world))
        worst = max(worst, float(np.abs(ours - reference.reshape(-1, 2)).max()))
        ours_cam = model.project(points @ R.T + tvec)
        worst = max(worst, float(np.abs(ours_cam - reference.reshape(-1, 2)).max()))
    assert worst < 1e-9, f"max |ours - cv2| = {worst:.2e} px"


def test_unprojection_inverts_projection() -> None:
    rng = np.random.default_rng(2)
    for _ in range(50):
        K, D = random_camera(rng)
        K[0, 1] = rng.uniform(-2, 2)  # our extension: skew
        model = _core.CameraModel.from_opencv(K, D, 800, 600)
        normalized = rng.uniform(-0.6, 0.6, (200, 2))
        pixels = model.project(np.column_stack([normalized, np.ones(200)]))
        back = model.undistort(pixels)
        assert np.abs(back - normalized).max() < 1e-9
        rays = model.unproject(pixels)
        assert np.allclose(np.linalg.norm(rays, axis=1), 1.0, atol=1e-15)
        assert np.abs(model.project(rays) - pixels).max() < 1e-9


def test_undistort_matches_cv2_with_skew_zero() -> None:
    # cv2.undistortPoints iterates a fixed number of times; with enough iterations it converges to the same point.
    rng = np.random.default_rng(3)
    K, D = random_camera(rng)
    D[:] = [-0.1, 0.01, 0.001, -0.001, 0.0]
    model = _core.CameraModel.from_opencv(K, D, 800, 600)
    pixels = np.column_stack([rng.uniform(0, 799, 100), rng.uniform(0, 599, 100)])
    reference = cv2.undistortPointsIter(
        pixels.reshape(-1, 1, 2), K, D, None, None, (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    ).reshape(-1, 2)
    assert np.abs(model.undistort(pixels) - reference).max() < 1e-8


def test_jacobians_against_finite_differences() -> None:
    model = _core.thesis_rig().model(0)
    point = np.array([0.05, -0.03, 0.8])
    j = model.jacobians(point)
    h = 1e-6
    numeric = np.column_stack(
        [(model.project((point + h * e)[None])[0] - model.project((point - h * e)[None])[0]) / (2 * h) for e in np.eye(3)]
    )
    assert np.allclose(j["point"], numeric, rtol=1e-6, atol=1e-6)
    assert j["intrinsics"].shape == (2, 10)


def test_bad_inputs_are_rejected() -> None:
    with pytest.raises(ValueError):
        _core.CameraModel.from_opencv(np.eye(3), np.array([0.0, 0, 0, 0, 0, 0.1, 0, 0]), 640, 480)
    with pytest.raises(ValueError):
        _core.CameraModel(0.0, 1.0, 0.0, 0.0)
    model = _core.CameraModel(500, 500, 320, 240)
    with pytest.raises(ValueError):
        model.project(np.zeros((3, 2)))
