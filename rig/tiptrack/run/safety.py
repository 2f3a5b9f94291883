"""Safety of the production run: abort signals, the bounded teardown, and the station's ``broken`` latch.

* Ctrl-C (SIGINT) and SIGTERM raise :class:`~tiptrack.run.phases.Aborted` in the run's main thread wherever it
  is (a device wait included); during the teardown they are noted and ignored, so the teardown always finishes.
* The teardown (``station.safe()``, then ``station.close()``) runs in a worker thread with a wall-clock bound;
  one that fails or does not finish in time latches the station as broken.
* The latch is a JSON file ``<state dir>/<station name>.broken.json``; while it is there no run starts on that
  station. ``tiptrack rehome`` re-homes the station and removes it. The state dir is ``DIR/.tiptrack-state``
  for the emulated station (every run has a new world) and ``$XDG_STATE_HOME/tiptrack`` (default
  ``~/.local/state/tiptrack``) for a hardware station; ``--state-dir`` overrides both.
"""

from __future__ import annotations

import json
import os
import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tiptrack.errors import TipTrackError
from tiptrack.records.atomic import write_atomic
from tiptrack.records.record import utc_now
from tiptrack.run.phases import Aborted
from tiptrack.station.protocol import Station

TEARDOWN_TIMEOUT_S = 60.0


# ---------------------------------------------------------------------------------------------- signals
@dataclass
class AbortSignals:
    """Installs SIGINT/SIGTERM handlers for the life of a ``with`` block (main thread only)."""

    received: list[str] = field(default_factory=list)
    shielded: bool = False
    _raised: bool = False
    _previous: dict[int, Any] = field(default_factory=dict)

    def _handler(self, number: int, _frame: Any) -> None:
        name = signal.Signals(number).name
        self.received.append(name)
        if self.shielded or self._raised:
            return  # noted; the run is already stopping, or in a block that must finish (the teardown)
        self._raised = True
        raise Aborted(f"aborted by {name}" + (" (Ctrl-C)" if name == "SIGINT" else ""))

    @property
    def reason(self) -> str | None:
        return f"aborted by {self.received[0]}" if self.received else None

    def request(self, source: str) -> None:
        """An abort asked for from another thread (the station interface's abort button, ``source`` saying whose):
        noted like a signal, it stops the run at its next ``check`` (a phase's progress, the start of a phase),
        through the same bounded teardown."""
        self.received.append(source)

    def check(self) -> None:
        """Raise Aborted if a signal arrived while shielded (call where stopping is safe again)."""
        if self.received and not self.shielded and not self._raised:
            self._raised = True
            raise Aborted(self.reason or "aborted")

    def __enter__(self) -> AbortSignals:
        if threading.current_thread() is threading.main_thread():
            for number in (signal.SIGINT, signal.SIGTERM):
                self._previous[number] = signal.signal(number, self._handler)
        return self

    def __exit__(self, *exc: object) -> None:
        for number, previous in self._previous.items():
            signal.signal(number, previous)
        self._previous.clear()

    @contextmanager
    def shield(self) -> Iterator[None]:
        """A block that signals must not interrupt (the teardown, the final writes)."""
        before = self.shielded
        self.shielded = True
        try:
            yield
        finally:
            self.shielded = before


# -------------------------------------------------------------------------------------------- teardown
@dataclass(frozen=True)
class TeardownOutcome:
    ok: bool
    results: list[dict[str, Any]]  # [{device, ok, error}] in the order the devices were put safe
    timed_out: bool = False

    def summary(self) -> str:
        if self.timed_out:
            return "teardown did not finish in time"
        failed = [f"{r['device']}: {r['error']}" for r in self.results if not r["ok"]]
        return "teardown failed: " + "; ".join(failed) if failed else "teardown ok"


def bounded(call: Callable[[], Any], timeout_s: float, clock: Any = None) -> tuple[bool, Any, BaseException | None]:
    """Run ``call`` in a daemon thread; (finished, result, exception). With the station's ``clock`` the wait is
    a wait for the devices (``Clock.waiting``): the emulated world runs on for the worker meanwhile."""
    box: dict[str, Any] = {}

    def worker() -> None:
        try:
            box["result"] = call()
        except BaseException as error:  # noqa: BLE001 - reported to the caller
            box["error"] = error

    thread = threading.Thread(target=worker, name="tiptrack-teardown", daemon=True)
    thread.start()
    with clock.waiting() if clock is not None else nullcontext():
        thread.join(timeout_s)
    if thread.is_alive():
        return False, None, None
    return True, box.get("result"), box.get("error")


def teardown(station: Station, timeout_s: float = TEARDOWN_TIMEOUT_S) -> TeardownOutcome:
    """Every device safe in reverse order of set-up (``station.safe()``), then the station closed; bounded. The
    devices' state afterwards is the devices' to tell (on the emulated station, its backdoor's truth: tests)."""

    def both() -> list[dict[str, Any]]:
        report = station.safe()
        results = [{"device": r.device, "ok": bool(r.ok), "error": r.error} for r in report.results]
        closing = station.close()  # safe() again (idempotent), drivers closed, world stopped
        if closing is not None:
            for r in closing.results:
                if not r.ok and all(x["device"] != r.device or x["ok"] for x in results):
                    results.append({"device": r.device, "ok": False, "error": f"on close: {r.error}"})
        return results

    finished, results, error = bounded(both, timeout_s, station.clock)
    if not finished:
        return TeardownOutcome(False, [], timed_out=True)
    if error is not None:
        return TeardownOutcome(False, [{"device": "station", "ok": False, "error": f"{type(error).__name__}: {error}"}])
    return TeardownOutcome(all(r["ok"] for r in results), results)


# ------------------------------------------------------------------------------------------------ latch
class StationBroken(TipTrackError):
    """The station is latched broken: a teardown failed; re-home it before the next run."""


def default_state_dir(emulated: bool, out: Path | None) -> Path:
    if emulated and out is not None:
        return out / ".tiptrack-state"
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "tiptrack"


def latch_path(state_dir: Path, station_name: str) -> Path:
    safe_name = "".join(c if c.isalnum() or c in "-_." else "_" for c in station_name)
    return state_dir / f"{safe_name}.broken.json"


def read_latch(path: Path) -> dict[str, Any] | None:
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return {"reason": "unreadable latch file"}


def set_latch(path: Path, *, station: str, tool_serial: str, reason: str, results: list[dict[str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, json.dumps({"station": station, "since": utc_now(), "tool_serial": tool_serial,
                                   "reason": reason, "teardown": results}, indent=2) + "\n")


def refuse_if_broken(path: Path, station: str) -> None:
    latch = read_latch(path)
    if latch is not None:
        raise StationBroken(
            f"station {station!r} is latched broken since {latch.get('since')} ({latch.get('reason')}); "
            f"check it, then re-home it with `tiptrack rehome --station ...` (latch file {path})")


def clear_latch(path: Path) -> bool:
    try:
        path.unlink()
        return True
    except FileNotFoundError:
        return False
