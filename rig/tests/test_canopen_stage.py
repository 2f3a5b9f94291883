"""The reference stage: motion physics, the CiA 402 drive emulator, python-can + canopen's BaseNode402 against it
and the CanopenStage driver with every CAN fault.

Everything runs on a simulated clock at speed factor 2 over the emulated slcan adapter's pty. "Within the
deadline" is checked in run time: a call given ``timeout_s`` never raises before ``timeout_s`` has passed on the
station's clock (tiptrack.devices.deadline), and raises before ``timeout_s`` plus SLACK_S: its last SDO request
waits at most the clock's wall floor (50 ms wall = 0.1 s of run time at speed 2), and the driver thread may be
scheduled late on a loaded machine while the world keeps its pace (HOST_LATENCY_S: up to 0.55 s of wall time was
measured with two busy loops on the 2 cores at a load average of 14).
"""

from __future__ import annotations

import logging
import math
import os
import queue
import struct
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from types import SimpleNamespace

import canopen
import numpy as np
import pytest

from tiptrack.devices.errors import (
    DeviceDisconnected,
    DeviceFault,
    DeviceLimitError,
    DeviceRejected,
    DeviceTimeout,
)
from tiptrack.devices.interfaces import Stage
from tiptrack.devices.stage_canopen import CanopenStage, CanopenStageSettings, _ClockedBus, state_of
from tiptrack.emulators.canopen_node402 import DriveState, Node402
from tiptrack.emulators.emulated_stage import EmulatedStage
from tiptrack.emulators.faults import DelayBytes, Direction, DropBytes, GarbleBytes
from tiptrack.emulators.sim_clock import SimulatedClock
from tiptrack.emulators.slcan_adapter import VirtualCanBus
from tiptrack.emulators.stage_physics import AxisSpec, StagePhysics, StageSpec
from tiptrack.emulators.world import World

pytestmark = pytest.mark.timeout(60)

SPEED = 2.0
HOST_LATENCY_S = 0.6  # wall time a loaded machine may keep the driver thread waiting
SLACK_S = (0.05 + HOST_LATENCY_S) * SPEED + 0.05  # one SDO wait at the wall floor, host latency, a poll
COUNTS_PER_M = 1e7


# ------------------------------------------------------------------------------------------------ physics
def _run(physics: StagePhysics, seconds: float, dt_s: float = 1e-3, record: str | None = None) -> np.ndarray:
    samples = []
    steps = int(round(seconds / dt_s))
    for k in range(steps):
        physics.step(int(k * dt_s * 1e9), int(dt_s * 1e9))
        if record is not None:
            axis = physics.axis(record)
            samples.append((axis.demand_m, axis.demand_velocity_m_s, axis.position_m))
    return np.array(samples)


@pytest.mark.parametrize(("distance", "velocity", "acceleration"), [(0.1, 0.05, 0.5), (0.002, 0.05, 0.5)])
def test_profile_is_the_trapezoid_within_its_limits_and_settles(distance: float, velocity: float,
                                                               acceleration: float) -> None:
    physics = StagePhysics(StageSpec(axes={"x": AxisSpec(encoder_noise_m=0.0)}))
    axis = physics.axis("x")
    axis.set_enabled(True)
    axis.command_move(distance, velocity, acceleration, acceleration)
    trace = _run(physics, 3.0, record="x")
    demand, demand_velocity, position = trace.T
    # Time of the ideal profile: trapezoid d/v + v/a, or triangle 2 sqrt(d/a) when v is never reached.
    ideal = distance / velocity + velocity / acceleration if distance > velocity**2 / acceleration \
        else 2.0 * math.sqrt(distance / acceleration)
    done = int(np.argmax(demand == distance)) * 1e-3
    assert done == pytest.approx(ideal, abs=3e-3)
    assert demand_velocity.max() <= velocity * (1 + 1e-9)
    accel = np.diff(demand_velocity) / 1e-3
    assert np.abs(accel).max() <= acceleration * (1 + 1e-6)
    # The servo lags while accelerating (about a / wn^2), overshoots a little, then settles onto the target.
    wn = 2 * math.pi * 8.0
    lag = np.abs(demand - position).max()
    assert 0.3 * acceleration / wn**2 < lag < 3 * acceleration / wn**2
    assert 0 < position.max() - distance < 1e-3
    assert abs(position[-1] - distance) < 1e-7


def test_profile_limits_are_clipped_to_the_axis_and_the_travel() -> None:
    physics = StagePhysics(StageSpec(axes={"x": AxisSpec(max_velocity_m_s=0.1, travel_max_m=0.3)}))
    axis = physics.axis("x")
    axis.set_enabled(True)
    axis.command_move(5.0, 10.0, 100.0, 100.0)
    trace = _run(physics, 4.0, record="x")
    assert trace[:, 1].max() <= 0.1 * (1 + 1e-9)
    assert trace[-1, 0] == pytest.approx(0.3)


def test_a_disabled_axis_coasts_to_rest_and_a_jammed_one_does_not_move() -> None:
    physics = StagePhysics(StageSpec(axes={"x": AxisSpec(), "y": AxisSpec()}))
    x, y = physics.axis("x"), physics.axis("y")
    for axis in (x, y):
        axis.set_enabled(True)
        axis.command_move(0.1, 0.05, 0.5, 0.5)
    y.jammed = True
    _run(physics, 0.5)
    moving_at = x.position_m
    x.set_enabled(False)
    _run(physics, 0.3)
    # coasting from 0.05 m/s with tau = 20 ms travels about 1 mm
    assert 0 < x.position_m - moving_at < 2e-3 and abs(x.velocity_m_s) < 1e-6
    assert y.position_m == 0.0 and y.following_error_m > 0.01


# --------------------------------------------------------------------------------------- drive emulator
def _write(node: Node402, index: int, fmt: str, value: int) -> None:
    node.od.entry(index, 0).write_bytes(struct.pack(fmt, value))


def _node() -> tuple[Node402, StagePhysics]:
    physics = StagePhysics()
    return Node402(1, physics.axis("x"), VirtualCanBus(), label="x"), physics


def test_402_state_machine_transitions() -> None:
    node, physics = _node()
    S = DriveState
    sequence = [(0x06, S.READY_TO_SWITCH_ON), (0x07, S.SWITCHED_ON), (0x0F, S.OPERATION_ENABLED),
                (0x07, S.SWITCHED_ON), (0x0F, S.OPERATION_ENABLED), (0x06, S.READY_TO_SWITCH_ON),
                (0x0F, S.OPERATION_ENABLED), (0x00, S.SWITCH_ON_DISABLED), (0x0F, S.SWITCH_ON_DISABLED),
                (0x06, S.READY_TO_SWITCH_ON), (0x02, S.SWITCH_ON_DISABLED)]
    assert node.state is S.SWITCH_ON_DISABLED
    for controlword, expected in sequence:
        _write(node, 0x6040, "<H", controlword)
        assert node.state is expected, hex(controlword)
        assert physics.axis("x").enabled == (expected is S.OPERATION_ENABLED)
        mask = 0x4F if expected in (S.SWITCH_ON_DISABLED, S.FAULT) else 0x6F
        assert node.statusword() & mask == expected.value


def test_quick_stop_option_codes_and_fault_reset_edge() -> None:
    node, _ = _node()
    for cw in (0x06, 0x0F, 0x02):
        _write(node, 0x6040, "<H", cw)
    assert node.state is DriveState.QUICK_STOP_ACTIVE
    node.step(0, 1_000_000)
    assert node.state is DriveState.SWITCH_ON_DISABLED  # 0x605A = 2: stop on the ramp, then disabled
    _write(node, 0x605A, "<h", 6)
    for cw in (0x06, 0x0F, 0x02):
        _write(node, 0x6040, "<H", cw)
    node.step(0, 1_000_000)
    assert node.state is DriveState.QUICK_STOP_ACTIVE  # 6: stays, and may resume
    _write(node, 0x6040, "<H", 0x0F)
    assert node.state is DriveState.OPERATION_ENABLED
    node.inject_fault(0x7305)
    node.step(0, 1_000_000)
    assert node.state is DriveState.FAULT and node.od[0x603F, 0].value == 0x7305
    assert node.od[0x1003, 1].value == 0x7305 and node.od[0x1001, 0].value & 0x01
    _write(node, 0x6040, "<H", 0x80)
    assert node.state is DriveState.SWITCH_ON_DISABLED and node.od[0x603F, 0].value == 0
    node.inject_fault(0x2310)
    _write(node, 0x6040, "<H", 0x80)  # bit 7 already high: no rising edge, no reset
    assert node.state is DriveState.FAULT
    _write(node, 0x6040, "<H", 0x00)
    _write(node, 0x6040, "<H", 0x80)
    assert node.state is DriveState.SWITCH_ON_DISABLED


def test_profile_position_handshake_buffer_and_halt() -> None:
    node, physics = _node()
    world_t = [0]

    def run(seconds: float) -> None:
        for _ in range(int(seconds / 1e-3)):
            physics.step(world_t[0], 1_000_000)
            node.step(world_t[0], 1_000_000)
            world_t[0] += 1_000_000

    _write(node, 0x6060, "<b", 1)
    for cw in (0x06, 0x07, 0x0F):
        _write(node, 0x6040, "<H", cw)
    assert node.statusword() & (1 << 10)  # nothing to do: target reached
    _write(node, 0x607A, "<i", 100_000)  # 10 mm
    _write(node, 0x6040, "<H", 0x1F)  # new set-point, not immediately
    assert node.statusword() & (1 << 12) and not node.statusword() & (1 << 10)
    _write(node, 0x6040, "<H", 0x0F)
    assert not node.statusword() & (1 << 12)
    _write(node, 0x607A, "<i", 50_000)  # a second set-point is buffered while the first runs
    _write(node, 0x6040, "<H", 0x1F)
    _write(node, 0x6040, "<H", 0x0F)
    run(0.5)  # 10 mm at 20 mm/s, 0.2 m/s^2: 0.6 s
    assert 0.008 < physics.axis("x").demand_m < 0.01 and physics.axis("x").demand_velocity_m_s > 0
    run(2.0)  # then the buffered one, back to 5 mm
    assert node.statusword() & (1 << 10) and physics.axis("x").position_m == pytest.approx(0.005, abs=2e-6)
    _write(node, 0x607A, "<i", 200_000)
    _write(node, 0x6040, "<H", 0x3F)
    _write(node, 0x6040, "<H", 0x2F)
    run(0.3)
    _write(node, 0x6040, "<H", 0x012F)  # halt
    run(0.3)
    halted_at = physics.axis("x").position_m
    assert node.statusword() & (1 << 10) and 0.005 < halted_at < 0.02
    _write(node, 0x6040, "<H", 0x002F)  # release: the move resumes
    run(1.5)
    assert node.statusword() & (1 << 10) and physics.axis("x").position_m == pytest.approx(0.02, abs=2e-6)


# ----------------------------------------------------------------------------- the stage on the pty
@dataclass
class Rig:
    clock: SimulatedClock
    world: World
    stage: EmulatedStage
    endpoint: dict
    drivers: list[CanopenStage]

    def driver(self, **overrides: object) -> CanopenStage:
        settings = replace(CanopenStageSettings(port=self.endpoint["port"]), **overrides)
        driver = CanopenStage(settings, self.clock)
        self.drivers.append(driver)
        return driver

    def elapsed(self, start_ns: int) -> float:
        return (self.clock.now_ns() - start_ns) * 1e-9


@pytest.fixture()
def rig() -> Iterator[Rig]:
    clock = SimulatedClock(speed=SPEED)
    world = World(clock)  # the station's default physics step (the stage sub-steps its servo itself)
    stage = EmulatedStage(world)
    endpoint = stage.start()
    world.start()
    harness = Rig(clock, world, stage, endpoint, [])
    yield harness
    for driver in harness.drivers:
        driver.close()
    world.stop()
    stage.stop()


def test_canopen_basenode402_enables_moves_and_reads_back(rig: Rig, tmp_path: Path,
                                                          caplog: pytest.LogCaptureFixture) -> None:
    """A third-party CiA 402 master (canopen.BaseNode402 on python-can's slcan) drives an axis."""
    caplog.set_level(logging.ERROR, logger="canopen")  # it warns on every SDO fallback (we map no PDOs)
    eds = tmp_path / "stage_x.eds"
    eds.write_text(rig.stage.eds("x"))
    network = canopen.Network()
    network.connect(interface="slcan", channel=rig.endpoint["port"], bitrate=500_000, sleep_after_open=0)
    try:
        node = canopen.BaseNode402(rig.endpoint["nodes"]["x"], str(eds))
        network.add_node(node)
        node.sdo.RESPONSE_TIMEOUT = 2.0  # wall s; its default 0.3 s is short for a loaded machine's threads
        node.nmt.state = "OPERATIONAL"
        node.setup_402_state_machine(read_pdos=False)
        assert node.sdo[0x1000].raw == 0x00020192
        assert node.state == "SWITCH ON DISABLED"
        node.op_mode = "PROFILED POSITION"
        assert node.op_mode == "PROFILED POSITION"
        node.state = "OPERATION ENABLED"
        assert node.state == "OPERATION ENABLED"
        target_counts = 123_456  # 12.3456 mm
        node.sdo[0x607A].raw = target_counts
        node.controlword = 0x0F
        start = rig.clock.now_ns()  # before the set-point: the move cannot have begun
        node.controlword = 0x3F  # new set-point, change immediately
        assert node.statusword & (1 << 12)
        node.controlword = 0x0F
        while not node.statusword & (1 << 10):
            assert rig.elapsed(start) < 5.0
            rig.clock.sleep(0.02)
        window = node.sdo[0x6067].raw
        actual = node.sdo[0x6064].raw
        assert abs(actual - target_counts) <= window + 5
        assert rig.stage.truth_m()["x"] == pytest.approx(target_counts / COUNTS_PER_M, abs=window / COUNTS_PER_M)
        # the move took at least the profile's time (12.3 mm at 20 mm/s, 0.2 m/s^2: 0.1 + 0.517 + 0.1 s)
        assert rig.elapsed(start) > 0.7
    finally:
        network.disconnect()


def test_driver_enables_moves_three_axes_and_reads_back(rig: Rig) -> None:
    driver = rig.driver()
    assert isinstance(driver, Stage)
    identity = driver.identity()
    assert identity.kind == "stage" and "stage drive" in identity.model and identity.serial_number.count(":") == 3
    assert driver.limits_m("x") == (0.0, 0.3)
    targets = {"x": 0.05, "y": 0.0123, "z": 0.2}
    for axis in driver.axes:
        driver.enable(axis)
        assert driver.state(axis) == "OPERATION ENABLED" and driver.nmt_state(axis) == "OPERATIONAL"
    start = rig.clock.now_ns()
    for axis, target in targets.items():
        driver.move_to(axis, target, velocity_m_s=0.05 if axis == "z" else None)
    driver.enable("x")  # enabling an enabled, moving axis changes nothing
    for axis in targets:
        driver.wait_reached(axis, timeout_s=10.0)
    # z: 0.2 m at 0.05 m/s with 0.2 m/s^2 takes 4.25 s; the other axes are shorter
    assert rig.elapsed(start) >= 0.2 / 0.05 + 0.05 / 0.2
    truth = rig.stage.truth_m()
    for axis, target in targets.items():
        assert driver.target_reached(axis)
        assert driver.position_m(axis) == pytest.approx(target, abs=2e-6 + 1e-6)  # window + encoder noise
        assert truth[axis] == pytest.approx(target, abs=2e-6)


def test_limits_are_checked_before_anything_is_sent(rig: Rig) -> None:
    driver = rig.driver()
    driver.enable("x")
    drive = rig.stage.drives["x"]
    before = drive.sdo_requests
    with pytest.raises(DeviceLimitError):
        driver.move_to("x", 0.31)
    with pytest.raises(DeviceLimitError):
        driver.move_to("x", -0.001)
    with pytest.raises(DeviceLimitError):
        driver.move_to("x", 0.1, velocity_m_s=0.5)  # above the drive's 0x607F (0.1 m/s)
    with pytest.raises(DeviceLimitError):
        driver.move_to("w", 0.1)
    assert drive.sdo_requests == before


def test_a_move_on_a_disabled_axis_is_refused(rig: Rig) -> None:
    driver = rig.driver()
    with pytest.raises(DeviceRejected) as error:
        driver.move_to("y", 0.01)
    assert state_of(int(error.value.code)) == "SWITCH ON DISABLED"


def test_drive_fault_on_the_bus_raises_with_its_code_and_reset_recovers(rig: Rig) -> None:
    driver = rig.driver()
    driver.enable("y")
    driver.move_to("y", 0.05, velocity_m_s=0.005)  # 10 s of travel: the fault comes well before the target
    rig.clock.sleep(1.0)
    rig.stage.inject_drive_fault("y", 0x2310)  # over-current
    with pytest.raises(DeviceFault) as error:
        driver.wait_reached("y", timeout_s=5.0)
    assert error.value.code == 0x2310
    assert [e.code for e in driver.emergencies if e.axis == "y"] == [0x2310]
    assert driver.error_code("y") == 0x2310
    stopped_at = rig.stage.truth_m()["y"]
    assert 0.002 < stopped_at < 0.045  # the fault reaction stopped the carriage short of the target
    driver.enable("y", timeout_s=5.0)  # resets the fault first: about 15 exchanges, host time is run time too
    assert driver.state("y") == "OPERATION ENABLED"
    driver.move_to("y", 0.05)
    driver.wait_reached("y", timeout_s=5.0)
    assert driver.position_m("y") == pytest.approx(0.05, abs=3e-6)
    assert [e.code for e in driver.emergencies if e.axis == "y"] == [0x2310, 0x0000]  # EMCY "error reset"


def test_a_persistent_fault_survives_reset_until_its_cause_is_gone(rig: Rig) -> None:
    driver = rig.driver()
    rig.stage.inject_drive_fault("z", 0x4310, persistent=True)  # over-temperature
    start = rig.clock.now_ns()
    with pytest.raises(DeviceFault) as error:
        driver.fault_reset("z", timeout_s=1.0)
    assert error.value.code == 0x4310
    assert rig.elapsed(start) <= 1.0 + SLACK_S
    rig.stage.clear_fault_cause("z")
    driver.fault_reset("z")
    assert driver.state("z") == "SWITCH ON DISABLED"


def test_a_jammed_carriage_trips_the_following_error(rig: Rig) -> None:
    driver = rig.driver()
    driver.enable("x")
    rig.stage.jam("x")
    driver.move_to("x", 0.1)
    with pytest.raises(DeviceFault) as error:
        driver.wait_reached("x", timeout_s=5.0)
    assert error.value.code == 0x8611


def test_sdo_aborts_raise_device_rejected_with_the_abort_code(rig: Rig) -> None:
    driver = rig.driver()
    with pytest.raises(DeviceRejected) as missing:
        driver.read_object("x", 0x2FFF)
    assert missing.value.code == 0x06020000
    rig.stage.force_sdo_abort("x", 0x6040, 0x08000022)
    with pytest.raises(DeviceRejected) as state:
        driver.enable("x")
    assert state.value.code == 0x08000022
    driver.enable("x")  # the next attempt goes through
    with rig.world.lock:  # the drive's software limit is narrowed after the driver read it
        rig.stage.drives["x"].od[0x607D, 2].value = 1_000_000
    with pytest.raises(DeviceRejected) as high:
        driver.move_to("x", 0.2)
    assert high.value.code == 0x06090031


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_an_unplugged_adapter_raises_disconnected_within_the_deadline(rig: Rig) -> None:
    driver = rig.driver()
    rig.stage.unplug_adapter()
    start = rig.clock.now_ns()
    with pytest.raises(DeviceDisconnected):
        driver.position_m("x", timeout_s=1.0)
    assert rig.elapsed(start) <= 1.0 + SLACK_S


@pytest.mark.parametrize("fault", ["silent node", "cut cable"])
def test_no_answer_raises_timeout_within_the_deadline_and_recovers(rig: Rig, fault: str) -> None:
    driver = rig.driver()
    if fault == "silent node":
        rig.stage.silence_node("z")
    else:
        rig.stage.cut_cable()
    start = rig.clock.now_ns()
    with pytest.raises(DeviceTimeout):
        driver.position_m("z", timeout_s=1.0)
    elapsed = rig.elapsed(start)
    assert 1.0 <= elapsed <= 1.0 + SLACK_S  # never before the run-time deadline
    if fault == "silent node":
        assert driver.position_m("x") == pytest.approx(0.0, abs=1e-6)  # the other drives still answer
        rig.stage.silence_node("z", False)
    else:
        rig.stage.cut_cable(False)
    assert driver.position_m("z") == pytest.approx(0.0, abs=1e-6)


def test_a_lost_answer_is_asked_again(rig: Rig) -> None:
    driver = rig.driver(heartbeat_ms=0)  # no heartbeats, so the lost frame is the SDO answer
    retries = driver.statistics.sdo_retries
    rig.stage.drop_frames_to_host(1)
    assert driver.position_m("y") == pytest.approx(0.0, abs=1e-6)
    assert driver.statistics.sdo_retries == retries + 1


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
@pytest.mark.parametrize("fault", [DropBytes(count=4, direction=Direction.TO_DEVICE),
                                   GarbleBytes(count=1, skip=5, direction=Direction.TO_HOST)])
def test_byte_faults_on_the_serial_line_are_recovered(rig: Rig, fault: object) -> None:
    driver = rig.driver(heartbeat_ms=0)  # no heartbeats, so the fault hits the SDO traffic
    driver.enable("z")
    driver.move_to("z", 0.004)
    driver.wait_reached("z", timeout_s=5.0)
    retries = driver.statistics.sdo_retries
    rig.stage.inject_line_fault(fault)
    assert driver.position_m("z") == pytest.approx(0.004, abs=3e-6)
    assert driver.statistics.sdo_retries > retries


def test_a_late_answer_times_out_and_does_not_confuse_the_next_request(rig: Rig) -> None:
    driver = rig.driver(heartbeat_ms=0)
    driver.enable("x")
    driver.move_to("x", 0.003)
    driver.wait_reached("x", timeout_s=5.0)
    rig.stage.inject_line_fault(DelayBytes(seconds=2.0, frames=1))
    start = rig.clock.now_ns()
    with pytest.raises(DeviceTimeout):
        driver.statusword("x", timeout_s=1.0)
    assert rig.elapsed(start) <= 1.0 + SLACK_S
    rig.clock.sleep(2.0)  # the held answer arrives, stale
    assert driver.position_m("x") == pytest.approx(0.003, abs=3e-6)


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")
def test_a_garbled_line_restarts_reception_and_the_request_is_repeated(rig: Rig) -> None:
    driver = rig.driver(heartbeat_ms=0)  # no heartbeats, so the garbled line is the SDO answer
    driver.enable("x")
    driver.move_to("x", 0.01)
    driver.wait_reached("x", timeout_s=5.0)
    rig.stage.garble_frames_to_host(1)
    assert driver.position_m("x") == pytest.approx(0.01, abs=3e-6)
    assert driver.statistics.garbled_lines == 1


def test_a_rebooted_drive_is_noticed_and_enable_recovers(rig: Rig) -> None:
    driver = rig.driver()
    driver.enable("x")
    rig.stage.power_cycle_drive("x")
    with pytest.raises(DeviceFault):
        driver.move_to("x", 0.01)
    assert driver.nmt_state("x") == "PRE-OPERATIONAL"
    driver.enable("x")
    driver.move_to("x", 0.01)
    driver.wait_reached("x", timeout_s=5.0)


def test_waiting_too_short_times_out_within_the_deadline(rig: Rig) -> None:
    driver = rig.driver()
    driver.enable("z")
    driver.move_to("z", 0.1, velocity_m_s=0.01)  # 10 s
    start = rig.clock.now_ns()
    with pytest.raises(DeviceTimeout):
        driver.wait_reached("z", timeout_s=1.0)
    assert 1.0 <= rig.elapsed(start) <= 1.0 + SLACK_S


def test_safe_stops_and_disables_every_axis(rig: Rig) -> None:
    driver = rig.driver()
    for axis in driver.axes:
        driver.enable(axis)
        driver.move_to(axis, 0.29, velocity_m_s=0.05)  # 5.8 s of travel
    rig.clock.sleep(1.0)
    driver.safe()
    for axis in driver.axes:
        assert driver.state(axis) == "SWITCH ON DISABLED"
    rig.clock.sleep(0.2)
    truth = rig.stage.truth_m()
    for axis in driver.axes:
        axis_model = rig.stage.physics.axis(axis)
        # stopped short of the target (the quick stop at 2 m/s^2 from 0.05 m/s takes 0.6 mm); how far it went
        # depends on how long the host took over the SDO exchanges in run time, at least the 1 s slept
        assert 0.04 < truth[axis] < 0.28 and abs(axis_model.velocity_m_s) < 1e-6 and not axis_model.enabled


def test_the_hosts_wait_for_an_sdo_answer_holds_the_world_while_a_frame_is_on_the_line() -> None:
    """The SDO client's wait for its answer is about to end (the world must not step) while the answer is queued,
    in the receiving thread's hands, or still on the adapter's line for that thread to read: a receiving thread
    starved for longer than the line's own output hold used to let the world step during the exchange."""
    read_end, write_end = os.pipe()
    readies: list[Callable[[], bool]] = []

    @contextmanager
    def waiting(ready: Callable[[], bool]) -> Iterator[None]:  # the clock's, recording the wait's end
        readies.append(ready)
        yield

    clock = SimpleNamespace(waiting=waiting)
    host = SimpleNamespace(clock=clock, _bus=_ClockedBus(SimpleNamespace(fileno=lambda: read_end), clock))
    sdo = SimpleNamespace(responses=queue.Queue(), read_response=lambda: b"answer")
    try:
        CanopenStage._wait_for_answers_on_the_clock(host, sdo)  # type: ignore[arg-type]
        assert sdo.read_response() == b"answer"
        answered = readies[0]
        assert not answered(), "nothing on the line, in hand or queued"
        os.write(write_end, b"t70517F\r")  # a frame on the line, not yet read by the receiving thread
        assert answered()
        os.read(read_end, 64)
        assert not answered()
        sdo.responses.put(b"x")
        assert answered()
    finally:
        os.close(read_end)
        os.close(write_end)
