"""The live state of one run, as every open page sees it: the phases with their progress and state, the
measurements with their limits as each phase ends, the notes and the log tail, the prompt waiting, and the
verdict at the end. It is the runner's ``RunUi`` (tiptrack.run.runner) and a logging handler; each change bumps
``version``, which the server-sent events wait on.
"""

from __future__ import annotations

import json
import logging
import threading
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tiptrack.logs import LineFormatter

LOG_TAIL = 40


@dataclass
class PhaseView:
    name: str
    title: str
    state: str = "NOT_RUN"
    fraction: float = 0.0
    message: str = ""


@dataclass
class Verdict:
    outcome: str
    reason: str | None
    failed: list[dict[str, Any]] = field(default_factory=list)
    report: bool = False


class _Tail(logging.Handler):
    def __init__(self, live: LiveRun) -> None:
        super().__init__(logging.INFO)
        self.live = live
        self.setFormatter(LineFormatter())

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.live.log(self.format(record))
        except Exception:  # noqa: BLE001 - a log line must never break the run
            self.handleError(record)


class LiveRun:
    """``record_path``: the run's record.json, read for a phase's measurements when it ends."""

    def __init__(self, serial: str, record_path: Path, started_by: str) -> None:
        self.serial = serial
        self.record_path = record_path
        self.started_by = started_by
        self.phases: list[PhaseView] = []
        self.measurements: list[dict[str, Any]] = []
        self.notes: deque[str] = deque(maxlen=LOG_TAIL)
        self.verdict: Verdict | None = None
        self.aborting: str | None = None
        self.version = 0
        self.changed = threading.Condition()
        self.handler = _Tail(self)

    def bump(self) -> None:
        with self.changed:
            self.version += 1
            self.changed.notify_all()

    def wait(self, seen: int, timeout_s: float) -> int:
        """Block until ``version`` passes ``seen`` (or the timeout); the version now."""
        with self.changed:
            self.changed.wait_for(lambda: self.version != seen, timeout=timeout_s)
            return self.version

    def log(self, line: str) -> None:
        with self.changed:
            self.notes.append(line)
        self.bump()

    def log_lines(self) -> list[str]:
        """The log tail, copied (lines arrive from the run's threads while a page is rendered)."""
        with self.changed:
            return list(self.notes)

    def _phase(self, name: str) -> PhaseView | None:
        return next((p for p in self.phases if p.name == name), None)

    # the runner's RunUi
    def start(self, phases: list[tuple[str, str]]) -> None:
        self.phases = [PhaseView(name, title) for name, title in phases]
        self.bump()

    def phase_started(self, name: str) -> None:
        phase = self._phase(name)
        if phase is not None:
            phase.state = "RUNNING"
        self.bump()

    def phase_progress(self, name: str, fraction: float, message: str) -> None:
        phase = self._phase(name)
        if phase is not None:
            phase.fraction, phase.message = max(0.0, min(1.0, float(fraction))), message
        self.bump()

    def phase_ended(self, name: str, outcome: str) -> None:
        phase = self._phase(name)
        if phase is not None:
            phase.state = outcome
            if outcome in ("PASS", "FAIL", "INCONCLUSIVE"):
                phase.fraction = 1.0
        try:
            record = json.loads(self.record_path.read_text())
            self.measurements = [m for m in record.get("measurements", [])]
        except (OSError, ValueError):
            pass
        self.bump()

    def note(self, message: str) -> None:
        self.log(message)

    def prompting(self, active: bool) -> None:
        self.bump()

    def stop(self) -> None:
        self.bump()

    def finish(self, verdict: Verdict) -> None:
        self.verdict = verdict
        self.bump()
