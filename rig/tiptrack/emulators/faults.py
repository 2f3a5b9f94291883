"""Faults the backdoor can inject into an emulated device.

Byte-level faults act on an endpoint's byte stream (``TO_HOST``: what the device sends; ``TO_DEVICE``: what the
host sends) and are applied by :class:`ByteFaults`, which every pseudo-terminal endpoint runs its traffic
through:

* ``DropBytes(count, skip)``: after passing ``skip`` bytes, lose the next ``count``;
* ``GarbleBytes(count, skip)``: after passing ``skip`` bytes, corrupt the next ``count`` (xor 0x5A);
* ``DelayBytes(seconds, frames)``: hold the next ``frames`` writes for ``seconds`` of run time;
* ``Disconnect()``: the device goes away (the endpoint closes its pseudo-terminal).

Protocol faults are answered by the device emulators themselves: ``ErrorReply(code, command)`` makes the next
matching command fail with the device's own code (a MIP NACK, an ESP300 error-queue entry, a Modbus exception).
Chamber faults act on the physics: ``ChamberStuck`` (the air temperature no longer follows the controller) and
``ChamberOvershoot`` (the loop turns badly underdamped).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from enum import Enum


class Direction(str, Enum):
    TO_HOST = "to_host"
    TO_DEVICE = "to_device"


@dataclass(frozen=True)
class DropBytes:
    count: int = 1
    skip: int = 0
    direction: Direction = Direction.TO_HOST


@dataclass(frozen=True)
class GarbleBytes:
    count: int = 1
    skip: int = 0
    direction: Direction = Direction.TO_HOST


@dataclass(frozen=True)
class DelayBytes:
    seconds: float
    frames: int = 1


@dataclass(frozen=True)
class Disconnect:
    pass


@dataclass(frozen=True)
class ErrorReply:
    """The next command (the next one matching ``command``, if given) fails with ``code``."""

    code: int
    command: int | str | None = None
    count: int = 1


@dataclass(frozen=True)
class ChamberStuck:
    stuck: bool = True


@dataclass(frozen=True)
class ChamberOvershoot:
    damping_ratio: float | None = 0.12  # None restores the healthy loop


ByteFault = DropBytes | GarbleBytes | DelayBytes | Disconnect
Fault = ByteFault | ErrorReply | ChamberStuck | ChamberOvershoot

GARBLE_MASK = 0x5A


@dataclass
class _Window:
    """Pass ``skip`` bytes, then act on ``count`` bytes."""

    skip: int
    count: int


@dataclass
class ByteFaultCounters:
    dropped: int = 0
    garbled: int = 0
    delayed_frames: int = 0


@dataclass
class ByteFaults:
    """The pending byte faults of one endpoint (thread-safe: the backdoor injects, the endpoint applies)."""

    counters: ByteFaultCounters = field(default_factory=ByteFaultCounters)
    _drops: dict[Direction, list[_Window]] = field(default_factory=lambda: {d: [] for d in Direction})
    _garbles: dict[Direction, list[_Window]] = field(default_factory=lambda: {d: [] for d in Direction})
    _delays: list[tuple[float, int]] = field(default_factory=list)  # (seconds, frames left)
    _held: list[tuple[int, bytes]] = field(default_factory=list)  # (release time ns, bytes)
    _disconnect: bool = False
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def inject(self, fault: ByteFault) -> None:
        with self._lock:
            if isinstance(fault, DropBytes):
                self._drops[fault.direction].append(_Window(fault.skip, fault.count))
            elif isinstance(fault, GarbleBytes):
                self._garbles[fault.direction].append(_Window(fault.skip, fault.count))
            elif isinstance(fault, DelayBytes):
                self._delays.append((fault.seconds, fault.frames))
            elif isinstance(fault, Disconnect):
                self._disconnect = True
            else:
                raise TypeError(f"not a byte fault: {fault!r}")

    @property
    def disconnect_requested(self) -> bool:
        return self._disconnect

    def clear(self) -> None:
        with self._lock:
            for d in Direction:
                self._drops[d].clear()
                self._garbles[d].clear()
            self._delays.clear()

    def _apply(self, data: bytes, direction: Direction) -> bytes:
        drops = self._drops[direction]
        garbles = self._garbles[direction]
        if not drops and not garbles:
            return data
        out = bytearray()
        for byte in data:
            if garbles:
                window = garbles[0]
                if window.skip > 0:
                    window.skip -= 1
                else:
                    byte ^= GARBLE_MASK
                    self.counters.garbled += 1
                    window.count -= 1
                    if window.count <= 0:
                        garbles.pop(0)
            if drops:
                window = drops[0]
                if window.skip > 0:
                    window.skip -= 1
                else:
                    self.counters.dropped += 1
                    window.count -= 1
                    if window.count <= 0:
                        drops.pop(0)
                    continue
            out.append(byte)
        return bytes(out)

    def incoming(self, data: bytes) -> bytes:
        """Host -> device bytes as the device receives them."""
        with self._lock:
            return self._apply(data, Direction.TO_DEVICE)

    def outgoing(self, data: bytes, now_ns: int) -> bytes:
        """Device -> host bytes: what goes on the line now (the rest is held until ``release``)."""
        with self._lock:
            data = self._apply(data, Direction.TO_HOST)
            if self._delays:
                seconds, frames = self._delays[0]
                release = now_ns + int(round(seconds * 1e9))
                if self._held:  # keep the order: nothing overtakes bytes already held
                    release = max(release, self._held[-1][0])
                self._held.append((release, data))
                self.counters.delayed_frames += 1
                if frames <= 1:
                    self._delays.pop(0)
                else:
                    self._delays[0] = (seconds, frames - 1)
                return b""
            if self._held:
                self._held.append((self._held[-1][0], data))
                return b""
            return data

    def release(self, now_ns: int) -> bytes:
        """Held bytes whose time has come."""
        with self._lock:
            out = bytearray()
            while self._held and self._held[0][0] <= now_ns:
                out += self._held.pop(0)[1]
            return bytes(out)

    @property
    def holding(self) -> bool:
        return bool(self._held)
