"""The import contracts of pyproject.toml (docs/architecture.md, "Layers") fail when a layer that runs on the
bench reaches the emulated world: a copy of the package passes them as it is, and fails them once one
procedure imports an emulator, directly or through the station factory.

The copy is renamed (``tiptrack`` -> ``tiptrack_copy``) so that import-linter analyses it and not the installed
package, whose editable finder would otherwise win."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "rig" / "tiptrack"


def _copy(tmp_path: Path) -> Path:
    target = tmp_path / "src" / "tiptrack_copy"
    shutil.copytree(PACKAGE, target, ignore=shutil.ignore_patterns("__pycache__", "*.so", "data"))
    for path in target.rglob("*.py"):
        path.write_text(re.sub(r"\btiptrack\b(?=[.\s])", "tiptrack_copy", path.read_text()))
    config = (ROOT / "pyproject.toml").read_text()
    contracts = config[config.index("[tool.importlinter]"):]
    (tmp_path / "importlinter.toml").write_text(re.sub(r'"tiptrack(?=[."])', '"tiptrack_copy', contracts))
    return target


def _lint(tmp_path: Path) -> tuple[int, str]:
    """lint-imports on the copy: (exit code, its report with the line breaks of its layout undone)."""
    lint = Path(sys.executable).with_name("lint-imports")
    if not lint.exists():
        pytest.fail("lint-imports is not installed: tools/bootstrap installs the test extras (import-linter)")
    result = subprocess.run([str(lint), "--no-cache", str(tmp_path / "importlinter.toml")], cwd=tmp_path,
                            env={"PYTHONPATH": str(tmp_path / "src"), "PATH": "/usr/bin:/bin", "COLUMNS": "400"},
                            capture_output=True, text=True, timeout=300)
    return result.returncode, " ".join((result.stdout + result.stderr).split())


@pytest.mark.timeout(600)
def test_a_procedure_that_imports_an_emulator_breaks_the_contracts(tmp_path: Path) -> None:
    package = _copy(tmp_path)
    code, report = _lint(tmp_path)
    assert code == 0 and "3 kept, 0 broken" in report, report  # the copy as it is keeps every contract

    procedure = package / "procedures" / "tip_calibration.py"
    procedure.write_text(procedure.read_text() + "\nfrom tiptrack_copy.emulators.tool_motion import ToolMotion\n")
    code, report = _lint(tmp_path)
    assert code != 0 and "1 broken" in report, report
    assert "tiptrack_copy.procedures is not allowed to import tiptrack_copy.emulators" in report, report
    assert "tiptrack_copy.procedures.tip_calibration -> tiptrack_copy.emulators.tool_motion" in report, report


@pytest.mark.timeout(600)
def test_a_procedure_that_opens_its_own_station_breaks_the_contracts_through_the_factory(tmp_path: Path) -> None:
    package = _copy(tmp_path)
    procedure = package / "procedures" / "thermal.py"
    procedure.write_text(procedure.read_text() + "\nfrom tiptrack_copy.station.factory import open_station\n")
    code, report = _lint(tmp_path)
    assert code != 0, report
    assert "tiptrack_copy.procedures.thermal -> tiptrack_copy.station.factory" in report, report
