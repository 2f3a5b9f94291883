"""A person at the terminal answers the run's prompts: ``tiptrack run --operator terminal`` on the built-in
emulated station, its standard input and output on a pseudo-terminal that this test reads and types into, as a
person (or a barcode scanner) would. The prompts come in the run's order with their pictures, each answer is
taken from the terminal, and the record holds them all."""

from __future__ import annotations

import json
import os
import pty
import re
import select
import subprocess
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.timeout(600), pytest.mark.module_cost(80)]
SERIAL = "TT-000077"


class Terminal:
    """The pseudo-terminal's master side: what the run printed so far, and typing into it."""

    def __init__(self, master: int) -> None:
        self.master = master
        self.text = ""
        self.cursor = 0  # where the last match ended: prompts are read in the order they came

    def wait_for(self, pattern: str, timeout_s: float) -> re.Match[str]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            match = re.compile(pattern).search(self.text, self.cursor)
            if match:
                self.cursor = match.end()
                return match
            readable, _, _ = select.select([self.master], [], [], 0.2)
            if readable:
                try:
                    self.text += os.read(self.master, 65536).decode(errors="replace")
                except OSError:  # the run closed its end
                    break
        raise AssertionError(f"no {pattern!r} on the terminal within {timeout_s:g} s; it shows:\n{self.text[-3000:]}")

    def type(self, line: str) -> None:
        os.write(self.master, (line + "\r").encode())


def test_the_terminal_operator_answers_every_prompt_in_order_with_its_picture(
        station_name: str, tiptrack_command: list[str], tmp_path: Path) -> None:
    if station_name != "emulated":
        pytest.skip("drives the built-in emulated station")
    master, slave = pty.openpty()
    log = (tmp_path / "stderr.txt").open("w")
    process = subprocess.Popen([*tiptrack_command, "run", "--tool-serial", SERIAL, "--out", str(tmp_path),
                                "--phases", "self_check,imu_calibration", "--operator", "terminal"],
                               stdin=slave, stdout=slave, stderr=log, close_fds=True)
    os.close(slave)
    terminal = Terminal(master)
    try:
        terminal.wait_for(r"OPERATOR \[scan_serial\] Scan the serial label", 120)
        terminal.wait_for(r"> ", 10)
        terminal.type(SERIAL)  # a barcode scanner types the label and presses Enter
        mountings = []
        for _ in range(3):  # the calibration's three mountings of the IMU fixture, each drawn
            prompt = terminal.wait_for(r"OPERATOR \[mount_imu\] Turn the IMU fixture on the rate table to "
                                       r"orientation (\w+)", 300)
            mountings.append(prompt.group(1))
            terminal.wait_for(rf"Fixture orientation {prompt.group(1)}: the IMU on the rate table's inner platform", 10)
            terminal.wait_for(r"platform \+x \(tilt axis\)", 10)
            terminal.wait_for(r"> ", 10)
            terminal.type("")
        assert process.wait(timeout=400) == 0, terminal.text[-3000:]
    finally:
        if process.poll() is None:
            process.kill()
        os.close(master)
        log.close()
    assert mountings == ["X", "Y", "Z"]
    record = json.loads((tmp_path / SERIAL / "record.json").read_text())
    assert record["outcome"] == "PASS" and record["operator_kind"] == "terminal"
    prompts = [(p["action"], p["parameters"].get("mounting"), p["outcome"], p["answer"]) for p in record["prompts"]]
    assert prompts == [("scan_serial", None, "answered", SERIAL), ("mount_imu", "X", "answered", "done"),
                       ("mount_imu", "Y", "answered", "done"), ("mount_imu", "Z", "answered", "done")]
    assert all(p["by"] == "terminal" and p["asked"] and p["answered"] for p in record["prompts"])
