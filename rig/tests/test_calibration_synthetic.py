"""In-memory chessboard detection and the check of a calibration against rendered truth (synthetic_truth)."""

from __future__ import annotations

import numpy as np
import pytest

from tiptrack.errors import InputError
from tiptrack.vision_calibration.opencv_yaml import CameraFileEntry, RigFile, write_rig_yaml
from tiptrack.vision_calibration.synthetic_truth import compare_with_truth, load_truth, main


def _board_image(squares_x: int, squares_y: int, square_px: int, margin_px: int) -> np.ndarray:
    """A clean printed board: square (i, j) dark when i + j is even, white margin, gray background."""
    board = np.indices((squares_y, squares_x)).sum(axis=0) % 2
    pixels = np.where(np.kron(board, np.ones((square_px, square_px))) == 0, 30, 200).astype(np.uint8)
    page = np.full((pixels.shape[0] + 2 * margin_px, pixels.shape[1] + 2 * margin_px), 200, np.uint8)
    page[margin_px:-margin_px, margin_px:-margin_px] = pixels
    image = np.full((page.shape[0] + 40, page.shape[1] + 40), 60, np.uint8)
    image[20:-20, 20:-20] = page
    return image


def test_detect_chessboard_on_an_array_finds_the_corners_in_board_order():
    from tiptrack import _core

    image = _board_image(9, 8, 20, 10)
    result = _core.detect_chessboard(image, _core.ChessboardSpec(8, 7, 0.05))
    assert result.found and result.method in ("classic", "sector-based")
    corners = np.asarray(result.corners)
    # Inner corner (col, row) sits at the pixel edge between squares: 20 + 10 + 20·(col + 1) − 0.5.
    cols, rows = np.meshgrid(np.arange(8), np.arange(7))
    expected = np.stack([30 + 20 * (cols.ravel() + 1) - 0.5, 30 + 20 * (rows.ravel() + 1) - 0.5], axis=1)
    assert np.abs(corners - expected).max() < 0.05
    assert result.grid_irregularity < 0.01
    # The board turned by 180 degrees in the image: corner 0 is still the one at the dark corner square, so every
    # physical corner keeps its index (pixel (x, y) of the original is at (W − 1 − x, H − 1 − y)).
    turned = _core.detect_chessboard(np.ascontiguousarray(image[::-1, ::-1]), _core.ChessboardSpec(8, 7, 0.05))
    assert turned.found
    size = np.array(image.shape[::-1]) - 1
    assert np.abs(np.asarray(turned.corners) - (size - corners)).max() < 0.05


def test_detect_chessboard_rejects_a_colour_image_array():
    from tiptrack import _core

    with pytest.raises(ValueError):
        _core.detect_chessboard(np.zeros((10, 10, 3), np.uint8), _core.ChessboardSpec(8, 7, 0.05))


def _pose(angle: float, translation: tuple[float, float, float]) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    T = np.eye(4)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = translation
    return T


def _truth_file(path, rig: RigFile, views: dict[str, np.ndarray]) -> None:
    write_rig_yaml(path, rig)
    text = path.read_text() + "views:\n"
    for view_id, T in views.items():
        data = ", ".join(repr(float(x)) for x in T.ravel())
        text += (f"   - id: \"{view_id}\"\n     held_out: 0\n     T_world_board: !!opencv-matrix\n        rows: 4\n"
                 f"        cols: 4\n        dt: d\n        data: [ {data} ]\n")
    path.write_text(text)


def test_compare_with_truth_registers_with_the_world_view_and_measures_the_errors(tmp_path):
    K = np.array([[200.0, 0, 160], [0, 258.0, 120], [0, 0, 1]])
    truth_cams = [CameraFileEntry("cam1", 320, 240, K, np.zeros(5), T_world_cam=_pose(0.3, (0.4, -0.6, 0.9))),
                  CameraFileEntry("cam2", 320, 240, K, np.zeros(5), T_world_cam=_pose(-0.2, (0.0, -0.1, 1.0)))]
    T_nav_world = _pose(np.pi / 2, (1.0, 2.0, 3.0))
    T_world_board = {"00": _pose(0.1, (0.1, -0.6, 0.2)), "07": _pose(-0.4, (0.2, -0.5, 0.3))}
    _truth_file(tmp_path / "truth.yaml", RigFile(truth_cams, T_nav_world, "truth"), T_world_board)
    truth = load_truth(tmp_path / "truth.yaml")
    assert set(truth.T_world_board) == {"00", "07"}

    # A calibration in the frame of board 07, with cam2's fx 0.2 % high and its centre 1.5 mm off along x.
    board_from_world = np.linalg.inv(T_world_board["07"])
    estimated = []
    for camera in truth_cams:
        T = board_from_world @ camera.T_world_cam
        K_est = K.copy()
        if camera.name == "cam2":
            K_est[0, 0] *= 1.002
            T[:3, 3] += board_from_world[:3, :3] @ np.array([0.0015, 0.0, 0.0])
        estimated.append(CameraFileEntry(camera.name, 320, 240, K_est, np.zeros(5), T_world_cam=T))
    result = compare_with_truth(RigFile(estimated, np.eye(4), "board 07"), "07", truth)
    errors = {c.name: c for c in result.cameras}
    assert errors["cam1"].centre_error_m < 1e-12 and abs(errors["cam1"].fx_error_rel) < 1e-12
    assert errors["cam2"].fx_error_rel == pytest.approx(0.002)
    assert errors["cam2"].centre_error_m == pytest.approx(0.0015)
    assert result.worst_centre_m == pytest.approx(0.0015) and result.worst_focal_rel == pytest.approx(0.002)
    with pytest.raises(InputError, match="world frame view"):
        compare_with_truth(RigFile(estimated, np.eye(4)), "99", truth)

    write_rig_yaml(tmp_path / "cams.yaml", RigFile(estimated, np.eye(4), "board 07"))
    (tmp_path / "summary.json").write_text('{"world_frame_view": "07"}')
    assert main(["--cams", str(tmp_path / "cams.yaml"), "--summary", str(tmp_path / "summary.json"),
                 "--truth", str(tmp_path / "truth.yaml")]) == 0
    (tmp_path / "summary.json").write_text("{}")
    assert main(["--cams", str(tmp_path / "cams.yaml"), "--summary", str(tmp_path / "summary.json"),
                 "--truth", str(tmp_path / "truth.yaml")]) == 2
