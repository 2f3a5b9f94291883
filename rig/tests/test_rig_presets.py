"""Thesis preset (Tables 4/5) and the coverage check: semicircle versus straight line coverage of a 0.5 m cube."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tiptrack import _core
from tiptrack.errors import InputError
from tiptrack.vision.coverage_plot import coverage, plot_coverage
from tiptrack.vision.rig_presets import rig_preset, thesis_workspace


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    return math.acos(max(-1.0, min(1.0, (np.trace(a.T @ b) - 1) / 2)))


def rodrigues(v: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(v)
    k = v / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def test_table4_rotations_agree_with_table5_translations_do_not() -> None:
    rig = rig_preset("thesis")
    for left, right, rotation_vector, translation in _core.thesis_table5():
        T = _core.T_right_left(rig, left, right)
        assert rotation_angle(T[:3, :3], rodrigues(np.asarray(rotation_vector))) < 0.01
        assert 0.39 < np.linalg.norm(T[:3, 3]) < 0.41  # Table 4: centres ≈ 400 mm apart
        assert 0.445 < np.linalg.norm(translation) < 0.48  # Table 5: 448–478 mm


def test_unknown_preset_is_an_input_error() -> None:
    with pytest.raises(InputError, match="unknown rig preset"):
        rig_preset("nope")


def test_semicircle_covers_more_than_a_line(tmp_path) -> None:
    workspace = thesis_workspace(0.5)
    # (A) thesis geometry: both see the whole cube with >= 2; the arc wins with >= 3.
    arc = coverage(rig_preset("thesis"), workspace)
    line = coverage(rig_preset("thesis-line"), workspace)
    assert arc.fraction_at_least_2 >= line.fraction_at_least_2
    assert arc.fraction_at_least_3 > line.fraction_at_least_3
    # (B) cameras brought in to the slant range where the 50° vertical field spans 0.5 m: the arc wins with >= 2.
    options = _core.thesis_layout_options()
    camera = options.camera
    slant = 0.25 / (0.5 * camera.height / camera.K[1, 1])
    options.radius, options.height = slant * math.cos(options.tilt), slant * math.sin(options.tilt)
    near_arc = coverage(_core.make_arc_rig(options), workspace)
    near_line = coverage(_core.make_line_rig(options, _core.arc_baseline(options.radius, options.spacing)), workspace)
    assert near_arc.fraction_at_least_2 > near_line.fraction_at_least_2 + 0.02
    plot_coverage({"arc": near_arc, "line": near_line}, tmp_path / "cov.png")
    assert (tmp_path / "cov.png").stat().st_size > 1000


def test_circles_of_eight_and_twelve() -> None:
    for name, count in (("circle8", 8), ("circle12", 12)):
        rig = rig_preset(name)
        assert len(rig) == count
        centres = rig.centres
        gaps = np.linalg.norm(np.roll(centres, -1, axis=0) - centres, axis=1)
        assert np.allclose(gaps, gaps[0], rtol=1e-12)
