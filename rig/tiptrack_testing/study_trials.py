"""Trial functions for the study-engine tests (rig/tests/test_study_engine.py): module-level, so that they pickle
to Dask workers by reference."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from tiptrack.sim_trial import SimTrialSettings
from tiptrack.studies.engine import TrialSeed
from tiptrack.studies.sim_trial_study import Figures, sim_trial_figures


def draw(spec: int, seed: TrialSeed) -> tuple[int, int, float]:
    """The trial's integer seed, its spec and a draw from its generator."""
    return seed.value, spec, float(seed.rng().normal())


def fail_on_three(spec: int, seed: TrialSeed) -> tuple[int, int, float]:
    """As :func:`draw`, but the spec 3 raises."""
    if spec == 3:
        raise RuntimeError(f"trial spec {spec} refused")
    return draw(spec, seed)


def counted_sim_trial(calls: Path, settings: SimTrialSettings, seed: TrialSeed,
                      fail_index: Optional[int] = None) -> Figures:
    """The study's sim-trial (:func:`sim_trial_figures`), first appending the trial's index to the file ``calls``
    (one line per call, so a test counts the trials run); the trial ``fail_index`` raises instead. Bind ``calls``
    (and ``fail_index``) with functools.partial."""
    with calls.open("a") as out:
        out.write(f"{seed.index}\n")
    if seed.index == fail_index:
        raise RuntimeError(f"trial {seed.index} refused")
    return sim_trial_figures(settings, seed)


def called(calls: Path) -> list[int]:
    """The trial indices :func:`counted_sim_trial` recorded, in call order."""
    return [int(line) for line in calls.read_text().split()] if calls.exists() else []
