"""The raw streams' earlier format, ``.ttraw``, read-only: runs recorded before the Arrow streams still read.

Frame layout (little-endian)::

    b"TTRF" | u32 header_length | u64 payload_length | u32 crc32(header + payload) | header | payload

``header`` is UTF-8 JSON: ``{"kind": "data", "stream": name, "columns": [[name, dtype, shape], ...]}`` (``shape``
per frame, first axis = samples) or ``{"kind": "event", ...fields}`` with an empty payload; ``payload`` is the
columns' C-order bytes one after the other. Reading stops at the first incomplete or corrupt frame and reports
the bytes it ignored.
"""

from __future__ import annotations

import json
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

SUFFIX = ".ttraw"
MAGIC = b"TTRF"
_PREFIX = struct.Struct("<4sIQI")


@dataclass
class LegacyStream:
    """A ``.ttraw`` file's columns (concatenated over frames), events, whole frames and ignored bytes."""

    columns: dict[str, np.ndarray] = field(default_factory=dict)
    events: list[dict[str, Any]] = field(default_factory=list)
    frames: int = 0
    torn_bytes: int = 0


def read_ttraw(path: Path) -> LegacyStream:
    """Read a ``.ttraw`` file up to its last whole frame."""
    data = Path(path).read_bytes()
    out = LegacyStream()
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
                parts.setdefault(name, []).append(
                    np.frombuffer(payload, dtype=array_type, count=count, offset=position).reshape(shape))
                position += count * array_type.itemsize
        out.frames += 1
        offset = end
    out.torn_bytes = len(data) - offset
    out.columns = {name: np.concatenate(chunks) for name, chunks in parts.items()}
    return out
