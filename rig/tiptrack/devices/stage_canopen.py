"""The reference XYZ stage: one CANopen CiA 402 drive per axis, driven through the ``canopen`` package on a
python-can bus (an slcan adapter by default; any python-can interface, e.g. socketcan, on the bench).

What the driver does on the wire (all by SDO, no PDO mapping needed):

* opening: NMT start (``000 [01 n]``), heartbeat producer 0x1017, a self-check (0x1000 must be a CiA 402
  device, 0x1008/0x100A/0x1018 identity, 0x1001 error register), the drive's software limits 0x607D
  (narrowing the host's), its max profile velocity 0x607F, then profile position mode (0x6060 = 1) and the
  position window 0x6067;
* ``enable``: fault reset if faulted, then shutdown 0x06 -> switch on 0x07 -> enable operation 0x0F,
  confirming each state on the statusword (masks 0x4F/0x6F);
* ``move_to``: limits checked on the host first; 0x6081, 0x607A, then controlword 0x3F (new set-point,
  change immediately), wait for the set-point acknowledge (bit 12), controlword 0x0F;
* ``target_reached`` / ``wait_reached``: statusword bit 10; a fault bit (3) raises DeviceFault with the
  drive's error code 0x603F (or the last EMCY's);
* ``fault_reset``: controlword 0x00 then 0x80 (rising edge of bit 7), confirmed by leaving FAULT;
* ``safe``: quick stop 0x02 (ramp at 0x6085), then disable voltage 0x00, on every axis.

Every call has a deadline in run time from the station's clock (``timeout_s``, default from the settings;
tiptrack.devices.deadline, as every driver); each SDO request waits at most ``sdo_timeout_s`` of it (converted
to wall time by the clock, stretched while the clock stalls) and a lost answer is asked again while time
remains. Errors: an SDO abort raises DeviceRejected with the abort code; no answer within the deadline
DeviceTimeout (a late answer to a request already asked again is discarded and the request asked once more);
a dead port DeviceDisconnected; a drive fault DeviceFault with the error code; a malformed answer
DeviceProtocolError; a request outside the limits DeviceLimitError before anything is sent. A garbled line
from the adapter stops python-can's receive thread; the driver notices, counts it, restarts the thread and asks
again.

Wire trace (tiptrack.logs.ExchangeTrace, DEBUG on ``tiptrack.wire.stage``): every SDO request and its answer
(``node 1 read 0x6041:00 -> 0x1237``, ``node 1 write 0x6040:00 = 0x000F -> ok``, ``... -> abort 0x06020000``,
``... -> no answer within 0.5 s; asking again``), a run of identical reads (statusword polls) as one line and a
count; NMT commands, EMCY frames received and heartbeat state changes. Errors are logged at WARNING where they are
raised (an EMCY with an error code too), retries at INFO.
"""

from __future__ import annotations

import collections
import logging
import struct
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import can
import canopen
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

from tiptrack.clock import Clock
from tiptrack.devices.deadline import Deadline
from tiptrack.devices.errors import (
    DeviceDisconnected,
    DeviceError,
    DeviceFault,
    DeviceLimitError,
    DeviceProtocolError,
    DeviceRejected,
    DeviceTimeout,
)
from tiptrack.devices.interfaces import DeviceIdentity
from tiptrack.logs import ExchangeTrace, logged

logger = logging.getLogger(__name__)

# statusword masks and values (CiA 402)
_STATES = (
    ("NOT READY TO SWITCH ON", 0x4F, 0x00),
    ("SWITCH ON DISABLED", 0x4F, 0x40),
    ("READY TO SWITCH ON", 0x6F, 0x21),
    ("SWITCHED ON", 0x6F, 0x23),
    ("OPERATION ENABLED", 0x6F, 0x27),
    ("QUICK STOP ACTIVE", 0x6F, 0x07),
    ("FAULT REACTION ACTIVE", 0x4F, 0x0F),
    ("FAULT", 0x4F, 0x08),
)
SW_FAULT = 1 << 3
SW_TARGET_REACHED = 1 << 10
SW_INTERNAL_LIMIT = 1 << 11
SW_SETPOINT_ACK = 1 << 12
SW_FOLLOWING_ERROR = 1 << 13

CW_DISABLE_VOLTAGE = 0x00
CW_QUICK_STOP = 0x02
CW_SHUTDOWN = 0x06
CW_SWITCH_ON = 0x07
CW_ENABLE_OPERATION = 0x0F
CW_NEW_SETPOINT = 0x10
CW_CHANGE_IMMEDIATELY = 0x20
CW_FAULT_RESET = 0x80

MODE_PROFILE_POSITION = 1
_MAX_STALE_ANSWERS = 3  # per request; beyond that a node answering other objects is a protocol error
_STALLED = 0.1  # an SDO wait in which less than this share of it passed on the station's clock: a stalled world
_MAX_STRETCH = 16.0  # the most an SDO wait is stretched (in wall time) while the clock stalls


def _value_text(fmt: str | None, value: object) -> str:
    """An object's value on the wire trace: 16-bit words (controlword, statusword, error code) in hex, other
    numbers in decimal, strings quoted, raw data in hex."""
    if fmt == "<H":
        return f"0x{value:04X}"
    if fmt == "raw":
        return bytes(value).hex(" ") or "(empty)"  # type: ignore[call-overload]
    if fmt is None:
        return repr(value)
    return str(value)


def state_of(statusword: int) -> str:
    """The CiA 402 state named by a statusword."""
    for name, mask, value in _STATES:
        if statusword & mask == value:
            return name
    return "UNKNOWN"


@dataclass(frozen=True)
class StageAxisSettings:
    """One axis: its drive's node id, the drive's position scale, the travel the host allows, and the default
    motion profile."""

    node_id: int
    counts_per_m: float = 1e7
    min_m: float = 0.0
    max_m: float = 0.300
    velocity_m_s: float = 0.02
    acceleration_m_s2: float = 0.2
    position_window_m: float = 2e-6

    def __post_init__(self) -> None:
        if not 1 <= self.node_id <= 127:
            raise ValueError(f"node_id must be 1..127, got {self.node_id!r}")
        if not self.counts_per_m > 0:
            raise ValueError(f"counts_per_m must be positive, got {self.counts_per_m!r}")
        if not self.max_m > self.min_m:
            raise ValueError(f"max_m must exceed min_m, got {self.min_m!r}..{self.max_m!r}")
        for name in ("velocity_m_s", "acceleration_m_s2", "position_window_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class CanopenStageSettings:
    port: str
    axes: Mapping[str, StageAxisSettings] = field(default_factory=lambda: {
        "x": StageAxisSettings(1), "y": StageAxisSettings(2), "z": StageAxisSettings(3)})
    interface: str = "slcan"
    bitrate: int = 500_000
    timeout_s: float = 2.0  # run-time budget of one call
    sdo_timeout_s: float = 0.5  # run time one SDO request waits for its answer
    heartbeat_ms: int = 100  # asked of every drive (0: off)
    poll_s: float = 0.02  # statusword polling period while waiting

    def __post_init__(self) -> None:
        if not self.port:
            raise ValueError("stage: a CAN channel (the slcan adapter's serial port) is required")
        if not self.axes:
            raise ValueError("stage: at least one axis is required")
        ids = [a.node_id for a in self.axes.values()]
        if len(set(ids)) != len(ids):
            raise ValueError(f"stage: node ids must be distinct, got {ids}")
        for name in ("timeout_s", "sdo_timeout_s", "poll_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"stage: {name} must be positive, got {getattr(self, name)!r}")


@dataclass
class StageStatistics:
    sdo_requests: int = 0
    sdo_retries: int = 0
    garbled_lines: int = 0  # receive-thread restarts after an undecodable adapter line
    stale_answers: int = 0  # answers to an earlier request, arrived after it was asked again (discarded)


@dataclass(frozen=True)
class Emergency:
    axis: str
    code: int
    register: int
    data: bytes


@dataclass
class _Axis:
    name: str
    settings: StageAxisSettings
    node: canopen.RemoteNode
    min_m: float
    max_m: float
    max_velocity_m_s: float | None = None
    controlword: int = 0
    profile_velocity_counts: int | None = None
    target_m: float | None = None
    heartbeats: int = 0  # heartbeats received (the receive thread counts them)
    heartbeat_state: int | None = None
    error_code: int | None = None  # the last 0x603F read


class CanopenStage:
    """The ``Stage`` interface (tiptrack.devices.interfaces) over CANopen CiA 402."""

    def __init__(self, settings: CanopenStageSettings, clock: Clock, bus: can.BusABC | None = None,
                 open_timeout_s: float | None = None) -> None:
        self.settings = settings
        self.clock = clock
        self.statistics = StageStatistics()
        self._lock = threading.RLock()
        self._emergencies: collections.deque[Emergency] = collections.deque(maxlen=64)
        self._network = canopen.Network(bus)
        self._network.NOTIFIER_CYCLE = 0.1  # the receive thread's wait: close() returns within it
        self._device = f"stage {settings.port}"
        self.wire = ExchangeTrace("stage")
        try:
            if bus is None:
                options = {"sleep_after_open": 0} if settings.interface == "slcan" else {}
                self._network.connect(interface=settings.interface, channel=settings.port,
                                      bitrate=settings.bitrate, **options)
            else:
                self._network.connect()
        except (can.CanError, OSError, ValueError) as error:
            raise logged(logger, DeviceDisconnected(self._device, f"cannot open the CAN adapter: {error}")) from None
        self.wire.event("open %s (%s, %d bit/s)", settings.port, settings.interface, settings.bitrate)
        self._axes: dict[str, _Axis] = {}
        for name, axis_settings in settings.axes.items():
            node = canopen.RemoteNode(axis_settings.node_id, canopen.ObjectDictionary())
            self._network.add_node(node)
            node.emcy.add_callback(lambda error, axis=name: self._on_emcy(axis, error))
            self._axes[name] = _Axis(name, axis_settings, node, axis_settings.min_m, axis_settings.max_m)
            node.nmt.add_heartbeat_callback(lambda state, axis=name: self._on_heartbeat(axis, state))
            self._wait_for_answers_on_the_clock(node.sdo)
        try:
            budget_s = open_timeout_s or settings.timeout_s
            for name in self._axes:
                self._configure(name, Deadline(clock, budget_s))
        except BaseException:
            self.close()
            raise

    def _wait_for_answers_on_the_clock(self, sdo: Any) -> None:
        """The SDO client's wait for an answer (after it has sent the request) is a wait for the device
        (Clock.waiting), about to end once the answer is queued: on the emulated station the run's time passes
        there and nowhere else in an exchange."""
        read_response = sdo.read_response

        def waiting_read_response() -> bytes:
            with self.clock.waiting(lambda: not sdo.responses.empty()):
                return read_response()

        sdo.read_response = waiting_read_response

    # ------------------------------------------------------------------------------------------ life cycle
    def close(self) -> None:
        self.wire.flush()
        bus = self._network.bus
        try:
            self._network.disconnect()
        except (can.CanError, OSError, ValueError, AttributeError):
            port = getattr(bus, "serialPortOrig", None)  # slcan: the adapter is gone, close the port itself
            if port is not None:
                try:
                    port.close()
                except OSError:
                    pass

    def __enter__(self) -> CanopenStage:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---------------------------------------------------------------------------------- the Stage interface
    @property
    def axes(self) -> tuple[str, ...]:
        return tuple(self._axes)

    def identity(self, timeout_s: float | None = None) -> DeviceIdentity:
        budget = self._budget(timeout_s)
        first = next(iter(self._axes))
        model = self._upload(first, 0x1008, 0, None, budget)
        firmware = self._upload(first, 0x100A, 0, None, budget)
        serials = [f"{name}:{self._upload(name, 0x1018, 4, '<I', budget):08X}" for name in self._axes]
        return DeviceIdentity(kind="stage", model=str(model), firmware=str(firmware),
                              serial_number=" ".join(serials), port=self.settings.port)

    def enable(self, axis: str, timeout_s: float | None = None) -> None:
        """NMT operational, fault reset if needed, then shutdown -> switch on -> enable operation."""
        with self._lock:
            budget = self._budget(timeout_s)
            ax = self._axis(axis)
            if ax.node.nmt.state != "OPERATIONAL":
                self._configure(axis, budget)
            if state_of(self._statusword(axis, budget)) in ("FAULT", "FAULT REACTION ACTIVE"):
                self._fault_reset(axis, budget)
            if self._upload(axis, 0x6061, 0, "<b", budget) != MODE_PROFILE_POSITION:
                self._download(axis, 0x6060, 0, "<b", MODE_PROFILE_POSITION, budget)
            path = {
                "SWITCH ON DISABLED": CW_SHUTDOWN,
                "READY TO SWITCH ON": CW_SWITCH_ON,
                "SWITCHED ON": CW_ENABLE_OPERATION,
                "QUICK STOP ACTIVE": CW_DISABLE_VOLTAGE,
                "NOT READY TO SWITCH ON": None,  # passes by itself
                "FAULT REACTION ACTIVE": None,
            }
            while True:
                statusword = self._statusword(axis, budget)
                state = state_of(statusword)
                if state == "OPERATION ENABLED":
                    ax.target_m = None
                    return
                if state == "FAULT":
                    raise self._fault_error(axis, budget, "faulted while being enabled")
                command = path.get(state)
                if command is not None:
                    self._controlword(axis, command, budget)
                if not self._wait_state_change(axis, state, budget):
                    raise logged(logger, DeviceTimeout(
                        self._name(axis), f"stuck in {state} (statusword 0x{statusword:04X}) while enabling, within "
                        f"{budget.seconds:g} s"))

    def disable(self, axis: str, timeout_s: float | None = None) -> None:
        """Shutdown (0x06): the power stage off, the drive ready to switch on again."""
        with self._lock:
            budget = self._budget(timeout_s)
            self._controlword(axis, CW_SHUTDOWN, budget)
            self._axis(axis).target_m = None

    def move_to(self, axis: str, position_m: float, velocity_m_s: float | None = None,
                timeout_s: float | None = None) -> None:
        """Start a profile-position move to ``position_m``; returns once the drive acknowledged the set-point."""
        with self._lock:
            ax = self._axis(axis)
            self._check_limits(ax, position_m, velocity_m_s)
            budget = self._budget(timeout_s)
            self._require_enabled(axis, budget)
            c = ax.settings.counts_per_m
            velocity = velocity_m_s if velocity_m_s is not None else ax.settings.velocity_m_s
            velocity_counts = max(1, int(round(velocity * c)))
            if velocity_counts != ax.profile_velocity_counts:
                self._download(axis, 0x6081, 0, "<I", velocity_counts, budget)
                ax.profile_velocity_counts = velocity_counts
            self._download(axis, 0x607A, 0, "<i", int(round(position_m * c)), budget)
            if ax.controlword & CW_NEW_SETPOINT:
                self._controlword(axis, CW_ENABLE_OPERATION, budget)
            self._controlword(axis, CW_ENABLE_OPERATION | CW_NEW_SETPOINT | CW_CHANGE_IMMEDIATELY, budget)
            statusword, acknowledged = self._poll(axis, budget, lambda sw: sw & (SW_SETPOINT_ACK | SW_FAULT))
            if statusword & SW_FAULT:
                raise self._fault_error(axis, budget, "faulted on a new set-point")
            if not acknowledged:
                raise logged(logger, DeviceTimeout(
                    self._name(axis), f"set-point not acknowledged within {budget.seconds:g} s "
                    f"(statusword 0x{statusword:04X})"))
            self._controlword(axis, CW_ENABLE_OPERATION, budget)
            ax.target_m = position_m

    def position_m(self, axis: str, timeout_s: float | None = None) -> float:
        with self._lock:
            ax = self._axis(axis)
            counts = self._upload(axis, 0x6064, 0, "<i", self._budget(timeout_s))
            return counts / ax.settings.counts_per_m

    def target_reached(self, axis: str, timeout_s: float | None = None) -> bool:
        with self._lock:
            budget = self._budget(timeout_s)
            statusword = self._statusword(axis, budget)
            if statusword & SW_FAULT:
                raise self._fault_error(axis, budget, "drive fault")
            if state_of(statusword) != "OPERATION ENABLED":
                raise logged(logger, DeviceFault(self._name(axis), f"not in operation (state {state_of(statusword)})",
                                  code=statusword))
            return bool(statusword & SW_TARGET_REACHED)

    def wait_reached(self, axis: str, timeout_s: float | None = None) -> None:
        """Poll the statusword until target reached (bit 10); DeviceFault on a drive fault, DeviceTimeout when the
        deadline passes first."""
        budget = self._budget(timeout_s)  # no lock held while waiting: other axes stay usable from other threads
        statusword, ended = self._poll(axis, budget, lambda sw: sw & (SW_FAULT | SW_TARGET_REACHED)
                                       or state_of(sw) != "OPERATION ENABLED")
        if statusword & SW_FAULT:
            raise self._fault_error(axis, budget, "drive fault during the move")
        state = state_of(statusword)
        if state != "OPERATION ENABLED":
            raise logged(logger, DeviceFault(self._name(axis), f"left operation during the move (state {state})",
                                             code=statusword))
        if not ended:
            target = self._axis(axis).target_m
            raise logged(logger, DeviceTimeout(self._name(axis), f"target {target!r} m not reached within "
                                               f"{budget.seconds:g} s"))

    def fault_reset(self, axis: str, timeout_s: float | None = None) -> None:
        """Reset a drive fault (rising edge of controlword bit 7); the drive is then switch-on disabled.
        DeviceFault with the error code if the fault persists."""
        with self._lock:
            self._fault_reset(axis, self._budget(timeout_s))

    def safe(self, timeout_s: float | None = None) -> None:
        """Quick stop, then disable voltage, on every axis; tries them all, then raises the first failure."""
        first: DeviceError | None = None
        for axis in self._axes:
            try:
                with self._lock:
                    budget = self._budget(timeout_s)
                    state = state_of(self._statusword(axis, budget))
                    if state == "OPERATION ENABLED":
                        self._controlword(axis, CW_QUICK_STOP, budget)
                        # wait for the ramp to end: the drive leaves QUICK STOP ACTIVE (option codes 1-4) or
                        # reports zero velocity (5-8); past the deadline, disable voltage anyway
                        while state_of(self._statusword(axis, budget)) in ("OPERATION ENABLED", "QUICK STOP ACTIVE"):
                            if self._upload(axis, 0x606C, 0, "<i", budget) == 0 or not self._sleep(budget):
                                break
                    self._controlword(axis, CW_DISABLE_VOLTAGE, budget)
                    self._axis(axis).target_m = None
            except DeviceError as error:
                first = first or error
        if first is not None:
            raise first

    # ---------------------------------------------------------------------------------------- diagnostics
    def statusword(self, axis: str, timeout_s: float | None = None) -> int:
        with self._lock:
            return self._statusword(axis, self._budget(timeout_s))

    def state(self, axis: str, timeout_s: float | None = None) -> str:
        return state_of(self.statusword(axis, timeout_s))

    def nmt_state(self, axis: str) -> str:
        """The NMT state last seen in the drive's heartbeat (or last commanded)."""
        return str(self._axis(axis).node.nmt.state)

    def error_code(self, axis: str, timeout_s: float | None = None) -> int:
        with self._lock:
            return int(self._upload(axis, 0x603F, 0, "<H", self._budget(timeout_s)))

    def read_object(self, axis: str, index: int, subindex: int = 0, timeout_s: float | None = None) -> bytes:
        """Raw SDO upload of any object (for diagnostics and the station's self-check)."""
        with self._lock:
            return bytes(self._upload(axis, index, subindex, "raw", self._budget(timeout_s)))

    def limits_m(self, axis: str) -> tuple[float, float]:
        """The travel the driver allows: the host's settings narrowed by the drive's software limits."""
        ax = self._axis(axis)
        return ax.min_m, ax.max_m

    @property
    def emergencies(self) -> list[Emergency]:
        return list(self._emergencies)

    # ------------------------------------------------------------------------------------------- internals
    def _axis(self, axis: str) -> _Axis:
        try:
            return self._axes[axis]
        except KeyError:
            raise logged(logger, DeviceLimitError(self._device, f"no axis {axis!r}; the axes are "
                                                  f"{list(self._axes)}")) from None

    def _name(self, axis: str) -> str:
        ax = self._axes.get(axis)
        return f"stage axis {axis} (node {ax.settings.node_id}, {self.settings.port})" if ax else self._device

    def _budget(self, timeout_s: float | None) -> Deadline:
        seconds = self.settings.timeout_s if timeout_s is None else timeout_s
        if not seconds > 0:
            raise ValueError(f"timeout_s must be positive, got {timeout_s!r}")
        return Deadline(self.clock, seconds)

    def _on_heartbeat(self, axis: str, state: int) -> None:
        ax = self._axes[axis]
        if state != ax.heartbeat_state:
            self.wire.event("node %d heartbeat: %s (0x%02X)", ax.settings.node_id,
                            canopen.nmt.NMT_STATES.get(state & 0x7F, "unknown"), state)
        ax.heartbeat_state = state
        ax.heartbeats += 1

    def _on_emcy(self, axis: str, error: canopen.emcy.EmcyError) -> None:
        emergency = Emergency(axis, int(error.code), int(error.register), bytes(error.data))
        self._emergencies.append(emergency)
        node = self._axes[axis].settings.node_id
        self.wire.event("node %d EMCY 0x%04X register 0x%02X data %s", node, emergency.code, emergency.register,
                        emergency.data.hex(" "))
        if emergency.code:
            logger.warning("%s: EMCY error code 0x%04X, error register 0x%02X", self._name(axis), emergency.code,
                           emergency.register)

    def _last_emergency_code(self, axis: str) -> int | None:
        for emergency in reversed(self._emergencies):
            if emergency.axis == axis:
                return emergency.code or None
        return None

    def _check_limits(self, ax: _Axis, position_m: float, velocity_m_s: float | None) -> None:
        if not ax.min_m <= position_m <= ax.max_m:
            raise logged(logger, DeviceLimitError(self._name(ax.name), f"target {position_m!r} m outside the travel "
                                   f"{ax.min_m:g}..{ax.max_m:g} m; nothing was sent"))
        if velocity_m_s is not None:
            top = ax.max_velocity_m_s
            if not velocity_m_s > 0 or (top is not None and velocity_m_s > top):
                raise logged(logger, DeviceLimitError(self._name(ax.name), f"velocity {velocity_m_s!r} m/s outside "
                                                      f"0..{top} m/s; nothing was sent"))

    def _configure(self, axis: str, budget: Deadline) -> None:
        """NMT start, heartbeat, self-check, limits and profile position mode for one drive."""
        ax = self._axis(axis)
        c = ax.settings.counts_per_m
        self._check_transport(axis)
        device_type = self._upload(axis, 0x1000, 0, "<I", budget)
        if device_type & 0xFFFF != 402:
            raise logged(logger, DeviceProtocolError(
                self._name(axis), f"not a CiA 402 drive (device type 0x{device_type:08X})", code=device_type))
        self.wire.event("node %d NMT start remote node (0x01)", ax.settings.node_id)
        try:
            ax.node.nmt.send_command(0x01)  # start remote node
        except can.CanError as error:
            raise logged(logger, DeviceDisconnected(self._name(axis), f"NMT start failed: {error}")) from None
        if self.settings.heartbeat_ms > 0:
            seen = ax.heartbeats
            self._download(axis, 0x1017, 0, "<H", self.settings.heartbeat_ms, budget)
            self._wait_heartbeat(axis, seen, budget)
        low = self._upload(axis, 0x607D, 1, "<i", budget) / c
        high = self._upload(axis, 0x607D, 2, "<i", budget) / c
        ax.min_m, ax.max_m = max(ax.settings.min_m, low), min(ax.settings.max_m, high)
        if not ax.max_m > ax.min_m:
            raise logged(logger, DeviceLimitError(
                self._name(axis), f"the drive's limits {low:g}..{high:g} m leave no travel inside the host's "
                f"{ax.settings.min_m:g}..{ax.settings.max_m:g} m"))
        ax.max_velocity_m_s = self._upload(axis, 0x607F, 0, "<I", budget) / c
        self._download(axis, 0x6060, 0, "<b", MODE_PROFILE_POSITION, budget)
        self._download(axis, 0x6067, 0, "<I", max(1, int(round(ax.settings.position_window_m * c))), budget)
        acceleration = max(1, int(round(ax.settings.acceleration_m_s2 * c)))
        self._download(axis, 0x6083, 0, "<I", acceleration, budget)
        self._download(axis, 0x6084, 0, "<I", acceleration, budget)
        ax.profile_velocity_counts = None
        ax.controlword = 0

    def _wait_heartbeat(self, axis: str, seen: int, budget: Deadline) -> None:
        """Wait for a heartbeat newer than the ``seen``-th that says OPERATIONAL (0x05)."""
        ax = self._axis(axis)
        node = ax.node
        while True:
            if ax.heartbeats > seen and ax.heartbeat_state == 0x05:
                return
            self._check_transport(axis)
            if not self._sleep(budget):
                raise logged(logger, DeviceTimeout(
                    self._name(axis), f"no OPERATIONAL heartbeat within {budget.seconds:g} s "
                    f"(NMT state {node.nmt.state})"))

    def _require_enabled(self, axis: str, budget: Deadline) -> None:
        statusword = self._statusword(axis, budget)
        # read after the statusword: a boot-up or heartbeat sent before its answer has been seen by now
        nmt = self._axis(axis).node.nmt.state
        if self.settings.heartbeat_ms > 0 and nmt != "OPERATIONAL":
            raise logged(logger, DeviceFault(self._name(axis), f"drive is in NMT state {nmt} (rebooted or stopped); "
                                             "call enable()"))
        if statusword & SW_FAULT:
            raise self._fault_error(axis, budget, "drive fault")
        state = state_of(statusword)
        if state != "OPERATION ENABLED":
            raise logged(logger, DeviceRejected(self._name(axis), f"not enabled (state {state}); call enable()",
                                                code=statusword))

    def _error_code(self, axis: str, budget: Deadline) -> int | None:
        """The drive's error code 0x603F if there is time to read it, else the last one read or sent by EMCY."""
        ax = self._axis(axis)
        if not budget.expired:
            try:
                ax.error_code = int(self._upload(axis, 0x603F, 0, "<H", budget)) or None
            except DeviceError:
                pass
        return ax.error_code or self._last_emergency_code(axis)

    def _fault_error(self, axis: str, budget: Deadline, what: str) -> DeviceFault:
        code = self._error_code(axis, budget)
        text = f"0x{code:04X}" if code is not None else "unknown"
        return logged(logger, DeviceFault(self._name(axis), f"{what}: drive error code {text}", code=code))

    def _fault_reset(self, axis: str, budget: Deadline) -> None:
        if state_of(self._statusword(axis, budget)) not in ("FAULT", "FAULT REACTION ACTIVE"):
            return
        self._error_code(axis, budget)  # remembered for the error below, should the deadline pass
        try:
            self._wait_state_change(axis, "FAULT REACTION ACTIVE", budget)
            self._controlword(axis, CW_DISABLE_VOLTAGE, budget)
            self._controlword(axis, CW_FAULT_RESET, budget)
            _, cleared = self._poll(axis, budget, lambda sw: not sw & SW_FAULT)
        except DeviceTimeout:
            if not budget.expired:  # the drive stopped answering
                raise
            cleared = False  # the deadline passed with the drive still faulted, as far as anyone knows
        if not cleared:
            raise self._fault_error(axis, budget, f"fault persists after reset ({budget.seconds:g} s)")
        ax = self._axis(axis)
        ax.target_m, ax.error_code = None, None

    def _wait_state_change(self, axis: str, state: str, budget: Deadline) -> bool:
        return self._poll(axis, budget, lambda sw: state_of(sw) != state)[1]

    def _sleep(self, budget: Deadline) -> bool:
        """Let one poll period pass (less if the deadline comes sooner); False once the deadline has passed."""
        if budget.expired:
            return False
        remaining = budget.run_remaining_s()
        if remaining > 0:
            self.clock.sleep(min(self.settings.poll_s, remaining))
        else:  # run time is up but not yet its wall floor: wait that out in wall time
            budget.wait()
        return not budget.expired

    def _poll(self, axis: str, budget: Deadline, done: Callable[[int], object]) -> tuple[int, bool]:
        """Read the statusword until ``done(statusword)``; returns the last one and whether ``done`` held before
        the deadline."""
        statusword = self._statusword(axis, budget)
        while True:
            if done(statusword):
                return statusword, True
            if not self._sleep(budget):
                return statusword, False
            try:
                statusword = self._statusword(axis, budget)
            except DeviceTimeout:
                if not budget.expired:  # the drive stopped answering
                    raise
                return statusword, False  # the deadline passed during the read: the last one stands

    def _controlword(self, axis: str, value: int, budget: Deadline) -> None:
        self._download(axis, 0x6040, 0, "<H", value, budget)
        self._axis(axis).controlword = value

    def _statusword(self, axis: str, budget: Deadline) -> int:
        return int(self._upload(axis, 0x6041, 0, "<H", budget))

    # ----------------------------------------------------------------------------------------------- SDO
    def _check_transport(self, axis: str) -> None:
        """Raise DeviceDisconnected if the adapter is gone; restart the receive thread after a garbled line."""
        notifier = self._network.notifier
        error = getattr(notifier, "exception", None) if notifier is not None else None
        if error is None:
            return
        if isinstance(error, (ValueError, IndexError)):  # an undecodable line: the port itself is fine
            self.statistics.garbled_lines += 1
            logger.info("%s: garbled adapter line (%s); receive thread restarted", self._device, str(error))
            notifier.stop(0.1)  # its thread has ended; this releases the bus for a new one
            self._network.notifier = can.Notifier(self._network.bus, self._network.listeners,
                                                  self._network.NOTIFIER_CYCLE)
            return
        raise logged(logger, DeviceDisconnected(self._name(axis), f"CAN adapter lost: {error}"))

    def _sdo(self, axis: str, budget: Deadline, what: str, action, request: str = ""):  # noqa: ANN001, ANN202
        """One SDO transfer (``action``), asked again while the deadline allows; ``request`` names it on the wire
        trace, where its failures are traced (its answer is traced by the caller, which decodes it)."""
        ax = self._axis(axis)
        request = request or f"node {ax.settings.node_id} {what}"
        stale = 0
        stretch = 1.0
        while True:
            self._check_transport(axis)
            if budget.expired:
                self.wire.exchange(request, "no answer (deadline)")
                raise logged(logger, DeviceTimeout(self._name(axis), f"no answer to {what} within "
                                                   f"{budget.seconds:g} s"))
            wait_s = min(self.settings.sdo_timeout_s, budget.run_remaining_s())
            # one request waits the wall equivalent of its share of the run time (the clock's floor at least),
            # stretched while the station's clock does not keep up with it (a loaded machine, below)
            ax.node.sdo.RESPONSE_TIMEOUT = min(stretch * self.clock.wall_timeout(wait_s), budget.backstop_remaining())
            self.statistics.sdo_requests += 1
            asked_ns = self.clock.now_ns()
            try:
                with self._lock:  # one request at a time on the bus (canopen's SDO client is not thread-safe)
                    return action(ax.node.sdo)
            except SdoAbortedError as abort:
                self.wire.exchange(request, f"abort 0x{int(abort.code):08X}")
                raise logged(logger, DeviceRejected(self._name(axis), f"SDO abort on {what}: {abort}",
                                                    code=int(abort.code))) from None
            except SdoCommunicationError as error:
                text = str(error)
                if ("instead" in text or text.startswith("Unexpected response")) and stale < _MAX_STALE_ANSWERS:
                    # the late answer to an earlier request (asked again after its wait ran out): ask again
                    stale += 1
                    self.statistics.stale_answers += 1
                    reason = f"stale answer ({error})"
                elif not text.startswith("No SDO response"):
                    self.wire.exchange(request, f"protocol error ({error})")
                    raise logged(logger, DeviceProtocolError(self._name(axis), f"{what}: {error}")) from None
                elif (self.clock.now_ns() - asked_ns) * 1e-9 < _STALLED * wait_s:
                    # the wait ran out in wall time while the station's clock hardly moved (the world held for
                    # an answer this starved process has not read yet): not lost; wait longer before asking again
                    stretch = min(2.0 * stretch, _MAX_STRETCH)
                    reason = f"no answer within {ax.node.sdo.RESPONSE_TIMEOUT:.3g} s of wall time, the clock stalled"
                else:
                    reason = f"no answer within {wait_s:.3g} s"
                self.statistics.sdo_retries += 1
                self.wire.exchange(request, f"{reason}; asking again")
                logger.info("%s: %s: %s; asking again", self._name(axis), what, reason)
            except can.CanError as error:
                self.wire.exchange(request, f"CAN error ({error})")
                raise logged(logger, DeviceDisconnected(self._name(axis), f"{what}: {error}")) from None
            except (ValueError, IndexError, struct.error) as error:
                notifier = self._network.notifier
                if notifier is not None and error is getattr(notifier, "exception", None):
                    # canopen re-raises the receive thread's error on the next send: a garbled line; the loop
                    # restarts reception (_check_transport) and asks again
                    self.statistics.sdo_retries += 1
                    self.wire.exchange(request, f"garbled adapter line ({error}); asking again")
                    logger.info("%s: %s: garbled adapter line (%s); asking again", self._name(axis), what, str(error))
                    continue
                self.wire.exchange(request, f"malformed answer ({error})")
                raise logged(logger, DeviceProtocolError(self._name(axis), f"{what}: malformed answer "
                                                         f"({error})")) from None

    def _upload(self, axis: str, index: int, subindex: int, fmt: str | None, budget: Deadline):  # noqa: ANN202
        what = f"reading 0x{index:04X}:{subindex:02X}"
        request = f"node {self._axis(axis).settings.node_id} read 0x{index:04X}:{subindex:02X}"
        data = self._sdo(axis, budget, what, lambda sdo: sdo.upload(index, subindex), request)
        if fmt == "raw":
            value = data
        elif fmt is None:
            value = data.decode("ascii", errors="replace").rstrip("\x00")
        else:
            size = struct.calcsize(fmt)
            if len(data) < size:
                self.wire.exchange(request, f"{bytes(data).hex(' ')} (short)")
                raise logged(logger, DeviceProtocolError(self._name(axis), f"{what}: {len(data)} bytes, "
                                                         f"expected {size}"))
            value = struct.unpack(fmt, data[:size])[0]
        if self.wire.enabled():
            self.wire.exchange(request, _value_text(fmt, value), poll=True)
        return value

    def _download(self, axis: str, index: int, subindex: int, fmt: str, value: int, budget: Deadline) -> None:
        what = f"writing 0x{index:04X}:{subindex:02X} = {value}"
        request = (f"node {self._axis(axis).settings.node_id} write 0x{index:04X}:{subindex:02X} = "
                   f"{_value_text(fmt, value)}")
        payload = struct.pack(fmt, value)
        self._sdo(axis, budget, what, lambda sdo: sdo.download(index, subindex, payload), request)
        self.wire.exchange(request, "ok")
