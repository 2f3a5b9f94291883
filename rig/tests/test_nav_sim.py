"""nav-sim: SDINS alone on synthesized data (tiptrack.nav_sim and the CLI command)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tiptrack.errors import InputError
from tiptrack.nav_sim import NavSimSettings, run_nav_sim


def _ideal(duration_s: float, rate_hz: float) -> np.ndarray:
    (result,) = run_nav_sim(NavSimSettings(duration_s=duration_s, rate_hz=rate_hz, cases=("ideal",)))
    return result.tip_error_m


def test_ideal_mechanization_keeps_the_tip_within_a_tenth_of_a_millimetre_for_ten_seconds() -> None:
    # The strapdown specification's < 0.1 mm over the first 10 s, through the user's path (the C++ suite checks the
    # same on its own trajectory seed).
    at100 = _ideal(10.0, 100.0)
    at200 = _ideal(10.0, 200.0)
    assert at100.max() < 0.1e-3
    assert at100[-1] / at200[-1] >= 3.5


def test_checkpoints_stop_at_the_run_length() -> None:
    (result,) = run_nav_sim(NavSimSettings(duration_s=5.0, cases=("ideal",)))
    assert [c.t_s for c in result.checkpoints] == pytest.approx([1.0, 5.0])
    last = result.checkpoints[-1]
    assert last.tip_error_max_m >= last.tip_error_rms_m >= 0.0
    assert last.tip_error_m == pytest.approx(result.tip_error_m[-1])


def test_sensor_errors_dominate_and_calibration_removes_the_deterministic_part() -> None:
    results = {r.name: r for r in run_nav_sim(NavSimSettings(duration_s=10.0))}
    ideal, calibrated, raw = (results[n].checkpoints[-1] for n in ("ideal", "calibrated", "uncalibrated"))
    # A MEMS unit alone drifts by orders of magnitude more than the mechanization's own error.
    assert calibrated.tip_error_m > 100 * ideal.tip_error_m
    # The uncalibrated unit's attitude error carries its turn-on biases and scale factors on top of the noise.
    assert raw.attitude_error_deg > calibrated.attitude_error_deg


def test_same_seed_same_numbers_other_seed_other_numbers() -> None:
    settings = NavSimSettings(duration_s=2.0, cases=("calibrated",))
    first = run_nav_sim(settings)[0].tip_error_m
    again = run_nav_sim(settings)[0].tip_error_m
    other = run_nav_sim(NavSimSettings(duration_s=2.0, cases=("calibrated",), seed=2))[0].tip_error_m
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first, other)


@pytest.mark.parametrize(
    ("settings", "where"),
    [
        (NavSimSettings(trajectory="no-such-path"), "--trajectory"),
        (NavSimSettings(samples=7), "--samples"),
        (NavSimSettings(cases=("perfect",)), "--case"),
        (NavSimSettings(rate_hz=0.0), "--rate"),
    ],
)
def test_bad_settings_name_the_argument(settings: NavSimSettings, where: str) -> None:
    with pytest.raises(InputError, match=where):
        run_nav_sim(settings)


def test_cli_writes_json_and_plot(tmp_path: Path) -> None:
    json_path, plot_path = tmp_path / "nav.json", tmp_path / "drift.png"
    result = subprocess.run(
        [sys.executable, "-m", "tiptrack.cli", "nav-sim", "--duration", "2", "--json", str(json_path),
         "--plot", str(plot_path)],
        capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(json_path.read_text())
    assert set(report["cases"]) == {"ideal", "calibrated", "uncalibrated"}
    assert [c["t_s"] for c in report["cases"]["ideal"]["checkpoints"]] == pytest.approx([1.0, 2.0])
    assert plot_path.stat().st_size > 10_000


def test_cli_unknown_spec_is_one_line(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "tiptrack.cli", "nav-sim", "--spec", "no-such-imu", "--duration", "1"],
        capture_output=True, text=True, timeout=120,
    )
    assert result.returncode == 2
    assert "no-such-imu" in result.stderr and "Traceback" not in result.stderr
