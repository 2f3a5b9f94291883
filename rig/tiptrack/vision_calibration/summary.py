"""Summary JSON of a calibration run. Keys that scripts rely on: ``cameras`` (name, rms_px, image_size, K, D),
``stereo`` (for a pair: baseline_m, rotation_deg, rms_px), ``rejected`` (image, reason); with extrinsics
``world_frame_view`` (the NN of the world board's images), ``world_frame_chosen_by`` and always ``T_nav_world``
(4x4, m), ``sigma_T_nav_world`` (rotation vector rad, translation m; null if unknown), ``T_nav_world_source``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tiptrack.vision_calibration.opencv_yaml import CameraFileEntry, RigFile
from tiptrack.vision_calibration.pipeline import CalibrationOutcome, StereoResult
from tiptrack.vision_calibration.world_frame import BOARD_FRAME


def _stereo_dict(pair: StereoResult) -> dict:
    return {"left": pair.left, "right": pair.right, "baseline_m": pair.baseline_m, "rotation_deg": pair.rotation_deg,
            "rms_px": pair.rms_px, "view_count": pair.view_count, "T_right_left": pair.T_right_left.tolist()}


def summary_dict(outcome: CalibrationOutcome) -> dict:
    summary: dict = {
        "board": {"inner_cols": outcome.board.inner_cols, "inner_rows": outcome.board.inner_rows,
                  "square_m": outcome.board.square_m},
        "cameras": [
            {"name": c.name, "rms_px": c.rms_px, "image_size": [c.width, c.height], "K": c.K.tolist(),
             "D": np.ravel(c.D).tolist(), "sigma_intrinsics": np.ravel(c.sigma_intrinsics).tolist(),
             "view_count": c.view_count, "rms_px_joint": c.rms_px_joint,
             **({"T_world_cam": c.T_world_cam.tolist(), "sigma_pose": c.sigma_pose.tolist()}
                if c.T_world_cam is not None else {})}
            for c in outcome.cameras
        ],
        "rejected": [{"image": r.image, "reason": r.reason} for r in outcome.rejected],
        "T_nav_world": np.asarray(outcome.T_nav_world).tolist(),
        "sigma_T_nav_world": (np.ravel(outcome.sigma_T_nav_world).tolist()
                              if outcome.sigma_T_nav_world is not None else None),
        "T_nav_world_source": outcome.T_nav_world_source,
    }
    if outcome.bundle_stereo:
        # After the joint adjustment; the pairwise (thesis) figures are in stereo_pairwise.
        pairs = [_stereo_dict(p) for p in outcome.bundle_stereo]
        summary["stereo_pairs"] = pairs
        summary["stereo_pairwise"] = [_stereo_dict(p) for p in outcome.stereo]
        if len(pairs) == 1:
            summary["stereo"] = pairs[0]
        summary["world_frame_view"] = outcome.world_view
        summary["world_frame_chosen_by"] = outcome.world_view_chosen_by
        summary["world_frame"] = world_frame_text(outcome)
        summary["bundle_rms_px"] = outcome.bundle_rms_px
        summary["view_residuals"] = outcome.view_residuals
    return summary


def write_summary(path: Path, outcome: CalibrationOutcome) -> None:
    Path(path).write_text(json.dumps(summary_dict(outcome), indent=2) + "\n")


def rig_file(outcome: CalibrationOutcome) -> RigFile:
    entries = [
        CameraFileEntry(c.name, c.width, c.height, c.K, np.ravel(c.D), np.ravel(c.sigma_intrinsics)[:4],
                        np.ravel(c.sigma_intrinsics)[4:9], c.rms_px_joint if c.rms_px_joint is not None else c.rms_px, c.T_world_cam, c.sigma_pose)
        for c in outcome.cameras
    ]
    # T_nav_world: the surveyed pose of the world board (--T-nav-board), else the identity until the registration
    # is measured (thesis §3.1.5 aligns the two frames).
    return RigFile(entries, np.asarray(outcome.T_nav_world, dtype=float), world_frame_text(outcome),
                   world_view=outcome.world_view, world_view_chosen_by=outcome.world_view_chosen_by,
                   sigma_T_nav_world=outcome.sigma_T_nav_world, T_nav_world_source=outcome.T_nav_world_source)


def world_frame_text(outcome: CalibrationOutcome) -> str:
    if outcome.world_view is None:
        return "none: intrinsics only (run with --stereo for extrinsics)"
    chosen = ("chosen with --world-view" if outcome.world_view_chosen_by == "--world-view"
              else "the best-fitting view seen by all cameras (thesis 3.1.5)")
    return f"board pose of image set {outcome.world_view!r}, {chosen}: {BOARD_FRAME}"
