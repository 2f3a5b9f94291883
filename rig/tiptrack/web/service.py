"""What the station interface does: start a run through the runner shared with ``tiptrack run``
(tiptrack.run.runner), abort it through the runner's bounded teardown, re-home the station, and hold the
engineer's choice of phases and limits for the next runs. One run at a time; the run works in a thread of its
own, which the emulated world then waits for (the host gate)."""

from __future__ import annotations

import dataclasses
import logging
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tiptrack.errors import InputError, TipTrackError
from tiptrack.limits import load_limits
from tiptrack.run.registry import default_registry
from tiptrack.run.rehome import rehome_station
from tiptrack.run.runner import Runner, RunSettings, check_tool_serial, select_phases
from tiptrack.station.protocol import Station, StationOpener
from tiptrack.web.live import LiveRun, Verdict
from tiptrack.web.operator import WebOperator

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class StationSettings:
    """The server's: every run starts from ``base`` (station, out, seed, phases, limits, operator, ...) with
    the run's serial and who started it."""

    base: RunSettings
    users_file: Path | None = None


@dataclass
class Sequence:
    phases: tuple[str, ...] | None
    limits: Path | None
    changed_by: str | None = None
    history: list[dict[str, Any]] = field(default_factory=list)


class StationService:
    def __init__(self, settings: StationSettings, open_station: StationOpener) -> None:
        self.settings = settings
        self.open_station = open_station
        self.registry = default_registry()
        self.sequence = Sequence(settings.base.phases, settings.base.limits)
        self.live: LiveRun | None = None
        self.operator: WebOperator | None = None
        self.runner: Runner | None = None
        self.thread: threading.Thread | None = None
        self.rehoming = False
        self._lock = threading.Lock()

    @property
    def out(self) -> Path:
        return self.settings.base.out

    @property
    def busy(self) -> bool:
        return self.rehoming or (self.thread is not None and self.thread.is_alive())

    @property
    def web_answers(self) -> bool:
        return self.settings.base.operator == "web"

    def phase_names(self) -> list[str]:
        return select_phases(self.registry, self.sequence.phases, self.settings.base.skip)

    # ------------------------------------------------------------------------------------------- runs
    def start(self, serial: str, by: str, resume: bool = False) -> LiveRun:
        """Start the run of ``serial`` (``resume``: continue its ABORTED, ERROR or INCONCLUSIVE run, as ``tiptrack
        run --resume``); InputError for a bad serial, a run in progress, or an existing run without ``resume``."""
        serial = (serial or "").strip()
        try:
            check_tool_serial(serial)
        except InputError:
            raise InputError("a tool serial is 'TT-' and six digits, e.g. TT-000123", where="serial",
                             value=serial) from None
        with self._lock:
            if self.busy:
                raise InputError("the station is busy (a run or a re-homing is in progress)", where="serial",
                                 value=serial)
            settings = dataclasses.replace(self.settings.base, tool_serial=serial, operator_name=by,
                                           phases=None if resume else self.sequence.phases,
                                           limits=self.sequence.limits, resume=resume)
            operator = WebOperator()
            live = LiveRun(serial, settings.out / serial / "record.json", by)
            operator.on_change = live.bump
            runner = Runner(settings, self.registry, self._opener(operator), live)
            prepared = runner.prepare()  # bad input is the request's error, before anything moves
            self.live, self.operator, self.runner = live, operator, runner
            self.thread = threading.Thread(target=self._run, args=(runner, live, prepared), name=f"run-{serial}", daemon=True)
            self.thread.start()
        return live

    def _opener(self, operator: WebOperator) -> StationOpener:
        opener, web = self.open_station, self.web_answers

        def open_with_web_operator(config: Any, **kwargs: Any) -> Station:
            if web:
                kwargs["person"] = operator
            station = opener(config, **kwargs)
            operator.clock = station.clock  # a prompt's timeout is run time on the station's clock
            return station

        return open_with_web_operator

    def _run(self, runner: Runner, live: LiveRun, prepared: Any) -> None:
        root = logging.getLogger("tiptrack")
        root.addHandler(live.handler)
        try:
            outcome = runner.run(prepared)
            failed = [m for m in outcome.record.measurements if m.get("outcome") == "FAIL"]
            live.finish(Verdict(outcome.outcome, outcome.reason, failed,
                                report=(runner.folder / "report.html").is_file()))
        except Exception as error:  # noqa: BLE001 - the verdict says it; the run's own record has the rest
            logger.exception("the run of %s could not run", live.serial)
            live.finish(Verdict("ERROR", f"{type(error).__name__}: {error}"))
        finally:
            root.removeHandler(live.handler)

    def abort(self, by: str, source: str | None = None) -> None:
        """Abort the run in progress: the record's reason is ``aborted by SOURCE`` (default: ``BY at the station
        interface``)."""
        runner, operator = self.runner, self.operator
        if runner is None or not self.busy or self.rehoming:
            raise InputError("no run is in progress", where="abort", value=by)
        reason = source or f"{by} at the station interface"
        if self.live is not None:
            self.live.aborting = reason
            self.live.bump()
        runner.abort(reason)
        if operator is not None:
            operator.abort(f"aborted by {reason}")

    def wait_idle(self, timeout_s: float) -> bool:
        thread = self.thread
        if thread is not None:
            thread.join(timeout_s)
        return not self.busy

    # ---------------------------------------------------------------------------------------- rehome
    def rehome(self, by: str) -> list[str]:
        with self._lock:
            if self.busy:
                raise InputError("the station is busy (a run or a re-homing is in progress)", where="rehome",
                                 value=by)
            self.rehoming = True
        try:
            base = self.settings.base
            logger.info("re-homing station %s, asked by %s at the station interface", base.station, by)
            report = rehome_station(base.station, out=base.out, state_dir=base.state_dir,
                                    open_station=self.open_station, seed=base.seed)
            return report.lines + ["station re-homed; latch cleared" if report.ok
                                   else "re-homing failed; the station stays latched broken"]
        except TipTrackError as error:
            return [f"re-homing failed: {error}"]
        finally:
            self.rehoming = False

    # ------------------------------------------------------------------------------------ sequence
    def change_sequence(self, phases: str, limits: str, by: str) -> None:
        """The engineer's: the phases (comma-separated, empty: the production sequence) and the limits file
        (empty: the shipped one) of the next runs. InputError naming the field and value if bad."""
        chosen = tuple(p.strip() for p in phases.split(",") if p.strip()) or None
        select_phases(self.registry, chosen, self.settings.base.skip)
        path = Path(limits.strip()) if limits.strip() else None
        load_limits(path)
        with self._lock:
            if self.busy:
                raise InputError("the sequence is changed between runs, not during one", where="phases", value=phases)
            self.sequence.history.append({"by": by, "phases": list(chosen) if chosen else None,
                                          "limits": str(path) if path else None})
            self.sequence.phases, self.sequence.limits, self.sequence.changed_by = chosen, path, by
        logger.info("sequence changed by %s: phases %s, limits %s", by, chosen or "(production)", path or "(shipped)")
