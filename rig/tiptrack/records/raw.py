"""Raw device data, written crash-safe as it arrives: one append-only Arrow IPC stream per stream under ``raw/``.

One file per stream (``raw/<phase>/<stream>.arrows``; a stream name may contain ``/``), in the format of
tiptrack.records.raw_arrow: the schema with the first append, one record batch per append, JSON events in a
stream of their own. Each ``append`` is written to the OS before it returns (one ``write``, no user-space
buffer), so a kill -9 loses nothing that was appended; each file is fsynced at least once a second of wall time
while data arrives, before a checkpoint and on close, so that a power cut loses at most about the last second.
``read_stream`` reads every whole batch and reports the bytes of a torn last message; a damaged middle is an
error naming the file and the byte offset. Runs recorded before, in ``.ttraw`` files (tiptrack.records.raw_legacy),
still read: ``read_stream`` picks the reader by the suffix.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tiptrack.errors import InputError
from tiptrack.records.raw_arrow import (EVENT_COLUMN, EVENTS, SUFFIX, ArrowStreamFile, data_batch, event_batch,
                                        column_values, scan_stream)
from tiptrack.records.raw_legacy import SUFFIX as LEGACY_SUFFIX
from tiptrack.records.raw_legacy import read_ttraw

FSYNC_INTERVAL_S = 1.0


def _safe_stream_path(root: Path, stream: str) -> Path:
    """A stream name -> its file: each '/'-separated part keeps letters, digits, '-', '_' and '.', any other
    character becomes '_' (the stream's schema keeps the name as given)."""
    parts = ["".join(c if c.isalnum() or c in "-_." else "_" for c in p) for p in stream.split("/") if p.strip()]
    if not parts or any(p in (".", "..") for p in parts):
        raise InputError("not a usable stream name", where="raw stream", value=stream)
    return root.joinpath(*parts[:-1], parts[-1] + SUFFIX)


class RawStore:
    """The run's raw folder. ``append``/``event`` are safe to call from one thread at a time. A stream that
    already has a file (a resumed run) is continued. ``clock`` (seconds) times the fsyncs."""

    def __init__(self, root: Path, *, fsync_interval_s: float = FSYNC_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.root = root
        root.mkdir(parents=True, exist_ok=True)
        self.fsync_interval_s = fsync_interval_s
        self._clock = clock
        self._files: dict[str, ArrowStreamFile] = {}
        self._last_sync: dict[str, float] = {}

    def _file(self, stream: str) -> ArrowStreamFile:
        handle = self._files.get(stream)
        if handle is None:
            handle = self._files[stream] = ArrowStreamFile(_safe_stream_path(self.root, stream), stream)
            self._last_sync[stream] = self._clock()
        return handle

    def append(self, stream: str, **columns: Any) -> None:
        """Append columns to ``stream`` as one record batch (the rows: see tiptrack.records.raw_arrow)."""
        handle = self._file(stream)
        self._write(stream, handle, data_batch(stream, columns, handle.schema))

    def event(self, stream: str, **fields: Any) -> None:
        """Append a small JSON event (e.g. a step boundary) to ``stream``, a stream of events only."""
        handle = self._file(stream)
        self._write(stream, handle, event_batch(stream, fields, handle.schema))

    def _write(self, stream: str, handle: ArrowStreamFile, batch: Any) -> None:
        handle.append(batch)
        now = self._clock()
        if now - self._last_sync[stream] >= self.fsync_interval_s:
            handle.sync()
            self._last_sync[stream] = now

    def sync(self) -> None:
        now = self._clock()
        for stream, handle in self._files.items():
            handle.sync()
            self._last_sync[stream] = now

    def close(self) -> None:
        for handle in self._files.values():
            handle.close()
        self._files.clear()
        self._last_sync.clear()


@dataclass
class RawStream:
    """A stream read back: its data columns concatenated over appends (``(rows, *row shape)`` each), its events,
    how many appends read back whole (``frames``: record batches, or a legacy file's frames) and the bytes after
    the last whole one (a write cut short by a crash or a power cut), ignored."""

    path: Path
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    frames: int = 0
    torn_bytes: int = 0

    def __len__(self) -> int:
        return 0 if not self.columns else int(next(iter(self.columns.values())).shape[0])


def read_stream(path: Path) -> RawStream:
    """Read a raw stream up to its last whole append: an ``.arrows`` file, or a ``.ttraw`` one of an older run.
    A torn tail is reported in ``torn_bytes``; a damaged middle of an ``.arrows`` file raises
    tiptrack.records.raw_arrow.CorruptStreamError (an InputError) naming the file and the offset."""
    path = Path(path)
    if path.suffix == LEGACY_SUFFIX:
        legacy = read_ttraw(path)
        return RawStream(path=path, columns=legacy.columns, events=legacy.events, frames=legacy.frames,
                         torn_bytes=legacy.torn_bytes)
    if path.suffix != SUFFIX:
        raise InputError(f"not a raw stream (a {SUFFIX} or {LEGACY_SUFFIX} file)", where=str(path))
    scanned = scan_stream(path)
    out = RawStream(path=path, frames=len(scanned.batches), torn_bytes=scanned.torn_bytes)
    if scanned.schema is None:
        return out
    if scanned.kind == EVENTS:
        texts = column_values([b.column(EVENT_COLUMN) for b in scanned.batches], scanned.schema.field(EVENT_COLUMN).type)
        out.events = [json.loads(text) for text in texts]
    else:
        out.columns = {f.name: column_values([b.column(f.name) for b in scanned.batches], f.type)
                       for f in scanned.schema}
    return out


def list_streams(root: Path) -> dict[str, Path]:
    """Stream name -> file, for every raw stream under ``root`` (``.arrows``, and ``.ttraw`` of older runs). A
    stream with both (a run recorded before and resumed after the change of format) lists its ``.ttraw`` file
    under its name plus ``.ttraw``."""
    root = Path(root)
    streams: dict[str, Path] = {}
    for path in sorted(root.rglob("*" + SUFFIX)):
        streams[str(path.relative_to(root).with_suffix(""))] = path
    for path in sorted(root.rglob("*" + LEGACY_SUFFIX)):
        name = str(path.relative_to(root).with_suffix(""))
        streams[name + LEGACY_SUFFIX if name in streams else name] = path
    return dict(sorted(streams.items()))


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
