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
"""

from __future__ import annotations

import collections
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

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

    def __post_init__(self) -> None:
        limit = 0x1FFFFFFF if self.extended else 0x7FF
        if not 0 <= self.can_id <= limit:
            raise ValueError(f"CAN id 0x{self.can_id:X} out of range for a {'29' if self.extended else '11'}-bit id")
        if len(self.data) > 8:
            raise ValueError(f"a classic CAN frame carries at most 8 bytes, got {len(self.data)}")

    @property
    def length(self) -> int:
        return self.dlc if self.remote else len(self.data)


Receiver = Callable[[CanFrame], None]


class VirtualCanBus:
    """A CAN segment: every attached station receives every frame another station sends."""

    def __init__(self, bitrate: int = 500_000) -> None:
        self.bitrate = bitrate
        self.cable_connected = True
        self._lock = threading.RLock()
        self._stations: list[Receiver] = []
        self.frames_delivered = 0

    def attach(self, receiver: Receiver) -> None:
        with self._lock:
            self._stations.append(receiver)

    def detach(self, receiver: Receiver) -> None:
        with self._lock:
            self._stations = [s for s in self._stations if s != receiver]

    def transmit(self, frame: CanFrame, sender: Receiver | None, bitrate: int | None = None) -> bool:
        """Send ``frame`` from ``sender``; True if it was acknowledged (some other station received it)."""
        if not self.cable_connected or (bitrate is not None and bitrate != self.bitrate):
            return False
        with self._lock:
            others = [s for s in self._stations if s != sender]  # == : bound methods are new objects
        for station in others:
            station(frame)
        self.frames_delivered += 1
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
            if not self.bus.transmit(frame, station, self.bitrate):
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
    (the drives' answers) follow the command's own answer; frames from other threads (heartbeats, EMCY from
    the world thread) wait in an outbox that the endpoint thread empties when woken."""

    def __init__(self, bus: VirtualCanBus, clock: SimulatedClock, lock: threading.RLock | None = None,
                 bitrate: int | None = None) -> None:
        self.bus = bus
        self.clock = clock
        self.state = SlcanAdapterState(bus=bus, bitrate=bitrate or bus.bitrate)
        self._lock = lock or threading.RLock()
        self.endpoint: PtyEndpoint | None = None
        self._pending = bytearray()
        self._outbox: collections.deque[bytes] = collections.deque()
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
        while self._outbox:
            endpoint.send(self._outbox.popleft())

    def _from_bus(self, frame: CanFrame) -> None:
        if not self.state.is_open:
            self.stats.frames_dropped += 1
            return
        if self._host_drop > 0:
            self._host_drop -= 1
            self.stats.frames_dropped += 1
            return
        line = format_frame(frame, self.clock.now_ns() // 1_000_000 if self.state.timestamps else None)
        if self._host_garble > 0 and len(line) > 6:
            self._host_garble -= 1
            line = line[:5] + b"G" + line[6:]
        self.stats.frames_to_host += 1
        self._outbox.append(line)
        endpoint = self.endpoint
        if endpoint is not None and threading.current_thread() is not endpoint._thread:  # noqa: SLF001
            endpoint.wake()
