"""Check a calibration of rendered board images against the truth they were rendered from.

``tools/bench/bench_rig_calibration --write-images DIR`` renders a board session through the thesis rig and writes
``DIR/<camera>_<NN>.png`` (the images ``tiptrack calibrate-cameras`` reads) with ``DIR/truth.yaml``: the true rig
in the layout of :mod:`opencv_yaml` (world = the thesis preset's world) plus the true board pose ``T_world_board``
of every view ``NN``. After ``tiptrack calibrate-cameras --images DIR ... --stereo --out cams.yaml --json
summary.json``, whose world frame is the board pose of image set ``world_frame_view``, the calibration is
registered to the navigation frame with that pose's truth (calib_rig.hpp: the world board's pose in the
navigation frame is known),

    T_nav_world(calibrated) = T_nav_world(truth) · T_world_board(truth, world_frame_view),

and its focal lengths and camera centres are compared with the truth (the rig calibration accuracy check)::

    python -m tiptrack.vision_calibration.synthetic_truth --cams cams.yaml --summary summary.json --truth DIR/truth.yaml
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from tiptrack.errors import InputError
from tiptrack.vision_calibration.opencv_yaml import RigFile, _as_matrix, _check_pose, _Loader, load_rig_yaml


@dataclass
class SyntheticTruth:
    rig: RigFile  # world = the thesis preset's world
    T_world_board: dict[str, np.ndarray]  # per view id NN


@dataclass
class CameraVersusTruth:
    name: str
    fx_error_rel: float  # (estimate − truth) / truth
    fy_error_rel: float
    centre_error_m: float  # |estimate − truth| of the camera centre, navigation frame


@dataclass
class CalibrationVersusTruth:
    world_view: str
    cameras: list[CameraVersusTruth]

    @property
    def worst_focal_rel(self) -> float:
        return max(max(abs(c.fx_error_rel), abs(c.fy_error_rel)) for c in self.cameras)

    @property
    def worst_centre_m(self) -> float:
        return max(c.centre_error_m for c in self.cameras)


def load_truth(path: Path) -> SyntheticTruth:
    """Reads DIR/truth.yaml: the rig (validated by load_rig_yaml) and the board pose of every view."""
    path = Path(path)
    rig = load_rig_yaml(path)
    text = path.read_text()
    doc = yaml.load(text.split("\n", 1)[1] if text.startswith("%YAML:1.0") else text, Loader=_Loader)
    views = doc.get("views")
    if not isinstance(views, list) or not views:
        raise InputError("must be a non-empty list of board poses", where=f"{path}: views", value=views)
    poses: dict[str, np.ndarray] = {}
    for i, view in enumerate(views):
        where = f"{path}: views[{i}]"
        if not isinstance(view, dict) or not isinstance(view.get("id"), str):
            raise InputError("needs a string id and a T_world_board", where=where, value=view)
        pose = _as_matrix(f"{where}.T_world_board", view.get("T_world_board"), (4, 4))
        _check_pose(f"{where}.T_world_board", pose)
        poses[view["id"]] = pose
    return SyntheticTruth(rig, poses)


def compare_with_truth(calibrated: RigFile, world_view: str, truth: SyntheticTruth, *,
                       use_rig_registration: bool = False) -> CalibrationVersusTruth:
    """Focal-length and camera-centre errors of `calibrated` (world = board pose of view `world_view`).

    The calibrated world is registered to nav with the truth's pose of that board, or, with
    `use_rig_registration`, with the calibrated rig's own T_nav_world (written from ``--T-nav-board``)."""
    if world_view not in truth.T_world_board:
        raise InputError("world frame view has no true board pose", where="truth: views", value=world_view)
    T_nav_calibrated = (np.asarray(calibrated.T_nav_world) if use_rig_registration
                        else truth.rig.T_nav_world @ truth.T_world_board[world_view])
    by_name = {c.name: c for c in truth.rig.cameras}
    cameras = []
    for camera in calibrated.cameras:
        if camera.name not in by_name:
            raise InputError("camera not in the truth", where="cams: cameras", value=camera.name)
        if camera.T_world_cam is None:
            raise InputError("has no T_world_cam (calibrate with --stereo)", where=f"cams: {camera.name}")
        true = by_name[camera.name]
        centre = (T_nav_calibrated @ camera.T_world_cam)[:3, 3]
        true_centre = (truth.rig.T_nav_world @ true.T_world_cam)[:3, 3]
        cameras.append(CameraVersusTruth(camera.name, camera.K[0, 0] / true.K[0, 0] - 1.0,
                                         camera.K[1, 1] / true.K[1, 1] - 1.0,
                                         float(np.linalg.norm(centre - true_centre))))
    return CalibrationVersusTruth(world_view, cameras)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cams", type=Path, required=True, help="cams.yaml written by calibrate-cameras --stereo")
    parser.add_argument("--summary", type=Path, required=True, help="its summary JSON (for world_frame_view)")
    parser.add_argument("--truth", type=Path, required=True, help="DIR/truth.yaml written by bench_rig_calibration")
    args = parser.parse_args(argv)
    try:
        summary = json.loads(args.summary.read_text())
        world_view = summary.get("world_frame_view")
        if not isinstance(world_view, str):
            raise InputError("has no world_frame_view (calibrate with --stereo)", where=str(args.summary))
        result = compare_with_truth(load_rig_yaml(args.cams), world_view, load_truth(args.truth))
    except (InputError, OSError, json.JSONDecodeError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(f"world = board pose of image set {result.world_view}, registered with its true pose")
    for c in result.cameras:
        print(f"{c.name}: fx {100 * c.fx_error_rel:+.4f} %, fy {100 * c.fy_error_rel:+.4f} %, "
              f"centre {1e3 * c.centre_error_m:.3f} mm")
    print(f"worst focal error {100 * result.worst_focal_rel:.4f} % (limit 0.3 %), "
          f"worst camera-centre error {1e3 * result.worst_centre_m:.3f} mm (limit 2 mm)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
