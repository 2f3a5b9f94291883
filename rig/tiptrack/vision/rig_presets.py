"""Named camera rigs: the ``thesis`` preset (thesis Tables 1, 3, 4; assumptions in docs/vision.md), the
generator's semicircle/circles (thesis eq. 3.1) and the straight line they are compared with (thesis Fig. 28)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tiptrack import _core
from tiptrack.errors import InputError

PRESETS = ("thesis", "thesis-arc", "thesis-line", "circle8", "circle12")


@dataclass(frozen=True)
class Workspace:
    """Axis-aligned box in the rig's world frame (m)."""

    minimum: np.ndarray
    maximum: np.ndarray

    @classmethod
    def cube(cls, centre: np.ndarray, side_m: float) -> "Workspace":
        half = 0.5 * side_m
        centre = np.asarray(centre, dtype=float)
        return cls(centre - half, centre + half)


def thesis_workspace(side_m: float = 0.5) -> Workspace:
    """A cube of ``side_m`` centred where the thesis cameras' optical axes meet (0.24 m above the board)."""
    return Workspace.cube(np.asarray(_core.thesis_workspace_centre()), side_m)


def _thesis_options(count: int = 4, spacing: float = math.pi / 4) -> _core.ArcLayoutOptions:
    options = _core.thesis_layout_options()
    options.count = count
    options.spacing = spacing
    return options


def rig_preset(name: str) -> _core.CameraRig:
    """The named rig. ``thesis``: Table 4 poses; ``thesis-arc``: the generator's semicircle of 4 with the thesis'
    mean radius, height and camera 1; ``thesis-line``: 4 parallel cameras on a straight line at the same distance
    and baseline; ``circle8`` / ``circle12``: the future-work full circles at the thesis radius and height."""
    if name == "thesis":
        return _core.thesis_rig()
    if name == "thesis-arc":
        return _core.make_arc_rig(_thesis_options())
    if name == "thesis-line":
        return _core.make_line_rig(_thesis_options(), _core.thesis_mean_baseline())
    if name in ("circle8", "circle12"):
        count = int(name.removeprefix("circle"))
        return _core.make_arc_rig(_thesis_options(count, 2 * math.pi / count))
    raise InputError(f"unknown rig preset; choose one of {', '.join(PRESETS)}", where="--rig", value=name)
