"""The raw streams' on-disk format: one Arrow IPC *stream* per raw stream (``<stream>.arrows``), written append-only.

What any Arrow reader (pyarrow, polars, DuckDB, pandas through pyarrow) sees:

- The first message is the schema, written with the stream's first append; every append after it is one record
  batch; ``close`` ends the stream with the end-of-stream marker (``0xFFFFFFFF 0x00000000``). A stream that was
  never closed (the writer was killed) is still a valid stream: a reader stops at the end of the file.
- Schema metadata: ``tiptrack.format`` = ``tiptrack-raw/1``, ``tiptrack.stream`` = the stream's name as given
  (the file name keeps letters, digits, ``-``, ``_`` and ``.``), ``tiptrack.kind`` = ``data`` or ``events``.
- A data stream has one column per keyword of ``append(stream, **columns)``, in the first append's order. A
  column's rows are its first axis; a row of more than one value (a vector N x 3, a matrix N x 3 x 3) is a
  fixed-size list (nested for a matrix) of the numpy dtype, so ``dtheta`` is ``fixed_size_list<double>[3]``:
  one column per quantity under the name the procedure gave it, read as ``Array(Float64, 3)`` by polars and
  ``DOUBLE[3]`` by DuckDB. Numbers and booleans keep their numpy type, numpy strings become ``utf8``, bytes
  ``binary``, ``datetime64`` a timestamp. The columns of one append normally share their first axis (one row per
  sample); when they do not (a step's summary: a temperature ``(1,)`` beside a bias vector ``(3,)``), the append
  is one row, in which a column of length 1 gives its value and any other column its whole array. Every later
  append must have the same columns (in any order) and types that cast safely to the first append's.
- An event stream has one column, ``event`` (``utf8``): each ``event(stream, **fields)`` is a one-row batch
  holding the fields as a JSON object (numpy values as plain numbers and lists, a non-finite float as null).
  A stream holds data or events, never both.
- Each batch's custom metadata ``tiptrack.crc32`` is the CRC-32 (8 hex digits) of the batch's column buffers in
  Arrow's buffer order (absent buffers skipped): the Arrow format has no checksum of its own.

Crash safety: an append is one ``write`` to an ``O_APPEND`` descriptor (no user-space buffer) before it returns,
so a kill -9 loses nothing that was appended (a kill during a large ``write`` can cut that append short: a torn
tail); the store (tiptrack.records.raw) decides when to fsync. A new file's folder entries are fsynced when the
file is created, so that the file itself survives a power cut.

Reading (:func:`scan_stream`) walks the stream message by message with the encapsulated-message framing of the
Arrow format (continuation marker, metadata length, ``Message`` flatbuffer whose ``bodyLength`` gives the body).
A message that the file ends inside of, a tail of zero bytes, or a last message that fails to decode or to match
its checksum is a torn tail: the whole batches before it are read and its bytes reported (``torn_bytes``). A
malformed or failing message with more messages after it is corruption: :class:`CorruptStreamError` names the
file and the message's byte offset. Reopening a stream to append (a resumed run) first cuts a torn tail or the
end-of-stream marker off, so the stream stays one valid stream.
"""

from __future__ import annotations

import io
import json
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from tiptrack.errors import InputError
from tiptrack.records.jsonable import to_jsonable

SUFFIX = ".arrows"  # the Arrow format's recommended extension for IPC streams
FORMAT = "tiptrack-raw/1"
KEY_FORMAT, KEY_STREAM, KEY_KIND, KEY_CRC = b"tiptrack.format", b"tiptrack.stream", b"tiptrack.kind", b"tiptrack.crc32"
DATA, EVENTS = "data", "events"
EVENT_COLUMN = "event"

CONTINUATION = 0xFFFFFFFF
END_OF_STREAM = struct.pack("<Ii", CONTINUATION, 0)
_PREFIX = struct.Struct("<Ii")
_SCHEMA, _RECORD_BATCH = 1, 3  # the Message flatbuffer's MessageHeader union
_HEADER_NAMES = {0: "empty", 1: "schema", 2: "dictionary batch", 3: "record batch", 4: "tensor", 5: "sparse tensor"}


class CorruptStreamError(InputError):
    """A raw stream damaged before its last message: ``path`` and ``offset`` (bytes) say where."""

    def __init__(self, path: Path, offset: int, reason: str) -> None:
        super().__init__(f"corrupt Arrow IPC stream at byte {offset}: {reason}", where=str(path))
        self.path, self.offset, self.reason = path, offset, reason


# ------------------------------------------------------------------------------------ numpy <-> Arrow columns
def _arrow_column(stream: str, name: str, rows: np.ndarray) -> pa.Array:
    """``rows`` (first axis = rows) as an Arrow array: a row of shape (a, b, ...) is a nested fixed-size list."""
    values = np.ascontiguousarray(rows)
    if values.dtype.byteorder == ">":
        values = values.astype(values.dtype.newbyteorder("="))
    flat = values.reshape(-1)
    kind = values.dtype.kind
    try:
        array = (pa.array(flat, type=pa.string()) if kind == "U" else
                 pa.array(flat, type=pa.binary()) if kind == "S" else pa.array(flat))
    except (pa.ArrowException, TypeError, ValueError) as error:
        raise InputError(f"a {values.dtype} column cannot be stored ({error})",
                         where=f"raw stream {stream!r} column {name!r}") from None
    for size in reversed(values.shape[1:]):
        array = pa.FixedSizeListArray.from_arrays(array, size)
    return array


def _rows(columns: dict[str, Any], stream: str) -> dict[str, np.ndarray]:
    """The append's columns with a common first axis: as given when they share it, else as one row."""
    arrays: dict[str, np.ndarray] = {}
    for name, value in columns.items():
        a = np.asarray(value)
        if a.dtype.hasobject:
            raise InputError("object arrays cannot be stored", where=f"raw stream {stream!r} column {name!r}")
        arrays[name] = a.reshape(1) if a.ndim == 0 else a
    if len({a.shape[0] for a in arrays.values()}) > 1:
        arrays = {name: a if a.shape[0] == 1 else a[None] for name, a in arrays.items()}
    return arrays


def data_batch(stream: str, columns: dict[str, Any], schema: pa.Schema | None) -> pa.RecordBatch:
    """One append as a record batch: with the stream's ``schema`` (cast to it, columns in its order), or for a new
    stream with a schema made from this append."""
    if not columns:
        raise InputError("append needs at least one column", where=f"raw stream {stream!r}")
    arrays = {name: _arrow_column(stream, name, rows) for name, rows in _rows(columns, stream).items()}
    if schema is None:
        schema = stream_schema(stream, DATA, [pa.field(name, array.type) for name, array in arrays.items()])
        return pa.RecordBatch.from_arrays(list(arrays.values()), schema=schema)
    if (schema.metadata or {}).get(KEY_KIND, DATA.encode()) != DATA.encode():
        raise InputError("the stream holds events: data goes to a stream of its own", where=f"raw stream {stream!r}")
    if set(arrays) != set(schema.names):
        raise InputError(f"the append's columns {sorted(arrays)} are not the stream's {sorted(schema.names)}",
                         where=f"raw stream {stream!r}")
    ordered = []
    for schema_field in schema:
        array = arrays[schema_field.name]
        if array.type != schema_field.type:
            try:
                array = pc.cast(array, schema_field.type, safe=True)
            except (pa.ArrowException, TypeError, ValueError):
                raise InputError(f"a {array.type} append to a column of {schema_field.type} (the first append's)",
                                 where=f"raw stream {stream!r} column {schema_field.name!r}") from None
        ordered.append(array)
    return pa.RecordBatch.from_arrays(ordered, schema=schema)


def event_batch(stream: str, fields: dict[str, Any], schema: pa.Schema | None) -> pa.RecordBatch:
    """One event as a one-row batch of its fields' JSON."""
    if schema is None:
        schema = stream_schema(stream, EVENTS, [pa.field(EVENT_COLUMN, pa.string())])
    elif (schema.metadata or {}).get(KEY_KIND) != EVENTS.encode():
        raise InputError("the stream holds data: events go to a stream of their own", where=f"raw stream {stream!r}")
    try:
        text = json.dumps(to_jsonable(fields), separators=(",", ":"), allow_nan=False)
    except TypeError as error:
        raise InputError(f"an event's fields must be JSON values ({error})", where=f"raw stream {stream!r}") from None
    return pa.RecordBatch.from_arrays([pa.array([text], type=pa.string())], schema=schema)


def stream_schema(stream: str, kind: str, fields: list[pa.Field]) -> pa.Schema:
    return pa.schema(fields, metadata={KEY_FORMAT: FORMAT, KEY_STREAM: stream, KEY_KIND: kind})


def column_values(chunks: list[pa.Array], arrow_type: pa.DataType) -> np.ndarray:
    """A column's batches as one numpy array of shape (rows, *row shape)."""
    array = pa.concat_arrays(chunks) if chunks else pa.array([], type=arrow_type)
    rows, shape = len(array), []
    while pa.types.is_fixed_size_list(array.type):
        shape.append(array.type.list_size)
        array = array.flatten()
    values = array.to_numpy(zero_copy_only=False)
    if pa.types.is_string(array.type) or pa.types.is_large_string(array.type):
        values = values.astype(str)
    elif pa.types.is_binary(array.type) or pa.types.is_large_binary(array.type):
        values = values.astype(bytes)
    return values.reshape(rows, *shape)


def batch_crc32(batch: pa.RecordBatch) -> int:
    crc = 0
    for column in batch.columns:
        for buffer in column.buffers():
            if buffer is not None:
                crc = zlib.crc32(buffer, crc)
    return crc


def _checksum(batch: pa.RecordBatch) -> dict[bytes, bytes]:
    return {KEY_CRC: f"{batch_crc32(batch):08x}".encode()}


# ------------------------------------------------------------------------------------------------- framing
@dataclass(frozen=True)
class MessageSpan:
    """One encapsulated IPC message in a file: bytes ``[offset, end)``; ``header`` its MessageHeader type, or
    None for the end-of-stream marker."""

    offset: int
    end: int
    header: int | None


class _Malformed(Exception):
    pass


def _message_fields(meta: bytes) -> tuple[int, int]:
    """(header type, body length) from a ``Message`` flatbuffer: fields version, header_type, header, bodyLength."""
    try:
        table = struct.unpack_from("<I", meta, 0)[0]
        vtable = table - struct.unpack_from("<i", meta, table)[0]
        if not 0 <= vtable < len(meta):
            raise _Malformed("its metadata is not a Message")
        vtable_size = struct.unpack_from("<H", meta, vtable)[0]

        def slot(index: int) -> int:
            position = 4 + 2 * index
            return struct.unpack_from("<H", meta, vtable + position)[0] if position < vtable_size else 0

        header_at, body_at = slot(1), slot(3)
        header = meta[table + header_at] if header_at else 0
        body_length = struct.unpack_from("<q", meta, table + body_at)[0] if body_at else 0
    except (struct.error, IndexError):
        raise _Malformed("its metadata is not a Message") from None
    return header, body_length


def _message_at(data: bytes | memoryview, offset: int) -> MessageSpan | None:
    """The message starting at ``offset``; None if the file ends inside it; _Malformed if it is not a message."""
    if len(data) - offset < _PREFIX.size:
        return None
    marker, meta_length = _PREFIX.unpack_from(data, offset)
    if marker != CONTINUATION:
        raise _Malformed("no continuation marker (0xFFFFFFFF) where a message should start")
    if meta_length == 0:
        return MessageSpan(offset, offset + _PREFIX.size, None)
    if meta_length < 0 or meta_length % 8:
        raise _Malformed(f"a metadata length of {meta_length} bytes (a positive multiple of 8 expected)")
    body_at = offset + _PREFIX.size + meta_length
    if body_at > len(data):
        return None
    header, body_length = _message_fields(bytes(data[offset + _PREFIX.size:body_at]))
    if body_length < 0 or body_length % 8:
        raise _Malformed(f"a body length of {body_length} bytes (a multiple of 8 expected)")
    end = body_at + body_length
    return None if end > len(data) else MessageSpan(offset, end, header)


def message_spans(data: bytes | memoryview) -> list[MessageSpan]:
    """The whole messages of bytes an IPC writer produced (one append's), in order."""
    spans, offset = [], 0
    while offset < len(data):
        span = _message_at(data, offset)
        if span is None:
            raise ValueError("the IPC writer produced a partial message")
        spans.append(span)
        offset = span.end
    return spans


# ------------------------------------------------------------------------------------------------- reading
@dataclass
class ScannedStream:
    """An Arrow stream read up to its last whole message."""

    path: Path
    size: int
    schema: pa.Schema | None = None
    batches: list[pa.RecordBatch] = field(default_factory=list)
    append_at: int = 0  # the end of the schema and the last whole batch: where the next append goes
    closed: bool = False  # ends with the end-of-stream marker
    torn_bytes: int = 0  # bytes after the last whole message, ignored

    @property
    def kind(self) -> str | None:
        return None if self.schema is None else (self.schema.metadata or {}).get(KEY_KIND, b"").decode() or None


def _all_zero(data: bytes, offset: int) -> bool:
    return not data[offset:].strip(b"\0")


def scan_stream(path: Path) -> ScannedStream:
    """Read an ``.arrows`` file: every whole batch, the torn tail's length; CorruptStreamError for a damaged
    middle (see the module docstring)."""
    path = Path(path)
    data = path.read_bytes()
    out = ScannedStream(path=path, size=len(data))
    spans: list[MessageSpan] = []
    offset = 0
    while offset < len(data):
        try:
            span = _message_at(data, offset)
        except _Malformed as why:
            if _all_zero(data, offset):  # a power cut can leave zeros where the last writes were
                break
            raise CorruptStreamError(path, offset, str(why)) from None
        if span is None:
            break
        if span.header is None:
            if not _all_zero(data, span.end):
                raise CorruptStreamError(path, span.end, "bytes after the end-of-stream marker")
            out.closed, offset = True, span.end
            break
        expected = _SCHEMA if not spans else _RECORD_BATCH
        if span.header != expected:
            raise CorruptStreamError(path, offset, f"a {_HEADER_NAMES.get(span.header, 'unknown')} message where "
                                                   f"a {_HEADER_NAMES[expected]} message belongs")
        spans.append(span)
        offset = span.end
    whole_end = offset
    out.torn_bytes = len(data) - whole_end
    good = _decode(out, data, spans)
    if good < len(spans):  # the last message failed to decode: a torn tail, not corruption
        out.closed = False
        out.torn_bytes = len(data) - spans[good].offset
    out.append_at = spans[good - 1].end if good else 0
    return out


def _decode(out: ScannedStream, data: bytes, spans: list[MessageSpan]) -> int:
    """Decode the messages ``spans`` into ``out``; returns how many decoded (all, or all but a bad last one)."""
    if not spans:
        return 0
    buffer = pa.py_buffer(data)

    def failed(index: int, reason: str) -> int:
        if index == len(spans) - 1 and not out.closed:
            return index
        raise CorruptStreamError(out.path, spans[index].offset, reason)

    try:
        reader = pa.ipc.open_stream(buffer.slice(0, spans[-1].end))
    except (pa.ArrowException, OSError) as error:
        return failed(0, f"the schema message does not decode ({error})")
    out.schema = reader.schema
    for index in range(1, len(spans)):
        try:
            batch, metadata = reader.read_next_batch_with_custom_metadata()
        except (pa.ArrowException, OSError, StopIteration) as error:
            return failed(index, f"the record batch does not decode ({error})")
        stored = (metadata or {}).get(KEY_CRC)
        if stored is not None and stored.decode() != f"{batch_crc32(batch):08x}":
            return failed(index, "the record batch does not match its checksum")
        out.batches.append(batch)
    return len(spans)


# ------------------------------------------------------------------------------------------------- writing
def _fsync_folder(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class ArrowStreamFile:
    """One stream's file, open for appending: a new file, or an existing stream continued. Nothing on disk
    changes until the first append, which creates the file (and fsyncs its new folder entries) or, for an
    existing stream, first cuts off its torn tail or end-of-stream marker."""

    def __init__(self, path: Path, stream: str) -> None:
        self.path, self.stream = path, stream
        self.schema: pa.Schema | None = None
        self._cut_to: int | None = None  # an existing stream's length once its tail is cut off
        if path.is_file() and path.stat().st_size:
            scanned = scan_stream(path)
            self.schema = scanned.schema
            if scanned.append_at != scanned.size:
                self._cut_to = scanned.append_at
        self._continued = self.schema is not None  # the file has the schema: the writer's own copy is dropped
        self.fd: int | None = None
        self.dirty = False
        self._sink = io.BytesIO()
        self._writer: pa.ipc.RecordBatchStreamWriter | None = None

    def append(self, batch: pa.RecordBatch) -> None:
        """Write one batch (after the schema if it is the stream's first) in one ``write``."""
        if self._writer is None:
            self.schema = self.schema or batch.schema
            self._writer = pa.ipc.new_stream(self._sink, self.schema)
        self._writer.write_batch(batch, custom_metadata=_checksum(batch))
        produced = self._sink.getvalue()
        self._sink.seek(0)
        self._sink.truncate()
        if self._continued:  # the writer's first output starts with the schema the file already has
            produced = produced[message_spans(produced)[0].end:]
            self._continued = False
        self._write(produced)

    def _open(self) -> int:
        new_folders = [p for p in reversed(self.path.parents) if not p.exists()]
        self.path.parent.mkdir(parents=True, exist_ok=True)
        existed = self.path.exists()
        if self._cut_to is not None:
            os.truncate(self.path, self._cut_to)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        if not existed:
            for folder in {p.parent for p in new_folders} | {self.path.parent}:
                _fsync_folder(folder)
        return fd

    def _write(self, data: bytes) -> None:
        if self.fd is None:
            self.fd = self._open()
        view = memoryview(data)
        while view:
            view = view[os.write(self.fd, view):]
        self.dirty = True

    def sync(self) -> None:
        if self.fd is not None and self.dirty:
            os.fsync(self.fd)
            self.dirty = False

    def close(self) -> None:
        """End the stream with the end-of-stream marker, fsync and close (a file never appended to is left as
        it was)."""
        if self.fd is None:
            return
        self._write(END_OF_STREAM)
        self.sync()
        os.close(self.fd)
        self.fd = None
