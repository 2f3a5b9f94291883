"""Kalibr ``camchain.yaml`` export (pinhole-radtan). Kalibr's radtan model has 4 coefficients (k1, k2, r1, r2):
k3 is dropped, so calibrate with ``--fix-k3`` for an exact export (a comment in the file gives k3 otherwise).
T_cn_cnm1 maps points from the previous camera's frame to this one's: x_cn = T_cn_cnm1 · x_cnm1."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from tiptrack.vision_calibration.opencv_yaml import RigFile


def camchain_dict(rig: RigFile) -> dict:
    chain: dict = {}
    for i, cam in enumerate(rig.cameras):
        entry = {
            "camera_model": "pinhole",
            "intrinsics": [float(cam.K[0, 0]), float(cam.K[1, 1]), float(cam.K[0, 2]), float(cam.K[1, 2])],
            "distortion_model": "radtan",
            "distortion_coeffs": [float(x) for x in cam.D[:4]],
            "resolution": [int(cam.width), int(cam.height)],
            "rostopic": f"/{cam.name}/image_raw",
        }
        if i > 0:
            previous = rig.cameras[i - 1]
            entry["cam_overlaps"] = [i - 1]
            if cam.T_world_cam is not None and previous.T_world_cam is not None:
                T = np.linalg.inv(cam.T_world_cam) @ previous.T_world_cam
                entry["T_cn_cnm1"] = [[float(x) for x in row] for row in T]
        chain[f"cam{i}"] = entry
    return chain


def write_camchain(path: Path, rig: RigFile) -> None:
    notes = [f"# {cam.name}: OpenCV k3 = {float(cam.D[4])!r} is not representable in radtan and was dropped"
             for cam in rig.cameras if abs(cam.D[4]) > 0]
    header = "# Kalibr camchain exported by tiptrack calibrate-cameras\n" + "".join(n + "\n" for n in notes)
    Path(path).write_text(header + yaml.safe_dump(camchain_dict(rig), sort_keys=False))
