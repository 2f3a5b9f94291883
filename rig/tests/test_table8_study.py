"""The Table 8 study on the engine: the same trials on a local Dask cluster of two worker processes as in process
(seeds spawned from one root, so where a trial ran does not matter), every filter on the same inputs (the vision
figures are the world's, one per trial), a recorded table that resumes without repeating finished trials, the
Markdown's cells, and refusals that name the option."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from tiptrack.cli import app
from tiptrack.errors import InputError
from tiptrack.studies.engine import TrialSeed, trial_seeds
from tiptrack.studies.study_store import open_study
from tiptrack.studies.table8_study import (FILTERS, KIND, ON_TIME, Cell, Table8Settings, markdown, run_table8,
                                           settings_json, table8_trial)

pytestmark = pytest.mark.module_cost(20)  # seconds, roughly (a local cluster's start and 8 one-second trials)

#: two cells of two one-second trials at 10 fps: about a second a trial with the on-time row
SMALL = Table8Settings(trajectories=("planar-path", "hand-3d"), rates_fps=(10.0,), seeds_per_cell=2, duration_s=1.0)


@pytest.fixture(scope="module")
def in_process() -> Any:
    return run_table8(SMALL, root_seed=8, workers=0)


def test_the_table_on_two_dask_workers_equals_the_table_in_process(in_process: Any) -> None:
    on_dask = run_table8(SMALL, root_seed=8, workers=2)
    assert not in_process.failed and not on_dask.failed
    assert [o.value for o in on_dask.outcomes] == [o.value for o in in_process.outcomes]
    assert [o.seed.value for o in on_dask.outcomes] == [s.value for s in trial_seeds(8, 4)]


def test_every_filter_runs_on_the_trials_same_world(in_process: Any) -> None:
    """One trial alone, from its seed, is the study's trial; its rows are the table's six filters and the
    on-time ESKF; the ESKF beats vision alone; the on-time row is not the delayed one (another world's fixes)."""
    first = in_process.outcomes[0]
    alone = table8_trial(Cell("planar-path", 10.0, 1.0, True), TrialSeed(index=0, root_seed=8))
    assert alone == first.value
    assert list(alone["filters"]) == [*FILTERS, ON_TIME]
    rows = alone["filters"]
    assert rows["eskf"]["tip_rms_mm"] < rows["vision-only"]["tip_rms_mm"]
    assert rows[ON_TIME]["tip_rms_mm"] != rows["eskf"]["tip_rms_mm"]
    assert alone["vision"]["frame_sets"] == pytest.approx(10.0, abs=1.0)


def test_the_markdown_gives_each_cells_median_and_quartiles(in_process: Any) -> None:
    text = markdown(in_process, "tiptrack table8-study ...", 3.0, "in process")
    values = in_process.values("hand-3d", 10.0, "eskf", "tip_rms_mm")
    assert len(values) == 2
    q1, median, q3 = np.percentile(values, [25, 50, 75])
    assert f"**{median:.3g}** ({q1:.3g}–{q3:.3g})" in text
    assert "## planar-path" in text and "## hand-3d" in text and "ESKF in detail" in text


def test_a_recorded_table_resumes_without_repeating_finished_trials(tmp_path: Path) -> None:
    """Interrupted after two of four trials (the store has them), the table run again runs the other two only
    and its result is the whole table's."""
    db = f"sqlite:///{tmp_path / 'studies.sqlite'}"
    calls: list[int] = []

    def counted(cell: Cell, seed: TrialSeed) -> dict[str, Any]:
        calls.append(seed.index)
        return {"filters": {name: {"tip_rms_mm": float(seed.index)} for name in FILTERS}, "vision": {}}

    class Interrupted(Exception):
        pass

    def interrupted(cell: Cell, seed: TrialSeed) -> dict[str, Any]:
        if seed.index >= 2:
            raise Interrupted
        return counted(cell, seed)

    with open_study(db, "t8", KIND, 3, settings_json(SMALL)) as store:
        first = run_table8(SMALL, 3, workers=0, store=store, trial=interrupted)
    assert [o.ok for o in first.outcomes] == [True, True, False, False]
    calls.clear()
    with open_study(db, "t8", KIND, 3, settings_json(SMALL)) as store:
        again = run_table8(SMALL, 3, workers=0, store=store, trial=counted)
        assert store.finished() == {0, 1, 2, 3}
    assert calls == [2, 3]  # the failed ones, run again; the finished ones read back
    assert [o.value["filters"]["eskf"]["tip_rms_mm"] for o in again.outcomes] == [0.0, 1.0, 2.0, 3.0]


def test_the_command_writes_the_table_and_refuses_bad_settings_by_name(tmp_path: Path) -> None:
    out, report = tmp_path / "t8.md", tmp_path / "t8.json"
    result = CliRunner().invoke(app, ["table8-study", "--root-seed", "8", "--seeds", "1", "--rates", "10",
                                      "--trajectories", "planar-path", "--duration", "1", "--no-on-time",
                                      "--workers", "0", "--out", str(out), "--json", str(report)])
    assert result.exit_code == 0, result.output
    assert "| 10 fps |" in out.read_text() and ON_TIME not in out.read_text()
    trials = json.loads(report.read_text())["trials"]
    assert [(t["trajectory"], t["camera_fps"], t["ok"]) for t in trials] == [("planar-path", 10.0, True)]
    for settings, where in ((Table8Settings(trajectories=("spiral",)), "--trajectories"),
                            (Table8Settings(rates_fps=(0.0,)), "--rates"),
                            (Table8Settings(seeds_per_cell=0), "--seeds")):
        with pytest.raises(InputError, match=where):
            settings.validate()
    bad = CliRunner().invoke(app, ["table8-study", "--root-seed", "1", "--rates", "20,fast"])
    assert bad.exit_code != 0 and "--rates" in str(bad.exception or bad.output)
