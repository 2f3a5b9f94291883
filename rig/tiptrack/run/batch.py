"""A batch: many tools on the multi-slot fixture of one station (``tiptrack run --batch FILE``).

The batch file names the units and their slots (the station file's ``slots``), as a YAML list or a serial range:

    batch: LOT-0042                      # the batch id (default: the file's name, or the range)
    units:
      - {serial: TT-000101, slot: "1"}
      - {serial: TT-000102, slot: "2", unit: noisy-gyro-x}   # emulated station: the slot's unit profile
    # or: range: TT-000101..TT-000108    (slots in the station file's order)

or the range itself as the argument (``--batch TT-000101..TT-000108``). The table and chamber phases (every phase
that needs neither the stage nor the cameras: self-check, IMU noise, IMU calibration, the thermal cycle, soak and
ramp, the table and chamber checks) run once for the batch, every
slot's IMU recorded through its own driver (tiptrack.run.batch_tape: the lead pass and the replays); then every
unit's run is the runner's, one tool after the other, with its shared phases answered from its own recording and
its own phases (tip calibration, registration, accuracy trial) live on the station with its slot's IMU. Each unit
gets its record, calibration file, report and results-database row (traceability: the batch and the slot); the
batch folder ``DIR/batch-ID/batch.json`` lists units, slots, verdicts and the station time.

A unit whose IMU stops answering is ERROR alone; the others go on. The table and chamber are made safe when the
shared phases end, the tool's devices after each tool, and the whole station at the end (a failed teardown
latches it broken, as a single run's).
"""

from __future__ import annotations

import json
import logging
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from tiptrack.errors import InputError, TipTrackError
from tiptrack.limits import load_limits
from tiptrack.logs import run_log
from tiptrack.records.atomic import write_atomic
from tiptrack.records.record import utc_now
from tiptrack.run.phases import Phase, PhaseContext
from tiptrack.run.runner import (
    EXIT_CODES,
    RunSettings,
    Runner,
    RunUi,
    SilentUi,
    check_tool_serial,
    merge_sections,
    select_phases,
)
from tiptrack.run.phases import Aborted
from tiptrack.run.safety import AbortSignals, default_state_dir, latch_path, refuse_if_broken, set_latch, teardown
from tiptrack.run.batch_tape import Recorder, RecordingStation, ReplayStation
from tiptrack.run.traceability import Product
from tiptrack.station.config import StationConfig, load_station
from tiptrack.station.protocol import StationOpener
from tiptrack.station.unit_profile import load_unit_profile

logger = logging.getLogger(__name__)

# the phases of the table and the chamber, once for the batch: every phase that needs neither the stage nor the
# cameras (the built-in ones: self_check, table_check, chamber_steps, imu_noise, imu_calibration, thermal_soak,
# thermal_ramp, thermal_cycle); the others are each tool's own
TOOL_DEVICES = frozenset({"stage", "cameras"})


def is_shared(phase: Phase) -> bool:
    """A phase of the whole fixture (the table, the chamber, the IMUs), run once for the batch."""
    return not TOOL_DEVICES & set(phase.needs)
RANGE = re.compile(r"^(TT-)([0-9]{6})\.\.(TT-)([0-9]{6})$")
WORST = ("PASS", "INCONCLUSIVE", "FAIL", "ABORTED", "ERROR")


@dataclass(frozen=True)
class BatchUnit:
    serial: str
    slot: str
    unit: str | None = None  # emulated station: the slot's unit profile (a shipped name or a file)


@dataclass(frozen=True)
class BatchPlan:
    batch_id: str
    units: tuple[BatchUnit, ...]
    source: str


def _range(text: str, where: str) -> list[str]:
    match = RANGE.match(text.strip())
    if match is None:
        raise InputError("a serial range is TT-NNNNNN..TT-NNNNNN", where=where, value=text)
    first, last = int(match.group(2)), int(match.group(4))
    if last < first:
        raise InputError("the range's last serial is before its first", where=where, value=text)
    return [f"TT-{n:06d}" for n in range(first, last + 1)]


def load_batch(batch: str, config: StationConfig) -> BatchPlan:
    """The batch from a file (YAML, see the module text) or a serial range; InputError naming the file, the field
    and the value for anything wrong (a serial, a slot the station lacks or twice, more units than slots, a unit
    profile on a hardware station)."""
    slots = [slot.name for slot in config.slots]
    if not slots:
        raise InputError("the station has no fixture slots (a station file's `slots`); a batch needs them",
                         where=str(config.source or config.name))
    path = Path(batch)
    if RANGE.match(batch.strip()) and not path.is_file():
        where, batch_id = "--batch", batch.strip()
        entries: list[Any] = list(_range(batch, where))
    else:
        where = str(path)
        try:
            document = yaml.safe_load(path.read_text())
        except OSError as error:
            raise InputError(f"cannot read the batch file ({error.strerror})", where=where) from None
        except yaml.YAMLError as error:
            raise InputError(f"not valid YAML ({str(error).splitlines()[0]})", where=where) from None
        batch_id = path.stem
        if isinstance(document, dict):
            unknown = sorted(set(document) - {"batch", "units", "range"})
            if unknown:
                raise InputError("unknown field; a batch file has batch, units or range", where=f"{where}: {unknown[0]}")
            batch_id = str(document.get("batch") or batch_id)
            if ("units" in document) == ("range" in document):
                raise InputError("give exactly one of units (a list) or range (TT-NNNNNN..TT-NNNNNN)", where=where)
            entries = (list(_range(str(document["range"]), f"{where}: range")) if "range" in document
                       else document["units"])
        else:
            entries = document
        if not isinstance(entries, list) or not entries:
            raise InputError("the units must be a non-empty list", where=f"{where}: units", value=entries)
    units: list[BatchUnit] = []
    free = list(slots)
    for index, entry in enumerate(entries):
        at = f"{where}: units.{index}"
        if isinstance(entry, str):
            entry = {"serial": entry}
        if not isinstance(entry, dict):
            raise InputError("a unit is a serial or {serial, slot, unit}", where=at, value=entry)
        unknown = sorted(set(entry) - {"serial", "slot", "unit"})
        if unknown:
            raise InputError("unknown field; a unit has serial, slot and unit", where=f"{at}.{unknown[0]}")
        serial = str(entry.get("serial", ""))
        try:
            check_tool_serial(serial)
        except InputError:
            raise InputError("a tool serial is 'TT-' and six digits", where=f"{at}.serial", value=serial) from None
        slot = entry.get("slot")
        if slot is None:
            if not free:
                raise InputError(f"more units than the fixture's {len(slots)} slots", where=at, value=serial)
            slot = free[0]
        slot = str(slot)
        if slot not in slots:
            raise InputError(f"the station's fixture has slots {', '.join(slots)}", where=f"{at}.slot", value=slot)
        if slot not in free:
            raise InputError("the slot holds another unit of the batch", where=f"{at}.slot", value=slot)
        free.remove(slot)
        unit = entry.get("unit")
        if unit is not None:
            if not config.emulated:
                raise InputError("a unit profile applies to an emulated station only", where=f"{at}.unit", value=unit)
            load_unit_profile(str(unit))  # checked now, before anything moves
        if any(u.serial == serial for u in units):
            raise InputError("the serial is in the batch twice", where=f"{at}.serial", value=serial)
        units.append(BatchUnit(serial, slot, None if unit is None else str(unit)))
    order = {name: i for i, name in enumerate(slots)}
    return BatchPlan(batch_id, tuple(sorted(units, key=lambda u: order[u.slot])), where)


@dataclass(frozen=True)
class BatchSettings:
    batch: str  # the batch file, or a serial range
    out: Path
    station: str = "emulated-fixture"
    seed: int | None = None
    speed: float | None = None
    phases: tuple[str, ...] | None = None
    skip: tuple[str, ...] = ()
    operator_name: str = ""
    operator: str | None = None
    db_url: str | None = None
    state_dir: Path | None = None
    teardown_timeout_s: float = 60.0
    limits: Path | None = None
    product: Product = field(default_factory=Product)  # part number and revision (batch and slot: the batch's)


@dataclass
class BatchOutcome:
    outcome: str
    folder: Path
    document: dict[str, Any]
    exit_code: int


class _NullSink:
    """The lead pass' raw sink: the units' runs record their own streams."""

    def __call__(self, *args: Any, **kwargs: Any) -> None: ...

    def __getattr__(self, name: str) -> Any:
        return lambda *args, **kwargs: None


@dataclass
class _PromptSink:
    """Where the batch station's one prompt recorder (the factory's RecordingOperator) writes: the lead's list in
    the shared phases, then each unit's record in turn. One recorder, so that a unit's prompt is logged once, not
    by a second recorder wrapped around the first."""

    target: Callable[[dict[str, Any]], None]

    def __call__(self, entry: dict[str, Any]) -> None:
        self.target(entry)


def _unit_config(config: StationConfig, plan: BatchPlan) -> StationConfig:
    """The station as the batch uses it: the batch's slots (in the file's order), each with its unit profile."""
    by_slot = {u.slot: u for u in plan.units}
    slots = tuple(s.model_copy(update={"unit": by_slot[s.name].unit or s.unit,
                                       **({"label": by_slot[s.name].serial} if config.emulated else {})})
                  for s in config.slots if s.name in by_slot)
    return config.model_copy(update={"slots": slots})


class BatchRunner:
    def __init__(self, settings: BatchSettings, registry: list[Phase], open_station: StationOpener,
                 ui: RunUi | None = None, on_open: Any = None) -> None:
        self.settings = settings
        self.registry = registry
        self.open_station = open_station
        self.ui = ui or SilentUi()
        self.on_open = on_open  # tests: called with the open station (fault injection)

    def run(self) -> BatchOutcome:
        s = self.settings
        config = load_station(s.station)
        plan = load_batch(s.batch, config)
        used = _unit_config(config, plan)
        self._used = used
        self._shared = {p.name for p in self.registry if is_shared(p)}
        selection = select_phases(self.registry, s.phases, s.skip)
        shared = [p.name for p in self.registry if p.name in selection and is_shared(p)]
        folder = s.out / f"batch-{re.sub(r'[^A-Za-z0-9_.-]', '_', plan.batch_id)}"
        if folder.exists():
            raise InputError("a batch of this id is already here; use another --out", where="--out",
                             value=str(folder))
        for unit in plan.units:
            if (s.out / unit.serial).exists():
                raise InputError(f"a run of {unit.serial} is already here; use another --out", where="--out",
                                 value=str(s.out / unit.serial))
        limits = load_limits(s.limits)
        latch = latch_path(s.state_dir or default_state_dir(config.emulated, s.out), config.name)
        refuse_if_broken(latch, config.name)
        folder.mkdir(parents=True)
        station_file = folder / "station.yaml"
        write_atomic(station_file, yaml.safe_dump(used.model_dump(mode="json", exclude={"source"}), sort_keys=False))
        started, wall0 = utc_now(), time.monotonic()
        document: dict[str, Any] = {
            "schema": "tiptrack.batch.v1", "batch": plan.batch_id, "source": plan.source, "station": config.identity,
            "station_file": str(config.source or config.name), "fixture_id": config.fixture_id, "seed": s.seed,
            "selection": selection, "shared_phases": shared,
            "tool_phases": [n for n in selection if n not in shared], "started": started, "units": []}
        lead_prompts: list[dict[str, Any]] = []
        self._prompts = _PromptSink(lead_prompts.append)
        kwargs: dict[str, Any] = {"require_ok": False, "operator": s.operator, "tool_serial": plan.units[0].serial,
                                  "prompt_log": self._prompts}
        if config.emulated:
            kwargs.update(seed=s.seed if s.seed is not None else 1, speed=s.speed)
        units_out: list[dict[str, Any]] = []
        recorder: Recorder | None = None
        signals = AbortSignals()  # Ctrl-C / SIGTERM in the shared phases: Aborted, then the teardown
        signals.__enter__()
        try:
            station = self.open_station(used, **kwargs)
        except BaseException:
            signals.__exit__(None, None, None)
            raise
        try:
            if self.on_open is not None:
                self.on_open(station)
            t0 = station.clock.now_ns()
            recorder = Recorder(folder / "_tapes", {u.slot: station.slot_imus[u.slot] for u in plan.units})
            with run_log(folder / "batch.log", level=logging.INFO):  # the shared phases' log (each unit has its own)
                logger.info("batch %s on station %r: %s in slots %s; shared phases %s", plan.batch_id, config.name,
                            ", ".join(u.serial for u in plan.units), ", ".join(u.slot for u in plan.units),
                            ", ".join(shared))
                fault = self._lead(station, recorder, shared, limits, lead_prompts, s.seed)
                logger.info("batch %s: shared phases done (%.1f s of run time)%s", plan.batch_id,
                            (station.clock.now_ns() - t0) * 1e-9, f"; stopped by {fault}" if fault else "")
            shared_s = (station.clock.now_ns() - t0) * 1e-9
            recorder.close()
            for device in (station.table, station.chamber):  # the shared phases are done with them
                if device is not None:
                    try:
                        device.safe()
                    except (TipTrackError, OSError) as error:
                        logger.warning("batch: %s", error)
            document["shared"] = {"station_time_s": shared_s, "fault": fault, "dead_slots": dict(recorder.dead)}
            for unit in plan.units:
                if document.get("aborted"):  # a signal stopped an earlier unit's run: the batch stops with it
                    units_out.append({"serial": unit.serial, "slot": unit.slot, "unit_profile": unit.unit,
                                      "outcome": "ABORTED", "reason": f"not run: {document['aborted']}",
                                      "tool_station_time_s": 0.0})
                    continue
                units_out.append(self._unit(unit, station, station_file, plan, selection, folder,
                                            recorder.dead.get(unit.slot), latch))
                if units_out[-1]["outcome"] == "ABORTED" and "aborted by SIG" in str(units_out[-1].get("reason")):
                    document["aborted"] = units_out[-1]["reason"]
        except Aborted as stop:
            document["aborted"] = str(stop)
            units_out = [{"serial": u.serial, "slot": u.slot, "unit_profile": u.unit, "outcome": "ABORTED",
                          "reason": f"{stop} in the batch's shared phases", "tool_station_time_s": 0.0}
                         for u in plan.units]
        except Exception as error:  # noqa: BLE001 - the batch's own failure: the units not done are ERROR, with it
            document["error"] = f"{type(error).__name__}: {error}"
            logger.error("batch %s: %s", plan.batch_id, document["error"])
            done = {u["serial"] for u in units_out}
            units_out += [{"serial": u.serial, "slot": u.slot, "unit_profile": u.unit, "outcome": "ERROR",
                           "reason": f"not run: the batch failed: {document['error']}", "tool_station_time_s": 0.0}
                          for u in plan.units if u.serial not in done]
        finally:
            with signals.shield():
                result = teardown(station, s.teardown_timeout_s)
            signals.__exit__(None, None, None)
            # a faulted unit's IMU does not answer its stop either: recorded, but it leaves nothing unsafe
            faulted = {("imu" if used.slots[0].name == slot else f"imu@{slot}"): why
                       for slot, why in (recorder.dead.items() if recorder is not None else ())}
            for r in result.results:
                if not r["ok"] and r["device"] in faulted:
                    r["faulted_unit"] = faulted[r["device"]]
            station_ok = not result.timed_out and bool(result.results) and all(
                r["ok"] or "faulted_unit" in r for r in result.results)
            document["teardown"] = result.results
            document["station_safe"] = station_ok
            if not station_ok:
                set_latch(latch, station=config.name, tool_serial=plan.batch_id, reason=result.summary(),
                          results=result.results)
        tool_s = [u.get("tool_station_time_s") or 0.0 for u in units_out]
        shared_s = document.get("shared", {}).get("station_time_s", 0.0)
        for u, own in zip(units_out, tool_s):
            u["station_time_s"] = shared_s / len(plan.units) + own
        document["units"] = units_out
        outcome = max((u["outcome"] for u in units_out), key=WORST.index, default="ERROR")
        if not station_ok:
            outcome = "ERROR"
        document.update(outcome=outcome, ended=utc_now(), wall_s=time.monotonic() - wall0,
                        station_time_s={"shared": shared_s, "tools": sum(tool_s), "total": shared_s + sum(tool_s),
                                        "per_unit_mean": (shared_s + sum(tool_s)) / len(plan.units)})
        write_atomic(folder / "batch.json", json.dumps(document, indent=2, allow_nan=False) + "\n")
        return BatchOutcome(outcome, folder, document, EXIT_CODES[outcome])

    # ------------------------------------------------------------------------------------------ lead pass
    def _lead(self, station: Any, recorder: Recorder, shared: list[str], limits: Any,
              prompts: list[dict[str, Any]], seed: int | None) -> str | None:
        """The shared phases once, every slot's IMU recorded; the station fault that stopped them, if one did."""
        view = RecordingStation(station, recorder)
        context = PhaseContext(station=view, seed=seed, tool_serial="", limits=limits)
        # the lead's fits (the thermal cycle's stop rule among them) are the first slot's: at its lever arm, as its
        # replay's
        lead_lever_arm = _lever_arm(self._used.slots[0].lever_arm_m)
        self.ui.start([(p.name, p.title) for p in self.registry if p.name in shared])
        for phase in self.registry:
            if phase.name not in shared:
                continue
            asked = len(prompts)
            start_ns = station.clock.now_ns()
            logger.info("batch: shared phase %s started (slots answering: %s)", phase.name, ", ".join(recorder.alive))
            recorder.mark("phase", phase.name, start_ns)
            recorder.shared_fault = None
            context.phase, context.raw_sink = phase.name, _NullSink()
            self.ui.phase_started(phase.name)
            try:
                config = _at_slot(phase.make_config, lead_lever_arm)(context)
                result = phase.call(view, config, lambda f, m, n=phase.name: self.ui.phase_progress(n, f, m),
                                    raw_sink=_NullSink(), resume_from=None)
                context.results[phase.name] = result
                if hasattr(result, "to_calibration"):
                    merge_sections(context.calibration, result.to_calibration() or {})
                self.ui.phase_ended(phase.name, "DONE")
                logger.info("batch: shared phase %s done (%.1f s of run time)", phase.name,
                            (station.clock.now_ns() - start_ns) * 1e-9)
            except Aborted:
                self.ui.phase_ended(phase.name, "ABORTED")
                raise
            except Exception as error:  # noqa: BLE001 - judged per unit on replay; a station fault stops the batch
                logger.warning("batch: lead pass of %s: %s: %s", phase.name, type(error).__name__, error)
                self.ui.phase_ended(phase.name, "ERROR")
                if recorder.shared_fault is not None or not recorder.alive:
                    reason = f"{phase.name}: {type(error).__name__}: {error}"
                    recorder.mark("phase_end", phase.name, station.clock.now_ns(), prompts[asked:])
                    return reason
            recorder.mark("phase_end", phase.name, station.clock.now_ns(), prompts[asked:])
        return None

    # ---------------------------------------------------------------------------------------- one tool
    def _unit(self, unit: BatchUnit, station: Any, station_file: Path, plan: BatchPlan, selection: list[str],
              folder: Path, dead: str | None, latch: Path) -> dict[str, Any]:
        s = self.settings
        settings = RunSettings(
            tool_serial=unit.serial, out=s.out, station=str(station_file), seed=s.seed, speed=s.speed,
            phases=tuple(selection), operator=s.operator, operator_name=s.operator_name, db_url=s.db_url,
            state_dir=s.state_dir, teardown_timeout_s=s.teardown_timeout_s, limits=s.limits,
            product=replace(s.product, batch=plan.batch_id, slot=unit.slot), unit=unit.unit)
        tape = folder / "_tapes" / f"slot-{unit.slot}.tape"

        def opener(config: Any, **kwargs: Any) -> Any:
            log = kwargs.get("prompt_log")
            self._prompts.target = log if log is not None else (lambda entry: None)  # the unit's record from now on
            view = ReplayStation(station, unit.slot, tape, first_slot=self._used.slots[0].name, serial=unit.serial,
                                 dead=dead)  # the station's operator and fixture: their recorder writes to `log`
            view.prompt_log = log
            return view

        entry: dict[str, Any] = {"serial": unit.serial, "slot": unit.slot, "unit_profile": unit.unit,
                                 "folder": str(s.out / unit.serial), "fault": dead}
        try:
            lever_arm = _lever_arm(self._used.slot(unit.slot).lever_arm_m)
            outcome = Runner(settings, self._registry(lever_arm), opener, self.ui).run()
        except TipTrackError as error:  # refused before it started (e.g. the station latched broken meanwhile)
            entry.update(outcome="ERROR", reason=f"{type(error).__name__}: {error}", tool_station_time_s=0.0)
            return entry
        record = outcome.record
        entry.update(outcome=outcome.outcome, reason=outcome.reason, record=outcome.outputs.get("record"),
                     calibration=outcome.outputs.get("calibration"),
                     phases={p.name: p.outcome for p in record.phases if p.name in selection},
                     tool_station_time_s=sum(p.run_time_s or 0.0 for p in record.phases
                                             if p.name in selection and p.name not in self._shared))
        return entry

    def _registry(self, lever_arm: tuple[float, float, float] | None) -> list[Phase]:
        """The runner's phases for one unit of the batch: a shared phase is replayed from the unit's tape (the
        self-check's label scan asked live, of the unit's slot; the IMU calibration's and the thermal phases'
        sequences at the slot's lever arm, ``_at_slot``), a tool's phase runs live."""
        out = []
        for phase in self.registry:
            if is_shared(phase):
                out.append(replace(phase, entry=_replayed(phase), load=None,
                                   make_config=_at_slot(phase.make_config, lever_arm)))
            else:
                out.append(replace(phase, entry=_live(phase), load=None))
        return out


def _lever_arm(lever_arm_m: Any) -> tuple[float, float, float] | None:
    """A slot's lever arm for the IMU sequences: None on the table's axis (the sequences' own default then)."""
    r = tuple(float(v) for v in lever_arm_m)
    return r if any(r) else None  # type: ignore[return-value]


def _at_slot(make: Any, lever_arm: tuple[float, float, float] | None) -> Any:
    """A configuration factory for the batch: the IMU calibration's and the thermal phases' sequences (a
    configuration with a ``sequence``, or the ramp's job's) know the slot's lever arm, so that their spins' reference
    force carries its centripetal force and the accelerometer's fit its correction (SequenceConfig.lever_arm_m);
    and the thermal cycle runs all its cycles (``stop_early=False``: the lead's stop rule sees the first slot's
    data only, and a unit's replay that stopped on its own data sooner would leave the lead's tape)."""
    def at_slot(config: Any) -> Any:
        sequence = getattr(config, "sequence", None)
        if lever_arm is None or sequence is None or not hasattr(sequence, "lever_arm_m"):
            return config
        return replace(config, sequence=replace(sequence, lever_arm_m=lever_arm))

    def config(context: PhaseContext) -> Any:
        made = make(context)
        if hasattr(made, "stop_early"):  # the thermal cycle: every unit's replay follows the lead's to its end
            made = replace(made, stop_early=False)
        if hasattr(getattr(made, "config", None), "sequence"):  # the ramp's job
            return replace(made, config=at_slot(made.config))
        return at_slot(made)
    return config


def _replayed(phase: Phase) -> Any:
    def entry(station: ReplayStation, config: Any, progress: Any, **kwargs: Any) -> Any:
        station.begin(phase.name)
        try:
            result = phase.call(station, config, progress, raw_sink=kwargs.get("raw_sink"),
                                resume_from=kwargs.get("resume_from"))
        except BaseException:
            station.abandon()
            raise
        for prompt in station.end(phase.name):  # the fixture's prompts of the batch, in the unit's record too
            if station.prompt_log is not None:
                station.prompt_log({**prompt, "batch": True})
        return result
    return entry


def _live(phase: Phase) -> Any:
    def entry(station: ReplayStation, config: Any, progress: Any, **kwargs: Any) -> Any:
        station.go_live()
        return phase.call(station, config, progress, raw_sink=kwargs.get("raw_sink"),
                          resume_from=kwargs.get("resume_from"))
    return entry


def run_batch(settings: BatchSettings, registry: list[Phase], open_station: StationOpener,
              ui: RunUi | None = None, on_open: Any = None) -> BatchOutcome:
    return BatchRunner(settings, registry, open_station, ui, on_open).run()


__all__ = ["BatchOutcome", "BatchPlan", "BatchSettings", "BatchUnit", "is_shared", "load_batch", "run_batch"]
