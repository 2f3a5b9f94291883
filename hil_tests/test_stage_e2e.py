"""End to end, the stage as on the bench: the emulator in its own process on wall time (speed 1), the
CanopenStage driver in this one on a WallClock, nothing shared but the slcan pty and the backdoor pipe.

It visits the corners of a small cube, checks each read-back against the emulator's truth, survives a drive
fault injected from the backdoor, and leaves every axis safe.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from collections.abc import Iterator

import pytest

from tiptrack.clock import WallClock
from tiptrack.devices.errors import DeviceFault
from tiptrack.devices.stage_canopen import CanopenStage, CanopenStageSettings, StageAxisSettings

pytestmark = pytest.mark.timeout(120)


class Emulator:
    def __init__(self) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-m", "tiptrack.emulators.emulated_stage", "--speed", "1"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        )
        assert self.process.stdout is not None
        self.endpoint = json.loads(self.process.stdout.readline())["stage"]

    def ask(self, command: str) -> object:
        assert self.process.stdin is not None and self.process.stdout is not None
        self.process.stdin.write(command + "\n")
        self.process.stdin.flush()
        answer = json.loads(self.process.stdout.readline())
        assert "ok" in answer, answer
        return answer["ok"]

    def close(self) -> int:
        if self.process.poll() is None:
            assert self.process.stdin is not None
            self.process.stdin.write("quit\n")
            self.process.stdin.close()
        return self.process.wait(timeout=10)


@pytest.fixture()
def emulator(station_name: str) -> Iterator[Emulator]:
    if station_name != "emulated":
        pytest.skip("the stage end-to-end test needs the emulator's backdoor")
    emulator = Emulator()
    yield emulator
    assert emulator.close() == 0


def test_stage_visits_a_cube_survives_a_fault_and_ends_safe(emulator: Emulator) -> None:
    nodes = emulator.endpoint["nodes"]
    counts_per_m = emulator.endpoint["counts_per_m"]
    settings = CanopenStageSettings(
        port=emulator.endpoint["port"], bitrate=emulator.endpoint["bitrate"],
        axes={axis: StageAxisSettings(node_id, counts_per_m=counts_per_m, velocity_m_s=0.05, acceleration_m_s2=0.5)
              for axis, node_id in nodes.items()},
    )
    with CanopenStage(settings, WallClock()) as stage:
        assert stage.identity().kind == "stage"
        for axis in stage.axes:
            stage.enable(axis)
        for corner in itertools.product((0.01, 0.02), repeat=3):
            for axis, target in zip(stage.axes, corner):
                stage.move_to(axis, target)
            for axis in stage.axes:
                stage.wait_reached(axis, timeout_s=5.0)
            truth = emulator.ask("truth")
            for axis, target in zip(stage.axes, corner):
                assert stage.position_m(axis) == pytest.approx(target, abs=3e-6)
                assert truth[axis] == pytest.approx(target, abs=2e-6)

        stage.move_to("y", 0.1)
        emulator.ask("fault y 0x7305")  # encoder fault
        with pytest.raises(DeviceFault) as fault:
            stage.wait_reached("y", timeout_s=5.0)
        assert fault.value.code == 0x7305
        stage.enable("y")
        stage.move_to("y", 0.03)
        stage.wait_reached("y", timeout_s=5.0)
        assert emulator.ask("truth")["y"] == pytest.approx(0.03, abs=2e-6)

        stage.safe()
        assert {emulator.ask(f"state {axis}") for axis in stage.axes} == {"SWITCH_ON_DISABLED"}
