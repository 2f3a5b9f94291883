"""Every prompt and its answer, with their times, handed to the run as they happen (the record's ``prompts``).

``RecordingOperator`` wraps the station's operator: each prompt is logged when it is shown and again when it is
answered (or times out, or is aborted), as a dict:

    {"action", "text", "parameters", "asked" (UTC), "asked_run_s" (the station clock), "answered" (UTC),
     "answered_run_s", "wait_s" (run time), "outcome": "answered" | "timeout" | "aborted", "answer", "by"}
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from datetime import datetime, timezone
from typing import Any

from tiptrack.clock import Clock
from tiptrack.devices.errors import OperatorAborted, OperatorTimeout
from tiptrack.devices.interfaces import Answer, Operator, Prompt

logger = logging.getLogger(__name__)
PromptLog = Callable[[dict[str, Any]], None]


def _utc() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


class RecordingOperator:
    def __init__(self, inner: Operator, clock: Clock, on_prompt: PromptLog) -> None:
        self.inner = inner
        self.clock = clock
        self.on_prompt = on_prompt

    @property
    def name(self) -> str:
        return self.inner.name

    def prompt(self, prompt: Prompt) -> Answer:
        asked_ns = self.clock.now_ns()
        entry: dict[str, Any] = {"action": prompt.action, "text": prompt.text, "parameters": prompt.parameters,
                                 "timeout_s": prompt.timeout_s, "asked": _utc(), "asked_run_s": asked_ns * 1e-9,
                                 "answered": None, "answered_run_s": None, "wait_s": None, "outcome": "asked",
                                 "answer": None, "by": None}
        logger.info("operator prompt %s: %s", prompt.action, prompt.text)
        self.on_prompt(dict(entry))
        try:
            answer = self.inner.prompt(prompt)
        except (OperatorTimeout, OperatorAborted) as stop:
            entry["outcome"] = "timeout" if isinstance(stop, OperatorTimeout) else "aborted"
            self._close(entry, asked_ns)
            logger.warning("operator prompt %s: %s", prompt.action, stop)
            raise
        entry.update(outcome="answered", answer=answer.value, by=answer.by)
        self._close(entry, asked_ns)
        logger.info("operator prompt %s answered %r by %s", prompt.action, answer.value, answer.by)
        return answer

    def _close(self, entry: dict[str, Any], asked_ns: int) -> None:
        now = self.clock.now_ns()
        entry.update(answered=_utc(), answered_run_s=now * 1e-9, wait_s=(now - asked_ns) * 1e-9)
        self.on_prompt(entry)

    def close(self) -> None:
        self.inner.close()
