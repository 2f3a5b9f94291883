"""Robust triangulation (fast form): one camera corrupted by 15 px in 10 % of frames on the thesis rig.

The bench (tools/bench/bench_triangulation.py) runs 20 000 frames; here 2000 frames keep the p95 estimate
within a few per cent (the p95 of 2000 samples has ≈ 2.5 % relative spread), far from the 3x bound."""

from __future__ import annotations

import numpy as np

from tiptrack import _core
from tiptrack.vision import triangulation_mc


def test_robust_keeps_p95_within_three_times_clean() -> None:
    rig = _core.thesis_rig()
    result = triangulation_mc.run(rig, np.asarray(_core.thesis_workspace_centre()), frames=2000, seed=5)
    p95 = result.p95_mm()
    assert p95["robust/corrupted"] <= 3.0 * p95["robust/clean"], p95
    assert result.bad_rejected > 0.95
    # The thesis average lets the bad camera through: its corrupted p95 grows well beyond its clean one.
    assert p95["thesis/corrupted"] > 1.5 * p95["thesis/clean"], p95


def test_not_seen_camera_and_single_view() -> None:
    rig = _core.thesis_rig()
    centre = np.asarray(_core.thesis_workspace_centre())
    pixels = rig.project(centre[None])[:, 0, :]
    pixels[3] = np.nan
    result = _core.triangulate(rig, pixels, "robust", np.array([0.5]))
    assert result["ok"] and result["observed"] == 3
    assert np.allclose(result["point"], centre, atol=1e-9)
    assert np.isnan(result["reprojection_px"][3])
    pixels[1:] = np.nan
    assert not _core.triangulate(rig, pixels, "robust")["ok"]
