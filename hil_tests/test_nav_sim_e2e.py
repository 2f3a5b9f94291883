"""End to end: the README's main job, ``tiptrack nav-sim`` on hand-3d for 60 s, through the installed CLI."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path


def _tiptrack() -> list[str]:
    script = Path(sys.executable).parent / "tiptrack"
    return [str(script)] if script.exists() else [shutil.which("tiptrack") or "tiptrack"]


def test_nav_sim_sixty_seconds_hand_motion(tmp_path: Path) -> None:
    json_path, plot_path = tmp_path / "nav-sim.json", tmp_path / "nav-sim.png"
    result = subprocess.run(
        [*_tiptrack(), "nav-sim", "--trajectory", "hand-3d", "--duration", "60", "--seed", "1",
         "--json", str(json_path), "--plot", str(plot_path)],
        capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(json_path.read_text())
    ideal = {c["t_s"]: c for c in report["cases"]["ideal"]["checkpoints"]}
    assert sorted(ideal) == [1.0, 10.0, 60.0]
    # The mechanization alone stays below 0.1 mm over the first 10 s.
    assert ideal[10.0]["tip_error_max_m"] < 0.1e-3
    # With sensor errors the error grows with time (the reason for the cameras).
    calibrated = [c["tip_error_rms_m"] for c in report["cases"]["calibrated"]["checkpoints"]]
    assert calibrated == sorted(calibrated) and calibrated[-1] > 1e-3
    assert "ideal" in result.stdout and plot_path.stat().st_size > 10_000
