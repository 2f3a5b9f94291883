"""The thesis' Table 8 against the truth as a study on the engine (what ``tiptrack table8-study`` runs): every
cell (trajectory x camera rate) gets ``seeds_per_cell`` trials, each one simulated world (the sim-trial's inputs
for the trial's seed) and the six filters on those same inputs, plus the ESKF once more with every fix on time.
The same computation as ``tools/bench/bench_table8.cpp`` (which runs threads of one process on seeds 1..N), here
with the engine's seeds (trial ``i`` of root seed ``S``: the child ``i`` of ``SeedSequence(S)``), in process, on a
local Dask cluster or on a running one, and with the results database's resume (docs/studies.md).

A trial's value (JSON): ``{"filters": {row: {figure: value | None}}, "vision": {...}}`` with the rows
``ROWS`` and the figures ``FIGURES``; the PCRB (the bound's mean over the run) is computed for the two ESKF rows,
the only ones whose table shows its efficiency.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Optional, Sequence

import numpy as np

from tiptrack.errors import InputError
from tiptrack.sim_trial import TRAJECTORIES
from tiptrack.studies.engine import ProgressCallback, TrialOutcome, TrialSeed, run_trials
from tiptrack.studies.sim_trial_study import finite_number

if TYPE_CHECKING:
    from tiptrack.studies.study_store import StudyStore

#: the study's kind in the results database (table ``study``)
KIND = "table8"
#: the filters of the table, in its column order (the C++ bench's kFilters)
FILTERS = ("modified", "switch", "continuous", "eskf", "vision-only", "sdins-only")
ON_TIME = "eskf-on-time"
ROWS = FILTERS + (ON_TIME,)
FIGURES = ("tip_rms_mm", "attitude_rms_deg", "tip_p95_mm", "tip_max_mm", "nees_mean", "nis_mean",
           "pcrb_efficiency", "output_rate_hz", "alarm_missed_samples")
VISION = ("tip_fixes", "frame_sets", "fix_error_rms_mm")

Value = dict[str, Any]


@dataclass(frozen=True)
class Table8Settings:
    trajectories: tuple[str, ...] = TRAJECTORIES
    rates_fps: tuple[float, ...] = (20.0, 16.0, 10.0, 5.0)
    seeds_per_cell: int = 20
    duration_s: float = 60.0
    on_time: bool = True  # the ESKF once more with every fix delivered at its exposure epoch

    def validate(self) -> None:
        for trajectory in self.trajectories:
            if trajectory not in TRAJECTORIES:
                raise InputError(f"must be one of {', '.join(TRAJECTORIES)}", where="--trajectories",
                                 value=trajectory)
        if not self.trajectories:
            raise InputError("name at least one", where="--trajectories", value="")
        if not self.rates_fps or any(not (r > 0 and math.isfinite(r)) for r in self.rates_fps):
            raise InputError("camera rates must be positive frame sets per second", where="--rates",
                             value=",".join(f"{r:g}" for r in self.rates_fps))
        if self.seeds_per_cell < 1:
            raise InputError("must be at least 1", where="--seeds", value=self.seeds_per_cell)
        if not self.duration_s > 0:
            raise InputError("must be positive", where="--duration", value=self.duration_s)

    def cells(self) -> list["Cell"]:
        """One spec per trial: every cell's trials in a row, cells in table order."""
        return [Cell(t, r, self.duration_s, self.on_time) for t in self.trajectories for r in self.rates_fps
                for _ in range(self.seeds_per_cell)]


@dataclass(frozen=True)
class Cell:
    trajectory: str
    camera_fps: float
    duration_s: float
    on_time: bool


def table8_trial(cell: Cell, seed: TrialSeed) -> Value:
    """One trial: the world of the trial's seed, the six filters on it (and the on-time ESKF). Module-level so
    that it pickles to Dask workers."""
    from tiptrack import _core as core

    def inputs(latency_s: float) -> Any:
        return core.sim_trial_inputs(trajectory=cell.trajectory, duration_s=cell.duration_s,
                                     camera_fps=cell.camera_fps, seed=seed.value, camera_latency_s=latency_s)

    def figures(world: Any, name: str) -> dict[str, Optional[float]]:
        metrics = core.run_trial_filter(world, "eskf" if name == ON_TIME else name, pcrb=name in ("eskf", ON_TIME),
                                        keep_series=False)["metrics"]
        return {key: finite_number(metrics[key]) for key in FIGURES}

    world = inputs(0.03)
    out: Value = {"filters": {name: figures(world, name) for name in FILTERS}}
    if cell.on_time:
        out["filters"][ON_TIME] = figures(inputs(0.0), ON_TIME)
    vision = dict(world.vision)
    out["vision"] = {key: finite_number(vision.get(key)) for key in VISION}
    return out


@dataclass(frozen=True)
class Table8Study:
    settings: Table8Settings
    root_seed: int
    outcomes: list[TrialOutcome[Value]]

    @property
    def failed(self) -> list[TrialOutcome[Value]]:
        return [o for o in self.outcomes if not o.ok]

    @functools.cached_property
    def cells(self) -> list[Cell]:
        """Each trial's cell, by trial index."""
        return self.settings.cells()

    def values(self, trajectory: str, fps: float, row: str, figure: str) -> list[float]:
        """The finite values of one figure of one row over a cell's finished trials."""
        out = []
        for o in self.outcomes:
            cell = self.cells[o.index]
            if not o.ok or o.value is None or cell.trajectory != trajectory or cell.camera_fps != fps:
                continue
            value = o.value["filters"].get(row, {}).get(figure)
            if value is not None:
                out.append(float(value))
        return out


def run_table8(settings: Table8Settings, root_seed: int, workers: Optional[int] = None,
               scheduler: Optional[str] = None, progress: Optional[ProgressCallback] = None,
               store: Optional["StudyStore"] = None,
               trial: Callable[[Cell, TrialSeed], Value] = table8_trial) -> Table8Study:
    """Every trial of the table; with ``store`` each outcome is stored as it arrives and the finished ones are
    read back instead of run (an interrupted table resumes). ``trial``: the trial function (a test's stand-in
    counts the calls)."""
    settings.validate()
    specs = settings.cells()
    finished = {i for i in store.finished() if i < len(specs)} if store is not None else set()
    outcomes = run_trials(trial, specs, root_seed, workers=workers, scheduler=scheduler, progress=progress,
                          on_outcome=store.store if store is not None else None, skip=finished)
    if store is not None and finished:
        outcomes = sorted([*store.outcomes(finished), *outcomes], key=lambda o: o.index)
    return Table8Study(settings=settings, root_seed=root_seed, outcomes=outcomes)


def settings_json(settings: Table8Settings) -> dict[str, Any]:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(settings).items()}


def _cell(values: Sequence[float]) -> str:
    """**median** (inter-quartile range), as the C++ bench prints a cell."""
    if not values:
        return "–"
    q1, median, q3 = (float(np.percentile(values, q)) for q in (25, 50, 75))
    return f"**{median:.3g}** ({q1:.3g}–{q3:.3g})"


def markdown(study: Table8Study, command: str, wall_s: float, where: str) -> str:
    """The table as docs/fusion-table8.md lays it out: tip RMS per filter and rate, attitude RMS, the ESKF's
    detail, per trajectory."""
    s = study.settings
    rows = [r for r in ROWS if s.on_time or r != ON_TIME]
    lines = ["# Thesis Table 8 against the truth, on the study engine", "",
             "Generated by `tiptrack table8-study` (do not edit by hand). Regenerate with", "", "```sh", command,
             "```", "",
             f"Each trial: the simulated trial of `tiptrack sim-trial`, {s.duration_s:g} s on the thesis rig, the six "
             "filters on the same inputs (the ESKF once more with every fix on time). Seeds: trial i's is the child i "
             f"of SeedSequence({study.root_seed}); {s.seeds_per_cell} per cell; {len(study.outcomes)} trials "
             f"({len(study.failed)} failed) in {wall_s:.0f} s wall, {where}.", "",
             "Cells: tip RMS against the truth over every 100 Hz output, mm: **median** (inter-quartile range) over "
             "the trials.", ""]
    for trajectory in s.trajectories:
        lines += [f"## {trajectory}", "", "| camera rate | " + " | ".join(rows) + " |",
                  "|---|" + "---|" * len(rows)]
        for fps in s.rates_fps:
            lines.append(f"| {fps:g} fps | " + " | ".join(
                _cell(study.values(trajectory, fps, r, "tip_rms_mm")) for r in rows) + " |")
        attitude_rows = [r for r in rows if r != "vision-only"]
        lines += ["", "Attitude RMS, deg:", "", "| camera rate | " + " | ".join(attitude_rows) + " |",
                  "|---|" + "---|" * len(attitude_rows)]
        for fps in s.rates_fps:
            lines.append(f"| {fps:g} fps | " + " | ".join(
                _cell(study.values(trajectory, fps, r, "attitude_rms_deg")) for r in attitude_rows) + " |")
        detail = ("tip_rms_mm", "attitude_rms_deg", "tip_p95_mm", "tip_max_mm", "nees_mean", "nis_mean",
                  "pcrb_efficiency", "output_rate_hz", "alarm_missed_samples")
        lines += ["", "ESKF in detail:", "", "| camera rate | " + " | ".join(detail) + " |",
                  "|---|" + "---|" * len(detail)]
        for fps in s.rates_fps:
            for row in ("eskf", ON_TIME) if s.on_time else ("eskf",):
                label = f"{fps:g} fps" + (", on time" if row == ON_TIME else "")
                lines.append(f"| {label} | " + " | ".join(
                    _cell(study.values(trajectory, fps, row, f)) for f in detail) + " |")
        lines.append("")
    for outcome in study.failed:
        cell = study.cells[outcome.index]
        lines.append(f"- trial {outcome.index} ({cell.trajectory}, {cell.camera_fps:g} fps, seed "
                     f"{outcome.seed.value}) failed: {outcome.error}")
    return "\n".join(lines).rstrip() + "\n"
