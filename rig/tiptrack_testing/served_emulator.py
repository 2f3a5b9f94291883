"""An emulated station served by ``tiptrack emulate`` in its own process, for tests that drive it as a bench:
the run is another process pointed at the written station file, and the test reads the devices' state through
the emulator's backdoor afterwards (as one would walk up to a bench), or tells the emulated operator what to do.

    with served_emulator(tmp_path, seed=5) as emulator:
        subprocess.run([... "run", "--station", str(emulator.station_file),
                        "--operator", f"emulated:{emulator.socket}", ...])
        emulator.truth()["chamber"]["setpoint_c"]
        emulator.request({"op": "operator_behaviour", "action": "move_tool", "behaviour": "ignore"})
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tiptrack.station.backdoor_client import BackdoorClient


@dataclass
class ServedEmulator:
    process: subprocess.Popen[str]
    station_file: Path
    socket: Path
    endpoints: dict[str, Any]

    @property
    def operator(self) -> str:
        """The ``--operator`` of a run against it."""
        return f"emulated:{self.socket}"

    def request(self, request: dict[str, Any]) -> dict[str, Any]:
        with BackdoorClient(self.socket, timeout_s=60.0) as client:
            return client.request(request)

    def truth(self) -> dict[str, Any]:
        return self.request({"op": "truth"})["truth"]

    @contextmanager
    def held(self) -> Iterator[WorldHold]:
        """The test as one more gated host of the world's clock (the backdoor's ``gate``): simulated time stands
        still except while the test lets it run (``WorldHold.run_until``), so an event a test must land between
        two of the run's steps (a signal, a fault) lands there however slowly either process is scheduled. The
        hold ends with the block (the connection closes, which leaves the gate)."""
        with BackdoorClient(self.socket, timeout_s=60.0) as client:
            now = client.request({"op": "clock", "call": "gate"})["t_ns"]
            yield WorldHold(client, int(now))


@dataclass
class WorldHold:
    client: BackdoorClient
    now_ns: int

    def run_until(self, condition: Callable[[], Any], what: str, step_s: float = 2.0,
                  limit_s: float = 3600.0) -> Any:
        """Let simulated time pass ``step_s`` at a time until ``condition()`` holds, then hold the world again
        (within one step of the instant it came true); ``limit_s`` of simulated time at most."""
        start = self.now_ns
        while self.now_ns - start < limit_s * 1e9:
            value = condition()
            if value:
                return value
            reply = self.client.request({"op": "clock", "call": "sleep_until",
                                         "t_ns": self.now_ns + int(step_s * 1e9)})
            self.now_ns = int(reply["t_ns"])
            if reply.get("closed"):
                break
        raise AssertionError(f"{what}: not within {limit_s:g} s of simulated time")


def assert_safe(truth: dict[str, Any], ambient_c: float = 23.0) -> None:
    """Every device in its safe state, as the emulated world has it: the table stopped with its motors off, the
    chamber at its ambient set point with no profile running, the stage's drives not enabled, the IMU idle."""
    for axis in truth["turntable"]:
        assert not axis["motor_on"] and abs(axis["rate_dps"]) < 0.01, axis
    assert abs(truth["chamber"]["setpoint_c"] - ambient_c) < 1e-6, truth["chamber"]
    assert all(state != "OPERATION_ENABLED" for state in truth["stage"]["drive_state"].values()), truth["stage"]


@contextmanager
def served_emulator(folder: Path, seed: int = 1, tool_serial: str = "", station: str = "emulated",
                    speed: float | None = None, timeout_s: float = 60.0) -> Iterator[ServedEmulator]:
    """``tiptrack emulate --write-station`` in a subprocess (this interpreter, so the same package), until the
    block ends (then SIGTERM, and kill after 20 s)."""
    folder.mkdir(parents=True, exist_ok=True)
    station_file, socket_path = folder / "station.yaml", folder / "backdoor.sock"
    command = [sys.executable, "-m", "tiptrack.cli", "emulate", "--station", station, "--seed", str(seed),
               "--write-station", str(station_file), "--backdoor", str(socket_path)]
    if tool_serial:
        command += ["--tool-serial", tool_serial]
    if speed is not None:
        command += ["--speed", str(speed)]
    log = (folder / "emulate.log").open("w")  # its warnings: a pipe nobody reads would block it once full
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=log, text=True)
    try:
        assert process.stdout is not None
        line = _first_line(process, timeout_s)
        endpoints = json.loads(line)
        yield ServedEmulator(process, station_file, socket_path, endpoints)
    finally:
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
            try:
                process.wait(20)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait(10)
        log.close()


def _first_line(process: subprocess.Popen[str], timeout_s: float) -> str:
    """The emulator's one line of endpoints (it prints it once everything is served)."""
    assert process.stdout is not None
    fd = process.stdout.fileno()
    deadline = time.monotonic() + timeout_s
    buffer = b""
    while time.monotonic() < deadline:
        readable, _, _ = select.select([fd], [], [], 0.2)
        if readable:
            chunk = os.read(fd, 65536)
            buffer += chunk
            if b"\n" in buffer:
                return buffer.split(b"\n", 1)[0].decode()
            if not chunk and process.poll() is not None:
                break
        elif process.poll() is not None:
            break
    if process.poll() is not None:
        raise RuntimeError(f"tiptrack emulate ended (exit {process.returncode}); see its log beside the station "
                           "file (emulate.log)")
    raise TimeoutError(f"tiptrack emulate printed no endpoints within {timeout_s:g} s")
