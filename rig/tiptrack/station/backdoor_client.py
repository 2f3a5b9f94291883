"""A client of an emulated world's backdoor socket (JSON lines on a Unix socket, served by ``tiptrack emulate``
and by ``tiptrack run --backdoor``): one request per line, one reply per line.

Used by the emulated operator in another process (``--operator emulated:SOCKET``), by the remote clock of a
station file written by ``tiptrack emulate --write-station``, and by tests. It speaks the protocol only: it
imports nothing of the emulated world.
"""

from __future__ import annotations

import json
import socket
import threading
from pathlib import Path
from typing import Any

from tiptrack.errors import InputError, TipTrackError


class BackdoorError(TipTrackError):
    """The backdoor refused a request, or its connection broke."""


class BackdoorClient:
    """``request(dict) -> dict`` over one connection (thread-safe: one request at a time). A refused request
    (``{"ok": false}``) raises BackdoorError with the server's reason."""

    def __init__(self, path: str | Path, timeout_s: float | None = None) -> None:
        self.path = str(path)
        self._lock = threading.Lock()
        self._socket = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        if timeout_s is not None:
            self._socket.settimeout(timeout_s)
        try:
            self._socket.connect(self.path)
        except OSError as error:
            self._socket.close()
            raise InputError(f"cannot reach the emulator's backdoor socket ({error.strerror or error}); is "
                             "`tiptrack emulate` running?", where="backdoor", value=self.path) from None
        self._stream = self._socket.makefile("rwb")
        self.closed = False

    def request(self, request: dict[str, Any]) -> dict[str, Any]:
        with self._lock:
            if self.closed:
                raise BackdoorError(f"backdoor {self.path}: the connection is closed")
            try:
                self._stream.write((json.dumps(request) + "\n").encode())
                self._stream.flush()
                line = self._stream.readline()
            except OSError as error:
                self.closed = True
                raise BackdoorError(f"backdoor {self.path}: {error}") from None
            if not line:
                self.closed = True
                raise BackdoorError(f"backdoor {self.path}: the emulator closed the connection")
        reply = json.loads(line)
        if not reply.get("ok"):
            raise BackdoorError(f"backdoor {self.path}: {reply.get('error', 'refused')} (request {request.get('op')})")
        return reply

    def close(self) -> None:
        with self._lock:
            if not self.closed:
                self.closed = True
                try:
                    self._stream.close()
                finally:
                    self._socket.close()

    def __enter__(self) -> BackdoorClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
