"""An slcan (Lawicel CAN232/CANUSB ASCII) CAN adapter on a pseudo-terminal, and the emulated CAN bus behind it.

The host opens the pty's slave path like a USB-serial adapter (python-can ``interface="slcan"``, any terminal).
Commands are ASCII lines ending in CR; the adapter answers CR for OK and BELL (0x07) for an error:

=========================  ===========================================  ==========================
command                    meaning                                      answer
=========================  ===========================================  ==========================
``Sn``                     bit rate n (0: 10k, 1: 20k, 2: 50k, 3: 100k,  CR (BELL while open)
                           4: 125k, 5: 250k, 6: 500k, 7: 800k, 8: 1M)
``sxxyy``                  SJA1000 BTR0/BTR1 (accepted, bit rate kept)  CR (BELL while open)
``O`` / ``L``              open the channel / open it listen-only       CR (BELL if already open)
``C``                      close the channel                            CR
``tiiildd..``              send an 11-bit data frame (dlc l, 0..8)      ``z`` CR
``Tiiiiiiiildd..``         send a 29-bit data frame                     ``Z`` CR
``riiil`` / ``Riiiiiiiil``  send a remote (RTR) frame                    ``z`` CR / ``Z`` CR
``F``                      status flags (open only), two hex digits     ``Fxx`` CR
``V`` / ``v``              hardware+software version / detailed          ``Vhhss`` CR / ``vhhss`` CR
``N``                      serial number                                ``Nxxxx`` CR
``Zn``                     time stamps off/on (4 hex digits, ms)        CR
empty line                 (flushes a half-typed command)               CR
anything else, malformed   (bad hex, dlc > 8, id out of range, channel  BELL
                           closed when sending)
=========================  ===========================================  ==========================

Frames from the bus are written as ``tiiildd..`` (``T`` for 29-bit, ``r``/``R`` for RTR), followed by
``tttt`` when time stamps are on, and CR. Status flags (``F``): bit 0 receive FIFO full, 1 transmit FIFO
full, 2 error warning, 3 data overrun, 5 error passive, 6 arbitration lost, 7 bus error.

The bus (:class:`VirtualCanBus`) delivers each frame to every other station, and only when the cable is
connected and the sender's bit rate matches the bus: otherwise the frame gets no acknowledge, which the
adapter reports through the error flags. The pty stays usable across client sessions (the adapter holds the
slave side open itself); :meth:`SlcanAdapter.unplug` closes it, as pulling the USB plug would.
Frames from the bus are not forwarded while the channel is closed.

**Timing on the bus.** A sender that says when it sends (``transmit(..., at_ns=)``: the drives their simulated
time, the adapter the clock's) gets its frame on the bus in order: it starts when both it is sent and the bus is
free, and lasts its bits at the bus' bit rate, ``47 + 8 n`` bits for n data bytes plus the worst-case stuffing
(one bit in five of the 34 + 8 n stuffed ones: ``(34 + 8 n - 1) // 4``; 67 + 8 n and 54 + 8 n for a 29-bit
frame), while SYNCs pass (outside streaming a frame starts when it is sent: a host's exchanges take no simulated
time, and a burst of them must not leave a backlog). The frame then carries ``queued_ns`` (when it was sent) and
``t_ns`` (when its last bit is on the bus).
Frames are delivered one after the other in that order, also those a station sends while it handles one (a
drive's TPDO in answer to a SYNC follows the SYNC everywhere). The receiving drives act at once (a SYNC at its
producer's instant; a synchronous RPDO counts for a SYNC only if its ``t_ns`` is not after it). Towards the host
the adapter keeps the order and, while SYNCs pass (a producer has announced its period, or the last two SYNCs
were less than two of their intervals ago), hands a frame over once the clock has come within one SYNC period
of its ``t_ns`` and has reached the instant of the latest SYNC sent at or before that ``t_ns`` (the first step
after SYNC production starts can be shorter than a period): the host sees the SYNC of instant T and the frames
that follow it on the bus within the period at T, never before the clock reads T, and a frame the bus could not
carry by T + period (an overloaded bit rate) only with the next SYNC or after it. At 1 Mbit/s a SYNC takes 56 us, a
TPDO of 6 bytes 114 us and an RPDO of 4 bytes 93 us: five axes' cycle is 1.09 ms of a 4 ms period. Outside
streaming every frame is handed over at once, as without the timing.
"""

from __future__ import annotations

import collections
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from tiptrack.emulators.pty_endpoint import PtyEndpoint
from tiptrack.emulators.sim_clock import SimulatedClock

OK = b"\r"
BELL = b"\a"

BITRATES = {0: 10_000, 1: 20_000, 2: 50_000, 3: 100_000, 4: 125_000, 5: 250_000, 6: 500_000, 7: 800_000,
            8: 1_000_000}

FLAG_RX_FIFO_FULL = 0x01
FLAG_TX_FIFO_FULL = 0x02
FLAG_ERROR_WARNING = 0x04
FLAG_DATA_OVERRUN = 0x08
FLAG_ERROR_PASSIVE = 0x20
FLAG_ARBITRATION_LOST = 0x40
FLAG_BUS_ERROR = 0x80


@dataclass(frozen=True)
class CanFrame:
    can_id: int
    data: bytes = b""
    extended: bool = False
    remote: bool = False
    dlc: int = -1  # for remote frames; data frames take len(data)
    queued_ns: int | None = field(default=None, compare=False)  # when its sender sent it (timed senders)
    t_ns: int | None = field(default=None, compare=False)  # when its last bit was on the bus (timed senders)

    def __post_init__(self) -> None:
        limit = 0x1FFFFFFF if self.extended else 0x7FF
        if not 0 <= self.can_id <= limit:
            raise ValueError(f"CAN id 0x{self.can_id:X} out of range for a {'29' if self.extended else '11'}-bit id")
        if len(self.data) > 8:
            raise ValueError(f"a classic CAN frame carries at most 8 bytes, got {len(self.data)}")

    @property
    def length(self) -> int:
        return self.dlc if self.remote else len(self.data)

    @property
    def bits(self) -> int:
        """Its length on the bus with the worst-case bit stuffing (the module text)."""
        data_bits = 0 if self.remote else 8 * len(self.data)
        fixed, stuffed = (67, 54) if self.extended else (47, 34)
        return fixed + data_bits + (stuffed + data_bits - 1) // 4


Receiver = Callable[[CanFrame], None]
SYNC_COB_ID = 0x80  # CiA 301's default COB-ID of SYNC, which the bus watches for its timing


class VirtualCanBus:
    """A CAN segment: every attached station receives every frame another station sends, in the order sent (the
    module text, "Timing on the bus")."""

    def __init__(self, bitrate: int = 500_000, sync_cob_id: int = SYNC_COB_ID) -> None:
        self.bitrate = bitrate
        self.sync_cob_id = sync_cob_id
        self.cable_connected = True
        self._lock = threading.RLock()
        self._stations: list[Receiver] = []
        self.frames_delivered = 0
        self.busy_until_ns = 0  # the end of the last timed frame
        self._deliveries: collections.deque[tuple[CanFrame, list[Receiver]]] = collections.deque()
        self._delivering = False
        self._syncs: collections.deque[int] = collections.deque(maxlen=16)  # the last SYNCs' instants
        self._producers: dict[object, int] = {}  # who announced a SYNC period (ns)

    def attach(self, receiver: Receiver) -> None:
        with self._lock:
            self._stations.append(receiver)

    def detach(self, receiver: Receiver) -> None:
        with self._lock:
            self._stations = [s for s in self._stations if s != receiver]

    def frame_ns(self, frame: CanFrame) -> int:
        """How long ``frame`` occupies the bus."""
        return int(round(frame.bits * 1e9 / self.bitrate))

    def announce_sync(self, producer: object, period_ns: int | None) -> None:
        """A SYNC producer on the bus (a drive) says its period (None: it stopped)."""
        with self._lock:
            if period_ns:
                self._producers[producer] = int(period_ns)
            else:
                self._producers.pop(producer, None)

    def release_horizon_ns(self, now_ns: int) -> int | None:
        """How far beyond ``now_ns`` a frame's end may lie for the host to have it now: one SYNC period while
        SYNCs pass, None (at once) otherwise (the module text)."""
        with self._lock:
            if self._producers:
                return min(self._producers.values())
            if len(self._syncs) < 2:
                return None
            interval = self._syncs[-1] - self._syncs[-2]
            if interval <= 0 or now_ns - self._syncs[-1] > 2 * interval:
                return None
            return interval

    def latest_sync_ns(self, at_or_before_ns: int) -> int | None:
        """The instant of the latest SYNC sent at or before ``at_or_before_ns`` (of the last few the bus keeps;
        None if none of them)."""
        with self._lock:
            for instant in reversed(self._syncs):
                if instant <= at_or_before_ns:
                    return instant
            return None

    def transmit(self, frame: CanFrame, sender: Receiver | None, bitrate: int | None = None,
                 at_ns: int | None = None) -> bool:
        """Send ``frame`` from ``sender`` (at simulated time ``at_ns``, when the sender knows it); True if it was
        acknowledged (some other station received it)."""
        if not self.cable_connected or (bitrate is not None and bitrate != self.bitrate):
            return False
        with self._lock:
            others = [s for s in self._stations if s != sender]  # == : bound methods are new objects
            if at_ns is not None:
                # Frames queue behind each other only while SYNCs pass: outside streaming a host's exchanges take
                # no simulated time (the world holds while a request is in flight), so a burst of them at one
                # instant must not pile up a backlog that a stream started next would inherit.
                queued = self.release_horizon_ns(int(at_ns)) is not None
                start = max(int(at_ns), self.busy_until_ns) if queued else int(at_ns)
                self.busy_until_ns = start + self.frame_ns(frame)
                frame = replace(frame, queued_ns=int(at_ns), t_ns=self.busy_until_ns)
                if frame.can_id == self.sync_cob_id and not frame.extended and not frame.remote:
                    self._syncs.append(int(at_ns))
            self._deliveries.append((frame, others))
            if self._delivering:  # sent while a frame is being delivered: it follows that one
                return bool(others)
            self._delivering = True
        try:
            while True:
                with self._lock:
                    if not self._deliveries:
                        self._delivering = False
                        break
                    queued, receivers = self._deliveries.popleft()
                for station in receivers:
                    station(queued)
                self.frames_delivered += 1
        except BaseException:
            with self._lock:
                self._deliveries.clear()
                self._delivering = False
            raise
        return bool(others)


def parse_frame_command(line: bytes) -> CanFrame:
    """Parse a ``t``/``T``/``r``/``R`` command (without CR). Raises ValueError when malformed."""
    text = line.decode("ascii")
    kind = text[:1]
    if kind not in ("t", "T", "r", "R"):
        raise ValueError(f"not a frame command: {text!r}")
    extended = kind in ("T", "R")
    id_digits = 8 if extended else 3
    if len(text) < 1 + id_digits + 1:
        raise ValueError(f"frame command too short: {text!r}")
    can_id = _hex(text[1:1 + id_digits])
    dlc_char = text[1 + id_digits]
    if not dlc_char.isdigit() or int(dlc_char) > 8:
        raise ValueError(f"bad data length {dlc_char!r}")
    dlc = int(dlc_char)
    payload = text[2 + id_digits:]
    if kind in ("r", "R"):
        if payload:
            raise ValueError("a remote frame carries no data")
        return CanFrame(can_id, b"", extended=extended, remote=True, dlc=dlc)
    if len(payload) != 2 * dlc:
        raise ValueError(f"data length {dlc} but {len(payload)} hex digits")
    return CanFrame(can_id, bytes.fromhex(payload) if payload else b"", extended=extended)


def format_frame(frame: CanFrame, timestamp_ms: int | None = None) -> bytes:
    """The adapter's line for a received frame, CR included."""
    if frame.remote:
        head = f"R{frame.can_id:08X}{frame.dlc:d}" if frame.extended else f"r{frame.can_id:03X}{frame.dlc:d}"
        body = ""
    else:
        size = len(frame.data)
        head = f"T{frame.can_id:08X}{size:d}" if frame.extended else f"t{frame.can_id:03X}{size:d}"
        body = frame.data.hex().upper()
    stamp = f"{timestamp_ms % 60000:04X}" if timestamp_ms is not None else ""
    return (head + body + stamp).encode("ascii") + OK


def _hex(digits: str) -> int:
    if not digits or any(c not in "0123456789abcdefABCDEF" for c in digits):
        raise ValueError(f"not hexadecimal: {digits!r}")
    return int(digits, 16)


@dataclass
class AdapterStats:
    commands: int = 0
    errors: int = 0
    frames_to_bus: int = 0
    frames_to_host: int = 0
    frames_dropped: int = 0  # to the host: while closed, or lost by fault injection
    unacknowledged: int = 0


@dataclass
class SlcanAdapterState:
    """The command interpreter, without the pty (so that the framing can be tested byte for byte)."""

    bus: VirtualCanBus
    bitrate: int = 500_000
    hardware_version: int = 0x10
    software_version: int = 0x13
    serial_number: str = "T1P5"
    is_open: bool = False
    listen_only: bool = False
    timestamps: bool = False
    flags: int = 0
    stats: AdapterStats = field(default_factory=AdapterStats)
    clock: SimulatedClock | None = None  # when the frames it sends go on the bus (None: untimed)

    def now_ns(self) -> int | None:
        return self.clock.now_ns() if self.clock is not None else None

    def handle(self, line: bytes, station: Receiver | None) -> bytes:
        """Answer one command line (without its CR)."""
        self.stats.commands += 1
        try:
            reply = self._handle(line, station)
        except (ValueError, UnicodeDecodeError):
            reply = BELL
        if reply == BELL:
            self.stats.errors += 1
        return reply

    def _handle(self, line: bytes, station: Receiver | None) -> bytes:
        if not line:
            return OK
        command = chr(line[0])
        rest = line[1:].decode("ascii")
        if command == "S":
            if self.is_open or len(rest) != 1 or not rest.isdigit() or int(rest) not in BITRATES:
                return BELL
            self.bitrate = BITRATES[int(rest)]
            return OK
        if command == "s":
            if self.is_open or len(rest) != 4:
                return BELL
            _hex(rest)
            return OK
        if command in ("O", "L"):
            if self.is_open or rest:
                return BELL
            self.is_open, self.listen_only, self.flags = True, command == "L", 0
            return OK
        if command == "C":
            if rest:
                return BELL
            self.is_open = False
            return OK
        if command in ("t", "T", "r", "R"):
            if not self.is_open or self.listen_only:
                return BELL
            frame = parse_frame_command(line)
            self.stats.frames_to_bus += 1
            if not self.bus.transmit(frame, station, self.bitrate, at_ns=self.now_ns()):
                self.stats.unacknowledged += 1
                self.flags |= FLAG_ERROR_PASSIVE | FLAG_BUS_ERROR | FLAG_ERROR_WARNING
            return (b"Z" if frame.extended else b"z") + OK
        if command == "F":
            if not self.is_open or rest:
                return BELL
            flags, self.flags = self.flags, 0  # reading clears the latched flags
            return f"F{flags:02X}".encode("ascii") + OK
        if command in ("V", "v"):
            if rest:
                return BELL
            return f"{command}{self.hardware_version:02X}{self.software_version:02X}".encode("ascii") + OK
        if command == "N":
            if rest:
                return BELL
            return f"N{self.serial_number}".encode("ascii") + OK
        if command == "Z":
            if self.is_open or rest not in ("0", "1"):
                return BELL
            self.timestamps = rest == "1"
            return OK
        return BELL


class SlcanAdapter:
    """The adapter served on a pseudo-terminal (:class:`~tiptrack.emulators.pty_endpoint.PtyEndpoint`, so the
    serial line takes the backdoor's byte faults like every other device's). ``lock`` (the world's) is held
    while a command's frame is on the bus, so that the drives see the world between physics steps.

    Two kinds of fault: on the serial line between adapter and host, the endpoint's ``faults``
    (DropBytes, GarbleBytes, DelayBytes, Disconnect); on the CAN side, whole frames lost or corrupted on their way
    to the host (``drop_to_host``, ``garble_to_host``). Frames the bus delivers while a command is being handled
    (the drives' answers) follow the command's own answer; frames from other threads (heartbeats, EMCY, SYNC
    and TPDOs from the world thread) wait in an outbox that the endpoint thread empties when woken, in order and,
    while SYNCs pass, each once the clock has come within a SYNC period of its end on the bus (the module
    text; ``after_step`` wakes the endpoint when the world's clock has moved on and frames wait)."""

    def __init__(self, bus: VirtualCanBus, clock: SimulatedClock, lock: threading.RLock | None = None,
                 bitrate: int | None = None) -> None:
        self.bus = bus
        self.clock = clock
        self.state = SlcanAdapterState(bus=bus, bitrate=bitrate or bus.bitrate, clock=clock)
        self._lock = lock or threading.RLock()
        self.endpoint: PtyEndpoint | None = None
        self._pending = bytearray()
        self._outbox: collections.deque[tuple[int | None, bytes]] = collections.deque()  # (end on the bus, line)
        self._host_drop = 0  # fault injection: frames to the host to lose
        self._host_garble = 0  # fault injection: frames to the host to corrupt
        bus.attach(self._from_bus)

    @property
    def stats(self) -> AdapterStats:
        return self.state.stats

    @property
    def port(self) -> str | None:
        return self.endpoint.path if self.endpoint is not None else None

    # --- lifecycle ---
    def start(self) -> str:
        """Open the pty and serve it; returns the port path for the host."""
        if self.endpoint is None:
            self.endpoint = PtyEndpoint("stage", self.clock, self)
            self.endpoint.start()
        return self.endpoint.path

    def stop(self) -> None:
        if self.endpoint is not None:
            self.endpoint.stop()
        self.bus.detach(self._from_bus)

    def unplug(self) -> None:
        """Pull the plug: the host's port goes dead (reads and writes fail with EIO)."""
        self.state.is_open = False
        if self.endpoint is not None:
            self.endpoint.disconnect()

    def drop_to_host(self, frames: int) -> None:
        """Lose the next ``frames`` frames on their way to the host."""
        self._host_drop += frames

    def garble_to_host(self, frames: int) -> None:
        """Corrupt the next ``frames`` frame lines to the host (a non-hex digit in the data field)."""
        self._host_garble += frames

    # --- the endpoint's protocol handler ---
    def on_bytes(self, data: bytes, endpoint: PtyEndpoint) -> None:
        self._pending.extend(data)
        while True:
            cut = self._pending.find(b"\r")
            if cut < 0:
                break
            line = bytes(self._pending[:cut]).lstrip(b"\n")
            del self._pending[:cut + 1]
            with self._lock:
                reply = self.state.handle(line, self._from_bus)
            endpoint.send(reply)  # the command's own answer first, then what the bus answered
            self.on_tick(endpoint)
        if len(self._pending) > 256:  # a run-away line without CR: reject it
            self._pending.clear()
            endpoint.send(BELL)

    def on_tick(self, endpoint: PtyEndpoint) -> None:
        while self._outbox and self._due(self._outbox[0][0]):
            endpoint.send(self._outbox.popleft()[1])

    def _due(self, end_ns: int | None) -> bool:
        """A frame that ends on the bus at ``end_ns`` may go to the host now (the module text): its end within
        one SYNC period of the clock, and the clock at or past the latest SYNC's instant before that end. The
        second matters when a step is shorter than a SYNC period (the first one after SYNC production starts,
        3.750 s to a SYNC at 3.752 s): the drive sends that SYNC and its TPDOs during the step, while the clock
        still reads the step's start, and their ends already lie within one period of it."""
        if end_ns is None:
            return True
        now = self.clock.now_ns()
        horizon = self.bus.release_horizon_ns(now)
        if horizon is None:
            return True
        if end_ns > now + horizon:
            return False
        sync_ns = self.bus.latest_sync_ns(end_ns)
        return sync_ns is None or sync_ns <= now

    @property
    def holding(self) -> bool:
        """Frames from the bus wait for the clock before they go to the host."""
        return bool(self._outbox)

    def after_step(self, now_ns: int) -> None:
        """A world listener: the clock has moved on; frames that waited for it go now."""
        endpoint = self.endpoint
        if self._outbox and endpoint is not None:
            endpoint.wake()

    def _from_bus(self, frame: CanFrame) -> None:
        if not self.state.is_open:
            self.stats.frames_dropped += 1
            return
        if self._host_drop > 0:
            self._host_drop -= 1
            self.stats.frames_dropped += 1
            return
        stamp = frame.t_ns if frame.t_ns is not None else self.clock.now_ns()
        line = format_frame(frame, stamp // 1_000_000 if self.state.timestamps else None)
        if self._host_garble > 0 and len(line) > 6:
            self._host_garble -= 1
            line = line[:5] + b"G" + line[6:]
        self.stats.frames_to_host += 1
        self._outbox.append((frame.t_ns, line))
        endpoint = self.endpoint
        if endpoint is not None and threading.current_thread() is not endpoint._thread:  # noqa: SLF001
            endpoint.wake()
