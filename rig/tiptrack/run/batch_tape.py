"""The batch's shared phases, recorded once and replayed per unit (``tiptrack run --batch``).

The table and chamber phases run once for the whole fixture: a *lead* pass calls each phase's public entry
point on a recording view of the station (``RecordingStation``), in which the IMU is a fan-out over every
slot's driver (``FanOutImu``): each call goes to every slot's IMU that still answers, and its answer is written to
that slot's tape, together with every answer of the shared devices (table, chamber, clock, fixture, operator,
self-check). The procedure sees the first answering slot's data. Then each unit's run (the runner, unchanged)
calls the same entry points on ``ReplayStation``, which answers every call from the unit's own tape: the
per-unit fitting code runs on the unit's own stream; the table's motion is the one it made.

A replay is checked call by call (the device and the method, and the arguments where they are small). A unit
whose own wait loop ends sooner than the lead's skips the lead's remaining polls of it (``IDLE_POLLS``: the time,
the IMU temperature, the sleeps; the station waited on for the lead meanwhile); a unit whose data would send the
procedure any other way (a longer wait, another move) stops with an ERROR naming the call, never with another
unit's answers. A slot whose IMU raised in the lead pass (it
stopped answering) gets that error in its replay, at that call: that unit ends ERROR; the others go on.

Tapes are pickles on disk, one per slot, written and read as a stream (a long thermal phase's IMU data is not
held in memory).
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import pickle
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from tiptrack.devices.interfaces import ImuBatch, Prompt
from tiptrack.errors import TipTrackError
from tiptrack.run.phases import Aborted
from tiptrack.station.report import SafeReport, SafeResult, SelfCheckReport

logger = logging.getLogger(__name__)
READ_CHUNK = 25  # samples per fan-out sub-read: one long stream step of the emulated world at 100 Hz
# the longest a sub-read waits (run time) whatever the procedure's own read allows: while it waits on a unit that
# has stopped answering, the other slots' streams pile up unread on their lines
SUBREAD_TIMEOUT_S = 10.0
# the calls of a wait loop (polls of the time and the IMU's temperature, sleeps): a replay whose procedure stops
# waiting sooner than the lead's skips the rest of them (the station waited on for the lead meanwhile)
IDLE_POLLS = {("clock", "now_ns"), ("clock", "now_s"), ("clock", "sleep"), ("imu", "temperature_c")}


class ReplayDiverged(TipTrackError):
    """A unit's replay asked the station for something the lead pass did not (its own data sent the procedure
    another way)."""


class _Raised:
    """A recorded exception (the exception itself when it pickles, else its type and text)."""

    def __init__(self, error: BaseException) -> None:
        try:
            pickle.loads(pickle.dumps(error))
            self.error: BaseException | None = error
        except Exception:  # noqa: BLE001 - any exception that does not survive a pickle is kept as text
            self.error = None
        self.text = f"{type(error).__name__}: {error}"

    def raise_(self) -> None:
        if self.error is not None:
            raise self.error
        raise TipTrackError(self.text)


def _key(args: tuple[Any, ...], kwargs: dict[str, Any]) -> str:
    """The arguments as compared on replay (their repr; long ones only by their length)."""
    text = repr((args, sorted(kwargs.items())))
    return text if len(text) <= 400 else f"<{len(text)} chars>"


class TapeWriter:
    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._file: BinaryIO | None = path.open("wb")

    def write(self, event: tuple[Any, ...]) -> None:
        if self._file is not None:
            pickle.dump(event, self._file, protocol=pickle.HIGHEST_PROTOCOL)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def read_tape(path: Path) -> Iterator[tuple[Any, ...]]:
    with path.open("rb") as file:
        while True:
            try:
                yield pickle.load(file)
            except EOFError:
                return


def _concat(batches: list[ImuBatch]) -> ImuBatch:
    def column(name: str) -> np.ndarray | None:
        parts = [getattr(b, name) for b in batches]
        return None if any(p is None for p in parts) else np.concatenate(parts)

    return ImuBatch(t_ns=np.concatenate([b.t_ns for b in batches]), dtheta=column("dtheta"), dvel=column("dvel"),
                    gyro=column("gyro"), accel=column("accel"), temperature_c=column("temperature_c"))


# ----------------------------------------------------------------------------------------------- recording
class Recorder:
    """The lead pass' tapes: one per slot; a slot's tape ends where its IMU raised."""

    def __init__(self, folder: Path, slots: dict[str, Any]) -> None:
        self.drivers = dict(slots)  # slot -> IMU driver
        self.tapes = {slot: TapeWriter(folder / f"slot-{slot}.tape") for slot in slots}
        self.dead: dict[str, str] = {}  # slot -> why its IMU stopped answering
        self.shared_fault: BaseException | None = None  # a shared device raised during the current phase

    @property
    def alive(self) -> list[str]:
        return [slot for slot in self.drivers if slot not in self.dead]

    def mark(self, *event: Any) -> None:
        for slot in self.alive:
            self.tapes[slot].write(("mark", *event))

    def shared(self, device: str, name: str, args: tuple[Any, ...], kwargs: dict[str, Any],
               call: Callable[[], Any]) -> Any:
        key = _key(args, kwargs)
        try:
            result = call()
        except BaseException as error:
            for slot in self.alive:
                self.tapes[slot].write(("call", device, name, key, _Raised(error), None))
            if isinstance(error, Exception):
                self.shared_fault = error
            raise
        for slot in self.alive:
            self.tapes[slot].write(("call", device, name, key, None, result))
        return result

    def value(self, device: str, name: str, value: Any) -> Any:
        for slot in self.alive:
            self.tapes[slot].write(("value", device, name, "", None, copy.deepcopy(value)))
        return value

    def fan_out(self, name: str, args: tuple[Any, ...], kwargs: dict[str, Any], attribute: bool = False) -> Any:
        """Call ``name`` on every answering slot's IMU (``read`` in sub-reads taken in turn, so that no slot's
        stream waits unread while another's is read); the first answering slot's answer is returned."""
        key = "" if attribute else _key(args, kwargs)
        results: dict[str, Any] = {}
        if name == "read":
            count = int(args[0] if args else kwargs["count"])
            rest = {k: v for k, v in kwargs.items() if k != "count"}
            if rest.get("timeout_s") is not None:
                rest["timeout_s"] = min(float(rest["timeout_s"]), SUBREAD_TIMEOUT_S)
            parts: dict[str, list[ImuBatch]] = {slot: [] for slot in self.alive}
            done = 0
            while done < count and parts:
                chunk = min(READ_CHUNK, count - done)
                for slot in list(parts):
                    try:
                        parts[slot].append(self.drivers[slot].read(chunk, **rest))
                    except Aborted:  # Ctrl-C / SIGTERM raised while this slot was read: the batch's, not the unit's
                        raise
                    except Exception as error:  # noqa: BLE001 - the slot's unit stopped answering
                        self._kill(slot, name, key, error)
                        del parts[slot]
                done += chunk
            results = {slot: _concat(batches) for slot, batches in parts.items()}
        else:
            for slot in self.alive:
                try:
                    value = getattr(self.drivers[slot], name)
                    results[slot] = value(*args, **kwargs) if callable(value) else copy.deepcopy(value)
                except Aborted:
                    raise
                except Exception as error:  # noqa: BLE001 - the slot's unit stopped answering
                    self._kill(slot, name, key, error)
        for slot, result in results.items():
            self.tapes[slot].write(("imu", "imu", name, key, None, result))
        if not results:
            raise TipTrackError(f"no slot's IMU answers any more ({'; '.join(self.dead.values())})")
        return results[next(iter(results))]

    def _kill(self, slot: str, name: str, key: str, error: BaseException) -> None:
        self.tapes[slot].write(("imu", "imu", name, key, _Raised(error), None))
        self.tapes[slot].close()
        self.dead[slot] = f"slot {slot}: IMU {name}: {type(error).__name__}: {error}"

    def close(self) -> None:
        for tape in self.tapes.values():
            tape.close()


class _RecordingDevice:
    def __init__(self, target: Any, device: str, recorder: Recorder) -> None:
        self._target, self._device, self._recorder = target, device, recorder

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._target, name)
        if callable(value):
            def call(*args: Any, **kwargs: Any) -> Any:
                return self._recorder.shared(self._device, name, args, kwargs, lambda: value(*args, **kwargs))
            return call
        return self._recorder.value(self._device, name, value)


class FanOutImu:
    """The IMU the lead pass' procedures see: every call goes to every answering slot (Recorder.fan_out)."""

    def __init__(self, recorder: Recorder) -> None:
        self._recorder = recorder

    def __getattr__(self, name: str) -> Any:
        lead = self._recorder.drivers[self._recorder.alive[0]] if self._recorder.alive else None
        if lead is not None and not callable(getattr(lead, name)):
            return self._recorder.fan_out(name, (), {}, attribute=True)
        return lambda *args, **kwargs: self._recorder.fan_out(name, args, kwargs)


class RecordingStation:
    """The station as the lead pass' procedures see it (the Station protocol): shared devices recorded, the IMU
    fanned out, no stage or cameras (the shared phases do not use them)."""

    def __init__(self, station: Any, recorder: Recorder) -> None:
        self._station, self._recorder = station, recorder
        self.clock = _RecordingDevice(station.clock, "clock", recorder)
        self.imu = FanOutImu(recorder)
        self.table = _RecordingDevice(station.table, "table", recorder) if station.table is not None else None
        self.chamber = _RecordingDevice(station.chamber, "chamber", recorder) if station.chamber is not None else None
        self.stage = None
        self.cameras = None
        self.operator = _RecordingDevice(station.operator, "operator", recorder)
        self.fixture = _RecordingDevice(station.fixture, "fixture", recorder)

    name = property(lambda self: self._station.name)
    geometry = property(lambda self: self._station.geometry)
    prompt_timeout_s = property(lambda self: self._station.prompt_timeout_s)

    def __getattr__(self, name: str) -> Any:  # stage_placement(), camera_rig(), ... as the station has them
        return getattr(self._station, name)

    def self_check(self) -> SelfCheckReport:
        return self._recorder.shared("station", "self_check", (), {}, self._station.self_check)

    def safe(self) -> SafeReport:
        return SafeReport(())

    def close(self) -> SafeReport | None:
        return None


# ------------------------------------------------------------------------------------------------- replay
class _Player:
    def __init__(self, path: Path, slot: str) -> None:
        self.slot = slot
        self._events = read_tape(path)
        self._pending: tuple[Any, ...] | None = None
        self.skipped_polls = 0  # wait-loop calls of the lead's that this unit's procedure did not make
        first = self.peek()
        self.t_ns = int(first[3]) if first is not None and first[:2] == ("mark", "phase") else 0  # the lead's time

    def _next(self) -> tuple[Any, ...] | None:
        if self._pending is not None:
            event, self._pending = self._pending, None
            return event
        return next(self._events, None)

    def peek(self) -> tuple[Any, ...] | None:
        if self._pending is None:
            self._pending = next(self._events, None)
        return self._pending

    def skip_to(self, kind: str) -> int:
        """Skip the calls before the next marker (of ``kind``: ReplayDiverged if another marker comes first)."""
        skipped = 0
        while True:
            event = self.peek()
            if event is None or event[0] == "mark":
                return skipped
            self._next()
            skipped += 1

    def mark(self, kind: str) -> tuple[Any, ...]:
        """The next marker of ``kind`` (ReplayDiverged if a device call comes first)."""
        event = self._next()
        if event is None:
            raise ReplayDiverged(f"slot {self.slot}: the tape ends before the batch's {kind!r}")
        if event[0] != "mark" or event[1] != kind:
            raise ReplayDiverged(f"slot {self.slot}: the procedure did not make the batch's {event[1]}.{event[2]} "
                                 f"call before the end of the phase (its data sent it another way)")
        return event

    def answer(self, kind: str, device: str, name: str, key: str) -> Any:
        event = self._next()
        if event is None:
            raise ReplayDiverged(f"slot {self.slot}: {device}.{name}: beyond the end of the slot's tape")
        if event[0] == "mark":
            self._pending = event
            raise ReplayDiverged(f"slot {self.slot}: {device}.{name}: the batch's phase made no more calls here "
                                 "(the unit's data sent the procedure another way)")
        _, recorded_device, recorded_name, recorded_key, raised, result = event
        skipped = 0
        while (recorded_device, recorded_name) != (device, name) and (recorded_device, recorded_name) in IDLE_POLLS:
            if recorded_device == "clock" and recorded_name == "now_ns" and raised is None:
                self.t_ns = int(result)
            following = self.peek()
            if following is None or following[0] == "mark":
                break
            event = self._next()
            _, recorded_device, recorded_name, recorded_key, raised, result = event  # type: ignore[misc]
            skipped += 1
        if skipped:
            self.skipped_polls += skipped
        if (recorded_device, recorded_name) != (device, name) or (key != recorded_key and "<" not in key + recorded_key):
            raise ReplayDiverged(f"slot {self.slot}: the procedure asked {device}.{name}{key[:120]} where the batch "
                                 f"asked {recorded_device}.{recorded_name}{recorded_key[:120]}")
        if device == "clock" and name in ("now_ns",):
            self.t_ns = int(result)
        if raised is not None:
            raised.raise_()
        return result


class _ReplayDevice:
    def __init__(self, player: _Player, device: str, live: Callable[[], Any], mode: Callable[[], str]) -> None:
        self._player, self._device, self._live, self._mode = player, device, live, mode

    def __getattr__(self, name: str) -> Any:
        mode = self._mode()
        if mode == "between" and self._device == "clock" and name in ("now_ns", "now_s"):
            t = self._player.t_ns  # the runner's own reading between two shared phases: the lead's time there
            return (lambda: t) if name == "now_ns" else (lambda: t * 1e-9)
        if mode != "replay":
            return getattr(self._live(), name)
        upcoming = self._player.peek()  # an attribute read is on the tape as a value (key ""), a call is not
        if upcoming is not None and upcoming[0] != "mark" and upcoming[1:4] == (self._device, name, "") \
                and upcoming[0] in ("value", "imu"):
            return self._player.answer(upcoming[0], self._device, name, "")
        return lambda *args, **kwargs: self._player.answer("call", self._device, name, _key(args, kwargs))


class _ScanLive:
    """The operator of a replayed phase: from the tape, but a label scan (the self-check's; the lead pass made
    none) is asked live, of the unit's slot (``slot`` in its parameters: the tool there)."""

    def __init__(self, replayed: Any, live: Callable[[], Any], slot: str) -> None:
        self._replayed, self._live, self._slot = replayed, live, slot

    def prompt(self, prompt: Prompt) -> Any:
        if prompt.action == "scan_serial":
            return self._live().prompt(dataclasses.replace(
                prompt, text=f"Slot {self._slot}: {prompt.text}", parameters={**prompt.parameters, "slot": self._slot}))
        return self._replayed.prompt(prompt)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._replayed, name)


class ReplayStation:
    """One unit's view of the batch station (the Station protocol). In a shared phase (``replaying``) every
    device answers from the unit's tape; in the tool's own phases the devices are the station's, the IMU the
    unit's slot's own driver, and prompts go to the station's operator (through ``operator``, which the batch
    runner wraps to log them in the unit's record)."""

    def __init__(self, station: Any, slot: str, tape: Path, *, first_slot: str, operator: Any = None,
                 fixture: Any = None, dead: str | None = None, serial: str = "") -> None:
        self._station, self.slot, self.dead, self.serial = station, slot, dead, serial
        self._taken = False  # the operator has taken this unit's tool out of the fixture
        self._own_imu = "imu" if slot == first_slot else f"imu@{slot}"  # its name in the station's self-check
        self._player = _Player(tape, slot)
        self.replaying = False
        self.shared_part = True  # until the tool's own phases start, the run's time is the lead's
        self._operator = operator if operator is not None else station.operator
        self._fixture = fixture if fixture is not None else station.fixture
        # between two shared phases the runner's clock reads the lead's time there; after the last (the tape has
        # nothing more) the live station's, so that a tool phase's run time starts when the unit's does, not when
        # the batch's shared phases ended (the units before it on the station had counted in it)
        mode = lambda: ("replay" if self.replaying else  # noqa: E731
                        "between" if self.shared_part and self._player.peek() is not None else "live")
        self.clock = _ReplayDevice(self._player, "clock", lambda: station.clock, mode)
        self._imu = _ReplayDevice(self._player, "imu", lambda: station.slot_imus[slot], mode)
        self._table = _ReplayDevice(self._player, "table", lambda: station.table, mode)
        self._chamber = _ReplayDevice(self._player, "chamber", lambda: station.chamber, mode)
        self._replay_operator = _ScanLive(_ReplayDevice(self._player, "operator", lambda: self._operator, mode),
                                          lambda: self._operator, slot)
        self._replay_fixture = _ReplayDevice(self._player, "fixture", lambda: self._fixture, mode)

    imu = property(lambda self: self._imu)
    table = property(lambda self: self._table if self._station.table is not None else None)
    chamber = property(lambda self: self._chamber if self._station.chamber is not None else None)
    stage = property(lambda self: None if self.replaying else self._station.stage)
    cameras = property(lambda self: None if self.replaying else self._station.cameras)
    operator = property(lambda self: self._replay_operator if self.replaying else self._operator)
    fixture = property(lambda self: self._replay_fixture if self.replaying else self._fixture)
    name = property(lambda self: self._station.name)
    geometry = property(lambda self: self._station.geometry)
    prompt_timeout_s = property(lambda self: self._station.prompt_timeout_s)

    def __getattr__(self, name: str) -> Any:  # stage_placement(), camera_rig(), ...
        return getattr(self._station, name)

    def begin(self, phase: str) -> None:
        """A shared phase starts: its marker on the tape (ReplayDiverged if the tape is elsewhere)."""
        self.replaying = True
        self._player.t_ns = int(self._player.mark("phase")[3])

    def end(self, phase: str) -> list[dict[str, Any]]:
        """A shared phase returned: its prompts (the lead's). A procedure that returned before the batch's phase
        ended (its own data met its stopping rule sooner, e.g. a thermal cycle's uncertainty targets) skips the
        rest: the station went on for the other units."""
        self.unused_calls = self._player.skip_to("phase_end")
        if self.unused_calls:
            logger.info("slot %s: the unit's %s was done %d station calls before the batch's", self.slot, phase,
                        self.unused_calls)
        event = self._player.mark("phase_end")
        self._player.t_ns = int(event[3])
        self.replaying = False
        return list(event[4])

    def abandon(self) -> None:
        self.replaying = False

    def go_live(self) -> None:
        """The tool's own phases: the station's devices and clock from now on; first the operator takes this
        unit's tool out of its slot (a ``confirm`` prompt with the ``slot`` and the ``tool_serial``)."""
        self.replaying = self.shared_part = False
        if not self._taken:
            self._operator.prompt(Prompt(
                "confirm", f"Take tool {self.serial} out of slot {self.slot} of the fixture; the next steps are "
                "for it. Press Enter to confirm.", parameters={"slot": self.slot, "tool_serial": self.serial},
                timeout_s=self._station.prompt_timeout_s))
            self._taken = True

    def self_check(self) -> SelfCheckReport:
        """The batch's self-check as this unit's: the shared devices and this slot's IMU (as ``imu``)."""
        if not self.replaying:
            return self._station.self_check()
        report = self._player.answer("call", "station", "self_check", _key((), {}))
        own = self._own_imu
        checks = []
        for check in report.devices:
            if check.device == own:
                checks.append(dataclasses.replace(check, device="imu"))
            elif check.device != "imu" and not check.device.startswith("imu@"):
                checks.append(check)
        return SelfCheckReport(tuple(checks))

    def safe(self) -> SafeReport:
        """The tool's own devices safe (the stage, and this slot's IMU idle): the table and the chamber are the
        batch's (made safe once its shared phases are done, and at its end)."""
        results = []
        for name, device in (("stage", self._station.stage), ("imu", self._station.slot_imus[self.slot])):
            if device is None:
                continue
            if name == "imu" and self.dead is not None:  # it stopped answering: nothing to stop, nothing to ask
                results.append(SafeResult(name, True, f"not asked: {self.dead}"))
                continue
            try:
                device.safe()
                results.append(SafeResult(name, True))
            except (TipTrackError, OSError) as error:
                results.append(SafeResult(name, False, str(error)))
        return SafeReport(tuple(results))

    def close(self) -> SafeReport | None:
        return None
