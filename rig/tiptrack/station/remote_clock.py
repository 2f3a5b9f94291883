"""The station's clock when the station is an emulated world in another process (a station file written by
``tiptrack emulate --write-station``: ``clock: {source: emulator, socket: PATH}``).

A bench runs on the wall clock. An emulated world runs on its own simulated time, as fast as the host lets it;
a host in the same process holds it while it computes (the host gate: docs/architecture.md). This clock gives a
host in another process the same: each of its gated threads (the one running the procedures, and a driver's
receiving thread that answers the devices, e.g. the CAN notifier that sends a set-point on every SYNC) holds the
world over its own backdoor connection while it runs; simulated time passes only while every gated thread waits
for a device (``waiting``) or sleeps (``sleep``). So the procedures and drivers are the bench's, and a run takes
the same simulated time as in process, whatever the two processes' share of the CPU.

Between two waits the world stands still, so a gated thread's ``now_ns`` is the time its last clock reply
carried (no round trip per call); a wait or a sleep fetches it anew. Other threads ask on a connection of their
own, so that they never queue behind a gated thread's sleep.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from tiptrack.station.backdoor_client import BackdoorClient, BackdoorError


@dataclass
class _Gate:
    """One gated thread's connection (its server-side twin holds the world while this thread runs)."""

    client: BackdoorClient
    now_ns: int
    depth: int = 0


class RemoteClock:
    def __init__(self, socket_path: str | Path) -> None:
        self._path = str(socket_path)
        self._others = BackdoorClient(socket_path)  # the time queries of threads that are not gated
        info = self._others.request({"op": "clock", "call": "info"})
        self.speed: float | None = info.get("speed")
        self._now_ns = int(info["t_ns"])
        self._closed = bool(info.get("closed"))
        self._gates: dict[int, _Gate] = {}
        self._lock = threading.Lock()

    # --- the Clock protocol (tiptrack.clock) ---
    def now_ns(self) -> int:
        gate = self._gates.get(threading.get_ident())
        if gate is None:
            return self._query()
        if gate.depth:
            self._call(gate, "now")
        return gate.now_ns

    def now_s(self) -> float:
        return self.now_ns() * 1e-9

    def sleep(self, seconds: float) -> None:
        if seconds <= 0:
            return
        gate = self._gates.get(threading.get_ident())
        target = self.now_ns() + int(round(seconds * 1e9))
        if gate is None:  # an ungated thread waits for the world without holding it
            while not self._closed and self._query() < target:
                time.sleep(0.001)
            return
        self._call(gate, "sleep_until", t_ns=target)

    def wall_timeout(self, seconds: float) -> float:
        return max(0.05, seconds / self.speed) if self.speed is not None else max(0.05, seconds)

    @contextmanager
    def waiting(self, ready: Callable[[], bool] | None = None) -> Iterator[None]:
        """The calling thread waits for a device; for a gated thread the world may step meanwhile. A wait whose
        data is already there (``ready()``) does not open the gate."""
        gate = self._gates.get(threading.get_ident())
        opens = gate is not None and not (ready is not None and ready())
        if opens:
            assert gate is not None
            if gate.depth == 0:
                self._call(gate, "enter_wait")
            gate.depth += 1
        try:
            yield
        finally:
            if opens:
                assert gate is not None
                gate.depth -= 1
                if gate.depth == 0:
                    self._call(gate, "leave_wait")

    @property
    def closed(self) -> bool:
        return self._closed

    # --- the gate ---
    def gate(self) -> None:
        """The calling thread holds the world while it runs (outside ``waiting`` and ``sleep``)."""
        me = threading.get_ident()
        if me in self._gates:
            return
        gate = _Gate(BackdoorClient(self._path), self._now_ns)
        with self._lock:
            self._gates[me] = gate
        self._call(gate, "gate")

    def close(self) -> None:
        with self._lock:
            gates, self._gates = list(self._gates.values()), {}
        for gate in gates:
            gate.client.close()
        self._others.close()
        self._closed = True

    def _query(self) -> int:
        if not self._closed:
            try:
                reply = self._others.request({"op": "clock", "call": "now"})
                self._closed = bool(reply.get("closed"))
                self._now_ns = max(self._now_ns, int(reply["t_ns"]))
            except BackdoorError:
                self._closed = True
        return self._now_ns

    def _call(self, gate: _Gate, name: str, **arguments: int) -> None:
        if self._closed:
            time.sleep(0.01)  # a stopped world: time stands still; let a deadline's wall floor pass
            return
        try:
            reply = gate.client.request({"op": "clock", "call": name, **arguments})
        except BackdoorError:
            self._closed = True
            return
        gate.now_ns = max(gate.now_ns, int(reply["t_ns"]))
        self._now_ns = max(self._now_ns, gate.now_ns)
        self._closed = bool(reply.get("closed"))
