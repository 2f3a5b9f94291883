"""A recorded study on a Dask scheduler and two workers that are separate processes (`dask scheduler`, `dask
worker`, as on the line's machines, not a LocalCluster of this process) gives the same trials as the same study in
process, and stores every one of them in the results database from the main process as they arrive."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Iterator

import pytest
from typer.testing import CliRunner

from tiptrack.cli import app
from tiptrack.sim_trial import SimTrialSettings
from tiptrack.studies.sim_trial_study import KIND, run_study, settings_json
from tiptrack.studies.study_store import open_study

pytestmark = pytest.mark.module_cost(15)  # seconds, roughly (measured 8-9 s)

#: a short simulated trial: a few tenths of a second each
SHORT = SimTrialSettings(duration_s=1.0, camera_fps=10.0)
#: how long the processes may take to start on a loaded machine before the fixture gives up (not a test figure)
START_TIMEOUT_S = 120.0


def _stop(processes: list[subprocess.Popen]) -> None:
    """Each process's own group (a worker's nanny and its worker process) terminated, then killed if it stays."""
    for process in processes:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGTERM)
    for process in processes:
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


@pytest.fixture(scope="module")
def dask_processes(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """`dask scheduler` and two `dask worker --nthreads 1` as subprocesses, always stopped; the scheduler's
    address."""
    from distributed import Client

    folder = tmp_path_factory.mktemp("dask")
    scheduler_file = folder / "scheduler.json"
    dask = str(Path(sys.executable).with_name("dask"))
    processes: list[subprocess.Popen] = []
    logs = []

    def start(name: str, *args: str) -> None:
        log = (folder / f"{name}.log").open("w")
        logs.append(log)
        processes.append(subprocess.Popen([dask, *args], cwd=folder, stdout=log, stderr=subprocess.STDOUT,
                                          start_new_session=True))

    try:
        start("scheduler", "scheduler", "--port", "0", "--scheduler-file", str(scheduler_file), "--no-dashboard")
        deadline = time.monotonic() + START_TIMEOUT_S
        while not scheduler_file.exists() or not scheduler_file.read_text().strip():
            if processes[0].poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"dask scheduler did not start: {(folder / 'scheduler.log').read_text()[-2000:]}")
            time.sleep(0.2)
        for n in (1, 2):
            start(f"worker{n}", "worker", "--scheduler-file", str(scheduler_file), "--nthreads", "1",
                  "--no-dashboard")
        address = json.loads(scheduler_file.read_text())["address"]
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=START_TIMEOUT_S)
            assert len(client.scheduler_info()["workers"]) == 2
        yield address
    finally:
        _stop(processes)
        for log in logs:
            log.close()


def test_a_recorded_study_on_separate_dask_processes_equals_the_same_study_in_process(
        tmp_path: Path, dask_processes: str) -> None:
    db = f"sqlite:///{tmp_path / 'studies.sqlite'}"
    out = tmp_path / "study.json"
    result = CliRunner().invoke(app, ["sim-trial-study", "--runs", "4", "--root-seed", "21", "--duration", "1",
                                      "--camera-fps", "10", "--scheduler", dask_processes, "--db", db,
                                      "--study", "on-dask", "--json", str(out)])
    assert result.exit_code == 0, result.output
    local = run_study(SHORT, runs=4, root_seed=21, workers=0)
    assert not local.failed
    report = json.loads(out.read_text())
    assert [t["figures"] for t in report["trials"]] == [o.value for o in local.outcomes]
    assert [t["seed"] for t in report["trials"]] == [o.seed.value for o in local.outcomes]
    with open_study(db, "on-dask", KIND, 21, settings_json(SHORT)) as store:
        assert store.finished() == {0, 1, 2, 3}
        assert [(o.index, o.value) for o in store.outcomes()] == [(o.index, o.value) for o in local.outcomes]
    # run again on the workers: every trial is finished, nothing is submitted, the report is the same
    again = CliRunner().invoke(app, ["sim-trial-study", "--runs", "4", "--root-seed", "21", "--duration", "1",
                                     "--camera-fps", "10", "--scheduler", dask_processes, "--db", db,
                                     "--study", "on-dask", "--json", str(out)])
    assert again.exit_code == 0, again.output
    assert json.loads(out.read_text()) == report
