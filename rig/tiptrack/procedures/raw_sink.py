"""The procedures' access to their raw-data sink, whichever form the caller gives: the run's crash-safe sink
(tiptrack.records.raw.PhaseSink, ``append(stream, **columns)``) or a plain callable ``(name, arrays_dict)``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class AppendingSink(Protocol):
    def append(self, stream: str, **columns: Any) -> None: ...


RawSinkLike = AppendingSink | Callable[[str, dict[str, np.ndarray]], None]


def sink_writer(raw_sink: RawSinkLike) -> Callable[..., None]:
    """``write(stream, **columns)`` for either sink form."""
    if isinstance(raw_sink, AppendingSink):
        return lambda stream, **columns: raw_sink.append(stream, **columns)
    return lambda stream, **columns: raw_sink(stream, columns)
