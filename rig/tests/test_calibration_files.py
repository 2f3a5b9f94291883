"""Rig YAML (OpenCV FileStorage) round trip, cv2 compatibility, loader validation, Kalibr export."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from tiptrack.errors import InputError
from tiptrack.vision_calibration.kalibr import camchain_dict, write_camchain
from tiptrack.vision_calibration.opencv_yaml import CameraFileEntry, RigFile, load_rig_yaml, write_rig_yaml


def _pose(angle: float, t) -> np.ndarray:
    T = np.eye(4)
    c, s = np.cos(angle), np.sin(angle)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = t
    return T


def _rig() -> RigFile:
    K = np.array([[519.1, 0, 321.5], [0, 519.6, 255.2], [0, 0, 1]])
    cams = [
        CameraFileEntry("left", 640, 512, K, np.array([-0.28, 0.09, 0.001, -0.0005, 0.0]), np.full(4, 0.3),
                        np.full(5, 1e-3), 0.17, _pose(0.0, [0, 0, 0]), np.full(6, 1e-4)),
        CameraFileEntry("right", 640, 512, K * [[1.01], [1], [1]], np.array([-0.27, 0.08, 0.0, 0.0, 0.01]),
                        None, None, 0.2, _pose(0.07, [0.092, 0.0, 0.01]), None),
    ]
    return RigFile(cams, _pose(0.3, [1.0, 2.0, 0.5]), "board pose 07")


def test_round_trip(tmp_path):
    rig = _rig()
    write_rig_yaml(tmp_path / "c.yaml", rig)
    back = load_rig_yaml(tmp_path / "c.yaml")
    assert np.array_equal(back.T_nav_world, rig.T_nav_world)
    for a, b in zip(rig.cameras, back.cameras):
        assert a.name == b.name and (a.width, a.height) == (b.width, b.height)
        assert np.array_equal(a.K, b.K) and np.array_equal(a.D, b.D) and np.array_equal(a.T_world_cam, b.T_world_cam)


def test_opencv_reads_it(tmp_path):
    cv2 = pytest.importorskip("cv2")
    rig = _rig()
    write_rig_yaml(tmp_path / "c.yaml", rig)
    fs = cv2.FileStorage(str(tmp_path / "c.yaml"), cv2.FILE_STORAGE_READ)
    assert np.array_equal(fs.getNode("T_nav_world").mat(), rig.T_nav_world)
    cams = fs.getNode("cameras")
    assert cams.size() == 2
    assert np.array_equal(cams.at(1).getNode("K").mat(), rig.cameras[1].K)
    assert np.array_equal(cams.at(0).getNode("T_world_cam").mat(), rig.cameras[0].T_world_cam)


@pytest.mark.parametrize(
    "old, new, field",
    [
        ("format: tiptrack-cameras", "format: other", "format"),
        ("rows: 3\n        cols: 3", "rows: 2\n        cols: 3", "cameras[0].K"),
        ("image_width: 640", "image_width: -1", "cameras[0].image_width"),
        ('name: "right"', 'name: "left"', "camera names must be unique"),
    ],
)
def test_loader_names_file_field_value(tmp_path, old, new, field):
    write_rig_yaml(tmp_path / "c.yaml", _rig())
    text = (tmp_path / "c.yaml").read_text()
    assert old in text
    (tmp_path / "c.yaml").write_text(text.replace(old, new, 1))
    with pytest.raises(InputError) as error:
        load_rig_yaml(tmp_path / "c.yaml")
    assert str(tmp_path / "c.yaml") in str(error.value) and field in str(error.value)


def test_loader_rejects_non_rotation(tmp_path):
    rig = _rig()
    rig.cameras[1].T_world_cam = rig.cameras[1].T_world_cam.copy()
    rig.cameras[1].T_world_cam[0, 0] = 2.0
    write_rig_yaml(tmp_path / "c.yaml", rig)
    with pytest.raises(InputError, match=r"cameras\[1\].T_world_cam.*rotation"):
        load_rig_yaml(tmp_path / "c.yaml")


def test_kalibr_camchain(tmp_path):
    rig = _rig()
    chain = camchain_dict(rig)
    assert chain["cam0"]["intrinsics"] == [519.1, 519.6, 321.5, 255.2]
    assert chain["cam0"]["distortion_model"] == "radtan" and len(chain["cam0"]["distortion_coeffs"]) == 4
    T = np.array(chain["cam1"]["T_cn_cnm1"])
    expected = np.linalg.inv(rig.cameras[1].T_world_cam) @ rig.cameras[0].T_world_cam
    assert np.allclose(T, expected)
    write_camchain(tmp_path / "camchain.yaml", rig)
    text = (tmp_path / "camchain.yaml").read_text()
    assert "k3 = 0.01" in text and yaml.safe_load(text)["cam1"]["resolution"] == [640, 512]
