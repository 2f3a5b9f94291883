"""The production run's framework pieces that need no station: phase selection, tool-serial format, how a
phase is called, section merging, the soak's step checkpoint, the abort signals and the broken latch."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest

from tiptrack.errors import InputError
from tiptrack.records.raw import PhaseSink, RawStore, load_checkpoint, read_stream
from tiptrack.run.adapters import _StepCheckpointSink
from tiptrack.run.phases import Aborted, Phase
from tiptrack.run.registry import default_registry
from tiptrack.run.runner import check_tool_serial, merge_sections, select_phases
from tiptrack.run.safety import AbortSignals, latch_path, refuse_if_broken, set_latch, StationBroken


def test_tool_serial_format() -> None:
    assert check_tool_serial("TT-012345") == "TT-012345"
    for bad in ("TT-12345", "tt-012345", "TT-0123456", "XX-012345", "TT-01234a", ""):
        with pytest.raises(InputError, match="--tool-serial"):
            check_tool_serial(bad)


def test_phase_selection_keeps_registry_order_and_refuses_unknown_names() -> None:
    registry = default_registry()
    default = select_phases(registry, None, ())
    assert default[0] == "self_check" and "table_check" not in default and default[-1] == "accuracy_trial"
    assert select_phases(registry, ("accuracy_trial", "self_check"), ()) == ["self_check", "accuracy_trial"]
    assert "thermal_ramp" not in select_phases(registry, None, ("thermal_ramp",))
    with pytest.raises(InputError, match="--skip"):
        select_phases(registry, None, ("soak",))


def test_a_phase_is_called_with_the_keywords_its_entry_accepts() -> None:
    seen = {}

    def plain(station, config, progress):
        seen["plain"] = config

    def full(station, config, progress, resume_from=None, raw_sink=None):
        seen["full"] = (resume_from, raw_sink)

    Phase("a", "a", entry=plain, resumable=True).call(None, 1, print, raw_sink="sink", resume_from={"x": 1})
    Phase("b", "b", entry=full, resumable=True).call(None, 2, print, raw_sink="sink", resume_from={"x": 1})
    Phase("c", "c", entry=full).call(None, 3, print, raw_sink="sink", resume_from={"x": 1})
    assert seen["plain"] == 1 and seen["full"] == (None, "sink")  # phase c is not resumable


def test_thermal_sections_of_soak_and_ramp_merge_other_sections_are_replaced() -> None:
    sections = {"imu": {"a": 1}, "thermal": {"soak": 1}}
    merge_sections(sections, {"thermal": {"ramp": 2}, "imu": {"b": 2}})
    assert sections == {"imu": {"b": 2}, "thermal": {"soak": 1, "ramp": 2}}


def test_the_soak_step_results_become_the_phase_checkpoint(tmp_path: Path) -> None:
    store = RawStore(tmp_path / "raw")
    sink = PhaseSink(store, "thermal_soak", tmp_path / "soak.checkpoint.json")
    steps: list[dict] = []
    wrapped = _StepCheckpointSink(sink, steps)
    wrapped("soak -20C/X 0", {"t_ns": np.arange(3), "dtheta": np.zeros((3, 3))})
    assert load_checkpoint(tmp_path / "soak.checkpoint.json") is None  # raw data only
    wrapped("soak -20C/result", {"temperature_c": np.array([-19.9]), "gyro_bias": np.array([1e-3, 0.0, -1e-3]),
                                 "start_s": np.array([10.0])})
    state = load_checkpoint(tmp_path / "soak.checkpoint.json")
    assert state == {"steps": [{"name": "soak -20C", "temperature_c": -19.9, "gyro_bias": [1e-3, 0.0, -1e-3],
                                "start_s": 10.0}]}
    store.close()
    assert len(read_stream(tmp_path / "raw" / "thermal_soak" / "soak -20C".replace(" ", "_") / "X_0.arrows")) == 3


def test_abort_signals_raise_in_the_main_thread_and_wait_while_shielded() -> None:
    with AbortSignals() as signals:
        with signals.shield():
            os.kill(os.getpid(), signal.SIGTERM)  # noted, not raised: a teardown must finish
        assert signals.received == ["SIGTERM"]
        with pytest.raises(Aborted, match="SIGTERM"):
            signals.check()
    with AbortSignals():
        with pytest.raises(Aborted, match="SIGINT"):
            os.kill(os.getpid(), signal.SIGINT)
            signal.sigtimedwait([], 0.1)  # give the handler a bytecode boundary
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_a_latched_station_is_refused_with_how_to_rehome_it(tmp_path: Path) -> None:
    latch = latch_path(tmp_path, "bench 1")
    refuse_if_broken(latch, "bench 1")  # not latched: nothing happens
    set_latch(latch, station="bench 1", tool_serial="TT-000001", reason="teardown failed: turntable: gone",
              results=[{"device": "turntable", "ok": False, "error": "gone"}])
    assert json.loads(latch.read_text())["reason"].startswith("teardown failed")
    with pytest.raises(StationBroken, match="rehome"):
        refuse_if_broken(latch, "bench 1")
