"""The station's clock when the station is an emulated world in another process (a station file written by
``tiptrack emulate --write-station``: ``clock: {source: emulator, socket: PATH}``).

A bench runs on the wall clock. An emulated world runs on its own simulated time, as fast as the host lets it;
a host in the same process holds it while it computes (the host gate: docs/architecture.md). This clock gives a
host in another process the same: it registers as the world's gated host over the backdoor socket, the world
holds while the host runs, and simulated time passes only while the host waits for a device (``waiting``) or
sleeps (``sleep``). So the procedures and drivers are the bench's, and a run takes the same simulated time as
in process, whatever the two processes' share of the CPU.

Between two waits the world stands still, so the gated thread's ``now_ns`` is the time the last clock reply
carried (no round trip per call); a wait or a sleep fetches it anew. Other threads (a CAN notifier, the camera
layer) ask on a second connection, so that they never queue behind the gated thread's sleep.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from tiptrack.station.backdoor_client import BackdoorClient, BackdoorError


class RemoteClock:
    def __init__(self, socket_path: str | Path) -> None:
        self._client = BackdoorClient(socket_path)  # the gated thread's: gate, waits, sleeps
        self._others = BackdoorClient(socket_path)  # every other thread's time queries
        info = self._client.request({"op": "clock", "call": "info"})
        self.speed: float | None = info.get("speed")
        self._now_ns = int(info["t_ns"])
        self._closed = bool(info.get("closed"))
        self._owner: int | None = None  # the gated thread's ident
        self._depth = 0

    # --- the Clock protocol (tiptrack.clock) ---
    def now_ns(self) -> int:
        if threading.get_ident() != self._owner:
            return self._query()
        if self._depth:
            self._call("now")
        return self._now_ns

    def now_s(self) -> float:
        return self.now_ns() * 1e-9

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self._call("sleep_until", t_ns=self.now_ns() + int(round(seconds * 1e9)))

    def wall_timeout(self, seconds: float) -> float:
        return max(0.05, seconds / self.speed) if self.speed is not None else max(0.05, seconds)

    @contextmanager
    def waiting(self, ready: Callable[[], bool] | None = None) -> Iterator[None]:
        """The calling thread waits for a device; for the gated thread the world may step meanwhile. A wait
        whose data is already there (``ready()``) does not open the gate."""
        gated = threading.get_ident() == self._owner and not (ready is not None and ready())
        if gated:
            if self._depth == 0:
                self._call("enter_wait")
            self._depth += 1
        try:
            yield
        finally:
            if gated:
                self._depth -= 1
                if self._depth == 0:
                    self._call("leave_wait")

    @property
    def closed(self) -> bool:
        return self._closed

    # --- the gate ---
    def gate(self) -> None:
        """The calling thread (the one that runs the procedures) holds the world while it runs."""
        self._call("gate")
        self._owner = threading.get_ident()

    def close(self) -> None:
        self._client.close()
        self._others.close()
        self._closed = True

    def _query(self) -> int:
        if not self._closed:
            try:
                reply = self._others.request({"op": "clock", "call": "now"})
                self._closed = bool(reply.get("closed"))
                return int(reply["t_ns"])
            except BackdoorError:
                self._closed = True
        return self._now_ns

    def _call(self, name: str, **arguments: int) -> None:
        if self._closed:
            time.sleep(0.01)  # a stopped world: time stands still; let a deadline's wall floor pass
            return
        try:
            reply = self._client.request({"op": "clock", "call": name, **arguments})
        except BackdoorError:
            self._closed = True
            return
        self._now_ns = max(self._now_ns, int(reply["t_ns"]))
        self._closed = bool(reply.get("closed"))
