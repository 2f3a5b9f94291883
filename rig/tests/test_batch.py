"""Batches on the multi-slot fixture (tiptrack.run.batch): the batch file, the slots' physics, and one batch of
three units on the emulated station with a short IMU noise phase, the third unit's IMU cut mid-phase.

The batch (one module fixture, about 15 s): slots 1-3 of the built-in ``emulated-fixture`` station, slot 2
served as the ``noisy-gyro-x`` unit profile, slot 3's IMU losing every byte to the host from about 10 s into the
noise recording (DropBytes: it stops answering). The noise phase is cut to 60 s so that the module stays fast.
"""

from __future__ import annotations

import json
import math
import sqlite3
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tiptrack.emulators.faults import Direction, DropBytes
from tiptrack.errors import InputError
from tiptrack.run import builtin_phases as builtin
from tiptrack.run.batch import BatchSettings, load_batch, run_batch
from tiptrack.run.registry import default_registry
from tiptrack.station.config import load_station, parse_station
from tiptrack.station.factory import open_station

pytestmark = pytest.mark.module_cost(20)

NOISE_S = 60.0
RATE_HZ = 100.0
CUT_AFTER_BYTES = 120_000  # slot 3: about 20 s of the MIP stream after the open's traffic
DEG = math.pi / 180.0


# ------------------------------------------------------------------------------------------ the batch file
def test_a_serial_range_fills_the_slots_in_the_station_files_order() -> None:
    plan = load_batch("TT-000101..TT-000103", load_station("emulated-fixture"))
    assert [(u.serial, u.slot) for u in plan.units] == [("TT-000101", "1"), ("TT-000102", "2"), ("TT-000103", "3")]
    assert plan.batch_id == "TT-000101..TT-000103"


def test_a_batch_file_assigns_slots_and_unit_profiles(tmp_path: Path) -> None:
    path = tmp_path / "lot.yaml"
    path.write_text("batch: LOT-7\nunits:\n  - {serial: TT-000201, slot: '5'}\n"
                    "  - {serial: TT-000202, slot: '2', unit: noisy-gyro-x}\n  - TT-000203\n")
    plan = load_batch(str(path), load_station("emulated-fixture"))
    assert plan.batch_id == "LOT-7"
    assert [(u.serial, u.slot, u.unit) for u in plan.units] == [
        ("TT-000203", "1", None), ("TT-000202", "2", "noisy-gyro-x"), ("TT-000201", "5", None)]  # in slot order


@pytest.mark.parametrize("text, field, value", [
    ("units:\n  - {serial: TT-000201, slot: '9'}\n", "units.0.slot", "9"),
    ("units:\n  - {serial: TT-000201, slot: '1'}\n  - {serial: TT-000202, slot: '1'}\n", "units.1.slot", "1"),
    ("units:\n  - {serial: TT-1, slot: '1'}\n", "units.0.serial", "TT-1"),
    ("units:\n  - {serial: TT-000201, unit: no-such-profile}\n", "", "no-such-profile"),
    ("units:\n  - {serial: TT-000201, colour: red}\n", "units.0.colour", None),
    ("range: TT-000101..TT-000109\n", "units.8", "TT-000109"),
])
def test_a_bad_batch_file_names_the_file_the_field_and_the_value(tmp_path: Path, text: str, field: str,
                                                                 value: Any) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as raised:
        load_batch(str(path), load_station("emulated-fixture"))
    message = str(raised.value)
    assert field in message and (value is None or str(value) in message)
    if field:
        assert str(path) in message


def test_a_unit_profile_in_a_slot_of_a_hardware_station_is_refused() -> None:
    with pytest.raises(InputError, match=r"slots\.0\.unit"):
        parse_station({"name": "bench", "imu": {"driver": "mip", "port": "/dev/ttyUSB0"},
                       "slots": [{"name": "1", "unit": "golden"}]}, "bench.yaml")
    with pytest.raises(InputError, match=r"slots\.1\.port"):
        parse_station({"name": "bench", "imu": {"driver": "mip", "port": "/dev/ttyUSB0"},
                       "slots": [{"name": "1"}, {"name": "2"}]}, "bench.yaml")


def test_the_phases_without_stage_or_cameras_are_the_batchs_shared_ones() -> None:
    from tiptrack.run.batch import is_shared

    registry = default_registry()
    assert [p.name for p in registry if is_shared(p)] == [
        "self_check", "table_check", "chamber_steps", "imu_noise", "imu_calibration", "thermal_soak",
        "thermal_ramp", "thermal_cycle"]
    assert [p.name for p in registry if not is_shared(p)] == [
        "tip_calibration", "registration", "accuracy_trial", "static_accuracy"]


# -------------------------------------------------------------------------------------- the slots' physics
def test_each_slot_reads_the_centripetal_force_of_the_table_at_its_own_lever_arm() -> None:
    """At a constant azimuth rate w, a unit at lever arm r (platform axes, table level) has the true specific
    force -w^2 r in the table's plane and -g along z: physics of the table's motion, the same for every slot."""
    config = load_station("emulated-fixture")
    # the table's axes exact (its drawn geometry tilts gravity by arc-seconds, turntable_geometry.py): the lever arm's
    # physics alone
    config = config.model_copy(update={"slots": config.slots[:3], "emulator": config.emulator.model_copy(
        update={"table_geometry": False})})
    rate = math.radians(90.0)
    with open_station(config, seed=4) as station:
        units = station.emulator.bench.slot_imus  # truth: tests only
        assert len({u.config.seed for u in units.values()}) == 3  # each its own seed
        station.table.motor_on(1)
        station.table.spin(1, 90.0)
        station.clock.sleep(3.0)  # up to speed
        queues = {name: unit.subscribe() for name, unit in units.items()}
        station.clock.sleep(2.0)
        for name, unit in units.items():
            batches = queues[name].take_until(2**62)
            unit.unsubscribe(queues[name])
            force = np.concatenate([b.true_dvel for b in batches]) / batches[0].dt_s
            lever = np.asarray(config.slot(name).lever_arm_m)
            expected = -rate**2 * lever + np.array([0.0, 0.0, -9.80665])
            np.testing.assert_allclose(force.mean(axis=0), expected, atol=1e-6)
        station.table.stop(1)


def test_a_slots_cracked_tip_profile_moves_that_slots_tool_only() -> None:
    """A cracked tip in slot 2 and in slot 1 (the bench's own unit, in the station's tool): each of those slots'
    tools has its tip moved by the profile's change from as drawn, slot 3's is as drawn."""
    from tiptrack.emulators.emulated_station import EmulatedStation
    from tiptrack.emulators.tool_motion import ToolGeometry
    from tiptrack.station.factory import emulator_spec
    from tiptrack.station.unit_profile import load_unit_profile

    config = load_station("emulated-fixture")
    slots = [config.slots[0].model_copy(update={"unit": "cracked-tip"}),
             config.slots[1].model_copy(update={"unit": "cracked-tip"}), config.slots[2]]
    config = config.model_copy(update={"slots": slots})
    world = EmulatedStation(emulator_spec(config, seed=4))
    change = np.asarray(load_unit_profile("cracked-tip").tip.offset_change_m)
    for index, (slot, moved) in enumerate(zip(slots, (True, True, False))):
        tool = world.slot_tools[slot.name]
        seed = world.spec.seed if index == 0 else int(world.bench.slot_imus[slot.name].config.seed)  # its drawing
        drawn = np.asarray(ToolGeometry.drawn(seed).tip_offset_b)
        expected = drawn + change if moved else drawn
        np.testing.assert_array_equal(np.asarray(tool.config.geometry.tip_offset_b), expected, err_msg=slot.name)


# ----------------------------------------------------------------------------------------- one batch
def _short_registry() -> list[Any]:
    out = []
    for phase in default_registry():
        if phase.name == "imu_noise":
            phase = replace(phase, make_config=lambda c: builtin.ImuNoiseConfig(
                duration_s=NOISE_S, imu_rate_hz=RATE_HZ, limits=c.limits.phase("imu_noise")))
        out.append(phase)
    return out


@pytest.fixture(scope="module")
def batch(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    out = tmp_path_factory.mktemp("batch")
    path = out / "lot.yaml"
    path.write_text("batch: LOT-1\nunits:\n  - {serial: TT-000301, slot: '1'}\n"
                    "  - {serial: TT-000302, slot: '2', unit: noisy-gyro-x}\n  - {serial: TT-000303, slot: '3'}\n")
    seen: dict[str, Any] = {}

    def on_open(station: Any) -> None:
        seen["units"] = dict(station.emulator.bench.slot_imus)  # truth: tests only
        seen["backdoor"] = station.emulator.backdoor
        station.inject("imu@3", DropBytes(count=10**12, skip=CUT_AFTER_BYTES, direction=Direction.TO_HOST))

    outcome = run_batch(BatchSettings(batch=str(path), out=out / "runs", seed=7, phases=("self_check", "imu_noise"),
                                      operator_name="tester"), _short_registry(), open_station, on_open=on_open)
    records = {u["serial"]: json.loads(Path(u["folder"], "record.json").read_text()) for u in outcome.document["units"]}
    return {"outcome": outcome, "records": records, "out": out / "runs", **seen}


def test_every_unit_gets_its_own_record_and_verdict(batch: dict[str, Any]) -> None:
    units = {u["serial"]: u for u in batch["outcome"].document["units"]}
    assert {s: (u["slot"], u["outcome"]) for s, u in units.items()} == {
        "TT-000301": ("1", "PASS"), "TT-000302": ("2", "FAIL"), "TT-000303": ("3", "ERROR")}
    noisy = batch["records"]["TT-000302"]
    failed = [m["name"] for m in noisy["measurements"] if m["outcome"] == "FAIL"]
    assert failed == ["imu_noise.gyro.white_noise_density.x"]  # its own profile's axis, nobody else's
    assert noisy["station"]["unit_profile"]["name"] == "noisy-gyro-x"
    for serial, record in batch["records"].items():
        assert record["tool_serial"] == serial
        assert record["traceability"]["batch"] == "LOT-1"
        assert record["traceability"]["slot"] == units[serial]["slot"]
        assert record["traceability"]["fixture_id"] == "EMU-FIXTURE-8"
        measured = {m["name"]: m["value"] for m in record["measurements"]}  # its own label, scanned in its slot
        assert measured["tool serial scanned"] == serial and measured["the scanned tool is the run's"] is True
        scans = [p for p in record["prompts"] if p["action"] == "scan_serial"]
        assert [p["parameters"]["slot"] for p in scans] == [units[serial]["slot"]]


def test_a_units_label_scan_is_asked_and_logged_once_in_its_own_log(batch: dict[str, Any]) -> None:
    for serial in batch["records"]:
        log = (batch["out"] / serial / "run.log").read_text()
        asked = [line for line in log.splitlines() if "operator prompt scan_serial:" in line]
        answered = [line for line in log.splitlines() if "operator prompt scan_serial answered" in line]
        assert len(asked) == 1 and len(answered) == 1, (serial, asked, answered)  # two recorders logged it twice


def test_the_unit_whose_imu_stops_answering_is_error_alone(batch: dict[str, Any]) -> None:
    dead = batch["records"]["TT-000303"]
    phases = {p["name"]: p for p in dead["phases"]}
    assert phases["self_check"]["outcome"] == "PASS"
    assert phases["imu_noise"]["outcome"] == "ERROR"
    assert "imu" in phases["imu_noise"]["reason"].lower() or "samples" in phases["imu_noise"]["reason"]
    shared = batch["outcome"].document["shared"]
    assert list(shared["dead_slots"]) == ["3"] and shared["fault"] is None
    for serial in ("TT-000301", "TT-000302"):  # the others recorded the whole phase
        phase = next(p for p in batch["records"][serial]["phases"] if p["name"] == "imu_noise")
        assert phase["outcome"] in ("PASS", "FAIL")
        assert phase["run_time_s"] >= NOISE_S


def test_the_station_ends_safe(batch: dict[str, Any]) -> None:
    """Every device safe at the end (the faulted unit's IMU, which answers nothing, named with its fault), no
    latch, the table stopped with its motors off, the chamber at its safe ambient."""
    document = batch["outcome"].document
    assert document["station_safe"] is True
    failed = [r for r in document["teardown"] if not r["ok"]]
    assert [r["device"] for r in failed] == ["imu@3"] and "slot 3" in failed[0]["faulted_unit"]
    assert not list(batch["out"].glob(".tiptrack-state/*.broken.json"))  # not latched broken
    truth = batch["backdoor"].truth()
    assert all(abs(axis["rate_dps"]) < 1e-9 and not axis["motor_on"] for axis in truth["turntable"])
    assert truth["chamber"]["setpoint_c"] == pytest.approx(23.0)


def test_each_unit_measures_its_own_noise_not_anothers(batch: dict[str, Any]) -> None:
    """Each unit's white-noise densities from its own stream against its own truth (the noisy unit's gyro x is
    five times the others'). The tolerance: the overlapping Allan deviation at tau = 1 s from 60 s of data has
    about 60 independent averages, a relative sigma of about 1/sqrt(2 x 60) = 9 % on the deviation; 4 sigma."""
    factor = {"gyro": 60.0 / DEG, "accel": 1e3 / 9.80665}
    for serial, slot in (("TT-000301", "1"), ("TT-000302", "2")):
        truth = batch["units"][slot].white_noise_densities()
        measured = {m["name"]: m["value"] for m in batch["records"][serial]["measurements"]}
        for sensor in ("gyro", "accel"):
            for index, axis in enumerate("xyz"):
                value = measured[f"imu_noise.{sensor}.white_noise_density.{axis}"] / factor[sensor]
                assert value / truth[sensor][index] == pytest.approx(1.0, abs=0.36), (serial, sensor, axis)
    one = {m["name"]: m["value"] for m in batch["records"]["TT-000301"]["measurements"]}
    two = {m["name"]: m["value"] for m in batch["records"]["TT-000302"]["measurements"]}
    assert two["imu_noise.gyro.white_noise_density.x"] > 3.0 * one["imu_noise.gyro.white_noise_density.x"]


def test_the_batch_record_lists_units_slots_verdicts_and_station_time(batch: dict[str, Any]) -> None:
    document = json.loads((batch["outcome"].folder / "batch.json").read_text())
    assert document["batch"] == "LOT-1" and document["outcome"] == "ERROR"
    assert document["shared_phases"] == ["self_check", "imu_noise"] and document["tool_phases"] == []
    assert [u["slot"] for u in document["units"]] == ["1", "2", "3"]
    shared = document["station_time_s"]["shared"]
    assert shared >= NOISE_S
    for unit in document["units"]:  # no tool phases: each unit's share is a third of the shared time
        assert unit["station_time_s"] == pytest.approx(shared / 3)
    log = (batch["outcome"].folder / "batch.log").read_text()  # the shared phases' own log
    assert "shared phase imu_noise started (slots answering: 1, 2, 3)" in log and "shared phase imu_noise done" in log


def test_the_results_database_has_every_unit_with_its_batch_and_slot(batch: dict[str, Any]) -> None:
    with sqlite3.connect(batch["out"] / "results.sqlite") as db:
        rows = db.execute("SELECT unit.serial, unit.batch, run.slot, run.outcome FROM run JOIN unit "
                          "ON unit.serial = run.unit_serial ORDER BY unit.serial").fetchall()
    assert rows == [("TT-000301", "LOT-1", "1", "PASS"), ("TT-000302", "LOT-1", "2", "FAIL"),
                    ("TT-000303", "LOT-1", "3", "ERROR")]


def test_the_operator_takes_one_slots_tool_out_and_moves_that_one() -> None:
    """A ``confirm`` prompt with a slot (what a batch asks before a tool's own phases) puts the tool in hand back
    in its slot and takes that slot's tool: the later moves move it, its own IMU with it."""
    config = load_station("emulated-fixture")
    config = config.model_copy(update={"slots": config.slots[:3]})
    with open_station(config, seed=5) as station:
        hands, tools = station.emulator.hands, station.emulator.slot_tools  # the emulator's hands: tests only
        assert len({id(tool) for tool in tools.values()}) == 3
        hands.act("confirm", {"slot": "2", "tool_serial": "TT-000002"})
        hands.act("move_tool", {"place": "pivot"})
        assert {name: tool.mount_kind for name, tool in tools.items()} == {"1": "table", "2": "pivot", "3": "table"}
        hands.act("confirm", {"slot": "3"})
        hands.act("move_tool", {"place": "stage"})
        assert {name: tool.mount_kind for name, tool in tools.items()} == {"1": "table", "2": "table", "3": "stage"}
        assert not station.emulator.bench.slot_imus["3"].on_table and station.emulator.bench.slot_imus["2"].on_table


# ------------------------------------------------------------------------------------------------ replay
def _tape(path: Path, calls: list[tuple[str, str, tuple[Any, ...], Any]]) -> Path:
    from tiptrack.run.batch_tape import TapeWriter, _key

    tape = TapeWriter(path)
    tape.write(("mark", "phase", "soak", 0))
    for device, name, args, result in calls:
        tape.write(("call", device, name, _key(args, {}), None, result))
    tape.write(("mark", "phase_end", "soak", 99, []))
    tape.close()
    return path


def _replay(path: Path) -> Any:
    from types import SimpleNamespace

    from tiptrack.run.batch_tape import ReplayStation

    live = SimpleNamespace(clock=None, table=object(), chamber=object(), slot_imus={"1": None}, operator=None,
                           fixture=None, stage=None, cameras=None, prompt_timeout_s=1.0)
    view = ReplayStation(live, "1", path, first_slot="1")
    view.begin("soak")
    return view


WAIT = [("clock", "now_ns", (), 1), ("imu", "temperature_c", (), 25.3), ("clock", "sleep", (30.0,), None),
        ("clock", "now_ns", (), 2), ("imu", "temperature_c", (), 25.1), ("table", "move_to", (2, 45.0), None)]


def test_a_replay_that_stops_waiting_sooner_skips_the_leads_remaining_polls(tmp_path: Path) -> None:
    view = _replay(_tape(tmp_path / "t", WAIT))
    assert view.clock.now_ns() == 1 and view.imu.temperature_c() == 25.3  # stable for this unit already
    view.table.move_to(2, 45.0)  # the lead waited one poll more: skipped
    assert view.end("soak") == [] and view._player.t_ns == 99  # at the lead's phase end (the last: live after)


def test_a_replay_that_asks_what_the_batch_did_not_stops_naming_the_call(tmp_path: Path) -> None:
    from tiptrack.run.batch_tape import ReplayDiverged

    view = _replay(_tape(tmp_path / "t", WAIT))
    with pytest.raises(ReplayDiverged, match=r"table\.move_to\(\(2, 30\.0\).*where the batch asked table\.move_to"):
        view.table.move_to(2, 30.0)
    view = _replay(_tape(tmp_path / "u", WAIT))
    view.clock.now_ns(), view.imu.temperature_c(), view.clock.sleep(30.0)
    view.clock.now_ns(), view.imu.temperature_c()
    with pytest.raises(ReplayDiverged, match=r"clock\.sleep.*where the batch asked table\.move_to"):
        view.clock.sleep(30.0)  # this unit would wait longer than the lead did


def test_sigterm_in_the_shared_phases_aborts_every_unit_and_leaves_the_station_safe(tmp_path: Path) -> None:
    import signal

    def terminated(context: Any) -> Any:
        signal.raise_signal(signal.SIGTERM)  # as `kill` would, while the batch's noise phase is being set up

    registry = [replace(p, make_config=terminated) if p.name == "imu_noise" else p for p in default_registry()]
    outcome = run_batch(BatchSettings(batch="TT-000601..TT-000602", out=tmp_path, seed=2,
                                      phases=("self_check", "imu_noise")), registry, open_station)
    document = json.loads((outcome.folder / "batch.json").read_text())
    assert outcome.outcome == "ABORTED" and outcome.exit_code == 2
    assert [u["outcome"] for u in document["units"]] == ["ABORTED", "ABORTED"]
    assert "SIGTERM" in document["aborted"] and document["station_safe"] is True
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the handlers are the process' own again


def test_a_signal_raised_while_one_slots_imu_is_read_stops_the_batch_and_kills_no_slot(tmp_path: Path) -> None:
    """The Ctrl-C / SIGTERM handler raises Aborted wherever the main thread is: most of a shared phase is spent in
    the fan-out's reads, whose guard against a unit that stopped answering must not take the abort for a dead
    unit (the batch went on, one slot short, and ignored every later signal)."""
    import numpy as np

    from tiptrack.devices.interfaces import ImuBatch
    from tiptrack.errors import TipTrackError
    from tiptrack.run.batch_tape import Recorder
    from tiptrack.run.phases import Aborted

    class Imu:
        def __init__(self, error: BaseException | None) -> None:
            self.error = error

        def read(self, count: int, **_: Any) -> ImuBatch:
            if self.error is not None:
                raise self.error
            return ImuBatch(t_ns=np.arange(count, dtype=np.int64), dtheta=np.zeros((count, 3)),
                            dvel=np.zeros((count, 3)))

    recorder = Recorder(tmp_path / "abort", {"1": Imu(None), "2": Imu(Aborted("aborted by SIGTERM"))})
    with pytest.raises(Aborted, match="SIGTERM"):
        recorder.fan_out("read", (25,), {})
    assert recorder.dead == {} and recorder.alive == ["1", "2"]
    recorder = Recorder(tmp_path / "dead", {"1": Imu(None), "2": Imu(TipTrackError("no answer"))})
    assert len(recorder.fan_out("read", (25,), {}).t_ns) == 25  # a unit that stops answering is dead alone
    assert list(recorder.dead) == ["2"] and recorder.alive == ["1"]


def test_a_batch_that_fails_itself_ends_every_unit_error_with_the_reason_and_the_station_safe(tmp_path: Path) -> None:
    def broken(station: Any) -> None:
        raise RuntimeError("the fixture's clamp reports open")

    outcome = run_batch(BatchSettings(batch="TT-000611..TT-000612", out=tmp_path, seed=2, phases=("self_check",)),
                        default_registry(), open_station, on_open=broken)
    document = json.loads((outcome.folder / "batch.json").read_text())
    assert outcome.outcome == "ERROR" and document["error"] == "RuntimeError: the fixture's clamp reports open"
    assert [u["outcome"] for u in document["units"]] == ["ERROR", "ERROR"] and document["station_safe"] is True


def test_a_replay_whose_procedure_is_done_sooner_than_the_batchs_phase_skips_the_rest(tmp_path: Path) -> None:
    """A unit whose own data met a stopping rule sooner (a thermal cycle's targets) ends its phase there: the
    station went on for the other units."""
    view = _replay(_tape(tmp_path / "t", [("table", "move_to", (2, 45.0), None), ("table", "move_to", (2, 0.0), None)]))
    view.table.move_to(2, 45.0)
    assert view.end("soak") == [] and view.unused_calls == 1


def test_a_units_clock_is_the_leads_between_shared_phases_and_the_stations_after_the_last(tmp_path: Path) -> None:
    """The runner reads the clock between phases: between two shared phases it is the lead's time there (the
    tape's), after the last one the live station's, so that the unit's first tool phase's run time starts when
    that unit's does (it counted every earlier unit's tool phases before: 290, 595, 887 ... s in a batch of 8)."""
    from types import SimpleNamespace

    from tiptrack.run.batch_tape import ReplayStation, TapeWriter

    tape = TapeWriter(tmp_path / "slot-1.tape")
    for event in (("mark", "phase", "a", 1_000, []), ("mark", "phase_end", "a", 5_000, []),
                  ("mark", "phase", "b", 5_000, []), ("mark", "phase_end", "b", 9_000, [])):
        tape.write(event)
    tape.close()
    live = SimpleNamespace(now_ns=lambda: 70_000_000_000)
    station = SimpleNamespace(clock=live, slot_imus={}, table=None, chamber=None, operator=None, fixture=None)
    unit = ReplayStation(station, "1", tmp_path / "slot-1.tape", first_slot="1")
    unit.begin("a")
    unit.end("a")
    assert unit.clock.now_ns() == 5_000  # between a and b: the lead's time
    unit.begin("b")
    unit.end("b")
    assert unit.clock.now_ns() == 70_000_000_000  # after the last shared phase: the station's
