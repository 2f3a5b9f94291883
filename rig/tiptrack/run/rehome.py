"""``tiptrack rehome``: bring a station latched broken back to a known state, then remove the latch.

Every table axis is homed (and its motor switched off), every stage axis (linear or rotary) is fault-reset,
enabled, moved to the low end of its travel (``Stage.travel``: the station file's, narrowed by the drive's limits)
and disabled, the chamber is set to ambient, the station self-checks, and the teardown runs;
the latch is removed only if every step succeeded.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tiptrack.devices.errors import DeviceError
from tiptrack.errors import TipTrackError
from tiptrack.run.safety import clear_latch, default_state_dir, latch_path, read_latch, teardown
from tiptrack.station.config import load_station
from tiptrack.station.protocol import StationOpener


@dataclass
class RehomeReport:
    ok: bool = True
    lines: list[str] = field(default_factory=list)

    def step(self, text: str, ok: bool = True) -> None:
        self.lines.append(("ok    " if ok else "FAIL  ") + text)
        self.ok = self.ok and ok


def rehome_station(station: str, out: Path | None, state_dir: Path | None, open_station: StationOpener,
                   seed: int | None = None, timeout_s: float = 120.0) -> RehomeReport:
    config = load_station(station)
    latch = latch_path(state_dir or default_state_dir(config.emulated, out), config.name)
    report = RehomeReport()
    previous = read_latch(latch)
    report.lines.append(f"latch {latch}: " + (f"set since {previous.get('since')} ({previous.get('reason')})"
                                              if previous else "not set"))
    kwargs: dict[str, Any] = {"require_ok": False}
    if config.emulated:
        kwargs["seed"] = seed if seed is not None else 1
    st = open_station(config, **kwargs)
    try:
        if st.table is not None:
            for axis in st.table.axes:
                try:
                    st.table.motor_on(axis)
                    st.table.home(axis)
                    st.table.wait_done(axis, timeout_s)
                    st.table.motor_off(axis)
                    report.step(f"table axis {axis} homed")
                except DeviceError as error:
                    report.step(f"table axis {axis}: {error}", False)
        if st.stage is not None:
            for axis in st.stage.axes:
                try:
                    st.stage.fault_reset(axis)
                    st.stage.enable(axis)
                    park = st.stage.travel(axis)[0]
                    unit = "rad" if st.stage.axis_kind(axis) == "rotary" else "m"
                    st.stage.move_to(axis, park)
                    st.stage.wait_reached(axis, timeout_s)
                    st.stage.disable(axis)
                    report.step(f"stage axis {axis} reset and parked at {park:g} {unit}")
                except (DeviceError, AttributeError, KeyError) as error:
                    report.step(f"stage axis {axis}: {error}", False)
        if st.chamber is not None:
            try:
                st.chamber.safe()
                report.step("chamber to ambient")
            except DeviceError as error:
                report.step(f"chamber: {error}", False)
        check = st.self_check()
        report.step("self-check: " + check.summary().replace("\n", "; "), check.ok)
    except TipTrackError as error:
        report.step(str(error), False)
    finally:
        outcome = teardown(st)
        report.step(outcome.summary(), outcome.ok)
    if report.ok:
        clear_latch(latch)
    return report
