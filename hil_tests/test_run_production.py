"""The production run itself, on the emulated station: ``tiptrack run`` with the default sequence (self-check,
IMU calibration, thermal soak and ramp, tip calibration, registration, accuracy trial) ends with PASS and every
output; the calibration file loads back into the core; the report opens in headless Chromium without errors and
its screenshot shows the plots; known-bad tools (the run's own calibration with the gyro scale factors 1 % off,
or the tip offset 1.5 mm off, validly re-signed) FAIL the trial through the reference.

The run takes minutes: it is done once per module and shared.
"""

from __future__ import annotations

import copy
import importlib
import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.stats import binom, norm

from tiptrack.records.calibration_file import build_document, load_calibration, write_calibration
from tiptrack.records.raw import list_streams, read_stream
from tiptrack.records.results_db import runs_of
from tiptrack.run.registry import default_registry

# The whole production sequence runs once (about 8 minutes on 2 cores) and its outputs are checked by the tests
# that share it; the corrupted-calibration trial (4 more minutes) and the interrupted soaks are slow.
pytestmark = [pytest.mark.timeout(1500), pytest.mark.module_cost(1200)]

SERIAL = "TT-000100"
ROOT = Path(__file__).resolve().parent.parent
SCREENSHOT = ROOT / "tools" / "report_screenshot"


PROCEDURES = ("imu_calibration", "thermal", "thermal_cycle", "tip_calibration", "registration", "accuracy_trial",
              "static_accuracy")


@pytest.mark.parametrize("name", PROCEDURES)
def test_every_procedure_of_the_production_sequence_imports(name: str) -> None:
    """A procedure that fails to import is a failure here, never a skip of the tests that use it."""
    importlib.import_module(f"tiptrack.procedures.{name}")


@pytest.fixture(scope="module")
def production(station_name: str, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    if station_name != "emulated":
        pytest.skip("the production-run acceptance runs on the emulated station (hardware: run it by hand)")
    out = tmp_path_factory.mktemp("production")
    start = time.monotonic()
    result = subprocess.run([sys.executable, "-m", "tiptrack.cli", "run", "--tool-serial", SERIAL, "--out", str(out),
                             "--seed", "1"], capture_output=True, text=True, timeout=1400)
    wall_s = time.monotonic() - start
    print(f"tiptrack run (production sequence, emulated, seed 1): exit {result.returncode}, {wall_s:.0f} s wall")
    return {"out": out, "folder": out / SERIAL, "result": result, "wall_s": wall_s}


def test_the_production_run_passes_with_every_output(production: dict[str, Any]) -> None:
    result, folder = production["result"], production["folder"]
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    record = json.loads((folder / "record.json").read_text())
    assert record["outcome"] == "PASS"
    selected = [p.name for p in default_registry() if p.default]
    assert {p["name"]: p["outcome"] for p in record["phases"] if p["name"] in selected} == dict.fromkeys(selected, "PASS")
    assert all(m["outcome"] in ("PASS", "MARGINAL", "INFO") for m in record["measurements"])
    streams = list_streams(folder / "raw")
    for name in selected[1:]:
        assert any(s.startswith(name + "/") for s in streams), f"no raw data from {name}"
    assert all(read_stream(path).torn_bytes == 0 for path in streams.values())
    rows = runs_of(f"sqlite:///{production['out'] / 'results.sqlite'}", SERIAL)
    assert [r["outcome"] for r in rows] == ["PASS"]


def test_the_calibration_file_is_signed_and_loads_back_into_the_core(production: dict[str, Any]) -> None:
    calibration = load_calibration(production["folder"] / "calibration.yaml")
    assert {"imu", "tip"} <= set(calibration.sections())
    parameters = calibration.imu_parameters()  # the core's ImuParameters
    assert parameters.to_dict()["gyro"]["scale_factor"].shape == (3,)
    assert calibration.imu_error_model() is not None
    assert calibration.tip_offset_m.shape == (3,)


@pytest.mark.skipif(shutil.which("chromium") is None, reason="needs Debian's chromium (tools/bootstrap installs it)")
def test_the_report_opens_in_headless_chromium_without_errors(production: dict[str, Any]) -> None:
    report = production["folder"] / "report.html"
    shot = production["folder"] / "report.png"
    check = subprocess.run([sys.executable, str(SCREENSHOT), str(report), "--out", str(shot), "--min-images", "5",
                            "--json"], capture_output=True, text=True, timeout=180)
    assert check.returncode == 0, check.stdout + check.stderr
    findings = json.loads(check.stdout)
    assert findings["problems"] == [] and findings["broken_images"] == 0
    assert shot.stat().st_size > 50_000


def _known_bad(production: dict[str, Any], tmp_path: Path, corrupt: Any) -> tuple[subprocess.CompletedProcess[str],
                                                                                  dict[str, Any]]:
    """The production run's calibration, corrupted by ``corrupt(sections)`` and validly re-signed, through
    ``tiptrack run --calibration`` (the registration and the trial run again on a fresh station of the same
    seed)."""
    good = load_calibration(production["folder"] / "calibration.yaml")
    sections = copy.deepcopy(good.sections())
    corrupt(sections)
    corrupted = tmp_path / "corrupted.yaml"
    write_calibration(corrupted, build_document(tool_serial=SERIAL, created="2026-12-13T00:00:00Z",
                                                software=good.document["software"], station="emulated",
                                                operator="test", sections=sections, provenance={}))
    result = subprocess.run([sys.executable, "-m", "tiptrack.cli", "run", "--tool-serial", SERIAL, "--out",
                             str(tmp_path / "out"), "--seed", "1", "--phases", "self_check,registration,accuracy_trial",
                             "--calibration", str(corrupted)], capture_output=True, text=True, timeout=1400)
    return result, json.loads((tmp_path / "out" / SERIAL / "record.json").read_text())


def _failed(record: dict[str, Any]) -> list[str]:
    return [m["name"] for m in record["measurements"] if m["phase"] == "accuracy_trial" and m["outcome"] == "FAIL"]


@pytest.mark.slow  # the registration and a second full accuracy trial (a 68 s motion per path)
def test_a_tool_whose_gyro_scale_factors_are_1_percent_off_fails_through_the_reference(
        production: dict[str, Any], tmp_path: Path) -> None:
    def corrupt(sections: dict[str, Any]) -> None:
        sections["imu"]["gyro"]["scale_factor"] = [k + 0.01 for k in sections["imu"]["gyro"]["scale_factor"]]

    result, record = _known_bad(production, tmp_path, corrupt)
    assert record["outcome"] == "FAIL" and result.returncode == 1, (result.returncode, _failed(record))
    assert any(name.startswith("trial.gyro_scale_") for name in _failed(record)), _failed(record)


@pytest.mark.slow  # the registration and a second full accuracy trial (a 68 s motion per path)
def test_a_tool_whose_tip_offset_is_1_5_mm_off_fails_through_the_reference(production: dict[str, Any],
                                                                           tmp_path: Path) -> None:
    def corrupt(sections: dict[str, Any]) -> None:
        sections["tip"]["offset_b_m"][0] += 1.5e-3

    result, record = _known_bad(production, tmp_path, corrupt)
    assert record["outcome"] == "FAIL" and result.returncode == 1, (result.returncode, _failed(record))
    assert any(name.startswith("trial.lever_arm_x") for name in _failed(record)), _failed(record)


@pytest.mark.slow  # the soak's own length (CI covers the same mechanics with chamber_steps in test_run.py)
@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_the_soak_interrupted_resumes_from_its_last_completed_step(station_name: str, tmp_path: Path,
                                                                   how: str) -> None:
    """The real soak, killed after its first completed step (SIGTERM, then kill -9) against an emulator in its own
    process: the record says ABORTED with the soak, the devices are safe after SIGTERM (read from the emulator),
    the raw data reads back, and --resume continues after the last completed step."""
    import os
    import signal

    from tiptrack_testing.served_emulator import assert_safe, served_emulator

    if station_name != "emulated":
        pytest.skip("emulated station only")
    folder = tmp_path / SERIAL
    checkpoint = folder / "state" / "thermal_soak.checkpoint.json"
    with served_emulator(tmp_path / "emulator", seed=2, tool_serial=SERIAL) as emulator:
        command = [sys.executable, "-m", "tiptrack.cli", "run", "--tool-serial", SERIAL, "--out", str(tmp_path),
                   "--station", str(emulator.station_file), "--operator", emulator.operator,
                   "--state-dir", str(tmp_path / "state-dir"), "--phases", "self_check,thermal_soak"]
        process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 900
        while not checkpoint.exists():
            assert process.poll() is None, "the run ended before the soak checkpointed a step: " + \
                process.stderr.read()[-2000:]
            assert time.monotonic() < deadline, "no soak checkpoint within 900 s"
            time.sleep(0.2)
        first = json.loads(checkpoint.read_text())
        os.kill(process.pid, getattr(signal, how))
        process.communicate(timeout=300)
        deadline = time.monotonic() + 20
        while json.loads((folder / "record.json").read_text())["outcome"] == "RUNNING":
            assert time.monotonic() < deadline, "the record stayed RUNNING"
            time.sleep(0.1)
        record = json.loads((folder / "record.json").read_text())
        soak = next(p for p in record["phases"] if p["name"] == "thermal_soak")
        assert record["outcome"] == "ABORTED" and soak["outcome"] == "ABORTED" and how in record["reason"]
        if how == "SIGTERM":
            assert_safe(emulator.truth())
        streams = list_streams(folder / "raw")
        soak_streams = [read_stream(p) for name, p in streams.items() if name.startswith("thermal_soak/")]
        assert soak_streams and all(s.torn_bytes == 0 for s in soak_streams) and sum(len(s) for s in soak_streams) > 0

        resumed = subprocess.run([*command[:-2], "--resume"], capture_output=True, text=True, timeout=1400)
        assert resumed.returncode == 0, resumed.stdout[-3000:] + resumed.stderr[-3000:]
    record = json.loads((folder / "record.json").read_text())
    soak = next(p for p in record["phases"] if p["name"] == "thermal_soak")
    assert record["outcome"] == "PASS" and soak["resumed_from_checkpoint"] and soak["attempts"] == 2
    assert json.loads(checkpoint.read_text()) != first  # it went on from the first checkpoint


# ------------------------------------------------------------------------------ the same from another process
BENCH_PATH_PHASES = "self_check,imu_calibration,tip_calibration"
_SIGMA_OF = [(re.compile(r"^(imu_cal\.\w+)\.scale_factor\.(\w)$"), r"\1.scale_factor_sigma.\2"),
             (re.compile(r"^(imu_cal\.\w+)\.bias\.(\w)$"), r"\1.bias_sigma.\2"),
             (re.compile(r"^(imu_cal\.\w+)\.misalignment\.(\w\w)$"), r"\1.misalignment_sigma.\2"),
             (re.compile(r"^tip\.imu\.offset_(\w)$"), r"tip.imu.sigma_\1")]


def agreement_in_sigma(a: dict[str, Any], b: dict[str, Any]) -> dict[str, float]:
    """Every estimate the two records share that reports its sigma: |a - b| over the combined sigma."""
    va = {m["name"]: m["value"] for m in a["measurements"]}
    vb = {m["name"]: m["value"] for m in b["measurements"]}
    out = {}
    for name in va.keys() & vb.keys():
        for pattern, sigma_name in _SIGMA_OF:
            if pattern.match(name):
                sigma = pattern.sub(sigma_name, name)
                if sigma in va and sigma in vb:
                    out[name] = abs(va[name] - vb[name]) / float(np.hypot(va[sigma], vb[sigma]))
    return out


def run_from_another_process(folder: Path, seed: int, serial: str, phases: str | None, block_truth: bool
                             ) -> tuple[subprocess.CompletedProcess[str], dict[str, Any]]:
    """``tiptrack run`` against ``tiptrack emulate --write-station`` in another process (the emulated operator
    through its socket), the emulator's truth blocked throughout when asked (every read of it raises); ``phases``
    None: the default sequence."""
    from tiptrack.station.backdoor_client import BackdoorError
    from tiptrack_testing.served_emulator import served_emulator

    with served_emulator(folder / "emulator", seed=seed, tool_serial=serial) as emulator:
        if block_truth:
            emulator.request({"op": "block_truth", "blocked": True})
        result = subprocess.run([sys.executable, "-m", "tiptrack.cli", "run", "--tool-serial", serial, "--out",
                                 str(folder / "out"), "--station", str(emulator.station_file), "--operator",
                                 emulator.operator, "--state-dir", str(folder / "state"),
                                 *(["--phases", phases] if phases else [])],
                                capture_output=True, text=True, timeout=3600)
        if block_truth:  # it stayed blocked: nothing could have read it
            with pytest.raises(BackdoorError, match="TruthBlocked"):
                emulator.truth()
    return result, json.loads((folder / "out" / serial / "record.json").read_text())


def test_the_same_phases_from_another_process_with_the_truth_blocked_agree_with_the_in_process_run(
        production: dict[str, Any], tmp_path: Path) -> None:
    """The IMU and tip calibrations through a station file against an emulator in another process, its truth
    unreachable: PASS, with every prompt answered in the record, no limited measurement computed from truth,
    and the estimates within 2 sigma of the in-process production run of the same unit (seed 1) as a family:
    no more outside than chance puts there, none outside 3.5 sigma."""
    result, remote = run_from_another_process(tmp_path, 1, SERIAL, BENCH_PATH_PHASES, block_truth=True)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert remote["outcome"] == "PASS" and remote["station"]["name"] == "emulated-remote"
    assert [(p["action"], p["outcome"]) for p in remote["prompts"]] == [
        ("scan_serial", "answered"), ("mount_imu", "answered"), ("mount_imu", "answered"),
        ("mount_imu", "answered"), ("move_tool", "answered"), ("seat_tool", "answered")]
    assert not [m["name"] for m in remote["measurements"] if "truth" in m["name"]]
    local = json.loads((production["folder"] / "record.json").read_text())
    ratios = agreement_in_sigma(local, remote)
    assert len(ratios) >= 3 * 2 * 3 + 3, sorted(ratios)  # scale factors, biases and misalignments, and the tip
    worst = max(ratios, key=ratios.get)
    outside = sorted(name for name, ratio in ratios.items() if ratio > 2.0)
    print(f"worst agreement: {worst} at {ratios[worst]:.2f} sigma over {len(ratios)} estimates; outside 2 sigma: "
          f"{outside}")
    # Each estimate within 2 of its combined sigmas, as a family: of n estimates agreeing in distribution, about
    # 4.6 % each fall outside 2 sigma by chance (the largest of 21 is 2.2 sigma on average), so the test allows
    # as many outside 2 sigma as a binomial(n, 0.046) reaches 99 % of the time (4 of 21), and none outside 3.5
    # sigma (the whole family's 1 % point)
    allowed = int(binom.ppf(0.99, len(ratios), 2 * norm.sf(2.0)))
    assert len(outside) <= allowed, (allowed, sorted(ratios.items(), key=lambda kv: -kv[1])[:5])
    assert ratios[worst] <= 3.5, sorted(ratios.items(), key=lambda kv: -kv[1])[:5]


@pytest.mark.slow  # the whole sequence twice, in process and through a station file (about 30 minutes each)
def test_the_whole_sequence_from_another_process_gives_the_in_process_verdicts(tmp_path: Path) -> None:
    """Every default phase, accuracy trial included, against an emulator in another process with its truth
    blocked: PASS, each phase's and each measurement's verdict (pass, fail or inconclusive) equal to the
    in-process run of the same seed, and the calibration estimates within 2 sigma of it."""
    serial = "TT-000005"
    local_run = subprocess.run([sys.executable, "-m", "tiptrack.cli", "run", "--tool-serial", serial, "--out",
                                str(tmp_path / "local"), "--seed", "5"], capture_output=True, text=True, timeout=3600)
    assert local_run.returncode == 0, local_run.stderr[-3000:]
    local = json.loads((tmp_path / "local" / serial / "record.json").read_text())
    result, remote = run_from_another_process(tmp_path / "remote", 5, serial, None, block_truth=True)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert remote["outcome"] == local["outcome"] == "PASS"
    assert {p["name"]: p["outcome"] for p in remote["phases"]} == {p["name"]: p["outcome"] for p in local["phases"]}
    assert "accuracy_trial" in {p["name"] for p in remote["phases"]}
    def verdict(outcome: str) -> str:  # a MARGINAL pass is a pass: the two runs' numbers differ within noise
        return "PASS" if outcome in ("PASS", "MARGINAL", "INFO") else outcome

    verdicts = {(m["phase"], m["name"]): verdict(m["outcome"]) for m in local["measurements"]}
    remote_verdicts = {(m["phase"], m["name"]): verdict(m["outcome"]) for m in remote["measurements"]}
    assert remote_verdicts == verdicts, {k: (verdicts.get(k), v) for k, v in remote_verdicts.items()
                                         if verdicts.get(k) != v}
    assert all(p["outcome"] == "answered" for p in remote["prompts"])
    assert len(remote["prompts"]) == len(local["prompts"])
    ratios = agreement_in_sigma(local, remote)
    worst = max(ratios, key=ratios.get)
    print(f"worst agreement: {worst} at {ratios[worst]:.2f} sigma over {len(ratios)} estimates")
    assert ratios[worst] <= 2.0
