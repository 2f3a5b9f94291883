"""``tiptrack run`` end to end, as a subprocess: outputs, refusals, device faults injected through the backdoor
mid-run, a teardown that fails (the broken latch and ``tiptrack rehome``), SIGTERM / kill -9 in the middle of a
resumable phase followed by ``--resume``, and an operator who does not answer or aborts.

Where a test checks the devices' state after the run, the station is an emulator served by ``tiptrack emulate``
in its own process and the run is pointed at its station file, as at a bench: the devices outlive the run, and
the test reads their state through the emulator's backdoor afterwards (rig/tiptrack_testing/served_emulator.py).

The framework's own phases drive the devices here (``self_check``, ``table_check``, ``chamber_steps``: the
latter is a short resumable chamber step test with a checkpoint per step); test_run_production.py runs the
production sequence.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from tiptrack.limits import DEFAULT_LIMITS_PATH
from tiptrack.records.raw import list_streams, read_stream
from tiptrack.records.results_db import runs_of
from tiptrack.station.config import STATIONS_DIR
from tiptrack_testing.served_emulator import ServedEmulator, assert_safe, served_emulator

pytestmark = [pytest.mark.timeout(900), pytest.mark.module_cost(250)]

SERIAL = "TT-000042"


@pytest.fixture(autouse=True)
def _emulated_only(station_name: str) -> None:
    if station_name != "emulated":
        pytest.skip("these tests inject faults through the emulator's backdoor")


def run_cli(command: list[str], *arguments: str, timeout: float = 180) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*command, *arguments], capture_output=True, text=True, timeout=timeout)


def start_cli(command: list[str], *arguments: str) -> subprocess.Popen[str]:
    return subprocess.Popen([*command, *arguments], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(condition: Callable[[], Any], timeout: float, what: str) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def read_json(path: Path) -> dict[str, Any] | None:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def _text(path: Path) -> str:
    try:
        return path.read_text(errors="replace")
    except FileNotFoundError:
        return ""


def checkpoint_steps(folder: Path) -> int:
    state = read_json(folder / "state" / "chamber_steps.checkpoint.json")
    return len(state["steps"]) if state else 0


def backdoor(path: Path, request: dict[str, Any]) -> dict[str, Any]:
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as client:
        client.connect(str(path))
        client.sendall((json.dumps(request) + "\n").encode())
        reply = client.makefile("rb").readline()
    answer = json.loads(reply)
    assert answer.get("ok"), answer
    return answer


def remote(emulator: ServedEmulator, tmp_path: Path) -> list[str]:
    """The options of a run against a served emulator: its station file, its emulated operator, a state dir."""
    return ["--station", str(emulator.station_file), "--operator", emulator.operator,
            "--state-dir", str(tmp_path / "state")]


def phase(record: dict[str, Any], name: str) -> dict[str, Any]:
    return next(p for p in record["phases"] if p["name"] == name)


# ---------------------------------------------------------------------------------------------- outputs
def test_run_drives_the_station_and_writes_every_output(tiptrack_command: list[str], tmp_path: Path) -> None:
    result = run_cli(tiptrack_command, "run", "--tool-serial", SERIAL, "--out", str(tmp_path),
                     "--phases", "self_check,table_check", "--operator-name", "alice", "--seed", "3")
    assert result.returncode == 0, result.stderr + result.stdout
    assert "PASS" in result.stdout and "self_check" in result.stdout
    folder = tmp_path / SERIAL
    record = json.loads((folder / "record.json").read_text())
    for key in ("outcome", "phases", "measurements", "station", "software", "tool_serial", "operator", "timestamps"):
        assert key in record
    assert record["outcome"] == "PASS" and record["tool_serial"] == SERIAL and record["operator"] == "alice"
    assert record["software"]["version"] and record["station"]["name"] == "emulated"
    outcomes = {p["name"]: p["outcome"] for p in record["phases"]}
    assert outcomes["self_check"] == outcomes["table_check"] == "PASS"
    assert outcomes["imu_calibration"] == outcomes["accuracy_trial"] == "SKIPPED"  # listed although never run
    assert all(p["start"] and p["end"] for p in record["phases"] if p["outcome"] == "PASS")
    for m in record["measurements"]:
        assert {"name", "value", "unit", "low", "high", "marginal", "outcome"} <= set(m)
    rate = next(m for m in record["measurements"] if m["name"].startswith("IMU z rate"))
    assert rate["unit"] == "deg/s" and rate["high"] == 1.5 and rate["outcome"] == "PASS"
    # the operator scanned the tool's label: the emulated operator's answer is in the record with its times
    assert record["operator_kind"] == "emulated"
    scan = record["prompts"][0]
    assert scan["action"] == "scan_serial" and scan["outcome"] == "answered" and scan["answer"] == SERIAL
    assert scan["phase"] == "self_check" and scan["asked"] and scan["answered"] and scan["wait_s"] >= 0
    # the run's log: the phases and the devices' wire trace
    log = (folder / "run.log").read_text()
    assert "phase table_check PASS" in log and "tiptrack.wire.turntable" in log
    # raw: 4 s of IMU at 50 Hz, read back whole
    imu = read_stream(folder / "raw" / "table_check" / "imu.arrows")
    assert len(imu) == 200 and imu.torn_bytes == 0 and imu.columns["dtheta"].shape == (200, 3)
    # report: one self-contained file
    report = (folder / "report.html").read_text()
    assert "<script" not in report and "src=\"http" not in report and SERIAL in report
    assert "No data" in report  # the plots of the phases that did not run say so
    # results database: one row for this run
    rows = runs_of(f"sqlite:///{tmp_path / 'results.sqlite'}", SERIAL)
    assert [r["outcome"] for r in rows] == ["PASS"] and rows[0]["operator"] == "alice"
    assert rows[0]["measurements"] == len(record["measurements"])


# --------------------------------------------------------------------------------------------- refusals
def _broken_calibration(path: Path) -> Path:
    from tiptrack.records.calibration_file import build_document, write_calibration

    document = build_document(tool_serial=SERIAL, created="2026-12-13T00:00:00Z", software={"version": "0.1.0"},
                              station="emulated", operator="x", sections={"tip": {"offset_b_m": [0.0, 0.0, 0.15]}},
                              provenance={})
    write_calibration(path, document)
    path.write_text(path.read_text().replace("0.15", "0.16"))  # edited without re-signing
    return path


@pytest.mark.parametrize("case", ["serial", "station", "calibration", "phase", "existing", "resume-nothing",
                                  "calibration-due", "limits"])
def test_bad_input_is_refused_before_anything_moves(tiptrack_command: list[str], tmp_path: Path, case: str) -> None:
    arguments = ["run", "--tool-serial", SERIAL, "--out", str(tmp_path), "--phases", "self_check"]
    expected = {"serial": "--tool-serial", "station": "bad-station.yaml", "calibration": "checksum",
                "phase": "unknown phase", "existing": "--resume", "resume-nothing": "no run to resume",
                "calibration-due": "reference stage's calibration (certificate EMU-CAL-STAGE) was due on 2020-01-31",
                "limits": 'limits.yaml: phases.tip_calibration["tip.imu.sigma_{axis}"].unit'}[case]
    if case == "serial":
        arguments[2] = "T-42"
    elif case == "station":
        bad = tmp_path / "bad-station.yaml"
        bad.write_text("name: bench\nemulated: false\nimu: {driver: mip, baudrate: -5}\n")
        arguments += ["--station", str(bad)]
    elif case == "calibration":
        arguments += ["--calibration", str(_broken_calibration(tmp_path / "calibration.yaml"))]
    elif case == "phase":
        arguments[-1] = "self_check,warp_drive"
    elif case == "existing":
        (tmp_path / SERIAL).mkdir()
    elif case == "resume-nothing":
        arguments.append("--resume")
    elif case == "calibration-due":  # the emulated station with its stage's certificate lapsed
        lapsed = tmp_path / "lapsed-station.yaml"
        lapsed.write_text((STATIONS_DIR / "emulated.yaml").read_text().replace(
            "{certificate: EMU-CAL-STAGE, due: 2099-12-31}", "{certificate: EMU-CAL-STAGE, due: 2020-01-31}"))
        arguments += ["--station", str(lapsed)]
    elif case == "limits":  # a limits file with a wrong unit
        limits = tmp_path / "limits.yaml"
        limits.write_text(DEFAULT_LIMITS_PATH.read_text().replace("unit: mm\n      high: 0.5", "unit: um\n      high: 0.5",
                                                                  1))
        arguments += ["--limits", str(limits)]
    before = sorted(p.name for p in tmp_path.iterdir())
    result = run_cli(tiptrack_command, *arguments, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert expected in result.stderr, result.stderr
    assert "Traceback" not in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # no run folder, no database: nothing ran


# ----------------------------------------------------------------------------------------------- faults
def test_a_device_fault_mid_run_is_an_error_with_the_reason_a_safe_station_and_intact_raw_data(
        tiptrack_command: list[str], tmp_path: Path) -> None:
    folder = tmp_path / SERIAL
    with served_emulator(tmp_path / "emulator", seed=1, tool_serial=SERIAL) as emulator:
        with emulator.held() as world:  # the fault lands in the second step, however the processes are scheduled
            process = start_cli(tiptrack_command, "run", "--tool-serial", SERIAL, "--out", str(tmp_path),
                                "--phases", "chamber_steps", *remote(emulator, tmp_path))
            world.run_until(lambda: checkpoint_steps(folder) >= 1, "the first chamber step")
            emulator.request({"op": "inject", "endpoint": "chamber", "fault": {"type": "ChamberStuck"}})
        _, stderr = process.communicate(timeout=180)
        assert process.returncode == 2, stderr
        assert_safe(emulator.truth())  # the devices, read after the run has ended
    record = json.loads((folder / "record.json").read_text())
    assert record["outcome"] == "ERROR"
    steps = phase(record, "chamber_steps")
    assert steps["outcome"] == "ERROR" and "DeviceFault" in steps["reason"] and "chamber" in steps["reason"]
    assert "chamber_steps" in record["reason"]
    assert all(r["ok"] for r in record["station"]["teardown"])
    streams = list_streams(folder / "raw")
    first = read_stream(streams["chamber_steps/step00/imu"])
    assert len(first) == 200 and first.torn_bytes == 0
    assert not list((tmp_path / "state").glob("*.broken.json"))


def test_a_teardown_that_fails_latches_the_station_until_it_is_rehomed(tiptrack_command: list[str],
                                                                        tmp_path: Path) -> None:
    socket_path = tmp_path / "backdoor.sock"
    process = start_cli(tiptrack_command, "run", "--tool-serial", SERIAL, "--out", str(tmp_path),
                        "--phases", "chamber_steps", "--backdoor", str(socket_path))
    wait_for(lambda: checkpoint_steps(tmp_path / SERIAL) >= 1 and socket_path.exists(), 120, "the first step")
    backdoor(socket_path, {"op": "inject", "endpoint": "turntable", "fault": {"type": "Disconnect"}})
    _, stderr = process.communicate(timeout=180)
    assert process.returncode == 2, stderr
    record = json.loads((tmp_path / SERIAL / "record.json").read_text())
    assert record["outcome"] == "ERROR" and "latched broken" in record["reason"]
    table = next(r for r in record["station"]["teardown"] if r["device"] == "turntable")
    assert not table["ok"] and table["error"]
    latch = tmp_path / ".tiptrack-state" / "emulated.broken.json"
    assert latch.is_file()

    refused = run_cli(tiptrack_command, "run", "--tool-serial", "TT-000043", "--out", str(tmp_path),
                      "--phases", "self_check", timeout=60)
    assert refused.returncode == 2 and "latched broken" in refused.stderr and "rehome" in refused.stderr
    assert not (tmp_path / "TT-000043").exists()

    rehomed = run_cli(tiptrack_command, "rehome", "--out", str(tmp_path), timeout=120)
    assert rehomed.returncode == 0, rehomed.stdout + rehomed.stderr
    assert not latch.exists()
    again = run_cli(tiptrack_command, "run", "--tool-serial", "TT-000043", "--out", str(tmp_path),
                    "--phases", "self_check", timeout=60)
    assert again.returncode == 0, again.stderr


# ------------------------------------------------------------------------------------- abort and resume
@pytest.mark.parametrize("how", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL], ids=["SIGTERM", "Ctrl-C", "kill-9"])
def test_killed_mid_phase_the_record_says_aborted_and_resume_completes(tiptrack_command: list[str],
                                                                       tmp_path: Path, how: signal.Signals) -> None:
    folder = tmp_path / SERIAL
    with served_emulator(tmp_path / "emulator", seed=1, tool_serial=SERIAL) as emulator:
        _killed_then_resumed(tiptrack_command, tmp_path, folder, how, emulator)


def _killed_then_resumed(tiptrack_command: list[str], tmp_path: Path, folder: Path, how: signal.Signals,
                         emulator: ServedEmulator) -> None:
    # the world held by the test from the start, so the signal lands after the first step and before the second
    # ends however the three processes are scheduled (a step is about 0.4 s of wall time)
    with emulator.held() as world:
        process = start_cli(tiptrack_command, "run", "--tool-serial", SERIAL, "--out", str(tmp_path),
                            "--phases", "self_check,chamber_steps", *remote(emulator, tmp_path))
        world.run_until(lambda: checkpoint_steps(folder) >= 1, "the first completed chamber step")
        os.kill(process.pid, how)
        if how == signal.SIGKILL:
            process.wait(timeout=120)
        else:  # the phase has ended ABORTED before the world moves on; then the teardown needs the world
            wait_for(lambda: "phase chamber_steps ABORTED" in _text(folder / "run.log"), 120, "the phase to stop")
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == (-signal.SIGKILL if how == signal.SIGKILL else 2), stderr

    # the record says ABORTED with the phase that was running (after kill -9: written by the run's sentinel)
    record = wait_for(lambda: (r := read_json(folder / "record.json")) and r["outcome"] != "RUNNING" and r,
                      15, "the record to be closed")
    assert record["outcome"] == "ABORTED"
    assert phase(record, "self_check")["outcome"] == "PASS"
    assert phase(record, "chamber_steps")["outcome"] == "ABORTED"
    if how != signal.SIGKILL:
        assert how.name in record["reason"] and "chamber_steps" in record["reason"]
        assert_safe(emulator.truth())  # the teardown ran before the process ended
    else:
        assert "SIGKILL" in record["reason"]
    # the raw data up to the interruption reads back: every checkpointed step has its whole recording
    completed = checkpoint_steps(folder)
    assert completed == 1  # the signal landed where the test held the world: after the first step, in the second
    streams = list_streams(folder / "raw")
    for index in range(completed):
        recording = read_stream(streams[f"chamber_steps/step{index:02d}/imu"])
        assert len(recording) >= 200 and recording.torn_bytes == 0
    assert len(read_stream(streams["chamber_steps/steps"]).events) == completed

    resumed = run_cli(tiptrack_command, "run", "--tool-serial", SERIAL, "--out", str(tmp_path), "--resume",
                      *remote(emulator, tmp_path))
    assert resumed.returncode == 0, resumed.stderr + resumed.stdout
    record = json.loads((folder / "record.json").read_text())
    assert record["outcome"] == "PASS" and len(record["attempts"]) == 2
    steps = phase(record, "chamber_steps")
    assert steps["outcome"] == "PASS" and steps["resumed_from_checkpoint"] and steps["attempts"] == 2
    assert phase(record, "self_check")["attempts"] == 1  # completed phases are kept, not run again
    events = read_stream(folder / "raw" / "chamber_steps" / "steps.arrows").events
    assert [e["index"] for e in events] == [0, 1, 2]  # each step done once: resumed after the last completed one
    rows = runs_of(f"sqlite:///{tmp_path / 'results.sqlite'}", SERIAL)
    assert len(rows) == 1 and rows[0]["outcome"] == "PASS" and rows[0]["attempts"] == 2


# ------------------------------------------------------------------------------------- the operator stops
@pytest.mark.parametrize(("action", "behaviour", "phases", "stopped"), [
    ("scan_serial", "ignore", "self_check,chamber_steps", "self_check"),
    # the resumed calibration is a whole one (about 3300 s of table time, a third of this module's wall): slow; the
    # operator's abort at a prompt and its resume are proven quickly in-process by the station interface's tests
    pytest.param("mount_imu", "abort", "self_check,imu_calibration", "imu_calibration", marks=pytest.mark.slow),
], ids=["unanswered-scan", "aborted-fixture-turn"])
def test_an_operator_who_does_not_answer_or_aborts_ends_the_run_aborted_and_safe_and_resume_completes(
        tiptrack_command: list[str], tmp_path: Path, action: str, behaviour: str, phases: str, stopped: str) -> None:
    folder = tmp_path / SERIAL
    with served_emulator(tmp_path / "emulator", seed=1, tool_serial=SERIAL) as emulator:
        emulator.request({"op": "operator_behaviour", "action": action, "behaviour": behaviour, "count": 1})
        result = run_cli(tiptrack_command, "run", "--tool-serial", SERIAL, "--out", str(tmp_path), "--phases", phases,
                         *remote(emulator, tmp_path))
        assert result.returncode == 2, result.stdout + result.stderr
        assert_safe(emulator.truth())
        record = json.loads((folder / "record.json").read_text())
        assert record["outcome"] == "ABORTED" and stopped in record["reason"] and action in record["reason"]
        assert phase(record, stopped)["outcome"] == "ABORTED"
        last = record["prompts"][-1]
        assert last["action"] == action and last["phase"] == stopped
        assert last["outcome"] == ("timeout" if behaviour == "ignore" else "aborted") and last["answered"]
        if behaviour == "ignore":  # it waited its whole timeout (run time), then gave up
            assert last["wait_s"] >= last["timeout_s"]

        resumed = run_cli(tiptrack_command, "run", "--tool-serial", SERIAL, "--out", str(tmp_path), "--resume",
                          *remote(emulator, tmp_path), timeout=600)
        assert resumed.returncode == 0, resumed.stdout + resumed.stderr
        assert_safe(emulator.truth())
    record = json.loads((folder / "record.json").read_text())
    assert record["outcome"] == "PASS" and len(record["attempts"]) == 2
    outcomes = [(p["action"], p["outcome"]) for p in record["prompts"]]
    assert (action, "timeout" if behaviour == "ignore" else "aborted") in outcomes  # the stop stays on record
    assert all(outcome == "answered" for _, outcome in outcomes[outcomes.index((action, last["outcome"])) + 1:])
