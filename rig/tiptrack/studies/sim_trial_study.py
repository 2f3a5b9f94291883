"""The Monte-Carlo study of the simulated trial (what ``tiptrack sim-trial-study`` runs): the same settings as
``tiptrack sim-trial``, run once per trial with the trial's seed (:attr:`TrialSeed.value`, a 32-bit integer from
the trial's child of ``SeedSequence(root_seed)``), and the distribution of each figure over the trials.

JSON keys: command, root_seed, runs, failed, settings (as sim-trial's, without the seed), figures (the names
summarised), summary ({figure: {n, mean, std, min, p5, p50, p95, max}}), trials (list of {index, seed,
spawn_key, ok, figures, error}).

With a :class:`~tiptrack.studies.study_store.StudyStore` (``--db URL --study NAME``) each outcome is stored as it
arrives, and the trials the store has as finished are not run again but read back, so that an interrupted study
resumes and its result covers every trial; a trial stored as failed is run again.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Optional, Sequence

import numpy as np

from tiptrack.sim_trial import SimTrialSettings, run_sim_trial, to_json_dict
from tiptrack.studies.engine import ProgressCallback, TrialOutcome, TrialSeed, run_trials

if TYPE_CHECKING:
    from tiptrack.studies.study_store import StudyStore

#: the study's kind in the results database (table ``study``)
KIND = "sim-trial"

#: the scalar figures of one sim-trial summarised by the study (sim-trial's JSON keys, plus counts)
FIGURES = ("tip_rms_mm", "tip_p95_mm", "tip_max_mm", "attitude_rms_deg", "output_rate_hz", "nees_mean", "nis_mean",
           "pcrb_efficiency", "alarm_episodes", "alarm_missed_samples", "false_episodes_per_minute",
           "alarm_share", "reinitializations", "fix_error_rms_mm", "tip_fixes")
PERCENTILES = (5, 50, 95)

log = logging.getLogger(__name__)

Figures = dict[str, Optional[float]]


def finite_number(value: Any) -> Optional[float]:
    """A figure as a float, or None where it is missing, a flag or not finite (a study's JSON and database)."""
    if value is None or isinstance(value, bool):
        return None
    number = float(value)
    return number if math.isfinite(number) else None


def sim_trial_figures(settings: SimTrialSettings, seed: TrialSeed) -> Figures:
    """One trial of the study: sim-trial with the trial's seed; its scalar figures (None where not finite or not
    defined for the filter). Module-level so that it pickles to Dask workers."""
    result = run_sim_trial(dataclasses.replace(settings, seed=seed.value))
    report = to_json_dict(result)
    figures: Figures = {key: finite_number(report[key]) for key in FIGURES[:8]}
    figures["alarm_episodes"] = float(len(report["alarm_episodes"]))
    figures["alarm_missed_samples"] = finite_number(report["alarm_missed_samples"])
    figures["false_episodes_per_minute"] = finite_number(report["continuity"].get("false_episodes_per_minute"))
    figures["alarm_share"] = finite_number(report["continuity"].get("alarm_share"))
    figures["reinitializations"] = finite_number(report["counts"]["reinitializations"])
    figures["fix_error_rms_mm"] = finite_number(report["vision"].get("fix_error_rms_mm"))
    figures["tip_fixes"] = finite_number(report["vision"].get("tip_fixes"))
    return figures


@dataclass(frozen=True)
class FigureSummary:
    n: int  # trials with a finite value
    mean: Optional[float]
    std: Optional[float]  # sample standard deviation (ddof 1); None below 2 values
    min: Optional[float]
    p5: Optional[float]
    p50: Optional[float]
    p95: Optional[float]
    max: Optional[float]


def summarise(values: Sequence[Optional[float]]) -> FigureSummary:
    finite = np.array([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if finite.size == 0:
        return FigureSummary(0, None, None, None, None, None, None, None)
    p5, p50, p95 = (float(np.percentile(finite, q)) for q in PERCENTILES)
    return FigureSummary(n=int(finite.size), mean=float(finite.mean()),
                         std=float(finite.std(ddof=1)) if finite.size > 1 else None, min=float(finite.min()),
                         p5=p5, p50=p50, p95=p95, max=float(finite.max()))


@dataclass(frozen=True)
class SimTrialStudy:
    settings: SimTrialSettings  # the seed in it is unused: each trial has its own
    root_seed: int
    outcomes: list[TrialOutcome[Figures]]

    @property
    def failed(self) -> list[TrialOutcome[Figures]]:
        return [o for o in self.outcomes if not o.ok]

    def summary(self) -> dict[str, FigureSummary]:
        ok = [o.value for o in self.outcomes if o.ok and o.value is not None]
        return {key: summarise([figures.get(key) for figures in ok]) for key in FIGURES}


def run_study(settings: SimTrialSettings, runs: int, root_seed: int, workers: Optional[int] = None,
              scheduler: Optional[str] = None, progress: Optional[ProgressCallback] = None,
              store: Optional["StudyStore"] = None,
              on_outcome: Optional[Callable[[TrialOutcome[Figures]], None]] = None,
              trial: Callable[[SimTrialSettings, TrialSeed], Figures] = sim_trial_figures) -> SimTrialStudy:
    """The study of ``runs`` trials. With ``store``, each outcome is stored as it arrives (before ``on_outcome``
    sees it) and the trials it has as finished are read back instead of run. ``trial`` is the trial function
    (sim-trial's; a test's stand-in counts the calls)."""
    from tiptrack.errors import InputError

    if runs < 1:
        raise InputError("must be at least 1", where="--runs", value=runs)
    settings.validate()
    finished = {i for i in store.finished() if i < runs} if store is not None else set()
    if finished:
        log.info("study %r: %d of %d trials already finished, running %d", store.name if store else "", len(finished),
                 runs, runs - len(finished))

    def arrived(outcome: TrialOutcome[Figures]) -> None:
        if store is not None:
            store.store(outcome)
        if on_outcome is not None:
            on_outcome(outcome)

    outcomes = run_trials(trial, [settings] * runs, root_seed, workers=workers, scheduler=scheduler,
                          progress=progress, on_outcome=arrived, skip=finished)
    if store is not None and finished:
        outcomes = sorted([*store.outcomes(finished), *outcomes], key=lambda o: o.index)
    return SimTrialStudy(settings=settings, root_seed=root_seed, outcomes=outcomes)


def settings_json(settings: SimTrialSettings) -> dict[str, Any]:
    """The study's settings as its JSON (and the results database's ``study.settings``): sim-trial's, no seed."""
    fields = dataclasses.asdict(settings)
    fields.pop("seed")
    fields["occlusions"] = [o.spelled() for o in settings.occlusions]
    return fields


def study_json(study: SimTrialStudy) -> dict[str, Any]:
    settings = settings_json(study.settings)
    return {
        "command": "sim-trial-study",
        "root_seed": study.root_seed,
        "runs": len(study.outcomes),
        "failed": len(study.failed),
        "settings": settings,
        "figures": list(FIGURES),
        "summary": {key: dataclasses.asdict(s) for key, s in study.summary().items()},
        "trials": [{"index": o.index, "seed": o.seed.value, "spawn_key": [o.index], "ok": o.ok,
                    "figures": o.value, "error": o.error} for o in study.outcomes],
        "definitions": {
            "seed": "the trial's sim-trial --seed: generate_state(1, uint32) of SeedSequence(root_seed, "
                    "spawn_key=(index,)), i.e. child index of SeedSequence(root_seed).spawn(runs)",
            "std": "sample standard deviation (ddof 1) over the trials with a finite value (n)",
            "pN": "N-th percentile (numpy linear interpolation)",
        },
    }
