"""A phase of the production run: a named entry point with its configuration factory and its flags.

The runner calls ``entry(station, config, progress, ...)`` with only the keyword arguments the entry point
accepts among ``raw_sink`` and ``resume_from`` (a resumable phase is handed its last checkpoint, or None), and
judges what ``result.to_record()`` returns. ``make_config(context)`` builds the phase's configuration from what
the run knows so far (the calibration sections of earlier phases, the seed, the station) and the phase's limits
from the run's limits file (``context.limits.phase(name)``).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from tiptrack.errors import TipTrackError
from tiptrack.limits import LimitsFile


class Aborted(TipTrackError):
    """The operator or the system stopped the run (Ctrl-C, SIGTERM): raised out of ``progress`` and out of the
    signal handler, wherever the run is; the runner tears down and records ABORTED."""


@dataclass
class PhaseContext:
    """What a phase's configuration factory may use."""

    station: Any
    seed: int | None
    tool_serial: str
    limits: LimitsFile
    calibration: dict[str, Any] = field(default_factory=dict)  # sections so far: imu, thermal, tip, camera_rig
    results: dict[str, Any] = field(default_factory=dict)  # phase name -> result object (this process only)
    phase: str = ""  # the phase whose configuration is being made
    raw_sink: Any = None  # that phase's raw sink (for procedures that take it in their configuration)


ProgressCallback = Callable[[float, str], None]


@dataclass(frozen=True)
class Phase:
    """``name`` (used by --phases/--skip and in the record), a one-line ``title``, the ``entry`` point (or a
    ``load`` returning it, so that a procedure module is imported only when its phase runs), ``make_config``,
    ``resumable`` (resumes from its last checkpoint), ``stop_on_fail`` (a failed limit ends the run: the later
    phases are not run), ``default`` (part of the production sequence when no --phases is given), and
    ``needs`` (the station devices it uses: a station without one of them cannot run it)."""

    name: str
    title: str
    entry: Callable[..., Any] | None = None
    load: Callable[[], Callable[..., Any]] | None = None
    make_config: Callable[[PhaseContext], Any] = lambda context: None
    resumable: bool = False
    stop_on_fail: bool = False
    default: bool = True
    needs: tuple[str, ...] = ()

    def entry_point(self) -> Callable[..., Any]:
        if self.entry is not None:
            return self.entry
        if self.load is None:
            raise TipTrackError(f"phase {self.name!r} has no entry point")
        try:
            return self.load()
        except ImportError as error:
            raise TipTrackError(f"phase {self.name!r}: its procedure is not installed ({error})") from None

    def call(self, station: Any, config: Any, progress: ProgressCallback, *, raw_sink: Any,
             resume_from: dict[str, Any] | None) -> Any:
        entry = self.entry_point()
        try:
            parameters = inspect.signature(entry).parameters
        except (TypeError, ValueError):
            parameters = {}
        accepts_any = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values())
        keywords: dict[str, Any] = {}
        if accepts_any or "raw_sink" in parameters:
            keywords["raw_sink"] = raw_sink
        if self.resumable and (accepts_any or "resume_from" in parameters):
            keywords["resume_from"] = resume_from
        return entry(station, config, progress, **keywords)
