"""A study recorded in the results database as its trials arrive (tiptrack.studies.study_store, run_trials'
on_outcome and skip, tiptrack sim-trial-study --db --study): an interrupted study resumes running only the
unfinished trials and ends equal to an uninterrupted one; a failed trial is stored as failed and run again; a
study name reused with another root seed, settings or kind is refused naming --study."""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from tiptrack.cli import app
from tiptrack.errors import InputError
from tiptrack.sim_trial import SimTrialSettings
from tiptrack.studies.engine import TrialOutcome, run_trials
from tiptrack.studies.sim_trial_study import KIND, run_study, settings_json, study_json
from tiptrack.studies.study_store import open_study
from tiptrack_testing.study_trials import called, counted_sim_trial, draw

pytestmark = pytest.mark.module_cost(10)  # seconds, roughly (measured 8-9 s)

#: a short simulated trial: a few tenths of a second each
SHORT = SimTrialSettings(duration_s=1.0, camera_fps=10.0)
CLI_SHORT = ["--duration", "1", "--camera-fps", "10", "--workers", "1"]


def _url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'db' / 'studies.sqlite'}"


def test_run_trials_skips_the_given_trials_and_hands_each_outcome_over_as_it_arrives() -> None:
    seen: list[TrialOutcome] = []
    outcomes = run_trials(draw, list(range(6)), root_seed=4, workers=0, skip={1, 4}, on_outcome=seen.append,
                          submit_order=[5, 4, 3, 2, 1, 0])
    assert [o.index for o in outcomes] == [0, 2, 3, 5]  # trial order, the skipped left out
    assert [o.index for o in seen] == [5, 3, 2, 0]  # as they arrived
    whole = run_trials(draw, list(range(6)), root_seed=4, workers=0)
    assert [o.value for o in outcomes] == [whole[i].value for i in (0, 2, 3, 5)]  # the seeds are by index


def test_an_interrupted_study_resumes_running_only_the_unfinished_trials(tmp_path: Path) -> None:
    url, calls = _url(tmp_path), tmp_path / "calls.txt"
    trial = functools.partial(counted_sim_trial, calls)
    arrived: list[int] = []

    def interrupt_after_three(outcome: TrialOutcome) -> None:
        arrived.append(outcome.index)
        if len(arrived) == 3:
            raise KeyboardInterrupt

    with open_study(url, "resume", KIND, 21, settings_json(SHORT)) as store:
        with pytest.raises(KeyboardInterrupt):
            run_study(SHORT, runs=8, root_seed=21, workers=0, store=store, on_outcome=interrupt_after_three,
                      trial=trial)
        assert store.finished() == {0, 1, 2}  # each stored before the callback saw it
    assert called(calls) == [0, 1, 2]
    with open_study(url, "resume", KIND, 21, settings_json(SHORT)) as store:
        resumed = run_study(SHORT, runs=8, root_seed=21, workers=0, store=store, trial=trial)
        assert store.finished() == set(range(8))
    assert called(calls) == [0, 1, 2, 3, 4, 5, 6, 7]  # the second run ran trials 3 to 7 only
    whole = run_study(SHORT, runs=8, root_seed=21, workers=0)
    assert [(o.index, o.seed, o.value, o.error) for o in resumed.outcomes] == \
        [(o.index, o.seed, o.value, o.error) for o in whole.outcomes]
    assert study_json(resumed) == study_json(whole)


def test_a_failed_trial_is_stored_as_failed_and_run_again_on_restart(tmp_path: Path) -> None:
    url, calls = _url(tmp_path), tmp_path / "calls.txt"
    with open_study(url, "retry", KIND, 5, settings_json(SHORT)) as store:
        first = run_study(SHORT, runs=3, root_seed=5, workers=0, store=store,
                          trial=functools.partial(counted_sim_trial, calls, fail_index=1))
        assert [o.ok for o in first.outcomes] == [True, False, True]
        assert store.finished() == {0, 2}
        (failed,) = [o for o in store.outcomes() if not o.ok]
        assert failed.index == 1 and failed.value is None and "RuntimeError: trial 1 refused" in (failed.error or "")
        again = run_study(SHORT, runs=3, root_seed=5, workers=0, store=store,
                          trial=functools.partial(counted_sim_trial, calls))
        assert store.finished() == {0, 1, 2}  # the failed row replaced
    assert called(calls) == [0, 1, 2, 1]
    assert not again.failed
    assert [o.value for o in again.outcomes] == [o.value for o in run_study(SHORT, runs=3, root_seed=5,
                                                                            workers=0).outcomes]


def test_a_study_name_reused_with_another_root_seed_settings_or_kind_is_refused(tmp_path: Path) -> None:
    url = _url(tmp_path)
    open_study(url, "s1", KIND, 7, settings_json(SHORT)).close()
    open_study(url, "s1", KIND, 7, settings_json(SHORT)).close()  # the same study: opened again
    with pytest.raises(InputError, match=r"^--study: .*its root seed is 7, not 8.*\(got 's1'\)"):
        open_study(url, "s1", KIND, 8, settings_json(SHORT))
    other = dataclasses.replace(SHORT, camera_fps=20.0)
    with pytest.raises(InputError, match=r"^--study: .*its settings differ \(camera_fps 10.0 there, 20.0 here\)"):
        open_study(url, "s1", KIND, 7, settings_json(other))
    with pytest.raises(InputError, match=r"^--study: .*its kind is 'sim-trial', not 'other'"):
        open_study(url, "s1", "other", 7, settings_json(SHORT))
    with pytest.raises(InputError, match=r"^--study: must be 1 to 128"):
        open_study(url, "", KIND, 7, settings_json(SHORT))


def test_cli_resumes_a_study_and_refuses_its_name_with_another_root_seed(tmp_path: Path) -> None:
    db = _url(tmp_path)
    args = ["sim-trial-study", "--root-seed", "9", *CLI_SHORT, "--db", db, "--study", "cli"]
    first = CliRunner().invoke(app, [*args, "--runs", "2"])
    assert first.exit_code == 0, first.output
    out = tmp_path / "study.json"
    second = CliRunner().invoke(app, [*args, "--runs", "3", "--json", str(out)])  # extended: trial 2 runs
    assert second.exit_code == 0, second.output
    report = json.loads(out.read_text())
    whole = run_study(SHORT, runs=3, root_seed=9, workers=0)
    assert report["runs"] == 3 and [t["figures"] for t in report["trials"]] == [o.value for o in whole.outcomes]
    with open_study(db, "cli", KIND, 9, settings_json(SHORT)) as store:
        assert store.finished() == {0, 1, 2}
    refused = CliRunner().invoke(app, ["sim-trial-study", "--root-seed", "10", *CLI_SHORT, "--db", db,
                                       "--study", "cli", "--runs", "2"])
    assert refused.exit_code != 0
    message = str(refused.exception) + refused.output
    assert "--study" in message and "root seed is 9, not 10" in message
    alone = CliRunner().invoke(app, ["sim-trial-study", "--root-seed", "9", *CLI_SHORT, "--study", "x", "--runs", "1"])
    assert alone.exit_code != 0 and "--db" in str(alone.exception) + alone.output
