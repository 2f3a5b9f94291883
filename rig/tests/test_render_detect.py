"""Bindings of the synthetic renderer and the marker detectors (bindings/render_detect.cpp)."""

from __future__ import annotations

import numpy as np
import pytest

from tiptrack import _core


def small_camera() -> _core.CameraModel:
    return _core.CameraModel(220.0, 220.0, 63.5, 47.5, width=128, height=96)


def pose(x: float, y: float, z: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t


def tip_only() -> _core.RenderScene:
    return _core.RenderScene(markers=[{"name": "tip", "centre_tool": [0.0, 0.0, 0.0], "radius_m": 0.004, "radiance_dn": 220.0}])


def window_at(pixel: np.ndarray, size: int = 21) -> tuple[int, int, int, int]:
    return (int(round(pixel[0])) - size // 2, int(round(pixel[1])) - size // 2, size, size)


def test_render_gives_an_image_and_truth_equal_to_the_camera_projection() -> None:
    rig = _core.thesis_rig()
    scene = _core.RenderScene()
    assert [m["name"] for m in scene.markers] == ["tip", "shaft"]
    centre = _core.thesis_workspace_centre()
    scene.set_tool_pose(pose(*centre), velocity=[0.2, -0.1, 0.0])
    renderer = _core.FrameRenderer()
    image, truth = renderer.render(rig.model(1), rig.T_world_cam(1), scene, 0.0, frame_index=3, camera_index=1)
    assert image.dtype == np.uint8 and image.shape == (240, 320)
    expected = rig.model(1).project_world(np.array([centre, centre + [0, 0, 0.12]]), rig.T_world_cam(1))
    got = np.array([m["pixel"] for m in truth["markers"]])
    np.testing.assert_allclose(got, expected, atol=1e-9)
    assert all(m["in_image"] and m["visible_fraction"] == pytest.approx(1.0) for m in truth["markers"])
    again, _ = renderer.render(rig.model(1), rig.T_world_cam(1), scene, 0.0, frame_index=3, camera_index=1)
    other, _ = renderer.render(rig.model(1), rig.T_world_cam(1), scene, 0.0, frame_index=4, camera_index=1)
    assert np.array_equal(image, again)
    assert not np.array_equal(image, other)


def test_both_detectors_find_a_rendered_tip_and_batches_match_single_calls() -> None:
    camera = small_camera()
    renderer = _core.FrameRenderer(_core.RenderOptions(seed=5))
    scene = tip_only()
    images, truths = [], []
    for k in range(12):
        scene.set_tool_pose(pose(0.004 * k - 0.02, 0.001 * k, 0.8))
        image, truth = renderer.render(camera, np.eye(4), scene, 0.0, frame_index=k)
        images.append(image)
        truths.append(truth["markers"][0]["pixel"])
    windows = np.array([window_at(p + [0.8, -0.6]) for p in truths])
    subpixel, thesis = _core.SubpixelDetector(), _core.ThesisDetector()
    batch = subpixel.detect_batch(np.stack(images), windows)
    thesis_batch = thesis.detect_batch(images, windows)
    assert batch["found"].all() and thesis_batch["found"].all()
    errors = np.linalg.norm(batch["pixel"] - np.array(truths), axis=1)
    assert np.sqrt(np.mean(errors**2)) < 0.08  # ≈ 0.035 px
    thesis_errors = np.linalg.norm(thesis_batch["pixel"] - np.array(truths), axis=1)
    assert np.sqrt(np.mean(thesis_errors**2)) < 0.8 and thesis_errors.max() < 2.5  # boundary pixels: ≈ 0.4 px RMS
    for k in (0, 5, 11):
        single = subpixel.detect(images[k], tuple(windows[k]))
        assert single["status"] == "found"
        np.testing.assert_allclose(single["pixel"], batch["pixel"][k])
        assert single["covariance"].shape == (2, 2) and single["snr"] > 50
    names = _core.detection_status_names()
    assert names[0] == "found" and "clutter" in names
    blobs = subpixel.find_blobs(images[0])
    assert len(blobs) == 1 and np.linalg.norm(blobs[0]["centroid"] - truths[0]) < 0.5


def test_occluded_tip_is_reported_not_found_and_reacquired_by_the_tracker() -> None:
    camera = small_camera()
    renderer = _core.FrameRenderer()
    scene = tip_only()
    tracker = _core.MarkerTracker(_core.TrackerOptions(detector="subpixel"))
    statuses = []
    for k in range(14):
        scene.set_tool_pose(pose(0.0, 0.0, 0.8))
        scene.clear_occluders()
        if 4 <= k < 8:
            scene.add_occluder(np.array([[50.0, 35.0], [78.0, 35.0], [78.0, 60.0], [50.0, 60.0]]), radiance_dn=20.0)
        image, truth = renderer.render(camera, np.eye(4), scene, 0.05 * k, frame_index=k)
        result = tracker.track(image)
        statuses.append(result["status"])
        if 4 <= k < 8:
            assert not result["found"] and np.isnan(result["pixel"]).all()
            assert truth["markers"][0]["visible_fraction"] == pytest.approx(0.0)
        elif k >= 9:
            assert result["found"], statuses
            assert np.linalg.norm(result["pixel"] - truth["markers"][0]["pixel"]) < 0.15
    assert "found" in statuses[:4] and statuses[4] != "found"


def test_frame_set_tracker_on_rendered_thesis_rig_sequences() -> None:
    scenario = _core.thesis_detection_scenario(seed=2, render=_core.RenderOptions(noise_outside_rois=False))
    times = [scenario.frame_time(k) for k in range(24)]
    renderer = _core.FrameRenderer(scenario.render_options)
    images, truth = renderer.render_sequence(scenario.rig, scenario.scene, times)
    assert images.shape == (24, 4, 240, 320) and images.dtype == np.uint8
    assert truth["pixel"].shape == (24, 4, 2, 2)
    tracker = _core.FrameSetTracker(4, _core.ranked_marker_options("subpixel", 2))
    result = tracker.track_sequence(images)
    assert result["pixel"].shape == (24, 4, 2, 2) and result["status"].shape == (24, 4, 2)
    found = result["found"][:, :, 0]
    assert found.mean() > 0.85
    errors = np.linalg.norm(result["pixel"][:, :, 0] - truth["pixel"][:, :, 0], axis=-1)[found]
    assert np.sqrt(np.mean(errors**2)) < 0.1
    assert np.isnan(result["pixel"][~result["found"]]).all()
    # One frame set at a time gives the same as the sequence.
    tracker.reset()
    first = tracker.track(images[0])
    np.testing.assert_array_equal(first["found"], result["found"][0])
    np.testing.assert_allclose(first["pixel"], result["pixel"][0])
    thesis = _core.FrameSetTracker(4, _core.ranked_marker_options("thesis", 2)).track_sequence(images)
    assert thesis["found"][:, :, 0].mean() > 0.8


def test_frame_set_tracker_at_five_frames_per_second() -> None:
    # At 5 frames/s the tip moves ~10 px between frames: the trackers search the frame when their window holds
    # the other marker, and a marker's memory for blends is 0.15 s of frames (core tests measure the rest).
    scenario = _core.thesis_detection_scenario(seed=1, frame_rate_hz=5.0)
    times = [scenario.frame_time(k) for k in range(40)]
    images, truth = _core.FrameRenderer(scenario.render_options).render_sequence(scenario.rig, scenario.scene, times)
    tracker = _core.FrameSetTracker(4, 2, frame_rate_hz=5.0)
    for c in range(4):
        for m in range(2):
            tracker.start(c, m, truth["pixel"][0, c, m])
    result = tracker.track_sequence(images)
    separated = np.linalg.norm(truth["pixel"][:, :, 0] - truth["pixel"][:, :, 1], axis=-1) > 8.0
    assert result["found"][:, :, 0][separated].mean() > 0.9
    with pytest.raises(ValueError, match="frame_rate_hz"):
        _core.FrameSetTracker(4, 2, frame_rate_hz=0.0)


def test_scene_trajectory_and_board_setters() -> None:
    rig = _core.thesis_rig()
    trajectory = _core.Trajectory("hand-3d", seed=3, origin_n=rig.T_nav_world[:3, :3] @ _core.thesis_workspace_centre())
    scene = _core.RenderScene()
    scene.set_tool_trajectory(trajectory, np.linalg.inv(rig.T_nav_world))
    assert scene.has_tool
    _, truth = _core.FrameRenderer().render(rig.model(0), rig.T_world_cam(0), scene, 1.0)
    assert truth["markers"][0]["in_image"]
    scene.clear_tool()
    board_pose = pose(0.0, -0.7, 0.0)
    scene.set_board(squares=(9, 8), square_m=0.05, T_world_board=board_pose)
    image, truth = _core.FrameRenderer(_core.RenderOptions(noise=False)).render(rig.model(1), rig.T_world_cam(1), scene, 0.0)
    assert truth["board_corners"].shape == (56, 2) and truth["markers"] == []
    assert image.max() > 150 and image.min() < 40


def test_inputs_are_validated_naming_the_argument() -> None:
    detector = _core.SubpixelDetector()
    image = np.full((48, 64), 20, np.uint8)
    with pytest.raises(ValueError, match="image"):
        detector.detect(image.astype(np.float32), (0, 0, 21, 21))
    with pytest.raises(ValueError, match="image"):
        detector.detect(np.zeros((4, 48, 64), np.uint8), (0, 0, 21, 21))
    with pytest.raises(ValueError, match="window"):
        detector.detect(image, (0, 0, 0, 21))
    with pytest.raises(ValueError, match="windows"):
        detector.detect_batch(np.stack([image, image]), np.zeros((3, 4), np.int32))
    with pytest.raises(ValueError, match="min_snr"):
        _core.SubpixelDetectorOptions(min_snr=-1.0)
    with pytest.raises(ValueError, match="unknown tracker option 'windows_px'"):
        _core.TrackerOptions(windows_px=21)
    with pytest.raises(ValueError, match="detector"):
        _core.TrackerOptions(detector="hough")
    with pytest.raises(ValueError, match="subframes"):
        _core.RenderOptions(subframes=0)
    scene = _core.RenderScene()
    with pytest.raises(ValueError, match="T_world_tool"):
        scene.set_tool_pose(np.ones((4, 4)))
    with pytest.raises(ValueError, match="T_world_cam"):
        _core.FrameRenderer().render(small_camera(), np.zeros((4, 4)), scene, 0.0)
    with pytest.raises(ValueError, match="polygon"):
        scene.add_occluder(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="markers"):
        _core.RenderScene(markers=[{"radius_m": 0.004}])
    tracker = _core.FrameSetTracker(2, 1)
    with pytest.raises(ValueError, match="one image per camera"):
        tracker.track([image])
    with pytest.raises(ValueError, match="camera"):
        tracker.start(2, 0, [1.0, 1.0])
