"""The reference stage: one CANopen CiA 402 drive per axis, the linear x, y, z (metres) and the rotary wrist axes
roll and pitch (radians), driven through the ``canopen`` package on a python-can bus (an slcan adapter by
default; any python-can interface, e.g. socketcan, on the bench). Positions are SI of the axis on the host and
counts on the wire (``counts_per_m``, or ``counts_per_rev`` per 2 pi); the travel is checked on the host, in SI,
before anything is sent.

What the driver does on the wire, by SDO unless said otherwise:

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
* ``safe``: any streaming session ended first (below), then quick stop 0x02 (ramp at 0x6085) and disable
  voltage 0x00 on every axis (and 0x6060 = 1 on a drive a session could not take out of CSP).

``stream`` (cyclic synchronous position mode, CSP), in this order:

1. each streamed axis: enabled as above; its position actual 0x6064 read (inside the travel, or nothing is
   streamed); RPDO1 and TPDO1 through the canopen package's PDO classes (``node.rpdo[1]``/``node.tpdo[1]``:
   ``read()`` what the drive has, then unless it is already so ``save()``: COB-ID with bit 31 set, transmission
   type 1, mapping count 0, the entries, the count, the COB-ID valid): RPDO1 on 0x200+n mapping 0x607A:00
   (INTEGER32), TPDO1 on 0x180+n mapping 0x6064:00 (INTEGER32) and 0x6041:00 (UNSIGNED16), both synchronous
   (type 1: the RPDO takes effect at the next SYNC, the TPDO goes out at every SYNC); the interpolation period
   0x60C2 (sub 1 value, sub 2 index: period = value * 10^index s); 0x607A = the position actual (the drive holds
   where it is); 0x6060 = 8, confirmed on 0x6061; NMT start; the same position as its RPDO (``2nn [counts]``),
   which replaces a set-point still buffered in the drive from the last session (a synchronous RPDO waits for a
   SYNC, and the one sent for the SYNC after a session's last never had it);
2. a receiving thread of the session's own, gated on the station's clock (below);
3. the SYNC producer: a drive (``sync_producer: node``): 0x1005 = 0x80 (not producing), 0x1006 = the period in
   us, 0x1005 = 0x40000080 (bit 30: produce); or the host (``host``): a thread that sends SYNC (``080 []``) every
   period on the station's clock;
4. on every SYNC k (``080 []`` received, or sent by the host): its host-side time ``clock.now_ns()``, then each
   axis' set-point for SYNC k+1 as its RPDO (``2nn [counts]``), from ``setpoints(k + 1, t_s)`` (``t_s``: SYNC 0's
   time plus k+1 periods), checked on the host first (inside the travel, and no faster than the drive's
   0x607F); SYNC 0 holds every drive where it is. A set-point refused, a drive's statusword out of operation
   enabled, or the callable's own error stops the set-points (the drives hold the last one) and is raised by
   the session's ``wait`` and ``stop``;
5. every TPDO (``18n [position, statusword]``) is the position latched at the last SYNC received; a second
   TPDO from a drive before the next SYNC while the SYNC before has none means the first was late: it goes to
   that SYNC (counted ``late``); a SYNC no TPDO of an axis came for is counted ``missing`` (NaN in the record);
   set-points sent when the next SYNC was already due are counted ``setpoints_late``;
6. ``stop``: the SYNC producer stopped (0x1005 = 0x80, or the host's thread), a couple of periods for the last
   TPDOs, each drive back in profile position mode (0x6060 = 1, confirmed on 0x6061; left enabled where the last
   set-point left it), the ungated receiving thread back; returns the ``StageRecord``.

The gate: the callbacks run in python-can's notifier thread, which reads the bus through ``_ClockedBus``: each
receive blocks inside ``Clock.waiting``, with "a frame is there to read" as the wait's end, and reads the frame
outside it. For a session the notifier is replaced by one whose thread gates itself on the clock
(``Clock.gate``) at its first receive: on the emulated station the world holds while that thread handles a
frame and steps only while it waits for the next, so the set-points for SYNC k+1 are on the line before the
world steps to SYNC k+1, however slow the host. At the session's end that thread parks in long sleeps on the
clock (a gated thread waiting for frames would keep the world attentive at every step; one that ended would
hold a remote world's gate) and an ungated notifier takes over. On the bench (WallClock) the gate is free.

Every call has a deadline in run time from the station's clock (``timeout_s``, default from the settings;
tiptrack.devices.deadline, as every driver); each SDO request waits at most ``sdo_timeout_s`` of it (converted
to wall time by the clock, stretched while the clock stalls) and a lost answer is asked again while time
remains. Errors: an SDO abort raises DeviceRejected with the abort code; no answer within the deadline
DeviceTimeout (a late answer to a request already asked again is discarded and the request asked once more);
a dead port DeviceDisconnected; a drive fault DeviceFault with the error code; a malformed answer
DeviceProtocolError; a request outside the limits DeviceLimitError before anything is sent. A garbled line
from the adapter stops python-can's receive thread; the driver notices, counts it, restarts the thread and asks
again (a session's gated thread drops the line and goes on).

Wire trace (tiptrack.logs.ExchangeTrace, DEBUG on ``tiptrack.wire.stage``): every SDO request and its answer
(``node 1 read 0x6041:00 -> 0x1237``, ``node 1 write 0x6040:00 = 0x000F -> ok``, ``... -> abort 0x06020000``,
``... -> no answer within 0.5 s; asking again``; the PDO classes' transfers in hex, and a line per PDO
configured), a run of identical reads (statusword polls) as one line and a count; NMT commands, EMCY frames
received and heartbeat state changes; a streaming session's start and end (its counts), a line per second of
SYNCs, and its first late or unexpected TPDOs. Errors are logged at WARNING where they are
raised (an EMCY with an error code too), retries at INFO.
"""

from __future__ import annotations

import collections
import logging
import math
import os
import re
import select
import struct
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import can
import canopen
import numpy as np
from canopen.objectdictionary import INTEGER8, INTEGER32, UNSIGNED8, UNSIGNED16, UNSIGNED32, ODRecord, ODVariable
from can.interfaces.slcan import slcanBus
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
from tiptrack.devices.interfaces import DeviceIdentity, StageRecord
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
MODE_CYCLIC_SYNC_POSITION = 8
_PARK_S = 60.0  # run time a retired gated thread sleeps at a time (see _ClockedBus)
# wall time a poll waits at most, after its sleep, for the receiving thread's frames in hand. The host runs
# meanwhile (on the emulated station the world stands still), so this only ends early when that thread is starved
# of CPU or stuck; at 0.5 s a starved thread on a loaded machine could let a poll count a heartbeat one period
# later than on a quiet one. A lapse is logged.
_HANDOVER_S = 5.0
SYNC_COB_ID = 0x80  # 0x1005's COB-ID of SYNC
SYNC_GENERATE = 1 << 30  # 0x1005 bit 30: the node produces SYNC every 0x1006 us
AXIS_KINDS = ("linear", "rotary")
_RATE_SUFFIX = {"velocity": "_s", "acceleration": "_s2", "position_window": ""}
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
    motion profile. ``kind`` 'linear' (metres: the ``_m`` fields) or 'rotary' (radians: ``counts_per_rev`` and the
    ``_rad`` fields); the other kind's fields are not used. ``scale``, ``low``, ``high``, ``velocity``,
    ``acceleration`` and ``position_window`` are the axis' own, in SI of its kind."""

    node_id: int
    counts_per_m: float = 1e7
    min_m: float = 0.0
    max_m: float = 0.300
    velocity_m_s: float = 0.02
    acceleration_m_s2: float = 0.2
    position_window_m: float = 2e-6
    kind: str = "linear"
    counts_per_rev: float = 4194304.0
    min_rad: float = math.radians(-35.0)
    max_rad: float = math.radians(35.0)
    velocity_rad_s: float = math.radians(90.0)
    acceleration_rad_s2: float = math.radians(900.0)
    position_window_rad: float = math.radians(0.001)

    def __post_init__(self) -> None:
        if not 1 <= self.node_id <= 127:
            raise ValueError(f"node_id must be 1..127, got {self.node_id!r}")
        if self.kind not in AXIS_KINDS:
            raise ValueError(f"kind must be one of {AXIS_KINDS}, got {self.kind!r}")
        scale, unit = ("counts_per_m", "m") if self.kind == "linear" else ("counts_per_rev", "rad")
        if not getattr(self, scale) > 0:
            raise ValueError(f"{scale} must be positive, got {getattr(self, scale)!r}")
        if not self.high > self.low:
            raise ValueError(f"max_{unit} must exceed min_{unit}, got {self.low!r}..{self.high!r}")
        for name in ("velocity", "acceleration", "position_window"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}_{unit}{_RATE_SUFFIX[name]} must be positive, got {getattr(self, name)!r}")

    @property
    def unit(self) -> str:
        return "m" if self.kind == "linear" else "rad"

    @property
    def scale(self) -> float:
        """Counts per SI unit of the axis (per metre, or per radian)."""
        return self.counts_per_m if self.kind == "linear" else self.counts_per_rev / (2.0 * math.pi)

    @property
    def low(self) -> float:
        return self.min_m if self.kind == "linear" else self.min_rad

    @property
    def high(self) -> float:
        return self.max_m if self.kind == "linear" else self.max_rad

    @property
    def velocity(self) -> float:
        return self.velocity_m_s if self.kind == "linear" else self.velocity_rad_s

    @property
    def acceleration(self) -> float:
        return self.acceleration_m_s2 if self.kind == "linear" else self.acceleration_rad_s2

    @property
    def position_window(self) -> float:
        return self.position_window_m if self.kind == "linear" else self.position_window_rad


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
    sync_period_s: float = 0.004  # the SYNC period of cyclic synchronous streaming (stream's default)
    sync_producer: str = "node"  # 'node': a drive produces SYNC (0x1005/0x1006); 'host': the driver does
    sync_producer_node: int | None = None  # the producing drive's node id (None: the first axis')

    def __post_init__(self) -> None:
        if not self.port:
            raise ValueError("stage: a CAN channel (the slcan adapter's serial port) is required")
        if not self.axes:
            raise ValueError("stage: at least one axis is required")
        ids = [a.node_id for a in self.axes.values()]
        if len(set(ids)) != len(ids):
            raise ValueError(f"stage: node ids must be distinct, got {ids}")
        for name in ("timeout_s", "sdo_timeout_s", "poll_s", "sync_period_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"stage: {name} must be positive, got {getattr(self, name)!r}")
        if self.sync_producer not in ("node", "host"):
            raise ValueError(f"stage: sync_producer must be 'node' or 'host', got {self.sync_producer!r}")
        if self.sync_producer_node is not None and self.sync_producer_node not in ids:
            raise ValueError(f"stage: sync_producer_node {self.sync_producer_node} is none of the axes' nodes {ids}")

    @property
    def producer_node(self) -> int:
        """The node that produces SYNC when ``sync_producer`` is 'node'."""
        return self.sync_producer_node or next(iter(self.axes.values())).node_id


@dataclass
class StageStatistics:
    sdo_requests: int = 0
    sdo_retries: int = 0
    garbled_lines: int = 0  # receive-thread restarts after an undecodable adapter line (or lines dropped, below)
    stale_answers: int = 0  # answers to an earlier request, arrived after it was asked again (discarded)
    streams: int = 0  # cyclic synchronous streaming sessions started
    unexpected_tpdos: int = 0  # a second TPDO from one drive between two SYNCs with nothing late to explain it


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
    low: float  # the travel the driver allows (SI): the settings' narrowed by the drive's software limits
    high: float
    max_velocity: float | None = None  # the drive's 0x607F (SI per second)
    controlword: int = 0
    profile_velocity_counts: int | None = None
    target: float | None = None
    csp: bool = False  # switched to cyclic synchronous position mode and not yet back
    heartbeats: int = 0  # heartbeats received (the receive thread counts them)
    heartbeat_state: int | None = None
    error_code: int | None = None  # the last 0x603F read


class _ClockedBus:
    """The python-can bus the driver's receiving thread (python-can's notifier) reads, with its waits on the
    station's clock: each ``recv`` blocks inside ``Clock.waiting``, with the frame's arrival as the wait's end
    (``pending``), and reads the frame outside it.

    On an slcan adapter the wrapper reads the port itself, whatever is there in one read, and parses the frame
    lines as python-can's slcan interface does (``t``/``T`` data, ``r``/``R`` remote frames; other lines, the
    adapter's answers, ignored; an undecodable one raises ValueError, as there): python-can's reader takes a
    system call per byte, a third of a millisecond per frame. ``send_batch`` writes several frames in one write
    (a SYNC's set-points), without python-can's drain after each.

    A streaming session's receiving thread is gated (``gate_next_receiver``: the next thread to receive gates
    itself, ``Clock.gate``): on the emulated station the world then holds while it handles a frame (a SYNC: the
    next set-points sent) and steps only while it waits for the next one. A gated thread that waited for frames
    after its session would keep the world attentive at every step, so at the session's end it is retired: it
    parks in long sleeps on the clock (``_park``) until the driver closes, and an ungated thread takes over the
    bus. On the bench all of it is free (WallClock). Everything else (send, shutdown, the adapter's attributes)
    is the wrapped bus'."""

    def __init__(self, bus: can.BusABC, clock: Clock, on_garbled: Callable[[BaseException], None] | None = None
                 ) -> None:
        self._bus = bus
        self._clock = clock
        self._on_garbled = on_garbled
        self._gate_next = False
        self._took_gate = threading.Event()
        self.gated_thread: int | None = None  # the receiving thread gated for the present session
        self._gated: set[int] = set()
        self._retired: dict[int, threading.Event] = {}  # thread -> set once it has parked
        self.closed = False  # the driver has closed: parked threads end
        try:
            self._fd: int | None = int(bus.fileno())
        except (NotImplementedError, can.CanError, OSError, ValueError, AttributeError):
            self._fd = None  # no descriptor to wait on: the bus' own blocking receive, inside waiting()
        self._queue = getattr(bus, "_queue", None)  # slcan: lines read while it waited for its own answers
        self._port = bus.serialPortOrig if isinstance(bus, slcanBus) and self._fd is not None else None
        self._partial = bytearray(getattr(bus, "_buffer", b"")) if self._port is not None else bytearray()
        self._frames: collections.deque[can.Message] = collections.deque()  # parsed, not yet received
        self._in_hand = False  # a receiving thread has taken frames off the line and not yet come back for more

    def __getattr__(self, name: str) -> Any:
        return getattr(self._bus, name)

    def gate_next_receiver(self) -> threading.Event:
        """The next thread to receive gates itself (start it after the previous receiver has stopped); the event
        says it has."""
        self.gated_thread = None
        self._took_gate = threading.Event()
        self._gate_next = True
        return self._took_gate

    def retire(self, ident: int) -> threading.Event:
        """The gated thread ``ident`` parks at its next turn (out of any receive); the event says it has."""
        parked = self._retired.setdefault(ident, threading.Event())
        if self.gated_thread == ident:
            self.gated_thread = None
        return parked

    @property
    def in_hand(self) -> bool:
        """A receiving thread holds frames it has taken off the line (parsed, or handed to the listeners, which
        it has not come back from): an answer to a request may be on its way to the waiting thread."""
        return self._in_hand or bool(self._frames)

    def wait_handed_over(self, timeout_s: float) -> None:
        """Wait (wall time, at most ``timeout_s``) until no frame is in a receiving thread's hands (``in_hand``):
        what it took off the line has been through the listeners. The caller does not wait on the clock
        meanwhile, so on the emulated station no time passes."""
        end = time.monotonic() + timeout_s
        while self.in_hand and time.monotonic() < end:
            time.sleep(0.0002)
        if self.in_hand:
            logger.warning("CAN receiving thread: frames still in its hands after %.1f s of wall time; the poll goes "
                           "on without them (a starved or stuck receiver)", timeout_s)

    def pending(self) -> bool:
        """A frame, or a part of one, is there to be read: the receiving thread's wait is about to end."""
        if self._frames or (self._queue is not None and self._queue.qsize()):
            return True
        if self._fd is None:
            return False
        try:
            readable, _, _ = select.select([self._fd], [], [], 0)
        except (OSError, ValueError):
            return False  # a closed port: the receive raises on its own
        return bool(readable)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        self._in_hand = False  # the last frame returned has been through the listeners (the notifier is back)
        me = threading.get_ident()
        if self._gate_next:
            self._gate_next = False
            self._clock.gate()
            self._gated.add(me)
            self.gated_thread = me
            self._took_gate.set()
        if self._fd is None:
            if me in self._retired:
                self._park(me)
                return None
            with self._clock.waiting():
                return self._bus.recv(timeout)
        end = None if timeout is None else time.monotonic() + timeout
        while True:
            if me in self._retired:
                self._park(me)
                return None
            if self.closed:
                return None
            if not self.pending():
                left = None if end is None else end - time.monotonic()
                if left is not None and left <= 0:
                    return None
                try:
                    with self._clock.waiting(self.pending):
                        select.select([self._fd], [], [], left)
                except (OSError, ValueError):
                    if self.closed:
                        return None
                    raise
                continue  # the retired check before reading
            self._in_hand = True  # from the read until this thread's next recv (its listeners in between)
            try:
                message = self._bus.recv(0) if self._port is None else self._read_slcan()
            except (ValueError, IndexError) as error:
                if me not in self._gated or self._on_garbled is None:
                    self._in_hand = False
                    raise  # the notifier stops; the driver restarts it (CanopenStage._check_transport)
                # a gated thread never ends on a garbled line (a gated thread that ended would hold a remote
                # world's gate for good): the undecodable line is counted and dropped
                self._on_garbled(error)
                message = None
            except BaseException:
                self._in_hand = False
                raise
            if message is not None:
                return message
            self._in_hand = False
            if end is not None and time.monotonic() >= end:
                return None

    def _read_slcan(self) -> can.Message | None:
        """The next frame from the adapter's port: what has been parsed, else whatever the port has, parsed."""
        if not self._frames:
            try:
                chunk = os.read(self._fd, 4096)  # type: ignore[arg-type]
            except BlockingIOError:
                return None
            except OSError as error:
                raise can.CanOperationError(f"Could not read from serial device: {error}") from error
            if not chunk:
                raise can.CanOperationError("Could not read from serial device: end of file")
            self._partial.extend(chunk)
            lines = _SLCAN_TERMINATOR.split(bytes(self._partial))
            self._partial = bytearray(lines.pop())  # the part after the last terminator
            undecodable: Exception | None = None
            for line in lines:
                try:
                    frame = _slcan_frame(line)
                except (ValueError, IndexError) as error:
                    undecodable = undecodable or error
                    continue
                if frame is not None:
                    self._frames.append(frame)
            if undecodable is not None:  # the frames after it are kept for the next receive
                raise undecodable
        return self._frames.popleft() if self._frames else None

    def send_batch(self, messages: Sequence[can.Message]) -> None:
        """Several data frames at once (one write on an slcan adapter)."""
        if self._port is None:
            for message in messages:
                self._bus.send(message)
            return
        text = b"".join(b"t%03X%d%s\r" % (m.arbitration_id, m.dlc, bytes(m.data).hex().upper().encode())
                        for m in messages)
        try:
            self._port.write(text)
        except (OSError, ValueError) as error:  # pyserial's SerialException is an OSError
            raise can.CanOperationError(f"Could not write to serial device: {error}") from error

    def _park(self, me: int) -> None:
        self._retired[me].set()
        while not self.closed and not getattr(self._clock, "closed", False):
            self._clock.sleep(_PARK_S)


_SLCAN_TERMINATOR = re.compile(rb"[\r\a]")


def _slcan_frame(line: bytes) -> can.Message | None:
    """A frame line of an slcan adapter (python-can's slcan parsing, for the frame kinds a CANopen bus carries);
    None for a line that is no frame (the adapter's answers)."""
    kind = line[:1]
    if kind in (b"t", b"r"):
        ident, dlc, start = int(line[1:4], 16), int(line[4:5]), 5
    elif kind in (b"T", b"R"):
        ident, dlc, start = int(line[1:9], 16), int(line[9:10]), 10
    else:
        return None
    extended, remote = kind in (b"T", b"R"), kind in (b"r", b"R")
    data = None if remote else bytearray.fromhex(line[start:start + 2 * dlc].decode("ascii"))
    return can.Message(arbitration_id=ident, is_extended_id=extended, timestamp=time.time(), is_remote_frame=remote,
                       dlc=dlc, data=data)


def _handover_wall_s(clock: Clock, budget: Deadline) -> float:
    """Wall time to wait for a receiving thread to start or to park (it is out of its receive within the
    notifier's 0.1 s cycle, given a CPU)."""
    return max(2.0, clock.wall_timeout(budget.seconds))


def _variable(name: str, index: int, subindex: int, data_type: int, access: str = "rw") -> ODVariable:
    variable = ODVariable(name, index, subindex)
    variable.data_type = data_type
    variable.access_type = access
    return variable


def _drive_dictionary() -> canopen.ObjectDictionary:
    """The objects of CiA 301/402 the driver maps into PDOs (RPDO1/TPDO1 communication and mapping records, target
    and actual position, statusword, and the controlword and modes a drive's default mapping holds), for the
    canopen package's PDO classes. Every other object the driver reads and writes by index (SDO), untyped."""
    dictionary = canopen.ObjectDictionary()
    for communication, mapping, label in ((0x1400, 0x1600, "RPDO1"), (0x1800, 0x1A00, "TPDO1")):
        record = ODRecord(f"{label} communication parameter", communication)
        record.add_member(_variable("Highest sub-index supported", communication, 0, UNSIGNED8, "ro"))
        record.add_member(_variable("COB-ID", communication, 1, UNSIGNED32))
        record.add_member(_variable("Transmission type", communication, 2, UNSIGNED8))
        dictionary.add_object(record)
        record = ODRecord(f"{label} mapping parameter", mapping)
        record.add_member(_variable("Number of mapped objects", mapping, 0, UNSIGNED8))
        for k in range(1, 9):
            record.add_member(_variable(f"Mapped object {k}", mapping, k, UNSIGNED32))
        dictionary.add_object(record)
    for index, name, data_type in ((0x6040, "Controlword", UNSIGNED16), (0x6041, "Statusword", UNSIGNED16),
                                   (0x6060, "Modes of operation", INTEGER8),
                                   (0x6061, "Modes of operation display", INTEGER8),
                                   (0x6064, "Position actual value", INTEGER32),
                                   (0x607A, "Target position", INTEGER32)):
        dictionary.add_object(_variable(name, index, 0, data_type))
    return dictionary


def _interpolation_period(period_s: float) -> tuple[int, int]:
    """0x60C2's (value, index): period = value * 10^index s, value 1..255, the largest index that fits."""
    for index in range(0, -7, -1):
        value = period_s / 10.0**index
        if 1 <= round(value) <= 255 and abs(value - round(value)) < 1e-6 * value:
            return int(round(value)), index
    raise ValueError(f"a SYNC period of {period_s!r} s is no whole number (1..255) of 1 s .. 1 us")


def _frame_bits(data_bytes: int) -> int:
    """A standard CAN frame's length on the bus with the worst bit stuffing (bits)."""
    return 47 + 8 * data_bytes + (34 + 8 * data_bytes - 1) // 4


class CanopenStage:
    """The ``Stage`` interface (tiptrack.devices.interfaces) over CANopen CiA 402."""

    def __init__(self, settings: CanopenStageSettings, clock: Clock, bus: can.BusABC | None = None,
                 open_timeout_s: float | None = None) -> None:
        self.settings = settings
        self.clock = clock
        self.statistics = StageStatistics()
        self._lock = threading.RLock()
        self._emergencies: collections.deque[Emergency] = collections.deque(maxlen=64)
        self._device = f"stage {settings.port}"
        self.wire = ExchangeTrace("stage")
        self._stream: CanopenStageStream | None = None
        self._sync_thread: _HostSync | None = None  # the host's SYNC producer of the running session
        self._raw_trace = threading.local()  # .on: trace each SDO transfer (the PDO classes' own)
        try:
            if bus is None:
                options = {"sleep_after_open": 0} if settings.interface == "slcan" else {}
                bus = can.Bus(interface=settings.interface, channel=settings.port, bitrate=settings.bitrate,
                              **options)
            self._bus = _ClockedBus(bus, clock, self._on_garbled)
            self._network = canopen.Network(self._bus)
            self._network.NOTIFIER_CYCLE = 0.1  # the receive thread's wait: close() returns within it
            self._network.connect()
        except (can.CanError, OSError, ValueError) as error:
            raise logged(logger, DeviceDisconnected(self._device, f"cannot open the CAN adapter: {error}")) from None
        self.wire.event("open %s (%s, %d bit/s)", settings.port, settings.interface, settings.bitrate)
        self._axes: dict[str, _Axis] = {}
        for name, axis_settings in settings.axes.items():
            node = canopen.RemoteNode(axis_settings.node_id, _drive_dictionary())
            self._network.add_node(node)
            self._trace_sdo_transfers(node)
            node.emcy.add_callback(lambda error, axis=name: self._on_emcy(axis, error))
            self._axes[name] = _Axis(name, axis_settings, node, axis_settings.low, axis_settings.high)
            node.nmt.add_heartbeat_callback(lambda state, axis=name: self._on_heartbeat(axis, state))
            node.tpdo[1].add_callback(lambda pdo, axis=name: self._on_tpdo(axis, pdo))
            self._wait_for_answers_on_the_clock(node.sdo)
        self._network.subscribe(SYNC_COB_ID, self._on_sync_frame)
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

        def answered() -> bool:
            # the answer queued, still in the receiving thread's hands (taken off the line, not yet through the
            # listeners), or on the line for that thread to take: the world must not step while the answer crosses
            # from the line to this thread. The line's own hold lapses when its output stays unread for a quarter
            # of a second (a host that stopped reading), which a receiving thread starved of CPU on a loaded
            # machine can take: the world then stepped during the exchange, and the run's time went on one step
            return not sdo.responses.empty() or self._bus.in_hand or self._bus.pending()

        def waiting_read_response() -> bytes:
            with self.clock.waiting(answered):
                return read_response()

        sdo.read_response = waiting_read_response

    def _trace_sdo_transfers(self, node: canopen.RemoteNode) -> None:
        """Each SDO transfer the canopen package's PDO classes make (their read() and save()) on the wire trace,
        as the driver's own are (``_upload``/``_download`` trace theirs in decoded form)."""
        sdo, upload, download = node.sdo, node.sdo.upload, node.sdo.download

        def traced_upload(index: int, subindex: int) -> bytes:
            data = upload(index, subindex)
            if getattr(self._raw_trace, "on", False):
                value = int.from_bytes(bytes(data), "little") if len(data) <= 4 else bytes(data).hex(" ")
                self.wire.exchange(f"node {node.id} read 0x{index:04X}:{subindex:02X}",
                                   f"0x{value:X}" if isinstance(value, int) else value)
            return data

        def traced_download(index: int, subindex: int, data: bytes, force_segment: bool = False) -> None:
            download(index, subindex, data, force_segment)
            if getattr(self._raw_trace, "on", False):
                value = int.from_bytes(bytes(data), "little", signed=False)
                self.wire.exchange(f"node {node.id} write 0x{index:04X}:{subindex:02X} = 0x{value:X}", "ok")

        sdo.upload, sdo.download = traced_upload, traced_download

    # ------------------------------------------------------------------------------------------ life cycle
    def close(self) -> None:
        stream = self._stream
        if stream is not None and stream.active:
            try:
                stream.end(self.settings.timeout_s)
            except Exception as error:  # noqa: BLE001 - closing: the port goes anyway
                logger.warning("%s: ending the streaming session on close: %s", self._device, error)
        self._bus.closed = True  # parked threads end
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
        self._require_not_streaming(axis)
        with self._lock:
            self._enable(axis, self._budget(timeout_s))

    def _enable(self, axis: str, budget: Deadline) -> None:
        with self._lock:
            ax = self._axis(axis)
            if ax.node.nmt.state != "OPERATIONAL":
                self._configure(axis, budget)
            if state_of(self._statusword(axis, budget)) in ("FAULT", "FAULT REACTION ACTIVE"):
                self._fault_reset(axis, budget)
            if self._upload(axis, 0x6061, 0, "<b", budget) != MODE_PROFILE_POSITION:
                self._download(axis, 0x6060, 0, "<b", MODE_PROFILE_POSITION, budget)
            ax.csp = False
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
                    ax.target = None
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
            self._axis(axis).target = None

    def axis_kind(self, axis: str) -> str:
        """'linear' (metres) or 'rotary' (radians)."""
        return self._axis(axis).settings.kind

    def travel(self, axis: str) -> tuple[float, float]:
        """The travel the driver allows (SI of the axis): the settings' narrowed by the drive's software limits."""
        ax = self._axis(axis)
        return ax.low, ax.high

    def move_to(self, axis: str, position: float, velocity: float | None = None, timeout_s: float | None = None,
                *, velocity_m_s: float | None = None) -> None:
        """Start a profile-position move to ``position`` (SI of the axis: m or rad) at ``velocity`` (m/s or rad/s;
        ``velocity_m_s`` is its older name, kept for today's callers: the axis' SI velocity whatever its kind);
        returns once the drive acknowledged the set-point."""
        if velocity_m_s is not None:
            if velocity is not None:
                raise TypeError("give velocity or velocity_m_s, not both")
            velocity = velocity_m_s
        with self._lock:
            ax = self._axis(axis)
            self._check_limits(ax, position, velocity)
            self._require_not_streaming(axis)
            budget = self._budget(timeout_s)
            self._require_enabled(axis, budget)
            c = ax.settings.scale
            velocity = velocity if velocity is not None else ax.settings.velocity
            velocity_counts = max(1, int(round(velocity * c)))
            if velocity_counts != ax.profile_velocity_counts:
                self._download(axis, 0x6081, 0, "<I", velocity_counts, budget)
                ax.profile_velocity_counts = velocity_counts
            self._download(axis, 0x607A, 0, "<i", int(round(position * c)), budget)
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
            ax.target = position

    def position(self, axis: str, timeout_s: float | None = None) -> float:
        """The position actual 0x6064, SI of the axis (m or rad)."""
        with self._lock:
            ax = self._axis(axis)
            counts = self._upload(axis, 0x6064, 0, "<i", self._budget(timeout_s))
            return counts / ax.settings.scale

    def position_m(self, axis: str, timeout_s: float | None = None) -> float:
        """``position`` of a linear axis (m); DeviceLimitError for a rotary one."""
        self._require_linear(axis, "position_m")
        return self.position(axis, timeout_s)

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
            ax = self._axis(axis)
            raise logged(logger, DeviceTimeout(self._name(axis), f"target {ax.target!r} {ax.settings.unit} not "
                                               f"reached within {budget.seconds:g} s"))

    def fault_reset(self, axis: str, timeout_s: float | None = None) -> None:
        """Reset a drive fault (rising edge of controlword bit 7); the drive is then switch-on disabled.
        DeviceFault with the error code if the fault persists."""
        with self._lock:
            self._fault_reset(axis, self._budget(timeout_s))

    # --------------------------------------------------------------------------------- streaming (CSP)
    def stream(self, axes: Sequence[str], setpoints: Callable[[int, float], Mapping[str, float]],
               period_s: float | None = None, timeout_s: float | None = None) -> CanopenStageStream:
        """Cyclic synchronous position streaming of ``axes`` with a SYNC every ``period_s`` (None: the settings'
        ``sync_period_s``); see the module text for what goes on the wire. On SYNC k the driver sends each axis'
        set-point for SYNC k+1, ``setpoints(k + 1, t_s)`` {axis: position SI}, ``t_s`` the run time SYNC k+1 is
        due; SYNC 0 holds every drive where it is. Returns, once the first SYNC has come, the running session
        (a context manager; ``stop()`` ends it and returns the record). ``timeout_s`` bounds each step of the
        set-up (each axis' configuration, the SYNC producer's start, the first SYNC)."""
        names = tuple(axes)
        if not names or len(set(names)) != len(names):
            raise ValueError(f"stream needs distinct axes, got {list(names)}")
        for name in names:
            self._axis(name)
        period = self.settings.sync_period_s if period_s is None else float(period_s)
        try:
            interpolation = _interpolation_period(period) if period > 0 else None
        except ValueError:
            interpolation = None
        period_us = int(round(period * 1e6))
        if interpolation is None or abs(period_us * 1e-6 - period) > 1e-9:
            raise logged(logger, DeviceLimitError(self._device, f"a SYNC period of {period!r} s is not a whole "
                                                  "number of microseconds (0x1006) and of 1..255 units of 10^-k s "
                                                  "(0x60C2)"))
        bits = _frame_bits(0) + len(names) * (_frame_bits(4) + _frame_bits(6))  # SYNC, then an RPDO and a TPDO each
        load = bits / period / self.settings.bitrate
        if load > 1.0:
            raise logged(logger, DeviceLimitError(self._device, f"{len(names)} axes every {period * 1e3:g} ms need "
                                                  f"{bits / period / 1e3:.0f} kbit/s with the worst bit stuffing, "
                                                  f"more than the bus' {self.settings.bitrate / 1e3:g} kbit/s"))
        if load > 0.7:
            logger.warning("%s: streaming %d axes every %g ms loads the bus to %.0f %% at worst", self._device,
                           len(names), period * 1e3, 100 * load)
        current = self._stream
        if current is not None and current.running:
            raise logged(logger, DeviceRejected(self._device, "a streaming session is running; stop it first"))
        session = CanopenStageStream(self, names, setpoints, period)
        self._stream = session
        self.statistics.streams += 1
        session.start(interpolation, period_us, timeout_s)
        return session

    def _enter_csp(self, axis: str, interpolation: tuple[int, int], budget: Deadline) -> int:
        """Enable the drive, map RPDO1 (target) and TPDO1 (position actual, statusword) with transmission type 1,
        the interpolation period, the target at the position actual, then mode 8 (confirmed on 0x6061), NMT
        operational and the same target by RPDO. Returns the position actual (counts) the drive holds until the
        first set-point."""
        with self._lock:
            self._enable(axis, budget)
            ax = self._axis(axis)
            n = ax.settings.node_id
            counts = int(self._upload(axis, 0x6064, 0, "<i", budget))
            position = counts / ax.settings.scale
            if not ax.low <= position <= ax.high:
                raise logged(logger, DeviceLimitError(self._name(axis), f"the drive is at {position:g} "
                                                      f"{ax.settings.unit}, outside the travel {ax.low:g}.."
                                                      f"{ax.high:g}: not streamed"))
            self._configure_pdo(axis, ax.node.rpdo[1], 0x200, ((0x607A, 0),), budget)
            self._configure_pdo(axis, ax.node.tpdo[1], 0x180, ((0x6064, 0), (0x6041, 0)), budget)
            self._download(axis, 0x60C2, 1, "<B", interpolation[0], budget)
            self._download(axis, 0x60C2, 2, "<b", interpolation[1], budget)
            self._download(axis, 0x607A, 0, "<i", counts, budget)  # CSP starts where the drive is
            ax.csp = True  # from here on the session's end (or safe()) puts the drive back in profile position
            self._download(axis, 0x6060, 0, "<b", MODE_CYCLIC_SYNC_POSITION, budget)
            mode = self._upload(axis, 0x6061, 0, "<b", budget)
            if mode != MODE_CYCLIC_SYNC_POSITION:
                raise logged(logger, DeviceRejected(self._name(axis), f"not in cyclic synchronous position mode "
                                                    f"(0x6061 = {mode})", code=mode))
            self.wire.event("node %d NMT start remote node (0x01)", n)
            try:
                ax.node.nmt.send_command(0x01)
            except can.CanError as error:
                raise logged(logger, DeviceDisconnected(self._name(axis), f"NMT start failed: {error}")) from None
            # The hold position also by RPDO, before the first SYNC: a synchronous RPDO is buffered until a SYNC
            # (CiA 301), and the last session's final set-point (sent for a SYNC that never came) is still in the
            # drive's buffer; applied at this session's first SYNC it would send the axis back to where that
            # session ended (measured on the emulated drives: 24 mm away, a 0.16 mm lurch at 0.4 g within the
            # trial's static second). The newer RPDO replaces it.
            try:
                self._send_targets({axis: counts})
            except (can.CanError, OSError, ValueError) as error:
                raise logged(logger, DeviceDisconnected(self._name(axis), f"the hold set-point's RPDO: {error}")
                             ) from None
            ax.target = None
            return counts

    def _send_targets(self, counts: Mapping[str, int]) -> None:
        """Each axis' target (counts) as its RPDO1, in one write: the canopen PDO's own encoding of its mapping,
        under canopen's send lock so that an SDO request from another thread does not interleave."""
        frames = []
        for axis, value in counts.items():
            pdo = self._axis(axis).node.rpdo[1]
            pdo.map[0].raw = value
            frames.append(can.Message(arbitration_id=pdo.cob_id, data=bytes(pdo.data), is_extended_id=False))
        with self._network.send_lock:
            self._bus.send_batch(frames)

    def _configure_pdo(self, axis: str, pdo: Any, cob_base: int, entries: tuple[tuple[int, int], ...],
                       budget: Deadline) -> None:
        """One PDO through the canopen package's PDO classes: ``read()`` what the drive has, then (unless it is
        already so) ``save()`` the COB-ID ``cob_base`` + node, transmission type 1 (synchronous, every SYNC),
        enabled, mapping ``entries``: CiA 301's order (COB-ID with bit 31 set, transmission type, mapping count
        0, the entries, the count, the COB-ID valid)."""
        node = self._axis(axis).settings.node_id
        label = "RPDO1" if cob_base == 0x200 else "TPDO1"
        mapped = ", ".join(f"0x{index:04X}:{sub:02X}" for index, sub in entries)
        request = f"node {node} {label}: COB-ID 0x{cob_base + node:03X}, transmission type 1, maps {mapped}"

        def configure(_sdo: Any) -> bool:
            self._raw_trace.on = True
            try:
                pdo.read()
                found = (pdo.cob_id, pdo.enabled, pdo.trans_type, [(v.index, v.subindex, v.length) for v in pdo.map])
                pdo.clear()
                for index, subindex in entries:
                    if pdo.add_variable(index, subindex) is None:
                        raise ValueError(f"0x{index:04X}:{subindex:02X} is not in the driver's object dictionary")
                pdo.cob_id, pdo.trans_type, pdo.enabled = cob_base + node, 1, True
                wanted = (pdo.cob_id, pdo.enabled, pdo.trans_type, [(v.index, v.subindex, v.length) for v in pdo.map])
                if wanted == found:
                    return False
                pdo.save()
                return True
            finally:
                self._raw_trace.on = False

        saved = self._sdo(axis, budget, f"configuring {label}", configure, request)
        self.wire.exchange(request, "saved" if saved else "already so")

    def _leave_csp(self, axis: str, budget: Deadline) -> None:
        """Back to profile position mode (0x6060 = 1, confirmed on 0x6061); the drive stays enabled, where the last
        set-point left it."""
        with self._lock:
            ax = self._axis(axis)
            self._download(axis, 0x6060, 0, "<b", MODE_PROFILE_POSITION, budget)
            mode = self._upload(axis, 0x6061, 0, "<b", budget)
            if mode != MODE_PROFILE_POSITION:
                raise logged(logger, DeviceRejected(self._name(axis), f"still in mode {mode} after 0x6060 = 1",
                                                    code=mode))
            ax.csp, ax.target = False, None

    def _start_sync(self, session: CanopenStageStream, period_us: int, budget: Deadline) -> None:
        if self.settings.sync_producer == "host":
            session.listen()
            self._sync_thread = _HostSync(self, session)
            return
        axis = self._axis_of_node(self.settings.producer_node)
        with self._lock:
            self._download(axis, 0x1005, 0, "<I", SYNC_COB_ID, budget)  # not producing while the period changes
            self._download(axis, 0x1006, 0, "<I", period_us, budget)
            session.listen()
            self._download(axis, 0x1005, 0, "<I", SYNC_COB_ID | SYNC_GENERATE, budget)

    def _stop_sync(self, session: CanopenStageStream, budget: Deadline) -> None:
        if self.settings.sync_producer == "host":
            if self._sync_thread is not None:
                self._sync_thread.end(budget)
                self._sync_thread = None
            return
        axis = self._axis_of_node(self.settings.producer_node)
        with self._lock:
            self._download(axis, 0x1005, 0, "<I", SYNC_COB_ID, budget)

    def _take_gated_receiver(self, budget: Deadline) -> None:
        """A receiving thread of the session's own, gated: the present one stopped (joined: out of any receive),
        a new notifier whose thread gates itself at its first receive."""
        network = self._network
        if network.notifier is not None:
            network.notifier.stop(1.0)
        took_gate = self._bus.gate_next_receiver()
        network.notifier = can.Notifier(network.bus, network.listeners, network.NOTIFIER_CYCLE)
        # in wall time, the world held by the caller's thread: the hand-over takes no run time, however long the
        # new thread takes to start (the session then starts at the same run time on any machine)
        if not took_gate.wait(_handover_wall_s(self.clock, budget)):
            raise logged(logger, DeviceTimeout(self._device, "the receiving thread did not take the gate"))

    def _release_gated_receiver(self, budget: Deadline) -> None:
        """The session's gated receiving thread parked (out of any receive), an ungated one in its place."""
        ident = self._bus.gated_thread
        network = self._network
        if ident is None or network.notifier is None:
            return
        parked = self._bus.retire(ident)
        readers = [r for r in getattr(network.notifier, "_readers", []) if isinstance(r, threading.Thread)]
        end = time.monotonic() + _handover_wall_s(self.clock, budget)
        while not parked.wait(0.01) and any(r.is_alive() for r in readers):  # in wall time, as above
            if time.monotonic() > end:
                raise logged(logger, DeviceTimeout(self._device, "the session's receiving thread did not park"))
        network.notifier.stop(0.0)  # its thread parked: no join
        network.notifier = can.Notifier(network.bus, network.listeners, network.NOTIFIER_CYCLE)

    def _axis_of_node(self, node_id: int) -> str:
        for name, ax in self._axes.items():
            if ax.settings.node_id == node_id:
                return name
        raise logged(logger, DeviceLimitError(self._device, f"no axis on node {node_id} (the SYNC producer)"))

    def _on_sync_frame(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """A SYNC on the bus (the receiving thread): its host-side time is the clock's now."""
        t_ns = self.clock.now_ns()
        session = self._stream
        if session is not None and self.settings.sync_producer == "node":
            session.on_sync(t_ns)

    def _on_tpdo(self, axis: str, pdo: Any) -> None:
        session = self._stream
        if session is not None:
            session.on_tpdo(axis, pdo)

    def _on_garbled(self, error: BaseException) -> None:
        self.statistics.garbled_lines += 1
        logger.info("%s: garbled adapter line (%s) dropped", self._device, error)

    def safe(self, timeout_s: float | None = None) -> None:
        """End a streaming session (SYNC production stopped, the drives back in profile position mode), then quick
        stop and disable voltage on every axis, and profile position mode on any drive still in cyclic synchronous
        mode; tries them all, then raises the first failure."""
        first: DeviceError | None = None
        stream = self._stream
        if stream is not None and stream.active:
            try:
                stream.end(timeout_s)
            except DeviceError as error:
                first = error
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
                    self._axis(axis).target = None
                    if self._axis(axis).csp:  # a session that could not end: never leave a drive in CSP
                        self._download(axis, 0x6060, 0, "<b", MODE_PROFILE_POSITION, budget)
                        self._axis(axis).csp = False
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
        """``travel`` of a linear axis (m)."""
        self._require_linear(axis, "limits_m")
        return self.travel(axis)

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

    def _check_limits(self, ax: _Axis, position: float, velocity: float | None) -> None:
        unit = ax.settings.unit
        if not ax.low <= position <= ax.high:  # also refuses NaN
            raise logged(logger, DeviceLimitError(self._name(ax.name), f"target {position!r} {unit} outside the "
                                                  f"travel {ax.low:g}..{ax.high:g} {unit}; nothing was sent"))
        if velocity is not None:
            top = ax.max_velocity
            if not velocity > 0 or (top is not None and velocity > top):
                raise logged(logger, DeviceLimitError(self._name(ax.name), f"velocity {velocity!r} {unit}/s outside "
                                                      f"0..{top} {unit}/s; nothing was sent"))

    def _require_not_streaming(self, axis: str) -> None:
        stream = self._stream
        if stream is not None and stream.running and axis in stream.axes:
            raise logged(logger, DeviceRejected(self._name(axis), "streaming (cyclic synchronous position mode); "
                                                "stop the session first"))

    def _require_linear(self, axis: str, what: str) -> None:
        if self._axis(axis).settings.kind != "linear":
            raise logged(logger, DeviceLimitError(self._name(axis), f"{what} is for linear axes; {axis} is rotary "
                                                  "(radians: position, travel, move_to's velocity)"))

    def _configure(self, axis: str, budget: Deadline) -> None:
        """NMT start, heartbeat, self-check, limits and profile position mode for one drive."""
        ax = self._axis(axis)
        c = ax.settings.scale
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
        ax.low, ax.high = max(ax.settings.low, low), min(ax.settings.high, high)
        unit = ax.settings.unit
        if not ax.high > ax.low:
            raise logged(logger, DeviceLimitError(
                self._name(axis), f"the drive's limits {low:g}..{high:g} {unit} leave no travel inside the host's "
                f"{ax.settings.low:g}..{ax.settings.high:g} {unit}"))
        ax.max_velocity = self._upload(axis, 0x607F, 0, "<I", budget) / c
        self._download(axis, 0x6060, 0, "<b", MODE_PROFILE_POSITION, budget)
        ax.csp = False
        self._download(axis, 0x6067, 0, "<I", max(1, int(round(ax.settings.position_window * c))), budget)
        acceleration = max(1, int(round(ax.settings.acceleration * c)))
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
        ax.target, ax.error_code = None, None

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
        # On the emulated station the sleep ends once the step's frames are off the line, perhaps still on their
        # way through the receiving thread's listeners (a heartbeat, a TPDO): what the caller polls next must
        # count them, or it sleeps one more period on some runs and not on others.
        self._bus.wait_handed_over(_HANDOVER_S)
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


# ------------------------------------------------------------------------------------ the streaming session
_TRACE_EVENTS = 10  # late and unexpected TPDOs traced one by one; beyond that only the session's summary


class CanopenStageStream:
    """A cyclic synchronous streaming session of a CanopenStage (the ``StageStream`` interface): made and started
    by ``CanopenStage.stream``. ``on_sync`` and ``on_tpdo`` run on the driver's receiving thread (or the host's
    SYNC producer); everything else on the caller's."""

    def __init__(self, stage: CanopenStage, axes: tuple[str, ...],
                 setpoints: Callable[[int, float], Mapping[str, float]], period_s: float) -> None:
        self._stage = stage
        self._clock = stage.clock
        self.axes = axes
        self.period_s = period_s
        self.period_ns = int(round(period_s * 1e9))
        self._setpoints = setpoints
        self._lock = threading.Lock()
        self._recorded = threading.Condition(self._lock)  # notified at each SYNC recorded and on a failure
        self.active = False  # drives (possibly) in CSP under this session: end() has work to do
        self.listening = False  # SYNCs and TPDOs are recorded
        self._sending = False  # set-points are sent on each SYNC
        self._gated_receiver = False  # the session has its own gated receiving thread (released at the end)
        self._final: StageRecord | None = None
        self._error: BaseException | None = None
        self._error_raised = False  # wait() or stop() has raised it to the caller
        self._settings = {a: stage._axis(a).settings for a in axes}
        self._limits = {a: (stage._axis(a).low, stage._axis(a).high, stage._axis(a).max_velocity) for a in axes}
        self._sync_t: list[int] = []
        self._positions: dict[str, list[float]] = {a: [] for a in axes}
        self._statusword: dict[str, list[int]] = {a: [] for a in axes}
        self._got: dict[str, list[bool]] = {a: [] for a in axes}
        self._in_effect: dict[str, list[float]] = {a: [] for a in axes}
        self._next: dict[str, int] = {}  # counts: the set-point each drive takes at the next SYNC
        self._late = {a: 0 for a in axes}
        self._setpoints_late = 0
        self._events = 0  # traced late/unexpected TPDOs
        self._trace_every = max(1, int(round(1.0 / period_s)))  # a progress line per second of SYNCs

    @property
    def running(self) -> bool:
        """Started and not yet ended."""
        return self.active and self._final is None

    # --- the StageStream interface ---
    @property
    def cycles(self) -> int:
        return len(self._sync_t)

    def wait(self, cycles: int, timeout_s: float | None = None) -> None:
        seconds = timeout_s if timeout_s is not None else (
            2.0 * max(0, cycles - self.cycles) * self.period_s + self._stage.settings.timeout_s)
        self._raise_error()
        if not self._await_cycles(cycles, Deadline(self._clock, seconds)):
            self._raise_error()
            if not self.listening:
                raise logged(logger, DeviceRejected(self._stage._device, "the streaming session has ended"))
            raise logged(logger, DeviceTimeout(self._stage._device, f"{self.cycles} of {cycles} SYNCs within "
                                               f"{seconds:g} s"))
        self._raise_error()

    def _await_cycles(self, cycles: int, budget: Deadline) -> bool:
        """Wait for the device (Clock.waiting) until ``cycles`` SYNCs are recorded: woken by the SYNC that makes
        them, at its own time on the emulated station (a sleep could wake at that time before or after the
        receiving thread has recorded that SYNC). False when the deadline passes first, the session stops
        listening, or its set-points stop."""

        def done() -> bool:
            return len(self._sync_t) >= cycles or not self.listening or self._error is not None

        with self._recorded:
            while not done():
                wait = budget.remaining()
                if wait <= 0:
                    return False
                with self._clock.waiting(done):
                    self._recorded.wait(min(wait, 0.05))
        return len(self._sync_t) >= cycles

    def record(self) -> StageRecord:
        if self._final is not None:
            return self._final
        return self._record(final=False)

    def stop(self, timeout_s: float | None = None) -> StageRecord:
        record = self.end(timeout_s)
        self._raise_error()
        return record

    def __enter__(self) -> CanopenStageStream:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.end()
            if not self._error_raised:  # what stopped the set-points, unless the block has seen it already
                self._raise_error()
            return
        try:  # the block's own error is the one to see
            self.end()
        except DeviceError as error:
            logger.warning("%s: ending the streaming session after an error: %s", self._stage._device, error)

    # --- start and end (the caller's thread) ---
    def start(self, interpolation: tuple[int, int], period_us: int, timeout_s: float | None) -> None:
        stage = self._stage
        self.active = True
        stage.wire.event("stream start: axes %s, SYNC every %g ms by %s", ",".join(self.axes), self.period_s * 1e3,
                         f"node {stage.settings.producer_node}" if stage.settings.sync_producer == "node" else "host")
        try:
            for axis in self.axes:
                counts = stage._enter_csp(axis, interpolation, stage._budget(timeout_s))
                self._next[axis] = counts
            budget = stage._budget(timeout_s)
            self._gated_receiver = True
            stage._take_gated_receiver(budget)
            self._sending = True
            stage._start_sync(self, period_us, budget)
            budget = stage._budget(timeout_s)
            if not self._await_cycles(1, budget):
                self._raise_error()
                raise logged(logger, DeviceTimeout(stage._device, f"no SYNC within {budget.seconds:g} s of "
                                                   "starting the producer"))
        except BaseException:
            try:
                self.end(timeout_s)
            except DeviceError as error:
                logger.warning("%s: ending a session that failed to start: %s", stage._device, error)
            raise

    def listen(self) -> None:
        self.listening = True

    def end(self, timeout_s: float | None = None) -> StageRecord:
        """Stop the SYNC producer, take the last SYNC's TPDOs, put every drive back in profile position mode;
        every step is tried, then the first failure raised. What stopped the set-points is not raised (stop)."""
        if self._final is not None:
            return self._final
        stage = self._stage
        self._sending = False
        first: DeviceError | None = None
        try:
            stage._stop_sync(self, stage._budget(timeout_s))
        except DeviceError as error:
            first = error
        if self.listening and self._sync_t:  # the last SYNC's TPDOs, a couple of periods at most
            budget = Deadline(self._clock, max(2.0 * self.period_s, stage.settings.poll_s))
            while not all(self._got[a][-1] for a in self.axes) and stage._sleep(budget):
                pass
        with self._recorded:
            self.listening = False
            self._recorded.notify_all()
        for axis in self.axes:
            if stage._axis(axis).csp:
                try:
                    stage._leave_csp(axis, stage._budget(timeout_s))
                except DeviceError as error:
                    first = first or error
        if self._gated_receiver:
            try:
                stage._release_gated_receiver(stage._budget(timeout_s))
            except DeviceError as error:
                first = first or error
            self._gated_receiver = False
        self.active = any(stage._axis(a).csp for a in self.axes)  # still in CSP: safe() tries again
        self._final = self._record(final=True)
        record = self._final
        stage.wire.event("stream end: %d SYNCs, missing %s, late %s, set-points late %d", len(record),
                         record.missing, record.late, record.setpoints_late)
        if first is not None:
            raise first
        return record

    # --- the receiving thread ---
    def on_sync(self, t_ns: int) -> None:
        """SYNC k has come (or been sent) at ``t_ns``: record it, then send the set-points for SYNC k+1."""
        k = self.open_cycle(t_ns)
        if k is not None:
            self.send_setpoints(k, t_ns)

    def open_cycle(self, t_ns: int) -> int | None:
        """Record SYNC k at ``t_ns`` (its TPDOs belong to it from now on); returns k (None: not listening). A
        host producer opens the cycle before it sends the SYNC, so that no TPDO can come before."""
        with self._lock:
            if not self.listening:
                return None
            k = len(self._sync_t)
            self._sync_t.append(t_ns)
            self._recorded.notify_all()
            for axis in self.axes:
                self._positions[axis].append(math.nan)
                self._statusword[axis].append(0)
                self._got[axis].append(False)
                self._in_effect[axis].append(self._next[axis] / self._settings[axis].scale)
        wire = self._stage.wire
        if k % self._trace_every == 0 and wire.enabled():
            wire.event("stream: SYNC %d at %.6f s", k, t_ns * 1e-9)
        return k

    def send_setpoints(self, k: int, t_ns: int) -> None:
        """The set-points for SYNC k+1, as RPDOs (they take effect at that SYNC)."""
        with self._lock:
            sending = self._sending and self._error is None
            t0 = self._sync_t[0]
        if not sending:
            return
        t_next_s = (t0 + (k + 1) * self.period_ns) * 1e-9
        try:
            targets = self._setpoints(k + 1, t_next_s)
            counts = self._check(k + 1, targets)
        except Exception as error:  # noqa: BLE001 - the caller's callable: its error ends the set-points
            self.fail(error)
            return
        try:
            self._stage._send_targets({axis: counts[axis] for axis in self.axes})
        except (can.CanError, OSError, ValueError) as error:
            self.fail(DeviceDisconnected(self._stage._device, f"sending the set-points for SYNC {k + 1}: {error}"))
            return
        late = self._clock.now_ns() - t_ns >= self.period_ns
        with self._lock:
            self._next.update(counts)
            if late:
                self._setpoints_late += 1

    def _check(self, index: int, targets: Mapping[str, float]) -> dict[str, int]:
        counts: dict[str, int] = {}
        for axis in self.axes:
            settings = self._settings[axis]
            low, high, top = self._limits[axis]
            unit = settings.unit
            if axis not in targets:
                raise ValueError(f"setpoints({index}, ...) gave no set-point for axis {axis}")
            value = float(targets[axis])
            if not low <= value <= high:
                raise DeviceLimitError(self._stage._name(axis), f"set-point {value!r} {unit} for SYNC {index} "
                                       f"outside the travel {low:g}..{high:g} {unit}; not sent (the drives hold "
                                       "the last set-point)")
            step = abs(value - self._next[axis] / settings.scale)
            if top is not None and step > top * self.period_s * (1 + 1e-9):
                raise DeviceLimitError(self._stage._name(axis), f"set-point for SYNC {index} {step:g} {unit} from "
                                       f"the last: faster than the drive's {top:g} {unit}/s; not sent (the "
                                       "drives hold the last set-point)")
            counts[axis] = int(round(value * settings.scale))
        return counts

    def on_tpdo(self, axis: str, pdo: Any) -> None:
        if axis not in self._positions:
            return
        try:
            counts, statusword = int(pdo.map[0].raw), int(pdo.map[1].raw)
        except (IndexError, ValueError, struct.error):
            with self._lock:
                self._stage.statistics.unexpected_tpdos += 1
            return
        event = ""
        with self._lock:
            if not self.listening or not self._sync_t:
                return
            c = len(self._sync_t) - 1
            got, positions, words = self._got[axis], self._positions[axis], self._statusword[axis]
            if got[c] and c >= 1 and not got[c - 1]:  # the one taken for this SYNC was the last one's, late
                positions[c - 1], words[c - 1], got[c - 1] = positions[c], words[c], True
                got[c] = False
                self._late[axis] += 1
                event = f"stream: {axis}'s TPDO for SYNC {c - 1} came after SYNC {c}"
            if got[c]:
                self._stage.statistics.unexpected_tpdos += 1
                event = f"stream: a second TPDO from {axis} after SYNC {c}, dropped"
            else:
                positions[c], words[c], got[c] = counts / self._settings[axis].scale, statusword, True
            traced = bool(event) and self._events < _TRACE_EVENTS
            self._events += bool(event)
        if traced:
            self._stage.wire.event("%s", event)
        if statusword & SW_FAULT or state_of(statusword) != "OPERATION ENABLED":
            code = self._stage._last_emergency_code(axis)
            state = state_of(statusword)
            self.fail(DeviceFault(self._stage._name(axis), f"{state} while streaming (statusword 0x{statusword:04X}"
                                  f", SYNC {c})" + (f", error code 0x{code:04X}" if code else ""), code=code))

    def fail(self, error: BaseException) -> None:
        """What stops the set-points (the drives hold the last one): raised by wait() and stop()."""
        with self._lock:
            first = self._error is None
            if first:
                self._error = error
            self._sending = False
            self._recorded.notify_all()
        if first:
            logger.warning("%s: streaming set-points stopped: %s", self._stage._device, error)

    # --- internals ---
    def _raise_error(self) -> None:
        if self._error is not None:
            self._error_raised = True
            raise self._error

    def _record(self, final: bool) -> StageRecord:
        with self._lock:
            n = len(self._sync_t)
            closed = n if final else max(0, n - 1)  # the last SYNC's TPDOs may be on their way
            return StageRecord(
                sync_index=np.arange(n, dtype=np.int64),
                sync_t_ns=np.array(self._sync_t, dtype=np.int64),
                positions={a: np.array(self._positions[a], dtype=np.float64) for a in self.axes},
                statusword={a: np.array(self._statusword[a], dtype=np.uint16) for a in self.axes},
                setpoints={a: np.array(self._in_effect[a], dtype=np.float64) for a in self.axes},
                missing={a: int(closed - sum(self._got[a][:closed])) for a in self.axes},
                late=dict(self._late),
                setpoints_late=self._setpoints_late,
                period_s=self.period_s,
            )


class _HostSync:
    """The host as SYNC producer (``sync_producer: host``), one thread per session, gated on the station's clock
    like the receiving thread: a SYNC (canopen's SyncProducer.transmit) every period on the station's clock, its
    host-side time taken as it is sent (the cycle opened first, so that no TPDO can come before it), the next
    set-points right after. At the session's end the thread parks in long sleeps on the clock until the driver
    closes (a gated thread that ended would hold a remote world's gate, one that waited would keep the world
    attentive)."""

    def __init__(self, stage: CanopenStage, session: CanopenStageStream) -> None:
        self._stage = stage
        self._clock = stage.clock
        self._session = session
        self._ending = False
        self.producing = True
        self._thread = threading.Thread(target=self._run, name=f"{stage._device} SYNC producer", daemon=True)
        self._thread.start()

    def end(self, budget: Deadline) -> None:
        """Stop producing; returns once the thread has (it sleeps a period at most)."""
        self._ending = True
        while self.producing and self._thread.is_alive():
            if not self._stage._sleep(budget):
                raise logged(logger, DeviceTimeout(self._stage._device, "the host's SYNC producer did not stop"))

    def _run(self) -> None:
        self._clock.gate()
        try:
            self._produce()
        finally:
            self.producing = False
        bus = self._stage._bus
        while not bus.closed and not getattr(self._clock, "closed", False):
            self._clock.sleep(_PARK_S)

    def _produce(self) -> None:
        session, clock = self._session, self._clock
        period_ns = session.period_ns
        due_ns = clock.now_ns() + period_ns
        while not self._ending:
            delay = due_ns - clock.now_ns()
            if delay > 0:
                clock.sleep(delay * 1e-9)
            if self._ending:
                return
            t_ns = clock.now_ns()
            k = session.open_cycle(t_ns)
            try:
                self._stage._network.sync.transmit()
            except (can.CanError, OSError, ValueError, IndexError) as error:
                session.fail(DeviceDisconnected(self._stage._device, f"sending SYNC: {error}"))
                return
            if k is not None:
                session.send_setpoints(k, t_ns)
            due_ns += period_ns
            behind = clock.now_ns() - due_ns
            if behind > period_ns:  # the host fell behind by more than a period (the bench): the next SYNC at once
                due_ns += (behind // period_ns) * period_ns
