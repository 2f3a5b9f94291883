"""Summary JSON of a calibration run. Keys that scripts rely on: ``cameras`` (name, rms_px, image_size, K, D),
``stereo`` (for a pair: baseline_m, rotation_deg, rms_px), ``rejected`` (image, reason)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tiptrack.vision_calibration.opencv_yaml import CameraFileEntry, RigFile
from tiptrack.vision_calibration.pipeline import CalibrationOutcome, StereoResult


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
    }
    if outcome.bundle_stereo:
        # After the joint adjustment; the pairwise (thesis) figures are in stereo_pairwise.
        pairs = [_stereo_dict(p) for p in outcome.bundle_stereo]
        summary["stereo_pairs"] = pairs
        summary["stereo_pairwise"] = [_stereo_dict(p) for p in outcome.stereo]
        if len(pairs) == 1:
            summary["stereo"] = pairs[0]
        summary["world_frame_view"] = outcome.world_view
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
    world = (f"board pose of image set {outcome.world_view!r}, seen by all cameras (thesis 3.1.5): origin at its "
             f"first inner corner, x along a row, y along a column, z into the board"
             if outcome.world_view is not None else "none: intrinsics only (run with --stereo for extrinsics)")
    # T_nav_world: identity until the SDINS registration is measured (thesis §3.1.5 aligns the two frames).
    return RigFile(entries, np.eye(4), world)
