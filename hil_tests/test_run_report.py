"""tools/report_screenshot against reports the run writes: a report with every plot opens in headless Chromium
without console errors or broken images and is captured whole; a page with errors is caught."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tiptrack.records.report import write_report

pytestmark = [pytest.mark.timeout(180),
              pytest.mark.skipif(shutil.which("chromium") is None, reason="needs Debian's chromium")]

SCRIPT = Path(__file__).resolve().parent.parent / "tools" / "report_screenshot"


def _screenshot(page: Path, *arguments: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), str(page), "--json", *arguments], capture_output=True,
                          text=True, timeout=150)


def test_a_report_with_every_plot_opens_cleanly_and_is_captured(tmp_path: Path) -> None:
    rng = np.random.default_rng(2)
    t = np.linspace(0, 60, 1200)
    temperature = np.linspace(-20, 60, 9)
    thermal = {"temperature_c": temperature, "gyro_bias": rng.random((9, 3)) * 1e-3,
               "accel_bias": rng.random((9, 3)) * 1e-3, "gyro_scale": rng.random((9, 3)) * 1e-4,
               "accel_scale": rng.random((9, 3)) * 1e-4}
    plots = {"allan": {"tau_s": np.logspace(-2, 3, 30), "gyro_adev": rng.random((30, 3)) * 1e-3,
                       "accel_adev": rng.random((30, 3)) * 1e-3},
             "thermal_soak": thermal, "thermal_ramp": thermal,
             "calibration_residuals": {"accel [mg]": rng.normal(size=80), "gyro [deg/s]": rng.normal(size=80)},
             "trajectory/planar": {"t_s": t, "tip_m": rng.random((1200, 3)) * 0.01, "truth_m": rng.random((1200, 3)) * 0.01},
             "error/planar": {"t_s": t, "tip_error_m": np.abs(rng.normal(size=1200)) * 3e-4,
                              "attitude_error_deg": np.abs(rng.normal(size=1200)) * 0.2, "alarm": [[20.0, 22.0]]}}
    record = {"tool_serial": "TT-000009", "outcome": "PASS", "operator": "ci", "station": {"name": "emulated"},
              "software": {"version": "0.1.0", "git_commit": None}, "timestamps": {}, "attempts": [],
              "phases": [{"name": "accuracy_trial", "outcome": "PASS", "start": "a", "end": "b"}],
              "measurements": [{"phase": "accuracy_trial", "name": "tip RMS", "value": 0.4, "unit": "mm", "low": None,
                                "high": 1.0, "marginal": 0.1, "outcome": "PASS"}]}
    page = tmp_path / "report.html"
    write_report(page, record, {"all": {"report": plots}})
    shot = tmp_path / "shot.png"
    result = _screenshot(page, "--out", str(shot), "--min-images", "7")
    assert result.returncode == 0, result.stdout + result.stderr
    findings = json.loads(result.stdout)
    assert findings["images"] == 7 and findings["broken_images"] == 0 and findings["problems"] == []
    import matplotlib.image

    pixels = matplotlib.image.imread(shot)
    assert pixels.shape[1] == 1200 and pixels.shape[0] == findings["page_height_px"]  # the whole page


def test_console_errors_and_broken_images_are_caught(tmp_path: Path) -> None:
    page = tmp_path / "bad.html"
    page.write_text('<html><body><img src="missing.png"><script>console.error("boom")</script></body></html>')
    result = _screenshot(page, "--min-images", "0")
    assert result.returncode == 1
    findings = json.loads(result.stdout)
    assert findings["broken_images"] == 1 and any("boom" in p for p in findings["problems"])
