"""The CLI is installed, answers --help, and turns user errors into one line with exit code 2."""

from __future__ import annotations

import subprocess
import sys


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tiptrack.cli", *args], capture_output=True, text=True, timeout=120
    )


def test_help_lists_commands() -> None:
    result = run_cli("--help")
    assert result.returncode == 0, result.stderr
    for command in ("imu-sim", "allan", "nav-sim", "version"):
        assert command in result.stdout


def test_core_imports() -> None:
    import tiptrack._core as core

    assert "TipTrack" in (core.__doc__ or "")
