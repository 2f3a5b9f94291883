"""Camera-rig calibration with the board carried by the stage and registration to the navigation frame through
the reference holder (rig/tiptrack/procedures/camera_registration.py; thesis §1.3, §3.1.5), compared here (never
in the record) with the emulated rig it renders."""

from __future__ import annotations

import numpy as np
import pytest

from tiptrack.frames import StagePlacement
from tiptrack.procedures.camera_registration import CameraRegistrationConfig, board_pose_nav, run_camera_registration
from tiptrack.station import load_station, open_station

pytestmark = pytest.mark.timeout(600)


def test_reference_board_pose_faces_the_cameras_with_its_centre_on_the_carriage() -> None:
    config = CameraRegistrationConfig()
    placement = StagePlacement()
    t = board_pose_nav(config, placement, np.array([0.15, 0.15, 0.15]), (0.0, 0.0))
    assert np.allclose(t[:3, :3], np.eye(3))  # printed side up: board z (into the board) = nav down
    cols, rows = config.squares
    centre = t[:3, 3] + np.array([(cols - 2) * config.square_m / 2, (rows - 2) * config.square_m / 2, 0.0])
    assert np.allclose(centre, placement.to_nav(np.array([0.15, 0.15, 0.15])))
    tilted = board_pose_nav(config, placement, np.array([0.15, 0.15, 0.15]), (30.0, 0.0))
    assert np.degrees(np.arccos(tilted[2, 2])) == pytest.approx(30.0)


@pytest.mark.slow
def test_stage_board_calibration_and_registration_recover_the_rig() -> None:
    with open_station(load_station("emulated"), seed=1, speed=None) as st:
        result = run_camera_registration(st, CameraRegistrationConfig(), lambda fraction, message: None)
        rig = st.camera_rig()
    assert result.rms_px < 0.5
    for c, cam in enumerate(result.cameras):  # against the rig the images were rendered from
        k_true = np.asarray(rig.model(c).K)
        focal_pct = 100.0 * max(abs(cam.K[0][0] / k_true[0, 0] - 1), abs(cam.K[1][1] / k_true[1, 1] - 1))
        est = result.T_nav_world @ np.asarray(cam.T_world_cam)
        true = np.asarray(rig.T_nav_world) @ np.asarray(rig.T_world_cam(c))
        assert focal_pct <= 0.3
        assert np.linalg.norm(est[:3, 3] - true[:3, 3]) <= 2e-3
    assert "camera_rig" in result.to_calibration()
