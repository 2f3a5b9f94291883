"""Camera-rig calibration with the board carried by the stage and registration to the navigation frame through
the reference holder (rig/tiptrack/procedures/camera_registration.py; thesis §1.3, §3.1.5), against the emulated rig."""

from __future__ import annotations

import numpy as np
import pytest

from tiptrack.procedures.camera_registration import CameraRegistrationConfig, board_pose_nav, run_camera_registration
from tiptrack.station import load_station, open_station

pytestmark = pytest.mark.timeout(600)


def test_reference_board_pose_faces_the_cameras_with_its_centre_on_the_carriage() -> None:
    config = CameraRegistrationConfig()
    t = board_pose_nav(config, np.array([0.15, 0.15, 0.15]), (0.0, 0.0))
    assert np.allclose(t[:3, :3], np.eye(3))  # printed side up: board z (into the board) = nav down
    cols, rows = config.squares
    centre = t[:3, 3] + np.array([(cols - 2) * config.square_m / 2, (rows - 2) * config.square_m / 2, 0.0])
    assert np.allclose(centre, config.placement.to_nav(np.array([0.15, 0.15, 0.15])))
    tilted = board_pose_nav(config, np.array([0.15, 0.15, 0.15]), (30.0, 0.0))
    assert np.degrees(np.arccos(tilted[2, 2])) == pytest.approx(30.0)


@pytest.mark.slow
def test_stage_board_calibration_and_registration_recover_the_rig() -> None:
    with open_station(load_station("emulated"), seed=1, speed=None) as st:
        result = run_camera_registration(st, CameraRegistrationConfig(), lambda fraction, message: None)
    assert result.rms_px < 0.5
    assert max(result.focal_error_pct) <= 0.3
    assert max(result.centre_error_m) <= 2e-3
    assert "camera_rig" in result.to_calibration()
