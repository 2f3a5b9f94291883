"""The production run: checks every input before anything moves (the limits file, the station's calibration
certificates and the tool's part number among them), then opens the station and runs the selected phases in order,
each judged by its limits from the run's limits file, rewriting ``record.json`` at every phase boundary, and ends
every path (pass, failed limit, device fault, Ctrl-C, SIGTERM) in the bounded teardown. Then the outputs:
``calibration.yaml``, ``report.html`` and the results-database row. A failed output is an ERROR, never a silent PASS.

Resume (``--resume``): an ABORTED or ERROR run in ``DIR/SN`` (or one left RUNNING by a process that died)
continues with the same phase selection; phases that completed (PASS or FAIL) keep their results, the others
run again, a resumable phase from its last checkpoint. Without ``--resume`` an existing run folder is refused.
"""

from __future__ import annotations

import json
import logging
import os
import re
import socket
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from tiptrack.devices.errors import OperatorStop
from tiptrack.errors import InputError, TipTrackError
from tiptrack.limits import LimitsFile, PhaseLimits, UndeclaredLimit, load_limits
from tiptrack.logs import run_log
from tiptrack.operators import parse_operator
from tiptrack.records.atomic import write_atomic
from tiptrack.records.calibration_file import Calibration, build_document, load_calibration, write_calibration
from tiptrack.records.jsonable import to_jsonable
from tiptrack.records.measurements import Measurement, measurement_from_dict
from tiptrack.records.raw import PhaseSink, RawStore, load_checkpoint
from tiptrack.records.record import (
    COMPLETED_PHASE_OUTCOMES,
    Attempt,
    PhaseEntry,
    RunRecord,
    close_stale,
    load_record,
    process_alive,
    utc_now,
)
from tiptrack.records.report import write_report
from tiptrack.records.results_db import check_url, store_run
from tiptrack.records.results_migrate import redact
from tiptrack.run.phases import Aborted, Phase, PhaseContext
from tiptrack.run.safety import (
    AbortSignals,
    StationBroken,
    default_state_dir,
    latch_path,
    refuse_if_broken,
    set_latch,
    teardown,
)
from tiptrack.run.sentinel import start_sentinel, stop_sentinel
from tiptrack.run.software import software_info
from tiptrack.run.traceability import Product, check_calibration, check_resumed, traceability, utc_today
from tiptrack.station.config import StationConfig, load_station
from tiptrack.station.protocol import Station, StationOpener
from tiptrack.station.unit_profile import UnitProfile, load_unit_profile, refuse_on_hardware

logger = logging.getLogger(__name__)
TOOL_SERIAL_PATTERN = re.compile(r"^TT-[0-9]{6}$")
EXIT_CODES = {"PASS": 0, "FAIL": 1, "ERROR": 2, "ABORTED": 2, "INCONCLUSIVE": 3}


class RunUi(Protocol):
    """What the runner tells the operator (the CLI's rich display; tests pass a silent one)."""

    def start(self, phases: list[tuple[str, str]]) -> None: ...
    def phase_started(self, name: str) -> None: ...
    def phase_progress(self, name: str, fraction: float, message: str) -> None: ...
    def phase_ended(self, name: str, outcome: str) -> None: ...
    def note(self, message: str) -> None: ...
    def prompting(self, active: bool) -> None:
        """An operator prompt is shown (True) or answered (False): a live display makes room for it."""
    def stop(self) -> None: ...


class SilentUi:
    def start(self, phases: list[tuple[str, str]]) -> None: ...
    def phase_started(self, name: str) -> None: ...
    def phase_progress(self, name: str, fraction: float, message: str) -> None: ...
    def phase_ended(self, name: str, outcome: str) -> None: ...
    def note(self, message: str) -> None: ...
    def prompting(self, active: bool) -> None: ...
    def stop(self) -> None: ...


@dataclass(frozen=True)
class RunSettings:
    tool_serial: str
    out: Path
    station: str = "emulated"
    seed: int | None = None
    speed: float | None = None
    phases: tuple[str, ...] | None = None  # None: the production sequence
    skip: tuple[str, ...] = ()
    resume: bool = False
    operator_name: str = ""  # who runs it (the record's ``operator``)
    operator: str | None = None  # who answers the prompts: terminal, emulated, emulated:SOCKET (None: the station's)
    db_url: str | None = None  # the central results database (the run is always stored in DIR/results.sqlite)
    calibration_in: Path | None = None
    state_dir: Path | None = None
    teardown_timeout_s: float = 60.0
    backdoor: Path | None = None  # emulated station: serve the backdoor (truth, faults) on this Unix socket
    limits: Path | None = None  # the limits file (None: the shipped one)
    product: Product = field(default_factory=Product)  # part number, revision, batch, slot (None: not given)
    unit: str | None = None  # emulated station: a unit profile, shipped name or file (None: the unit as drawn)


@dataclass
class RunOutcome:
    outcome: str
    reason: str | None
    folder: Path
    record: RunRecord
    exit_code: int = 2
    outputs: dict[str, str] = field(default_factory=dict)


MERGED_SECTIONS = ("thermal",)  # sections several phases contribute to (soak and ramp); the others are replaced


def merge_sections(target: dict[str, Any], new: dict[str, Any]) -> dict[str, Any]:
    for key, section in (new or {}).items():
        if key in MERGED_SECTIONS and isinstance(target.get(key), dict) and isinstance(section, dict):
            target[key] = {**target[key], **section}
        else:
            target[key] = section
    return target


def check_tool_serial(serial: str) -> str:
    if not TOOL_SERIAL_PATTERN.match(serial):
        raise InputError("a tool serial is 'TT-' and six digits, e.g. TT-000123", where="--tool-serial", value=serial)
    return serial


def select_phases(registry: list[Phase], phases: tuple[str, ...] | None, skip: tuple[str, ...]) -> list[str]:
    names = [p.name for p in registry]
    for option, chosen in (("--phases", phases or ()), ("--skip", skip)):
        unknown = [n for n in chosen if n not in names]
        if unknown:
            raise InputError(f"unknown phase; the phases are: {', '.join(names)}", where=option, value=unknown[0])
    wanted = set(phases) if phases else {p.name for p in registry if p.default}
    return [n for n in names if n in wanted and n not in skip]


def _station_record(config: StationConfig, unit: UnitProfile | None = None) -> dict[str, Any]:
    """The validated station file, and its ``id`` for records (``station_id``, or its name); with a unit profile
    (emulated), ``unit_profile``: its name, description, file and SHA-256 (what limit sample the result is of)."""
    record = {**config.model_dump(mode="json"), "id": config.identity}
    if unit is not None:
        record["unit_profile"] = unit.record()
    return to_jsonable(record)


def _recorded_unit(record: RunRecord) -> UnitProfile | None:
    """A resumed run's unit profile: the one its record names (None: none)."""
    recorded = (record.station or {}).get("unit_profile")
    if not recorded:
        return None
    return load_unit_profile(Path(recorded["source"]) if recorded.get("source") else str(recorded["name"]))


def check_declared(limits: PhaseLimits, measurements: list[dict[str, Any]]) -> None:
    """Every measurement a phase judges against a limit is one its limits file declares (UndeclaredLimit if not:
    a limit in a phase's code that the file does not hold)."""
    for m in measurements:
        if (m.get("low") is not None or m.get("high") is not None) and limits.declaring(str(m.get("name"))) is None:
            raise UndeclaredLimit(f"phase {limits.phase!r} judged {m.get('name')!r} against a limit "
                                  f"(low {m.get('low')}, high {m.get('high')}) that the limits file {limits.source} "
                                  "does not declare")


class Runner:
    """The run of one tool: ``open_station`` opens the station (the factory's, handed in by the command line)."""

    def __init__(self, settings: RunSettings, registry: list[Phase], open_station: StationOpener,
                 ui: RunUi | None = None) -> None:
        self.settings = settings
        self.registry = registry
        self.open_station = open_station
        self.ui = ui or SilentUi()
        self.folder = settings.out / settings.tool_serial
        self.unit: UnitProfile | None = None  # the emulated unit's profile (set by _prepare)
        self.record_path = self.folder / "record.json"
        self.phase_dir = self.folder / "phases"
        self.state_dir = self.folder / "state"
        self.signals = AbortSignals()
        self._current_phase: str | None = None  # the phase running now (for the prompts' record)
        self._stored: dict[str, Any] | None = None  # the record as the results database got it

    def abort(self, source: str) -> None:
        """Stop the run from another thread (the station interface): ABORTED at its next check, through the
        bounded teardown, as Ctrl-C does; the record's reason is ``aborted by <source>``."""
        self.signals.request(source)

    # ---------------------------------------------------------------------------------------- preparation
    def _prepare(self) -> tuple[StationConfig, RunRecord, Calibration | None, Path, LimitsFile]:
        """Every check that can fail on bad input, before anything moves."""
        s = self.settings
        check_tool_serial(s.tool_serial)
        config = load_station(s.station)
        if s.operator is not None:
            parse_operator(s.operator)
        if not config.emulated and (s.seed is not None or s.speed is not None or s.backdoor is not None):
            raise InputError("--seed, --speed and --backdoor apply to the emulated station only", where="--station",
                             value=s.station)
        if s.unit is not None and not config.emulated:
            refuse_on_hardware(config.name, s.unit)
        self.unit = load_unit_profile(s.unit) if s.unit is not None else None
        limits = load_limits(s.limits)
        calibration = load_calibration(s.calibration_in) if s.calibration_in is not None else None
        if calibration is not None and calibration.tool_serial != s.tool_serial:
            raise InputError(f"is for tool {calibration.tool_serial}, not {s.tool_serial}",
                             where=str(s.calibration_in), value=calibration.tool_serial)
        if s.db_url:
            check_url(s.db_url)
        selection = select_phases(self.registry, s.phases, s.skip)
        latch = latch_path(s.state_dir or default_state_dir(config.emulated, s.out), config.name)
        refuse_if_broken(latch, config.name)
        if s.resume:
            record = self._resume_record(selection, config, limits)
        else:
            software = software_info()
            trace = traceability(config, s.product, operator=s.operator_name, software=software, limits=limits,
                                 today=utc_today())
            if self.folder.exists():
                raise InputError("a run of this tool is already here; use --resume to continue it, or another --out",
                                 where="--out", value=str(self.folder))
            record = RunRecord(
                tool_serial=s.tool_serial, operator=s.operator_name, station=_station_record(config, self.unit),
                software=software, selection=selection, seed=s.seed,
                phases=[PhaseEntry(p.name, "NOT_RUN" if p.name in selection else "SKIPPED", resumable=p.resumable)
                        for p in self.registry],
                timestamps={"created": utc_now(), "started": None, "ended": None},
                calibration_input=str(s.calibration_in) if s.calibration_in else None,
                operator_kind=s.operator or ("emulated" if config.emulated else "terminal"),
                limits=limits.provenance(), traceability=trace.to_json(), unit=trace.unit(s.tool_serial),
            )
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            self.phase_dir.mkdir(exist_ok=True)
            self.state_dir.mkdir(exist_ok=True)
        except OSError as error:
            raise InputError(f"cannot create the run folder ({error.strerror})", where="--out",
                             value=str(self.folder)) from None
        return config, record, calibration, latch, limits

    @property
    def local_db_url(self) -> str:
        """The station's own results database, which every run is committed to first."""
        return f"sqlite:///{(self.settings.out / 'results.sqlite').resolve()}"

    def _resume_record(self, selection: list[str], config: StationConfig, limits: LimitsFile) -> RunRecord:
        s = self.settings
        if not self.record_path.is_file():
            raise InputError("there is no run to resume here (no record.json)", where="--resume",
                             value=str(self.folder))
        record = load_record(self.record_path)
        if record.outcome == "RUNNING":
            alive = [a for a in record.attempts if a.outcome == "RUNNING" and process_alive(a.pid, a.host)]
            if alive:
                raise InputError(f"the run is still in progress (pid {alive[0].pid} on {alive[0].host})",
                                 where="--resume", value=str(self.folder))
            close_stale(record, "the run process ended without closing its record (found on --resume)")
        if record.outcome not in ("ABORTED", "ERROR", "INCONCLUSIVE"):
            raise InputError(f"the run here finished with {record.outcome}; only an ABORTED, ERROR or INCONCLUSIVE run "
                             "can be resumed (use another --out for a new run)", where="--resume",
                             value=str(self.folder))
        if record.tool_serial != s.tool_serial:
            raise InputError("the record is for another tool", where="--resume", value=record.tool_serial)
        if (s.phases is not None or s.skip) and selection != record.selection:
            raise InputError(f"a resumed run keeps its phase selection ({', '.join(record.selection)}); "
                             "leave out --phases/--skip", where="--resume", value=selection)
        if s.seed is not None and record.seed is not None and s.seed != record.seed:
            raise InputError(f"the run was started with --seed {record.seed}", where="--seed", value=s.seed)
        recorded_unit = (record.station or {}).get("unit_profile")
        if self.unit is not None and (recorded_unit or {}).get("name") != self.unit.name:
            raise InputError(f"the run was started with unit profile "
                             f"{(recorded_unit or {}).get('name') or '(none)'}", where="--unit", value=s.unit)
        started = record.limits
        if started and started.get("sha256") != limits.sha256:
            raise InputError(f"the run was judged by the limits file {started.get('path')} (version "
                             f"{started.get('version')}, sha256 {started.get('sha256')}); a resumed run keeps it: "
                             "pass that file with --limits", where="--limits", value=str(limits.path))
        check_resumed(record.traceability, s.product)
        due = check_calibration(config, utc_today())  # still in calibration now
        record.limits = limits.provenance()
        if record.traceability:
            record.traceability["calibration_due"] = due
        return record

    # ------------------------------------------------------------------------------------------- helpers
    def _save(self, record: RunRecord) -> None:
        record.save(self.record_path)

    def _phase_file(self, name: str) -> Path:
        return self.phase_dir / f"{name}.json"

    def _load_phase_data(self, record: RunRecord) -> dict[str, dict[str, Any]]:
        data: dict[str, dict[str, Any]] = {}
        for entry in record.phases:
            path = self._phase_file(entry.name)
            if entry.outcome in COMPLETED_PHASE_OUTCOMES and path.is_file():
                data[entry.name] = json.loads(path.read_text())
        return data

    # ----------------------------------------------------------------------------------------------- run
    def prepare(self) -> tuple[StationConfig, RunRecord, Calibration | None, Path, LimitsFile]:
        """Every check that can fail on bad input (InputError, StationBroken), before anything moves: for a
        caller that reports them before it hands the run to another thread (the station interface)."""
        return self._prepare()

    def run(self, prepared: tuple[StationConfig, RunRecord, Calibration | None, Path, LimitsFile] | None = None
            ) -> RunOutcome:
        """Check the inputs (unless ``prepare()`` did: ``prepared``), then run with everything the package logs
        (the drivers' wire trace included) in ``DIR/SERIAL/run.log``, appended to by a resumed run."""
        config, record, calibration_in, latch, limits = prepared if prepared is not None else self._prepare()
        with run_log(self.folder / "run.log"):
            logger.info("run of %s on station %r: phases %s%s", record.tool_serial, config.name,
                        ", ".join(record.selection), " (resumed)" if self.settings.resume else "")
            logger.info("limits file %s: version %s, sha256 %s", record.limits.get("path"),
                        record.limits.get("version"), record.limits.get("sha256"))
            outcome = self._run(config, record, calibration_in, latch, limits)
            logger.info("run of %s ended %s%s", record.tool_serial, outcome.outcome,
                        f": {outcome.reason}" if outcome.reason else "")
        return outcome

    def _run(self, config: StationConfig, record: RunRecord, calibration_in: Calibration | None,
             latch: Path, limits: LimitsFile) -> RunOutcome:
        s = self.settings
        resumed = s.resume
        record.attempts.append(Attempt(pid=os.getpid(), host=socket.gethostname(), start=utc_now(), resumed=resumed))
        record.outcome, record.reason = "RUNNING", None
        record.timestamps["started"] = record.timestamps.get("started") or utc_now()
        record.timestamps["ended"] = None
        for entry in record.phases:  # what a resumed run will do again
            if entry.name in record.selection and entry.outcome not in COMPLETED_PHASE_OUTCOMES:
                entry.outcome, entry.end = "NOT_RUN", None
        self._save(record)
        sentinel = start_sentinel(self.record_path, os.getpid())
        phase_data = self._load_phase_data(record)
        context = PhaseContext(station=None, seed=s.seed if s.seed is not None else record.seed,
                               tool_serial=s.tool_serial, limits=limits)
        provenance: dict[str, str] = {}
        if calibration_in is not None:
            for name, section in calibration_in.sections().items():
                context.calibration[name] = section
                provenance[name] = f"input {calibration_in.path}"
        for name, data in phase_data.items():
            merge_sections(context.calibration, data.get("calibration") or {})
            for key in data.get("calibration") or {}:
                provenance[key] = name
        raw = RawStore(self.folder / "raw")
        station: Station | None = None
        teardown_note: str | None = None
        outputs: dict[str, str] = {}
        try:
            with self.signals:
                kept = [e.name for e in record.phases if e.name in record.selection and e.outcome in COMPLETED_PHASE_OUTCOMES]
                self.ui.start([(p.name, p.title) for p in self.registry if p.name in record.selection and p.name not in kept])
                if kept:
                    self.ui.note(f"resuming: kept from the interrupted run: {', '.join(kept)}")
                self.ui.note(f"limits: version {record.limits.get('version')} ({record.limits.get('path')})")
                try:
                    station = self._open_station(config, record)
                    context.station = station
                    self._run_phases(record, station, context, raw, phase_data, provenance)
                except (Aborted, OperatorStop) as abort:
                    self._finish_aborted(record, str(abort))
                except (TipTrackError, OSError) as error:
                    self._finish_error(record, f"{type(error).__name__}: {error}")
                except Exception as error:  # noqa: BLE001 - an unexpected failure is an ERROR with its reason
                    self._finish_error(record, f"unexpected {type(error).__name__}: {error}")
                finally:
                    with self.signals.shield():
                        if station is not None:
                            self.ui.note("teardown: every device to its safe state (reverse order of set-up)")
                            outcome = teardown(station, s.teardown_timeout_s)
                            record.station["teardown"] = outcome.results
                            if not outcome.ok:
                                teardown_note = outcome.summary()
                                set_latch(latch, station=config.name, tool_serial=s.tool_serial,
                                          reason=teardown_note, results=outcome.results)
                                self._escalate(record, f"{teardown_note}; station latched broken ({latch})")
                        raw.close()
                with self.signals.shield():
                    if self.signals.received and record.outcome in ("PASS", "FAIL", "INCONCLUSIVE", "RUNNING"):
                        self._finish_aborted(record, self.signals.reason or "aborted")
                    if record.outcome == "RUNNING":
                        self._conclude(record)
                    record.timestamps["ended"] = utc_now()
                    outputs = self._write_outputs(record, phase_data, provenance, config)
        finally:
            record.timestamps["ended"] = record.timestamps.get("ended") or utc_now()
            for attempt in record.attempts:
                if attempt.pid == os.getpid() and attempt.outcome == "RUNNING":
                    attempt.outcome, attempt.end = record.outcome, utc_now()
            if self._stored is None or record.to_json() != self._stored:  # unchanged: keep the hash stored
                self._save(record)
            stop_sentinel(sentinel)
            self.ui.stop()
        return RunOutcome(record.outcome, record.reason, self.folder, record, EXIT_CODES[record.outcome], outputs)

    def _open_station(self, config: StationConfig, record: RunRecord) -> Station:
        s = self.settings
        self.ui.note(f"opening station {config.name!r}")

        def log_prompt(entry: dict[str, Any]) -> None:
            record.log_prompt(self._current_phase, entry)
            self._save(record)
            self.ui.prompting(entry["outcome"] == "asked")

        kwargs: dict[str, Any] = {"require_ok": False, "operator": s.operator, "tool_serial": s.tool_serial,
                                  "prompt_log": log_prompt}
        if config.emulated:
            kwargs.update(seed=s.seed if s.seed is not None else 1, speed=s.speed)
            unit = self.unit if self.unit is not None else _recorded_unit(record)
            if unit is not None:
                kwargs["unit"] = unit
        return self.open_station(config, **kwargs)

    def _run_phases(self, record: RunRecord, station: Station, context: PhaseContext, raw: RawStore,
                    phase_data: dict[str, dict[str, Any]], provenance: dict[str, str]) -> None:
        for phase in self.registry:
            entry = record.phase(phase.name)
            if phase.name not in record.selection or entry.outcome in COMPLETED_PHASE_OUTCOMES:
                continue
            self.signals.check()  # an abort asked for between two phases stops here
            devices = {"imu": station.imu, "turntable": station.table, "chamber": station.chamber,
                       "stage": station.stage, "cameras": station.cameras}
            missing = [d for d in phase.needs if devices[d] is None]
            if missing:
                raise TipTrackError(f"phase {phase.name!r} needs the station's {', '.join(missing)}")
            measurements = self._run_one(record, entry, phase, station, context, raw, phase_data, provenance)
            failed = [m for m in measurements if m.failed]
            if failed and (phase.stop_on_fail or any(m.abort for m in failed)):
                record.outcome = "FAIL"
                record.reason = (f"phase {phase.name} failed {failed[0].name!r} "
                                 f"({failed[0].value!r} {failed[0].unit}); the later phases were not run")
                return

    def _run_one(self, record: RunRecord, entry: PhaseEntry, phase: Phase, station: Station, context: PhaseContext,
                 raw: RawStore, phase_data: dict[str, dict[str, Any]], provenance: dict[str, str]) -> list[Measurement]:
        checkpoint_path = self.state_dir / f"{phase.name}.checkpoint.json"
        resume_from = load_checkpoint(checkpoint_path) if phase.resumable else None
        entry.outcome, entry.start, entry.end, entry.reason = "RUNNING", utc_now(), None, None
        entry.attempts += 1
        entry.resumed_from_checkpoint = resume_from is not None
        self._save(record)
        logger.info("phase %s started%s", phase.name, " (from its checkpoint)" if resume_from is not None else "")
        self.ui.phase_started(phase.name)
        raw.event("_run/phases", phase=phase.name, event="start", resumed=resume_from is not None, t=entry.start)
        sink = PhaseSink(raw, phase.name, checkpoint_path)
        clock_start = station.clock.now_ns()

        def progress(fraction: float, message: str) -> None:
            self.signals.check()
            self.ui.phase_progress(phase.name, fraction, message)

        context.phase, context.raw_sink = phase.name, sink
        self._current_phase = phase.name
        try:
            config = phase.make_config(context)
            result = phase.call(station, config, progress, raw_sink=sink, resume_from=resume_from)
            produced = list(result.to_record() or [])
            check_declared(context.limits.phase(phase.name), produced)
            measurements = [measurement_from_dict(m, phase.name) for m in produced]
            calibration = to_jsonable(result.to_calibration()) if hasattr(result, "to_calibration") else {}
            report = to_jsonable(result.to_report()) if hasattr(result, "to_report") else {}
        except BaseException as error:
            stopped = isinstance(error, (Aborted, KeyboardInterrupt, OperatorStop))
            entry.outcome = "ABORTED" if stopped else "ERROR"
            entry.reason = str(error) if isinstance(error, (Aborted, OperatorStop)) else f"{type(error).__name__}: {error}"
            entry.end = utc_now()
            entry.run_time_s = (station.clock.now_ns() - clock_start) * 1e-9
            logger.warning("phase %s %s: %s", phase.name, entry.outcome, entry.reason)
            self.ui.phase_ended(phase.name, entry.outcome)
            raise
        raw.sync()
        context.results[phase.name] = result
        merge_sections(context.calibration, calibration or {})
        for key in calibration or {}:
            provenance[key] = phase.name
        phase_data[phase.name] = {"measurements": [m.to_json() for m in measurements],
                                  "calibration": calibration, "report": report}
        write_atomic(self._phase_file(phase.name), json.dumps(phase_data[phase.name], allow_nan=False) + "\n")
        record.set_measurements(phase.name, measurements)
        entry.outcome = ("FAIL" if any(m.failed for m in measurements) else
                         "INCONCLUSIVE" if any(m.outcome == "INCONCLUSIVE" for m in measurements) else "PASS")
        entry.end = utc_now()
        entry.run_time_s = (station.clock.now_ns() - clock_start) * 1e-9
        raw.event("_run/phases", phase=phase.name, event="end", outcome=entry.outcome, t=entry.end)
        self._save(record)
        logger.info("phase %s %s (%d measurements, %.1f s of run time)", phase.name, entry.outcome, len(measurements),
                    entry.run_time_s)
        self.ui.phase_ended(phase.name, entry.outcome)
        return measurements

    # -------------------------------------------------------------------------------------------- outcome
    def _close_running(self, record: RunRecord, outcome: str, reason: str) -> None:
        for entry in record.phases:
            if entry.outcome == "RUNNING":
                entry.outcome, entry.end, entry.reason = outcome, utc_now(), reason

    def _finish_aborted(self, record: RunRecord, reason: str) -> None:
        self._close_running(record, "ABORTED", reason)
        running = next((p.name for p in record.phases if p.outcome == "ABORTED" and p.reason == reason), None)
        record.outcome = "ABORTED"
        record.reason = reason + (f" during phase {running}" if running else "")

    def _finish_error(self, record: RunRecord, reason: str) -> None:
        self._close_running(record, "ERROR", reason)
        failed = next((p.name for p in record.phases if p.outcome == "ERROR" and p.reason == reason), None)
        record.outcome = "ERROR"
        record.reason = (f"phase {failed}: " if failed else "") + reason

    def _escalate(self, record: RunRecord, reason: str) -> None:
        """A teardown or output failure: the run is at least an ERROR, keeping an earlier reason."""
        if record.outcome in ("RUNNING", "PASS", "FAIL", "INCONCLUSIVE"):
            record.outcome = "ERROR"
        record.reason = f"{record.reason}; {reason}" if record.reason else reason

    def _conclude(self, record: RunRecord) -> None:
        outcomes = [p.outcome for p in record.phases if p.name in record.selection]
        if "ERROR" in outcomes:
            record.outcome = "ERROR"
        elif "ABORTED" in outcomes:
            record.outcome = "ABORTED"
        elif "FAIL" in outcomes:
            record.outcome = "FAIL"
            failed = [m for m in record.measurements if m["outcome"] == "FAIL"]
            record.reason = f"{len(failed)} measurement(s) outside their limits" + (
                f", first: {failed[0]['phase']}: {failed[0]['name']}" if failed else "")
        elif "NOT_RUN" in outcomes:
            record.outcome = "ERROR"
            record.reason = "phases were left unrun: " + ", ".join(
                p.name for p in record.phases if p.outcome == "NOT_RUN")
        elif "INCONCLUSIVE" in outcomes:
            record.outcome = "INCONCLUSIVE"
            unsure = [m for m in record.measurements if m["outcome"] == "INCONCLUSIVE"]
            record.reason = (f"{len(unsure)} measurement(s) within their uncertainty of a limit: retest the tool "
                             f"(`tiptrack run --resume` runs the inconclusive phases again)"
                             + (f", first: {unsure[0]['phase']}: {unsure[0]['name']}" if unsure else ""))
        else:
            record.outcome = "PASS"

    def _write_outputs(self, record: RunRecord, phase_data: dict[str, dict[str, Any]],
                       provenance: dict[str, str], config: Any) -> dict[str, str]:
        outputs: dict[str, str] = {}
        s = self.settings
        for attempt in record.attempts:
            if attempt.pid == os.getpid() and attempt.outcome == "RUNNING":
                attempt.outcome, attempt.end = record.outcome, utc_now()
        sections: dict[str, Any] = {}
        for phase in self.registry:  # in phase order, so that a later phase's section wins
            if phase.name in phase_data:
                merge_sections(sections, phase_data[phase.name].get("calibration") or {})
        if s.calibration_in is not None:
            for key, value in load_calibration(s.calibration_in).sections().items():
                sections.setdefault(key, value)
        steps = []
        if sections:
            def calibration() -> None:
                document = build_document(tool_serial=s.tool_serial, created=utc_now(), software=record.software,
                                          station=config.name, operator=s.operator_name, sections=sections,
                                          provenance=provenance)
                write_calibration(self.folder / "calibration.yaml", document)
                outputs["calibration"] = str(self.folder / "calibration.yaml")
            steps.append(("calibration.yaml", calibration))
        outputs["record"] = str(self.record_path)
        outputs["raw"] = str(self.folder / "raw")

        def report() -> None:
            record.outputs = {**outputs, "report": str(self.folder / "report.html")}
            write_report(self.folder / "report.html", record.to_json(), phase_data)
            outputs["report"] = str(self.folder / "report.html")

        def database() -> None:
            # the record is saved as stored, so that the database's hash of record.json is the file's
            named = {"database": self.local_db_url, **({"central_database": redact(s.db_url)} if s.db_url else {})}
            record.outputs = {**outputs, **named}
            self._save(record)
            self._stored = record.to_json()
            result = store_run(self.local_db_url, self._stored, str(self.record_path), central_url=s.db_url)
            outputs.update(named)
            if result.central_error is not None:
                self.ui.note(f"central results database {result.central} not reached ({result.central_error}); "
                             f"the run is marked pending: `tiptrack results sync --db URL --from {s.out}` uploads it")

        steps += [("report.html", report), ("results database", database)]
        rendered: tuple[str, str | None] | None = None
        for name, step in steps:
            try:
                step()
                if name == "report.html":
                    rendered = (record.outcome, record.reason)
            except Exception as error:  # noqa: BLE001 - a failed output is an ERROR, never a silent PASS
                self._escalate(record, f"could not write the {name}: {type(error).__name__}: {error}")
        if rendered is not None and rendered != (record.outcome, record.reason):
            try:  # the database failed after the report was written: the report must not say PASS
                report()
            except Exception:  # noqa: BLE001 - already an ERROR with its reason
                pass
        record.outputs = outputs
        return outputs


def run_production(settings: RunSettings, registry: list[Phase], open_station: StationOpener,
                   ui: RunUi | None = None) -> RunOutcome:
    """Check the inputs, run, write the outputs. InputError/StationBroken before anything moves."""
    return Runner(settings, registry, open_station, ui).run()


__all__ = ["RunOutcome", "RunSettings", "Runner", "StationBroken", "check_tool_serial", "run_production",
           "select_phases"]
