"""The stage driver's wrist axes and cyclic synchronous streaming, against the emulated stage on its slcan pty.

The world runs as fast as it can (``speed=None``) and the test's thread is gated on its clock, as a procedure's
is on the emulated station: simulated time passes only while the test or the driver waits for a device, so each
session is the same whatever the machine's load (the last test: the same record bit for bit with both cores
busy). The streaming sessions are short (0.5 to 2 s of SYNCs at 250 Hz) to keep the wall time down.
"""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import can
import numpy as np
import pytest

from tiptrack.devices.errors import DeviceLimitError, DeviceRejected
from tiptrack.devices.interfaces import Stage, StageRecord, StageStream
from tiptrack.devices.stage_canopen import CanopenStage, CanopenStageSettings, StageAxisSettings, _ClockedBus
from tiptrack.emulators.emulated_stage import EmulatedStage, StageEmulatorConfig
from tiptrack.emulators.sim_clock import SimulatedClock
from tiptrack.emulators.stage_physics import StageSpec, wrist_axes
from tiptrack.emulators.world import World

pytestmark = pytest.mark.timeout(120)

BITRATE = 1_000_000  # five axes at 250 Hz: a SYNC and ten PDOs every 4 ms
PERIOD_S = 0.004
LINEAR = ("x", "y", "z")
ROTARY = ("roll", "pitch")
AXES = LINEAR + ROTARY
START = {"x": 0.15, "y": 0.12, "z": 0.10, "roll": math.radians(-5.0), "pitch": math.radians(8.0)}
AMPLITUDE = {"x": 2e-3, "y": 1.5e-3, "z": 1e-3, "roll": math.radians(6.0), "pitch": math.radians(4.0)}
FREQUENCY_HZ = {"x": 1.0, "y": 1.5, "z": 2.0, "roll": 1.2, "pitch": 2.5}


@dataclass
class Rig:
    clock: SimulatedClock
    world: World
    emulated: EmulatedStage
    stage: CanopenStage


def _driver_axes(endpoint: dict) -> dict[str, StageAxisSettings]:
    axes = {}
    for name, node in endpoint["nodes"].items():
        scale = endpoint["axes"][name]
        if scale["kind"] == "rotary":
            axes[name] = StageAxisSettings(node, kind="rotary", counts_per_rev=scale["counts_per_rev"])
        else:
            axes[name] = StageAxisSettings(node, counts_per_m=scale["counts_per_m"], velocity_m_s=0.05,
                                           acceleration_m_s2=0.5)
    return axes


def _open(producer: str = "node") -> Rig:
    clock = SimulatedClock(speed=None)
    world = World(clock)
    emulated = EmulatedStage(world, StageEmulatorConfig(bitrate=BITRATE, physics=StageSpec(axes=wrist_axes())))
    endpoint = emulated.start()
    clock.gate()  # the test's thread holds the world while it runs, as a procedure's does
    world.start()
    settings = CanopenStageSettings(port=endpoint["port"], axes=_driver_axes(endpoint), bitrate=BITRATE,
                                    sync_period_s=PERIOD_S, sync_producer=producer)
    try:
        stage = CanopenStage(settings, clock)
    except BaseException:
        _shut(clock, world, emulated, None)
        raise
    return Rig(clock, world, emulated, stage)


def _shut(clock: SimulatedClock, world: World, emulated: EmulatedStage, stage: CanopenStage | None) -> None:
    try:
        if stage is not None:
            try:
                stage.safe()
            finally:
                stage.close()
    finally:
        world.stop()
        emulated.stop()
        clock.ungate()


@pytest.fixture()
def rig() -> Iterator[Rig]:
    harness = _open()
    yield harness
    _shut(harness.clock, harness.world, harness.emulated, harness.stage)


def _park(stage: CanopenStage, positions: dict[str, float]) -> None:
    for axis, position in positions.items():
        stage.enable(axis)
        stage.move_to(axis, position)
    for axis in positions:
        stage.wait_reached(axis, timeout_s=10.0)


def _waves(t0_s: list[float]) -> Callable[[int, float], dict[str, float]]:
    """Each axis from START by A (1 - cos(w t)): it starts at rest where it is parked."""

    def setpoints(cycle: int, t_s: float) -> dict[str, float]:
        if not t0_s:
            t0_s.append(t_s - PERIOD_S)  # SYNC 0: the drives hold where they are
        t = t_s - t0_s[0]
        return {a: START[a] + AMPLITUDE[a] * (1.0 - math.cos(2 * math.pi * FREQUENCY_HZ[a] * t)) for a in AXES}

    return setpoints


def _session(stage: CanopenStage, seconds: float) -> StageRecord:
    with stage.stream(AXES, _waves([])) as session:
        session.wait(int(round(seconds / PERIOD_S)))
        return session.stop()


def _mode(stage: CanopenStage, axis: str) -> int:
    return int.from_bytes(stage.read_object(axis, 0x6061), "little", signed=True)


# --------------------------------------------------------------------------------------------- wrist axes
def test_rotary_axes_move_and_read_back_in_radians(rig: Rig) -> None:
    stage = rig.stage
    assert isinstance(stage, Stage)
    assert [stage.axis_kind(a) for a in AXES] == ["linear"] * 3 + ["rotary"] * 2
    low, high = stage.travel("roll")
    assert (low, high) == pytest.approx((math.radians(-35.0), math.radians(35.0)))
    assert stage.travel("x") == pytest.approx((0.0, 0.3))
    for axis, target in (("roll", math.radians(20.0)), ("pitch", math.radians(-12.5))):
        stage.enable(axis)
        stage.move_to(axis, target, math.radians(60.0))
    for axis, target in (("roll", math.radians(20.0)), ("pitch", math.radians(-12.5))):
        stage.wait_reached(axis, timeout_s=5.0)
        # within the position window (1 mdeg) and a count or two of encoder noise (1.5 urad each)
        assert stage.position(axis) == pytest.approx(target, abs=math.radians(0.001) + 5e-6)
        counts_per_rad = rig.emulated.endpoint()["axes"][axis]["counts_per_rev"] / (2 * math.pi)
        raw = int.from_bytes(stage.read_object(axis, 0x6064), "little", signed=True)
        assert raw / counts_per_rad == pytest.approx(target, abs=math.radians(0.001) + 5e-6)
    assert stage.position("x") == pytest.approx(stage.position_m("x"), abs=1e-6)
    with pytest.raises(DeviceLimitError, match="rotary"):
        stage.position_m("roll")
    with pytest.raises(DeviceLimitError, match="rotary"):
        stage.limits_m("pitch")


def test_limits_are_refused_before_anything_is_sent(rig: Rig) -> None:
    stage, drives = rig.stage, rig.emulated.drives
    stage.enable("pitch")
    stage.enable("z")
    before = {a: drives[a].sdo_requests for a in ("pitch", "z")}
    with pytest.raises(DeviceLimitError, match="outside the travel"):
        stage.move_to("pitch", math.radians(36.0))
    with pytest.raises(DeviceLimitError, match="outside the travel"):
        stage.move_to("pitch", math.nan)
    with pytest.raises(DeviceLimitError, match="velocity"):
        stage.move_to("pitch", 0.1, math.radians(200.0))  # the drive's 0x607F is 90 deg/s
    with pytest.raises(DeviceLimitError, match="outside the travel"):
        stage.move_to("z", 0.31)
    assert {a: drives[a].sdo_requests for a in ("pitch", "z")} == before
    # a streamed set-point outside the travel is never sent: the drives hold the last one and the session says so
    with stage.stream(("pitch",), lambda k, t: {"pitch": min(0.002 * k, math.radians(40.0))}) as session:
        with pytest.raises(DeviceLimitError, match="outside the travel"):
            session.wait(400)
        with pytest.raises(DeviceLimitError):
            session.stop()
    record = session.record()
    assert np.nanmax(record.positions["pitch"]) < math.radians(35.0)
    assert record.setpoints["pitch"].max() <= math.radians(35.0)
    assert _mode(stage, "pitch") == 1


# ------------------------------------------------------------------------------------------------ streaming
def _check_session(record: StageRecord, seconds: float) -> None:
    n = len(record)
    assert n >= int(round(seconds / PERIOD_S))
    assert record.axes == AXES
    assert np.array_equal(record.sync_index, np.arange(n))
    assert np.all(np.diff(record.sync_t_ns) == int(PERIOD_S * 1e9))  # simulated time, exactly one period apart
    assert record.missing == {a: 0 for a in AXES} and record.late == {a: 0 for a in AXES}
    assert record.setpoints_late == 0
    assert all(np.isfinite(record.positions[a]).all() for a in AXES)
    assert all((record.statusword[a] & 0x6F == 0x27).all() for a in AXES)  # operation enabled throughout


def _servo_prediction(record: StageRecord, axis: str, spec: object) -> np.ndarray:
    """The axis' steady-state response to START + A (1 - cos(w t)) as the emulator models it (docs/reference-stage.md,
    "The emulated stage"): at the SYNCs G = H(jw) sinc^2(w T / 2) e^{-jw T} e^{+jw h}, the demand the set-points
    delayed by one period and joined by straight lines, the servo H(s) = (wn^2 + 2 zeta wn s) / (s^2 + 2 zeta wn s
    + wn^2) integrated in sub-steps h (which lead it by one)."""
    w = 2 * math.pi * FREQUENCY_HZ[axis]
    wn = 2 * math.pi * spec.servo_natural_frequency_hz  # type: ignore[attr-defined]
    zeta = spec.servo_damping  # type: ignore[attr-defined]
    substep = spec.max_substep_s  # type: ignore[attr-defined]
    s = 1j * w
    h = (wn**2 + 2 * zeta * wn * s) / (s**2 + 2 * zeta * wn * s + wn**2)
    sinc = math.sin(w * PERIOD_S / 2) / (w * PERIOD_S / 2)
    g = h * sinc**2 * np.exp(-1j * w * PERIOD_S) * np.exp(1j * w * substep)
    t = (record.sync_t_ns - record.sync_t_ns[0]) * 1e-9  # the set-points' time: k T at SYNC k
    return START[axis] + AMPLITUDE[axis] * (1.0 - np.real(g * np.exp(1j * w * t)))


def test_a_streaming_session_records_every_sync_and_follows_the_setpoints(rig: Rig) -> None:
    stage = rig.stage
    _park(stage, START)
    seconds = 2.0
    wall = time.monotonic()
    record = _session(stage, seconds)
    wall = time.monotonic() - wall
    _check_session(record, seconds)
    spec = rig.emulated.config.physics.axes
    settled = (record.sync_t_ns - record.sync_t_ns[0]) * 1e-9 > 0.5  # the start's transient has died out
    for axis in AXES:
        position, setpoint = record.positions[axis], record.setpoints[axis]
        assert setpoint[0] == pytest.approx(START[axis], abs=2e-6)  # SYNC 0 holds the drive where it is
        lag = np.abs(position - setpoint)[settled]
        assert lag.max() < 0.6 * AMPLITUDE[axis]  # it follows, with the servo's lag
        predicted = _servo_prediction(record, axis, spec[axis])
        noise = 5e-7 if axis in LINEAR else 1e-5  # a few counts of encoder noise and quantization
        residual = np.abs(position - predicted)[settled]
        assert residual.max() < 0.005 * AMPLITUDE[axis] + noise, f"{axis}: {residual.max():.3g}"
    for axis in AXES:
        assert _mode(stage, axis) == 1  # back in profile position mode
        assert stage.state(axis) == "OPERATION ENABLED"
    stage.move_to("x", 0.2)  # and moves as before
    stage.wait_reached("x", timeout_s=10.0)
    print(f"{len(record)} SYNCs of five axes in {wall:.1f} s of wall time")


def test_the_host_can_produce_the_sync() -> None:
    harness = _open(producer="host")
    try:
        _park(harness.stage, START)
        record = _session(harness.stage, 0.5)
        _check_session(record, 0.5)
        assert all(_mode(harness.stage, a) == 1 for a in AXES)
    finally:
        _shut(harness.clock, harness.world, harness.emulated, harness.stage)


def test_streaming_refuses_what_it_cannot_do_and_safe_ends_a_session(rig: Rig) -> None:
    stage = rig.stage
    with pytest.raises(DeviceLimitError, match="kbit/s"):
        stage.stream(AXES, _waves([]), period_s=0.0002)  # 5 kHz: more than the bus carries
    with pytest.raises(DeviceLimitError, match="microseconds"):
        stage.stream(AXES, _waves([]), period_s=0.0040005)
    _park(stage, {a: START[a] for a in ("x", "roll")})
    session = stage.stream(("x", "roll"), lambda k, t: {"x": START["x"], "roll": START["roll"]})
    assert isinstance(session, StageStream)
    with pytest.raises(DeviceRejected, match="stop the session first"):
        stage.move_to("x", 0.2)
    with pytest.raises(DeviceRejected, match="running"):
        stage.stream(("y",), lambda k, t: {"y": 0.0})
    session.wait(25)
    stage.safe()  # ends the session: never a drive left in CSP
    assert not session.running
    assert [_mode(stage, a) for a in ("x", "roll")] == [1, 1]
    assert stage.state("x") == "SWITCH ON DISABLED"
    assert session.record().missing == {"x": 0, "roll": 0}


def _loaded_session(load: bool) -> StageRecord:
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(os.cpu_count() or 2)] \
        if load else []
    try:
        harness = _open()
        try:
            _park(harness.stage, START)
            return _session(harness.stage, 0.6)
        finally:
            _shut(harness.clock, harness.world, harness.emulated, harness.stage)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def _assert_same_record(quiet: StageRecord, other: StageRecord) -> None:
    assert len(quiet) == len(other)
    assert quiet.sync_t_ns[0] == other.sync_t_ns[0]  # the session started at the same run time
    assert np.array_equal(quiet.sync_t_ns - quiet.sync_t_ns[0], other.sync_t_ns - other.sync_t_ns[0])
    for axis in AXES:
        assert np.array_equal(quiet.positions[axis], other.positions[axis]), axis
        assert np.array_equal(quiet.statusword[axis], other.statusword[axis]), axis
        assert np.array_equal(quiet.setpoints[axis], other.setpoints[axis]), axis


def test_the_same_session_gives_the_same_record_under_load() -> None:
    """The session's receiving thread is gated on the world's clock: the set-points for SYNC k+1 are on the line
    before the world steps to it, however busy the machine, so the record is the same bit for bit."""
    quiet = _loaded_session(load=False)
    loaded = _loaded_session(load=True)
    _check_session(loaded, 0.6)
    _assert_same_record(quiet, loaded)


def test_the_same_session_gives_the_same_record_with_a_slow_receiving_thread(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Outside a session the driver's receiving thread is not gated: an SDO answer, a heartbeat or a TPDO it has
    taken off the line is on its way to the caller's thread while the world could step. The caller's waits count
    it (the SDO wait is about to end while the receiving thread holds a frame, a poll's sleep ends once the frame
    is through the listeners), so a receiving thread that takes 3 ms over every third frame (a loaded machine,
    made reproducible) changes no exchange's run time: the session starts at the same SYNC, with the same record."""
    quiet = _loaded_session(load=False)
    read = _ClockedBus._read_slcan
    frames = itertools.count()

    def slow_read(bus: _ClockedBus) -> can.Message | None:
        message = read(bus)
        if message is not None and next(frames) % 3 == 0:
            time.sleep(0.003)
        return message

    monkeypatch.setattr(_ClockedBus, "_read_slcan", slow_read)
    slow = _loaded_session(load=False)
    _check_session(slow, 0.6)
    _assert_same_record(quiet, slow)


def test_a_second_session_starts_where_the_drives_are_not_where_the_first_one_ended(rig: Rig) -> None:
    """The first session's last set-point, sent for a SYNC that never came, stays buffered in each drive (a
    synchronous RPDO waits for its SYNC); the next session, parked 24 mm away, must not take it at its first SYNC.
    Without the hold set-point by RPDO at the start the axes lurched back by 0.16 mm (0.4 g) and returned."""
    stage = rig.stage
    first = {a: START[a] for a in LINEAR}
    _park(stage, first)
    with stage.stream(LINEAR, lambda cycle, t_s: first) as session:
        session.wait(20)
        session.stop()
    second = {a: START[a] + 0.024 for a in LINEAR}
    _park(stage, second)
    with stage.stream(LINEAR, lambda cycle, t_s: second) as session:
        session.wait(50)
        record = session.stop()
    for axis in LINEAR:
        moved = np.abs(np.asarray(record.positions[axis]) - second[axis])
        # at rest on the set-point: the encoder's noise and the park's 10 um window, not a lurch of 0.1 mm
        assert moved.max() < 15e-6, (axis, moved.max())
