"""Vision: camera model, rig presets and layouts, coverage, triangulation (C++ core in ``tiptrack._core``)."""

from __future__ import annotations

from tiptrack._core import (
    ArcLayoutOptions,
    CameraModel,
    CameraRig,
    arc_baseline,
    camera_from_fov,
    compute_coverage,
    make_arc_rig,
    make_line_rig,
    radius_for_workspace,
    triangulate,
    triangulate_batch,
)

__all__ = [
    "ArcLayoutOptions",
    "CameraModel",
    "CameraRig",
    "arc_baseline",
    "camera_from_fov",
    "compute_coverage",
    "make_arc_rig",
    "make_line_rig",
    "radius_for_workspace",
    "triangulate",
    "triangulate_batch",
]
