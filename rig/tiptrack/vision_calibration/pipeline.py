"""The calibration pipeline: detect corners → single-camera Zhang per camera → pairwise stereo of neighbours
(thesis §3.1.4) → joint bundle adjustment (all intrinsics, camera poses and board poses; world = a board pose
seen by every camera, thesis §3.1.5: the one given as ``world_view``, else the best-fitting one). The frame
conventions are in :mod:`tiptrack.vision_calibration.world_frame`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from tiptrack.errors import InputError
from tiptrack.vision_calibration.board import BoardSpec
from tiptrack.vision_calibration.images import ImageSet

MIN_VIEWS = 3


@dataclass
class Rejection:
    image: str
    reason: str


@dataclass
class CameraResult:
    name: str
    width: int
    height: int
    K: np.ndarray
    D: np.ndarray  # k1 k2 p1 p2 k3
    sigma_intrinsics: np.ndarray  # fx fy cx cy k1 k2 p1 p2 k3
    rms_px: float  # this camera's own (Zhang) calibration RMS, OpenCV's definition
    view_count: int
    rms_px_joint: float | None = None  # its residual RMS in the joint adjustment (board poses shared by all cameras)
    T_world_cam: np.ndarray | None = None
    sigma_pose: np.ndarray | None = None  # rotvec (rad) x y z, centre (m) x y z


@dataclass
class StereoResult:
    left: str
    right: str
    T_right_left: np.ndarray
    baseline_m: float
    rotation_deg: float
    rms_px: float  # this camera's own (Zhang) calibration RMS, OpenCV's definition
    view_count: int
    rms_px_joint: float | None = None  # its residual RMS in the joint adjustment (board poses shared by all cameras)


@dataclass
class CalibrationOutcome:
    board: BoardSpec
    cameras: list[CameraResult]
    rejected: list[Rejection]
    stereo: list[StereoResult] = field(default_factory=list)  # pairwise, initial (thesis Table 5)
    bundle_stereo: list[StereoResult] = field(default_factory=list)  # neighbours after the joint adjustment
    world_view: str | None = None  # view id (NN) whose board frame is the world frame
    world_view_chosen_by: str | None = None  # "--world-view" or "best fit"
    bundle_rms_px: float | None = None
    bundle_report: str | None = None
    view_residuals: list[dict] = field(default_factory=list)
    # Registration of the world frame to the navigation frame: x_nav = T_nav_world · x_world.
    T_nav_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    sigma_T_nav_world: np.ndarray | None = None  # rotation vector x y z (rad), translation x y z (m)
    T_nav_world_source: str = "identity: no survey of the world board given"


Detections = dict[str, dict[str, np.ndarray]]  # camera -> view id -> N×2 corners


def detect_all(
    images: ImageSet, board: BoardSpec, progress: Callable[[str], None] | None = None
) -> tuple[Detections, list[Rejection], dict[str, tuple[int, int]]]:
    from tiptrack import _core

    core_board = board.to_core()
    detections: Detections = {name: {} for name in images.camera_names}
    sizes: dict[str, tuple[int, int]] = {}
    rejected = [Rejection(path.name, reason) for path, reason in images.ignored]
    for name in images.camera_names:
        for view, path in sorted(images.cameras[name].items()):
            result = _core.detect_chessboard_file(str(path), core_board)
            if progress:
                progress(path.name)
            if result.width == 0:
                rejected.append(Rejection(path.name, result.reason))
                continue
            size = (result.width, result.height)
            if sizes.setdefault(name, size) != size:
                rejected.append(Rejection(path.name, f"image size {size[0]}x{size[1]} differs from camera "
                                          f"{name}'s {sizes[name][0]}x{sizes[name][1]}"))
                continue
            if not result.found:
                rejected.append(Rejection(path.name, result.reason))
                continue
            detections[name][view] = np.asarray(result.corners)
    return detections, rejected, sizes


def calibrate(
    detections: Detections,
    sizes: dict[str, tuple[int, int]],
    board: BoardSpec,
    rejected: list[Rejection],
    *,
    stereo: bool,
    fix_k3: bool = False,
    huber_px: float = 0.0,
    world_view: str | None = None,
) -> CalibrationOutcome:
    """``world_view``: view id (the NN of the file names) whose board frame becomes the world frame; it must be
    detected by every camera. None: the best-fitting view seen by every camera (the core's choice)."""
    from tiptrack import _core
    from tiptrack.vision_calibration.world_frame import board_is_symmetric, check_world_view_detected

    core_board = board.to_core()
    names = list(detections)
    for name in names:
        if len(detections[name]) < MIN_VIEWS:
            raise InputError(
                f"camera {name!r} has {len(detections[name])} usable board images, at least {MIN_VIEWS} needed "
                f"(see the rejected images)"
            )
    singles = {}
    for name in names:
        views = [detections[name][v] for v in sorted(detections[name])]
        width, height = sizes[name]
        singles[name] = _core.calibrate_single_camera(views, core_board, width, height, fix_k3)
    cameras = [
        CameraResult(name, sizes[name][0], sizes[name][1], np.asarray(singles[name].K), np.asarray(singles[name].D),
                     np.asarray(singles[name].sigma), singles[name].rms_px, len(detections[name]))
        for name in names
    ]
    outcome = CalibrationOutcome(board, cameras, rejected)
    if not stereo:
        if world_view is not None:
            raise InputError("a world view needs --stereo (without it no camera poses are estimated)",
                             where="--world-view", value=world_view)
        return outcome
    if len(names) < 2:
        raise InputError("--stereo needs images of at least two cameras", value=names)

    # Pairwise stereo of neighbours on their common views (thesis §3.1.4, Table 5).
    for left, right in zip(names, names[1:]):
        common = sorted(set(detections[left]) & set(detections[right]))
        if not common:
            raise InputError(f"cameras {left!r} and {right!r} share no board image with a detected board")
        pair = _core.calibrate_stereo_pair([detections[left][v] for v in common],
                                           [detections[right][v] for v in common], core_board,
                                           singles[left], singles[right])
        outcome.stereo.append(StereoResult(left, right, np.asarray(pair.T_right_left), pair.baseline_m,
                                           pair.rotation_deg, pair.rms_px, pair.view_count))

    # Joint bundle adjustment.
    view_ids = sorted({v for name in names for v in detections[name]}, key=lambda v: (int(v), v))
    view_index = {v: i for i, v in enumerate(view_ids)}
    view_of = [[view_index[v] for v in sorted(detections[name])] for name in names]
    single_list = [singles[name] for name in names]
    if world_view is not None:
        if board_is_symmetric(board):
            raise InputError("a board that looks the same turned by 180 degrees cannot define a world frame",
                             where="--board", value=f"{board.inner_cols}x{board.inner_rows}")
        check_world_view_detected(world_view, world_view, detections)
        reference = view_index[world_view]
    else:
        reference = _core.choose_reference_view(single_list, view_of, len(view_ids))
        if reference < 0:
            raise InputError("no board image was detected by every camera; the world frame needs one (thesis 3.1.5)")
    guess = _core.initial_rig_from_single(single_list, view_of, reference, len(view_ids))
    observations = [
        _core.BoardObservation(c, view_index[v], detections[name][v])
        for c, name in enumerate(names) for v in sorted(detections[name])
    ]
    options = _core.BundleOptions(huber_px=huber_px, fix_k3=fix_k3)
    result = _core.bundle_adjust_rig(core_board, guess, observations, reference, options)
    outcome.world_view = view_ids[reference]
    outcome.world_view_chosen_by = "--world-view" if world_view is not None else "best fit"
    outcome.bundle_rms_px = result.rms_px
    outcome.bundle_report = result.report
    for c, camera in enumerate(outcome.cameras):
        estimate = result.cameras[c]
        camera.K, camera.D = np.asarray(estimate.K), np.asarray(estimate.D)
        camera.sigma_intrinsics = np.asarray(result.intrinsic_sigma[c])
        camera.T_world_cam = np.asarray(estimate.T_world_cam)
        camera.sigma_pose = np.asarray(result.pose_sigma[c])
        camera.rms_px_joint = result.camera_rms_px[c]
    for left, right in zip(range(len(names)), range(1, len(names))):
        T_right_left = np.linalg.inv(outcome.cameras[right].T_world_cam) @ outcome.cameras[left].T_world_cam
        angle = np.degrees(np.arccos(np.clip((np.trace(T_right_left[:3, :3]) - 1) / 2, -1, 1)))
        pairwise = outcome.stereo[left]
        outcome.bundle_stereo.append(StereoResult(names[left], names[right], T_right_left,
                                                  float(np.linalg.norm(T_right_left[:3, 3])), float(angle),
                                                  pair_rms(result, left, right), pairwise.view_count))
    outcome.view_residuals = [
        {"camera": names[r.camera], "view": view_ids[r.view], "rms_px": r.rms_px, "max_px": r.max_px}
        for r in result.view_residuals
    ]
    return outcome


def pair_rms(result, left: int, right: int) -> float:
    """RMS (OpenCV definition) of the two cameras' residuals over their common views, after the adjustment."""
    by_view: dict[int, dict[int, float]] = {}
    for r in result.view_residuals:
        by_view.setdefault(r.view, {})[r.camera] = r.rms_px
    squares = [by_view[v][c] ** 2 for v in by_view if left in by_view[v] and right in by_view[v] for c in (left, right)]
    return float(np.sqrt(np.mean(squares))) if squares else float("nan")
