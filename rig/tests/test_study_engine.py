"""The study engine (tiptrack.studies.engine) and tiptrack sim-trial-study: seeds spawned by trial index, the
same results in process and on a 2-worker Dask cluster whatever the submission order, failed trials reported
with their index and seed, and the command's JSON."""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest
from typer.testing import CliRunner

from tiptrack.cli import app
from tiptrack.errors import InputError
from tiptrack.sim_trial import SimTrialSettings
from tiptrack.studies.engine import TrialSeed, run_trials, trial_seeds
from tiptrack.studies.sim_trial_study import FIGURES, run_study, sim_trial_figures
from tiptrack_testing.study_trials import draw, fail_on_three

#: a short simulated trial: a few tenths of a second each
SHORT = SimTrialSettings(duration_s=1.0, camera_fps=10.0)


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    """A 2-worker local cluster (1 thread each), shared by the module's tests through its address."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        yield cluster.scheduler_address


def test_seeds_are_the_children_of_the_root_sequence() -> None:
    children = np.random.SeedSequence(7).spawn(5)
    for seed, child in zip(trial_seeds(7, 5), children):
        assert seed.sequence().generate_state(4).tolist() == child.generate_state(4).tolist()
    # trial i's seed does not depend on the size of the study
    assert trial_seeds(7, 2)[1].value == trial_seeds(7, 50)[1].value


def test_in_process_and_cluster_agree_whatever_the_order(scheduler: str) -> None:
    specs = list(range(6))
    in_process = run_trials(draw, specs, root_seed=11, workers=0)
    assert [o.index for o in in_process] == specs
    on_cluster = run_trials(draw, specs, root_seed=11, scheduler=scheduler)
    shuffled = run_trials(draw, specs, root_seed=11, scheduler=scheduler, submit_order=[4, 1, 5, 0, 3, 2])
    one = run_trials(draw, specs, root_seed=11, workers=1, submit_order=[5, 4, 3, 2, 1, 0])
    values = [o.value for o in in_process]
    assert [o.value for o in on_cluster] == values
    assert [o.value for o in shuffled] == values
    assert [o.value for o in one] == values
    assert [v[1] for v in values] == specs
    other = run_trials(draw, specs, root_seed=12, workers=0)
    assert all(a.value != b.value for a, b in zip(in_process, other))


def test_own_local_cluster_is_started_and_closed() -> None:
    outcomes = run_trials(draw, [0, 1, 2], root_seed=5, workers=2)
    assert [o.value for o in outcomes] == [o.value for o in run_trials(draw, [0, 1, 2], root_seed=5, workers=0)]


def test_a_failed_trial_is_reported_and_the_others_return(scheduler: str, caplog: pytest.LogCaptureFixture) -> None:
    for where in ({"workers": 0}, {"scheduler": scheduler}):
        with caplog.at_level(logging.WARNING, logger="tiptrack.studies.engine"):
            outcomes = run_trials(fail_on_three, [0, 1, 2, 3, 4], root_seed=3, **where)
        assert [o.ok for o in outcomes] == [True, True, True, False, True]
        failed = outcomes[3]
        assert failed.index == 3 and failed.seed == TrialSeed(index=3, root_seed=3) and failed.value is None
        assert "RuntimeError" in (failed.error or "") and "refused" in (failed.error or "")
        assert outcomes[4].value == draw(4, TrialSeed(index=4, root_seed=3))
        assert f"trial 3 (seed {failed.seed.value}) failed" in caplog.text


@pytest.mark.parametrize(("kwargs", "where"), [({"workers": -1}, "--workers"),
                                               ({"workers": 2, "scheduler": "tcp://a:1"}, "--scheduler"),
                                               ({"scheduler": "localhost"}, "--scheduler"),
                                               ({"submit_order": [0, 0]}, "submit_order")])
def test_bad_options_name_the_option(kwargs: dict, where: str) -> None:
    with pytest.raises(InputError, match=where):
        run_trials(draw, [0, 1], root_seed=1, **kwargs)


def test_sim_trial_study_is_the_same_in_process_and_on_the_cluster(scheduler: str) -> None:
    local = run_study(SHORT, runs=4, root_seed=21, workers=0)
    remote = run_study(SHORT, runs=4, root_seed=21, scheduler=scheduler)
    assert not local.failed and not remote.failed
    assert [o.value for o in local.outcomes] == [o.value for o in remote.outcomes]
    tip = [o.value["tip_rms_mm"] for o in local.outcomes]
    assert len(set(tip)) == 4  # the trials differ from one another
    # a trial is sim-trial with its seed
    assert sim_trial_figures(SHORT, local.outcomes[2].seed) == local.outcomes[2].value
    summary = local.summary()["tip_rms_mm"]
    assert summary.n == 4 and summary.mean == pytest.approx(float(np.mean(tip)))
    assert summary.std == pytest.approx(float(np.std(tip, ddof=1)))
    assert summary.min <= summary.p5 <= summary.p50 <= summary.p95 <= summary.max
    other = run_study(SHORT, runs=4, root_seed=22, workers=0)
    assert [o.value["tip_rms_mm"] for o in other.outcomes] != tip


def test_cli_writes_every_trials_seed_and_figures(tmp_path: Path) -> None:
    out = tmp_path / "study" / "study.json"
    result = CliRunner().invoke(app, ["sim-trial-study", "--runs", "3", "--root-seed", "9", "--workers", "1",
                                      "--duration", "1", "--camera-fps", "10", "--json", str(out)])
    assert result.exit_code == 0, result.output
    report = json.loads(out.read_text())
    assert report["command"] == "sim-trial-study" and report["runs"] == 3 and report["failed"] == 0
    assert [t["index"] for t in report["trials"]] == [0, 1, 2]
    assert [t["seed"] for t in report["trials"]] == [s.value for s in trial_seeds(9, 3)]
    assert set(report["summary"]) == set(FIGURES)
    assert set(report["summary"]["tip_rms_mm"]) == {"n", "mean", "std", "min", "p5", "p50", "p95", "max"}
    assert all(isinstance(t["figures"]["attitude_rms_deg"], float) for t in report["trials"])
    assert "tip_rms_mm" in result.output


def test_cli_runs_on_a_running_scheduler(tmp_path: Path, scheduler: str) -> None:
    out = tmp_path / "study.json"
    args = ["sim-trial-study", "--runs", "2", "--root-seed", "9", "--duration", "1", "--camera-fps", "10"]
    remote = CliRunner().invoke(app, [*args, "--scheduler", scheduler, "--json", str(out)])
    assert remote.exit_code == 0, remote.output
    local = run_study(SHORT, runs=2, root_seed=9, workers=0)
    assert [t["figures"] for t in json.loads(out.read_text())["trials"]] == [o.value for o in local.outcomes]


def test_cli_refuses_both_workers_and_scheduler() -> None:
    result = CliRunner().invoke(app, ["sim-trial-study", "--runs", "2", "--root-seed", "1", "--workers", "2",
                                      "--scheduler", "tcp://127.0.0.1:1", "--duration", "1"])
    assert result.exit_code != 0
    assert "--scheduler" in str(result.exception) or "--scheduler" in result.output
