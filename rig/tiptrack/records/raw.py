"""Raw device data, written crash-safe as it arrives: append-only framed files under ``raw/``.

One file per stream (``raw/<phase>/<stream>.ttraw``; a stream name may contain ``/``). Each ``append`` writes one
self-describing frame with a single ``write`` on an ``O_APPEND`` descriptor (no user-space buffer, so a kill -9
loses nothing that was appended), and the file is fsynced at least once a second of wall time while data
arrives (and on close), so that a power cut loses at most the last second. The reader stops at the first
incomplete or corrupt frame (a torn tail) and says how many bytes it ignored.

Frame layout (little-endian)::

    b"TTRF" | u32 header_length | u64 payload_length | u32 crc32(header + payload) | header | payload

``header`` is UTF-8 JSON: ``{"kind": "data", "stream": name, "columns": [[name, dtype, shape], ...]}`` (``shape`` per frame, first
axis = samples) or ``{"kind": "event", ...fields}`` with an empty payload; ``payload`` is the columns' C-order
bytes one after the other.
"""

from __future__ import annotations

import json
import os
import struct
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tiptrack.errors import InputError

MAGIC = b"TTRF"
_PREFIX = struct.Struct("<4sIQI")
SUFFIX = ".ttraw"
FSYNC_INTERVAL_S = 1.0


def _safe_stream_path(root: Path, stream: str) -> Path:
    """A stream name -> its file: each '/'-separated part keeps letters, digits, '-', '_' and '.', any other
    character becomes '_' (the frame headers keep the name as given)."""
    parts = ["".join(c if c.isalnum() or c in "-_." else "_" for c in p) for p in stream.split("/") if p.strip()]
    if not parts or any(p in (".", "..") for p in parts):
        raise InputError("not a usable stream name", where="raw stream", value=stream)
    return root.joinpath(*parts[:-1], parts[-1] + SUFFIX)


class _AppendFile:
    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        self.dirty = False
        self.last_sync = time.monotonic()

    def write(self, frame: bytes) -> None:
        view = memoryview(frame)
        while view:
            written = os.write(self.fd, view)
            view = view[written:]
        self.dirty = True

    def sync(self) -> None:
        if self.dirty:
            os.fsync(self.fd)
            self.dirty = False
        self.last_sync = time.monotonic()

    def close(self) -> None:
        self.sync()
        os.close(self.fd)


def encode_frame(header: dict[str, Any], payload: bytes = b"") -> bytes:
    header_bytes = json.dumps(header, separators=(",", ":")).encode()
    crc = zlib.crc32(payload, zlib.crc32(header_bytes))
    return _PREFIX.pack(MAGIC, len(header_bytes), len(payload), crc) + header_bytes + payload


class RawStore:
    """The run's raw folder. ``append``/``event`` are safe to call from one thread at a time."""

    def __init__(self, root: Path) -> None:
        self.root = root
        root.mkdir(parents=True, exist_ok=True)
        self._files: dict[str, _AppendFile] = {}

    def _file(self, stream: str) -> _AppendFile:
        handle = self._files.get(stream)
        if handle is None:
            handle = self._files[stream] = _AppendFile(_safe_stream_path(self.root, stream))
        return handle

    def append(self, stream: str, **columns: Any) -> None:
        """Append columns to ``stream`` as one frame. Columns normally share their first axis (samples); each is
        stored with its own shape, and read back concatenated column by column."""
        if not columns:
            raise InputError("append needs at least one column", where=f"raw stream {stream!r}")
        arrays = {name: np.ascontiguousarray(value) for name, value in columns.items()}
        for name, a in arrays.items():
            if a.dtype.hasobject:
                raise InputError("object arrays cannot be stored", where=f"raw stream {stream!r} column {name!r}")
        header = {"kind": "data", "stream": stream,
                  "columns": [[name, a.dtype.str, list(a.shape) or [1]] for name, a in arrays.items()]}
        payload = b"".join(a.tobytes() for a in arrays.values())
        self._write(stream, encode_frame(header, payload))

    def event(self, stream: str, **fields: Any) -> None:
        """Append a small JSON event (e.g. a step boundary) to ``stream``."""
        self._write(stream, encode_frame({"kind": "event", "stream": stream, **fields}))

    def _write(self, stream: str, frame: bytes) -> None:
        handle = self._file(stream)
        handle.write(frame)
        if time.monotonic() - handle.last_sync >= FSYNC_INTERVAL_S:
            handle.sync()

    def sync(self) -> None:
        for handle in self._files.values():
            handle.sync()

    def close(self) -> None:
        for handle in self._files.values():
            handle.close()
        self._files.clear()


@dataclass
class RawStream:
    """A stream read back: its data columns concatenated over frames, its events, and what was ignored."""

    path: Path
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    frames: int = 0
    torn_bytes: int = 0  # bytes after the last whole frame (a write cut short by a crash), ignored

    def __len__(self) -> int:
        return 0 if not self.columns else int(next(iter(self.columns.values())).shape[0])


def read_stream(path: Path) -> RawStream:
    """Read a ``.ttraw`` file up to its last whole frame."""
    data = Path(path).read_bytes()
    out = RawStream(path=Path(path))
    parts: dict[str, list[np.ndarray]] = {}
    offset = 0
    while offset + _PREFIX.size <= len(data):
        magic, header_length, payload_length, crc = _PREFIX.unpack_from(data, offset)
        start = offset + _PREFIX.size
        end = start + header_length + payload_length
        if magic != MAGIC or end > len(data):
            break
        header_bytes = data[start:start + header_length]
        payload = data[start + header_length:end]
        if zlib.crc32(payload, zlib.crc32(header_bytes)) != crc:
            break
        header = json.loads(header_bytes)
        if header.get("kind") == "event":
            out.events.append({k: v for k, v in header.items() if k not in ("kind", "stream")})
        else:
            position = 0
            for name, dtype, shape in header["columns"]:
                array_type = np.dtype(dtype)
                count = int(np.prod(shape)) if shape else 1
                size = count * array_type.itemsize
                parts.setdefault(name, []).append(
                    np.frombuffer(payload, dtype=array_type, count=count, offset=position).reshape(shape))
                position += size
        out.frames += 1
        offset = end
    out.torn_bytes = len(data) - offset
    out.columns = {name: np.concatenate(chunks) for name, chunks in parts.items()}
    return out


def list_streams(root: Path) -> dict[str, Path]:
    """Stream name -> file, for every ``.ttraw`` under ``root``."""
    return {str(p.relative_to(root).with_suffix("")): p for p in sorted(Path(root).rglob("*" + SUFFIX))}


class PhaseSink:
    """What a phase is handed as ``raw_sink``: streams under ``raw/<phase>/`` and its checkpoint."""

    def __init__(self, store: RawStore, phase: str, checkpoint_path: Path,
                 on_checkpoint: Any = None) -> None:
        self._store = store
        self.phase = phase
        self.checkpoint_path = checkpoint_path
        self._on_checkpoint = on_checkpoint

    def append(self, stream: str, **columns: Any) -> None:
        self._store.append(f"{self.phase}/{stream}", **columns)

    def __call__(self, stream: str, arrays: dict[str, Any]) -> None:
        """The plain-callable form ``raw_sink(name, arrays)`` some procedures use."""
        self.append(stream, **arrays)

    def event(self, stream: str, **fields: Any) -> None:
        self._store.event(f"{self.phase}/{stream}", **fields)

    def checkpoint(self, state: dict[str, Any]) -> None:
        """Save the phase's resumable state atomically (raw data first, so it is never behind the state)."""
        from tiptrack.records.atomic import write_atomic
        from tiptrack.records.jsonable import to_jsonable

        self._store.sync()
        write_atomic(self.checkpoint_path, json.dumps(to_jsonable(state), indent=1, allow_nan=False) + "\n")
        if self._on_checkpoint is not None:
            self._on_checkpoint(state)


def load_checkpoint(path: Path) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise InputError(f"cannot read the phase checkpoint ({error})", where=str(path)) from None
