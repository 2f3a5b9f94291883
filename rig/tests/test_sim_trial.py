"""sim-trial: the simulated trial through the user's path (tiptrack.sim_trial and the CLI command)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tiptrack.errors import InputError
from tiptrack.sim_trial import METRIC_KEYS, Occlusion, SimTrialSettings, parse_occlusion


def test_occlusion_spellings() -> None:
    assert parse_occlusion("cam2:10-12s", 4) == Occlusion(2, 10.0, 12.0)
    assert parse_occlusion("cam1:0.5s-1.5s", 4) == Occlusion(1, 0.5, 1.5)
    assert parse_occlusion("CAM4:3-4", 4) == Occlusion(4, 3.0, 4.0)


@pytest.mark.parametrize("text", ["cam5:1-2s", "cam0:1-2s", "cam2:3-1s", "camera2:1-2", "cam2:1", "cam2:a-bs"])
def test_bad_occlusions_name_the_option_and_the_value(text: str) -> None:
    with pytest.raises(InputError) as error:
        parse_occlusion(text, 4)
    assert "--occlude" in str(error.value) and repr(text) in str(error.value)


@pytest.mark.parametrize(
    ("settings", "where"),
    [
        (SimTrialSettings(filter="kalman"), "--filter"),
        (SimTrialSettings(trajectory="circle"), "--trajectory"),
        (SimTrialSettings(rig="line"), "--rig"),
        (SimTrialSettings(camera_fps=0.0), "--camera-fps"),
        (SimTrialSettings(calibration_scale_error=0.7), "--calibration-scale-error"),
        (SimTrialSettings(duration_s=5.0, occlusions=(Occlusion(2, 6.0, 7.0),)), "--occlude"),
    ],
)
def test_bad_settings_name_the_option(settings: SimTrialSettings, where: str) -> None:
    with pytest.raises(InputError, match=where):
        settings.validate()


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "tiptrack.cli", "sim-trial", *args], capture_output=True, text=True,
                          timeout=300)


def test_cli_writes_the_json_keys_and_the_plot(tmp_path: Path) -> None:
    json_path, plot_path = tmp_path / "trial.json", tmp_path / "trial.png"
    result = _cli("--duration", "3", "--camera-fps", "10", "--filter", "eskf", "--seed", "2",
                  "--occlude", "cam1:1-2s", "--occlude", "cam3:1.5-2s",
                  "--json", str(json_path), "--plot", str(plot_path))
    assert result.returncode == 0, result.stderr
    report = json.loads(json_path.read_text())
    assert set(METRIC_KEYS) <= set(report)
    for key in ("tip_rms_mm", "tip_p95_mm", "tip_max_mm", "attitude_rms_deg", "output_rate_hz", "nees_mean",
                "nis_mean", "pcrb_efficiency"):
        assert isinstance(report[key], float), key
    assert report["tip_max_mm"] >= report["tip_p95_mm"] >= 0.0
    # Output at the IMU rate whatever the camera rate.
    assert report["output_rate_hz"] == pytest.approx(100.0, abs=1.0)
    assert isinstance(report["alarm_missed_samples"], int)
    for episode in report["alarm_episodes"]:
        assert set(episode) == {"start_s", "end_s", "max_true_error_mm"}
        assert episode["end_s"] >= episode["start_s"]
    assert report["settings"]["occlusions"] == ["cam1:1-2s", "cam3:1.5-2s"]
    assert report["settings"]["filter"] == "eskf" and report["settings"]["camera_fps"] == 10.0
    continuity = report["continuity"]
    for key in ("false_episodes", "false_episodes_per_minute", "alarm_share", "state_changes",
                "max_state_changes_per_second", "missed_samples"):
        assert key in continuity, key
    assert continuity["missed_samples"] == report["alarm_missed_samples"]
    assert report["counts"]["reinitializations"] >= 0
    assert report["vision"]["frame_sets"] == 30
    assert plot_path.stat().st_size > 10_000


def test_cli_rejects_a_bad_occlusion_naming_option_and_value() -> None:
    result = _cli("--duration", "2", "--occlude", "cam7:1-2s")
    assert result.returncode == 2
    assert "--occlude" in result.stderr and "cam7:1-2s" in result.stderr
    result = _cli("--duration", "2", "--occlude", "cam2:1.5-1s")
    assert result.returncode == 2
    assert "--occlude" in result.stderr and "cam2:1.5-1s" in result.stderr
