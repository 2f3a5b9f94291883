"""Cyclic synchronous position streaming on the emulated stage (canopen_node402.py, slcan_adapter.py, world.py),
driven from the host side with the ``canopen`` package's own classes over python-can's slcan interface on the
adapter's pseudo-terminal: the PDOs mapped by SDO through ``node.rpdo`` / ``node.tpdo`` (read, map, save), the SYNC
from a drive (0x1005 bit 30, 0x1006) on the simulated clock or from the host (``network.sync``) on the wall
clock, every axis' TPDO at every SYNC, the servo following a sinusoidal set-point with the lag and amplitude of its
second-order model, and a set-point step beyond the following-error window faulting the drive. The CiA 301 rules
of the PDO and SYNC objects are checked on the drive's SDO server, abort code by abort code.

The host's receiving thread is gated on the simulated clock (``GatedBus``): the world holds while it handles a
frame (a SYNC: the next set-points sent), as the driver's does, so that at speed None every set-point is on the
bus before its SYNC.
"""

from __future__ import annotations

import math
import select
import struct
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
import canopen
import numpy as np
import pytest
from canopen.sdo.exceptions import SdoAbortedError

from tiptrack.emulators.canopen_node402 import (
    ABORT_DEVICE_STATE,
    ABORT_MAPPING_LENGTH,
    ABORT_NO_OBJECT,
    ABORT_NOT_MAPPABLE,
    ABORT_RANGE,
    Node402,
)
from tiptrack.emulators.emulated_stage import EmulatedStage, StageEmulatorConfig
from tiptrack.emulators.sim_clock import SimulatedClock
from tiptrack.emulators.slcan_adapter import CanFrame, VirtualCanBus
from tiptrack.emulators.stage_physics import StagePhysics, StageSpec, wrist_axes
from tiptrack.emulators.world import World

pytestmark = pytest.mark.timeout(120)

PERIOD_S = 0.004  # 250 Hz
PERIOD_NS = 4_000_000
BITRATE = 1_000_000
AXES = ("x", "y", "z", "roll", "pitch")
SYNC = 0x80


class GatedBus:
    """python-can's bus for the host, whose receiving thread (canopen's notifier) gates itself on the simulated
    clock at its first receive and waits for frames inside ``Clock.waiting``: the world steps only while the
    thread waits, and holds while it handles a frame."""

    def __init__(self, bus: can.BusABC, clock: SimulatedClock) -> None:
        self._bus = bus
        self._clock = clock
        self._fd = int(bus.fileno())
        self._gated: set[int] = set()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._bus, name)

    def _pending(self) -> bool:
        queue = getattr(self._bus, "_queue", None)
        if queue is not None and queue.qsize():
            return True
        try:
            readable, _, _ = select.select([self._fd], [], [], 0)
        except (OSError, ValueError):
            return False
        return bool(readable)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        me = threading.get_ident()
        if me not in self._gated:
            self._clock.gate()
            self._gated.add(me)
        end = None if timeout is None else time.monotonic() + timeout
        while True:
            if not self._pending():
                left = None if end is None else max(0.0, end - time.monotonic())
                with self._clock.waiting(self._pending):
                    try:
                        select.select([self._fd], [], [], left)
                    except (OSError, ValueError):
                        return None
            try:
                message = self._bus.recv(0)
            except (can.CanError, OSError, ValueError):
                return None
            if message is not None:
                return message
            if end is not None and time.monotonic() >= end:
                return None


@dataclass
class Host:
    """The host side: a canopen network with one RemoteNode per drive (its dictionary from the drive's EDS)."""

    clock: SimulatedClock
    world: World
    stage: EmulatedStage
    network: canopen.Network
    nodes: dict[str, canopen.RemoteNode]
    sync_t_ns: list[int] = field(default_factory=list)
    tpdos: dict[str, list[tuple[int, int, int]]] = field(default_factory=dict)  # axis -> (SYNC index, counts, sw)
    emcy: dict[str, list[int]] = field(default_factory=dict)
    on_sync: Callable[[int, int], None] | None = None  # (SYNC index, its host time)

    def sync_received(self, can_id: int, data: bytearray, timestamp: float) -> None:
        self.sync_t_ns.append(self.clock.now_ns())
        if self.on_sync is not None:
            self.on_sync(len(self.sync_t_ns) - 1, self.sync_t_ns[-1])

    def tpdo_received(self, axis: str, pdo: Any) -> None:
        counts, statusword = struct.unpack("<iH", bytes(pdo.data))
        self.tpdos[axis].append((len(self.sync_t_ns) - 1, counts, statusword))

    def configure_csp(self, axis: str) -> None:
        """Enable, map RPDO1 (0x607A) and TPDO1 (0x6064, 0x6041) with transmission type 1 through canopen's PDO
        classes, the interpolation period, the target at the position actual, mode 8."""
        node = self.nodes[axis]
        node.sdo[0x6040].raw = 0x06
        node.sdo[0x6040].raw = 0x07
        node.sdo[0x6040].raw = 0x0F
        for pdo, cob_base, entries in ((node.rpdo[1], 0x200, (0x607A,)), (node.tpdo[1], 0x180, (0x6064, 0x6041))):
            pdo.read()
            pdo.clear()
            for index in entries:
                assert pdo.add_variable(index) is not None
            pdo.cob_id, pdo.trans_type, pdo.enabled = cob_base + node.id, 1, True
            pdo.save()
        node.sdo[0x60C2][1].raw = 4
        node.sdo[0x60C2][2].raw = -3
        node.sdo[0x607A].raw = node.sdo[0x6064].raw
        node.sdo[0x6060].raw = 8
        assert node.sdo[0x6061].raw == 8

    def send_setpoint(self, axis: str, counts: int) -> None:
        pdo = self.nodes[axis].rpdo[1]
        pdo.map[0].raw = int(counts)
        pdo.transmit()

    def scale(self, axis: str) -> float:
        return self.stage.drives[axis]._scale  # noqa: SLF001 - counts per SI unit, the drive's own


@pytest.fixture()
def host_at(tmp_path: Path) -> Iterator[Callable[[float | None], Host]]:
    made: list[tuple[World, EmulatedStage, canopen.Network]] = []

    def make(speed: float | None) -> Host:
        clock = SimulatedClock(speed=speed)
        world = World(clock)
        stage = EmulatedStage(world, StageEmulatorConfig(bitrate=BITRATE))
        endpoint = stage.start()
        world.start()
        bus = can.Bus(interface="slcan", channel=endpoint["port"], bitrate=BITRATE, sleep_after_open=0)
        network = canopen.Network(GatedBus(bus, clock) if speed is None else bus)
        network.NOTIFIER_CYCLE = 0.1
        network.connect()
        made.append((world, stage, network))
        nodes = {}
        host = Host(clock, world, stage, network, nodes)
        for axis in AXES:
            eds = tmp_path / f"{axis}.eds"
            eds.write_text(stage.eds(axis))
            node = canopen.RemoteNode(endpoint["nodes"][axis], str(eds))
            network.add_node(node)
            node.sdo.RESPONSE_TIMEOUT = 2.0  # wall s: a loaded machine's threads
            node.tpdo[1].add_callback(lambda pdo, axis=axis: host.tpdo_received(axis, pdo))
            node.emcy.add_callback(lambda error, axis=axis: host.emcy[axis].append(error.code))
            nodes[axis] = node
            host.tpdos[axis] = []
            host.emcy[axis] = []
        network.subscribe(SYNC, host.sync_received)
        network.nmt.send_command(0x01)  # all nodes operational
        return host

    yield make
    for world, stage, network in made:
        network.disconnect()
        world.stop()
        stage.stop()


def _envelope(t: float, ramp_s: float) -> float:
    """0 -> 1 over ``ramp_s`` (raised cosine): the sinusoid starts without a jump in velocity."""
    return 1.0 if t >= ramp_s else 0.5 - 0.5 * math.cos(math.pi * t / ramp_s)


def _expected_gain(natural_hz: float, damping: float, f_hz: float, period_s: float, substep_s: float) -> complex:
    """The second-order follower with velocity feed-forward, ``H(s) = (wn^2 + 2 zeta wn s) / (s^2 + 2 zeta wn s +
    wn^2)``, driven by the set-points linearly interpolated one period late (``sinc^2(w T / 2) e^{-s T}``), and
    sampled at the SYNCs; the integration acts on the demand at the end of each sub-step (``e^{+s h}``)
    (stage_physics.py)."""
    wn, s = 2 * math.pi * natural_hz, 2j * math.pi * f_hz
    h = (wn * wn + 2 * damping * wn * s) / (s * s + 2 * damping * wn * s + wn * wn)
    x = math.pi * f_hz * period_s
    return h * (math.sin(x) / x) ** 2 * np.exp(-s * (period_s - substep_s))


def _fit(t_s: np.ndarray, y: np.ndarray, f_hz: float) -> complex:
    """The complex amplitude of the sinusoid at f_hz in y (least squares on sine, cosine and a constant)."""
    w = 2 * math.pi * f_hz
    m = np.stack([np.sin(w * t_s), np.cos(w * t_s), np.ones_like(t_s)], axis=1)
    c, *_ = np.linalg.lstsq(m, y, rcond=None)
    return complex(c[0], c[1])


def test_node_produced_sync_streams_every_axis_and_the_servo_follows_its_model(
        host_at: Callable[[float | None], Host]) -> None:
    """Speed None: a drive produces SYNC every 4 ms on the simulated clock; for 3.4 s of simulated time every
    axis' TPDO comes at every SYNC; x (8 Hz) follows a 4 Hz sinusoid and roll (40 Hz) a 20 Hz one with the
    amplitude and lag of their second-order model (at w / wn = 1/2, where the servo's own gain and lag show); then
    a 20 mm step of x's set-point (4 x its 5 mm following-error window) faults it, a 1 mm step of y does not: at its
    peak acceleration of 10 m/s^2 x needs sqrt(2 (20 - 5) mm / 10 m/s^2) = 55 ms to come within the window, longer
    than the 20 ms of 0x6066, so the monitor trips at the first step after 20 ms beyond it (24 ms: the error is
    beyond it at the end of the step's first period)."""
    host = host_at(None)
    with host.world.lock:  # the carriage parked mid-travel (a sinusoid about the travel's end would be clipped)
        for axis in ("x", "y", "z"):
            host.stage.physics.axis(axis).position = 0.15
    for axis in AXES:
        host.configure_csp(axis)
    start = {axis: host.nodes[axis].sdo[0x6064].raw for axis in AXES}
    f_hz = {"x": 4.0, "roll": 20.0}
    # 2 mm (peak 50 mm/s, 1.3 m/s^2) and 5 mrad (0.6 rad/s, 79 rad/s^2): below the servos' peak accelerations
    amplitude = {"x": 2e-3, "roll": 0.005}
    ramp_s, step_s = 0.5, 2.4
    sent: dict[int, dict[str, int]] = {}

    def setpoint(axis: str, t: float) -> int:
        counts = start[axis]
        if axis in f_hz and t < step_s:
            counts += round(amplitude[axis] * _envelope(t, ramp_s) * math.sin(2 * math.pi * f_hz[axis] * t)
                            * host.scale(axis))
        if t >= step_s and axis in ("x", "y"):
            counts += round((0.02 if axis == "x" else 1e-3) * host.scale(axis))
        return int(counts)

    def on_sync(k: int, t_ns: int) -> None:
        t_next = (k + 1) * PERIOD_S  # the set-points for the next SYNC (run time from the first)
        sent[k + 1] = {axis: setpoint(axis, t_next) for axis in AXES}
        for axis, counts in sent[k + 1].items():
            host.send_setpoint(axis, counts)

    host.on_sync = on_sync
    producer = host.nodes["x"]
    producer.sdo[0x1006].raw = int(PERIOD_S * 1e6)
    producer.sdo[0x1005].raw = 0x40000080  # produce SYNC
    host.clock.sleep(step_s + 0.2)
    producer.sdo[0x1005].raw = 0x80
    host.clock.sleep(0.02)

    syncs = np.asarray(host.sync_t_ns, dtype=np.int64)
    n = syncs.size
    assert n >= int(round((step_s + 0.2) / PERIOD_S)) - 1
    assert np.all(np.diff(syncs) == PERIOD_NS)  # on the simulated clock, every period, the host sees them at T
    assert host.world.short_steps >= n - 1  # the world stepped on the SYNCs
    for axis in AXES:  # one TPDO per axis per SYNC, between that SYNC and the next
        indices = [k for k, _, _ in host.tpdos[axis]]
        assert indices == list(range(n)), axis
    t = (syncs - syncs[0]) * 1e-9
    for axis in f_hz:
        spec = host.stage.physics.axis(axis).spec
        counts = np.array([c for _, c, _ in host.tpdos[axis]], dtype=float)
        position = (counts - start[axis]) / host.scale(axis)
        window = (t > ramp_s + 0.5) & (t < step_s)  # after the ramp and the servo's transient, before the step
        measured = _fit(t[window], position[window], f_hz[axis]) / amplitude[axis]
        expected = _expected_gain(spec.servo_natural_frequency_hz, spec.servo_damping, f_hz[axis], PERIOD_S,
                                  spec.max_substep_s)
        w = 2 * math.pi * f_hz[axis]
        # The encoders' noise (one count) moves the fitted amplitude by ~1e-6 of it: the tolerances are the
        # integration's departure from the continuous model, held acceleration at wn h = 0.05, which stays below
        # 2 wn h (w / wn)^2 = 2.5 % in gain and a quarter of a sub-step in lag at w / wn = 1/2.
        wn_h = 2 * math.pi * spec.servo_natural_frequency_hz * spec.max_substep_s
        ratio = f_hz[axis] / spec.servo_natural_frequency_hz
        assert abs(abs(measured) / abs(expected) - 1) < 2 * wn_h * ratio**2, axis
        lag, expected_lag = -np.angle(measured) / w, -np.angle(expected) / w
        assert abs(lag - expected_lag) < spec.max_substep_s / 4, (axis, lag, expected_lag)
        assert abs(expected) > 1.1  # the servo's resonance shows: a mis-set bandwidth would not pass
    # the step: x faults once its error has been beyond the window for 0x6066 = 20 ms, y does not
    step_index = int(np.searchsorted(t, step_s - 1e-9))
    statusword = {axis: np.array([sw for _, _, sw in host.tpdos[axis]]) for axis in AXES}
    for axis in AXES:
        assert not np.any(statusword[axis][:step_index + 1] & 0x08), axis  # no fault before it
        assert np.all(statusword[axis][2:step_index + 1] & (1 << 12)), axis  # following the set-points
    faulted = np.flatnonzero(statusword["x"] & 0x08)
    assert faulted.size and 20e-3 < t[faulted[0]] - t[step_index] <= 20e-3 + 3 * PERIOD_S
    assert 0x8611 in host.emcy["x"]
    assert not np.any(statusword["y"] & 0x08) and not host.emcy["y"]
    assert host.stage.drive_state("x") in ("FAULT", "FAULT_REACTION_ACTIVE")


def test_host_produced_sync_at_wall_time(host_at: Callable[[float | None], Host]) -> None:
    """Speed 1: the host's canopen SyncProducer sends SYNC every 4 ms of wall time; every drive takes each as it
    comes (the world steps on the multiples of the interpolation period meanwhile) and every axis' TPDO answers
    every SYNC; the drives hold the set-point the host sent."""
    host = host_at(1.0)
    for axis in AXES:
        host.configure_csp(axis)
        host.send_setpoint(axis, host.nodes[axis].sdo[0x6064].raw)
    before = {axis: host.stage.drives[axis].syncs_received for axis in AXES}
    host.network.sync.start(PERIOD_S)
    time.sleep(1.0)
    host.network.sync.stop()

    def taken() -> dict[str, int]:
        return {axis: host.stage.drives[axis].syncs_received - before[axis] for axis in AXES}

    # the SYNCs still on their way when the producer stopped (a loaded machine's world lags the wall clock): count
    # once the drives have taken every one, i.e. the counts stand still for a few world steps
    deadline = time.monotonic() + 10.0
    received = taken()
    while time.monotonic() < deadline:
        time.sleep(0.2)
        now = taken()
        if now == received:
            break
        received = now
    assert len(set(received.values())) == 1  # every drive saw every SYNC
    count = received["x"]
    deadline = time.monotonic() + 10.0  # the last answers
    while any(len(host.tpdos[axis]) < count for axis in AXES) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert 0.5 * 1.0 / PERIOD_S < count < 1.5 * 1.0 / PERIOD_S  # wall time: a loaded machine's jitter allowed
    for axis in AXES:
        assert len(host.tpdos[axis]) == count, axis
        assert host.stage.drive_state(axis) == "OPERATION_ENABLED"
        assert all(sw & (1 << 12) and not sw & (1 << 13) for _, _, sw in host.tpdos[axis])
    assert host.world.short_steps > 0


# --------------------------------------------------------------------- the objects' rules, on the SDO server
class SdoProbe:
    """A bare SDO client on a virtual bus: expedited downloads and uploads, the answer or the abort code."""

    def __init__(self) -> None:
        self.bus = VirtualCanBus(BITRATE)
        self.physics = StagePhysics(StageSpec(axes=wrist_axes()))
        self.node = Node402(4, self.physics.axis("roll"), self.bus, label="roll")
        self.answers: list[CanFrame] = []
        self.bus.attach(self.answers.append)

    def _request(self, data: bytes) -> bytes:
        self.answers.clear()
        self.bus.transmit(CanFrame(0x604, data), self.answers.append)
        (answer,) = [f for f in self.answers if f.can_id == 0x584]
        return answer.data

    def write(self, index: int, sub: int, value: int, size: int = 4) -> int:
        """0 when written, else the abort code."""
        command = 0x23 | ((4 - size) << 2)
        answer = self._request(struct.pack("<BHB", command, index, sub) + value.to_bytes(4, "little", signed=value < 0))
        return 0 if answer[0] == 0x60 else struct.unpack_from("<I", answer, 4)[0]

    def read(self, index: int, sub: int) -> int:
        answer = self._request(struct.pack("<BHB", 0x40, index, sub) + bytes(4))
        assert answer[0] & 0xE0 == 0x40, answer.hex()
        size = 4 - ((answer[0] >> 2) & 3)
        return int.from_bytes(answer[4:4 + size], "little")


def test_pdo_and_sync_objects_follow_the_cia301_rules() -> None:
    probe = SdoProbe()
    w = probe.write
    # the defaults: RPDO1 and TPDO1 do not exist, CiA 402's default mappings, TPDO without RTR
    assert probe.read(0x1400, 1) == 0x80000204 and probe.read(0x1800, 1) == 0xC0000184
    assert probe.read(0x1600, 1) == 0x60400010 and probe.read(0x1A00, 1) == 0x60410010
    assert probe.read(0x6502, 0) == 0x81  # profile position and cyclic synchronous position
    # re-mapping TPDO1 by CiA 301's procedure: sub 0 = 0, the entries, the count, then the COB-ID valid
    assert w(0x1A00, 1, 0x60640020) == ABORT_DEVICE_STATE  # while sub 0 is not 0
    assert w(0x1A00, 0, 0, 1) == 0
    assert w(0x1A00, 1, 0x60640020) == 0
    assert w(0x1A00, 2, 0x60650020) == ABORT_NOT_MAPPABLE  # the following-error window is no process data
    assert w(0x1A00, 2, 0x60640010) == ABORT_NOT_MAPPABLE  # not the object's own length
    assert w(0x1A00, 2, 0x607A0020) == ABORT_NOT_MAPPABLE  # a TPDO carries what the drive reads, not targets
    assert w(0x1A00, 2, 0x5FFF0020) == ABORT_NO_OBJECT
    assert w(0x1A00, 2, 0x60410010) == 0
    for k in (3, 4):
        assert w(0x1A00, k, 0x60640020) == 0
    assert w(0x1A00, 0, 4, 1) == ABORT_MAPPING_LENGTH  # 32 + 16 + 32 + 32 bits > 64
    assert w(0x1A00, 0, 9, 1) == ABORT_MAPPING_LENGTH
    assert w(0x1A00, 0, 2, 1) == 0
    assert w(0x1800, 2, 254, 1) == ABORT_RANGE  # event-driven TPDOs are not supported
    assert w(0x1800, 2, 1, 1) == 0
    assert w(0x1800, 1, 0x40000704) == ABORT_RANGE  # a restricted CAN-ID (NMT error control)
    assert w(0x1800, 1, 0x60000184) == ABORT_RANGE  # a 29-bit CAN-ID
    assert w(0x1800, 1, 0x40000184) == 0  # the PDO exists now
    assert w(0x1A00, 0, 0, 1) == ABORT_DEVICE_STATE  # no mapping change while it does
    assert w(0x1800, 1, 0x40000185) == ABORT_RANGE  # nor a new CAN-ID
    assert w(0x1400, 2, 254, 1) == 0 and w(0x1400, 2, 252, 1) == ABORT_RANGE
    # SYNC: the producer's COB-ID cannot change while it produces
    assert w(0x1006, 0, 4000) == 0 and w(0x1005, 0, 0x40000080) == 0
    assert probe.node.producing_sync
    assert w(0x1005, 0, 0x40000081) == ABORT_RANGE
    assert w(0x1005, 0, 0x00000080) == 0 and not probe.node.producing_sync
    assert w(0x60C2, 2, -7, 1) != 0  # the interpolation period down to microseconds only


def test_the_eds_declares_the_pdos_and_their_mapping_flags_for_canopen(tmp_path: Path) -> None:
    stage_world = World(SimulatedClock(speed=None))
    stage = EmulatedStage(stage_world)
    path = tmp_path / "roll.eds"
    path.write_text(stage.eds("roll"))
    od = canopen.import_od(str(path), node_id=4)
    for index in (0x1005, 0x1006, 0x1400, 0x1600, 0x1800, 0x1A00, 0x60C2, 0x6502):
        assert index in od, hex(index)
    assert od[0x6064].pdo_mappable and od[0x6041].pdo_mappable and od[0x607A].pdo_mappable
    assert not od[0x6065].pdo_mappable and not od[0x1006].pdo_mappable
    assert od[0x1A00][1].writable and od[0x1800][2].writable and not od[0x1800][0].writable
    node = canopen.RemoteNode(4, od)
    assert sorted(node.tpdo.map) == [1] and sorted(node.rpdo.map) == [1]
    assert node.tpdo[1].predefined_cob_id == 0x184
    stage.stop()
