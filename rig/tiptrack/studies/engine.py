"""The study engine: run one function over many trials, each with its own seed, in process or on Dask.

Trial ``i`` of a study with root seed ``S`` is seeded by ``numpy.random.SeedSequence(S).spawn(n)[i]``, which is
``SeedSequence(S, spawn_key=(i,))`` whatever ``n`` is: its seed depends on its index and the root seed only, never
on the worker that ran it, the order the trials were submitted or finished in, or how many trials the study has.
A trial function that is deterministic for its spec and seed therefore gives the same study on one process, on a
local cluster or on a remote one.

``workers`` 0 or 1 runs the trials in this process without Dask; otherwise a
``distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True)`` is started (and always
closed), or ``scheduler="tcp://host:port"`` names a running cluster. A trial that raises is returned as a failed
:class:`TrialOutcome` (its index, its seed and the error); the others still return, and the caller decides.

``on_outcome`` is called in this process with each outcome as it arrives (in process after each trial, on Dask as
each future completes, in the order they finish), e.g. to record it; what it raises (a KeyboardInterrupt
included) stops the study, the trials still out on Dask cancelled with the client. ``skip`` names trials not to
run (already finished): they are neither run nor returned, and their seeds are those they had.
"""

from __future__ import annotations

import contextlib
import logging
import os
import traceback
import uuid
from dataclasses import dataclass
from typing import Any, Callable, Collection, Generic, Iterator, Optional, Sequence, TypeVar

import numpy as np

from tiptrack.errors import InputError

log = logging.getLogger(__name__)

Spec = TypeVar("Spec")
Value = TypeVar("Value")

#: called after each finished trial with (trials done, trials in all)
ProgressCallback = Callable[[int, int], None]


@dataclass(frozen=True)
class TrialSeed:
    """The seed of one trial: child ``index`` of ``SeedSequence(root_seed)``."""

    index: int
    root_seed: int

    def sequence(self) -> np.random.SeedSequence:
        """``SeedSequence(root_seed).spawn(n)[index]`` for any n > index."""
        return np.random.SeedSequence(self.root_seed, spawn_key=(self.index,))

    @property
    def value(self) -> int:
        """A 32-bit integer drawn from the child sequence, for code that takes an integer seed."""
        return int(self.sequence().generate_state(1, dtype=np.uint32)[0])

    def rng(self) -> np.random.Generator:
        return np.random.default_rng(self.sequence())

    def as_dict(self) -> dict[str, Any]:
        return {"index": self.index, "root_seed": self.root_seed, "spawn_key": [self.index], "seed": self.value}


@dataclass(frozen=True)
class TrialOutcome(Generic[Value]):
    """What one trial gave: its value, or the error it raised (``value`` is None then)."""

    index: int
    seed: TrialSeed
    value: Optional[Value] = None
    error: Optional[str] = None  # the exception's type and message
    traceback: Optional[str] = None

    @property
    def ok(self) -> bool:
        return self.error is None


def trial_seeds(root_seed: int, n: int) -> list[TrialSeed]:
    """The seeds of trials 0 … n-1 of a study (the same as ``SeedSequence(root_seed).spawn(n)``)."""
    if root_seed < 0:
        raise InputError("must not be negative", where="--root-seed", value=root_seed)
    return [TrialSeed(index=i, root_seed=root_seed) for i in range(n)]


def run_one(fn: Callable[[Spec, TrialSeed], Value], spec: Spec, seed: TrialSeed) -> TrialOutcome[Value]:
    """Run one trial, turning an exception into a failed outcome (on a worker as in process)."""
    try:
        return TrialOutcome(index=seed.index, seed=seed, value=fn(spec, seed))
    except Exception as error:  # noqa: BLE001 - a failed trial is data for the caller
        return TrialOutcome(index=seed.index, seed=seed, error=f"{type(error).__name__}: {error}",
                            traceback=traceback.format_exc())


def _validate(n: int, workers: Optional[int], scheduler: Optional[str], submit_order: Optional[Sequence[int]]
              ) -> list[int]:
    if workers is not None and workers < 0:
        raise InputError("must not be negative", where="--workers", value=workers)
    if workers is not None and scheduler is not None:
        raise InputError("give --workers or --scheduler, not both", where="--scheduler", value=scheduler)
    if scheduler is not None and "://" not in scheduler:
        raise InputError("use a scheduler address such as tcp://host:8786", where="--scheduler", value=scheduler)
    order = list(range(n)) if submit_order is None else [int(i) for i in submit_order]
    if sorted(order) != list(range(n)):
        raise InputError(f"must be a permutation of 0 … {n - 1}", where="submit_order", value=submit_order)
    return order


@contextlib.contextmanager
def dask_client(workers: Optional[int], scheduler: Optional[str]) -> Iterator[Any]:
    """A ``distributed.Client`` on ``scheduler`` or on a new local cluster of ``workers`` processes (one thread
    each; the machine's core count when None); the client and any cluster it started are always closed."""
    try:
        from distributed import Client, LocalCluster
    except ImportError as error:  # pragma: no cover - dask[distributed] is a dependency
        raise InputError(f"needs dask[distributed] ({error}); pip install 'dask[distributed]'",
                         where="--workers" if scheduler is None else "--scheduler",
                         value=workers if scheduler is None else scheduler) from None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError) as error:
            raise InputError(f"cannot reach the scheduler ({error})", where="--scheduler", value=scheduler) from None
        with client:
            yield client
        return
    n_workers = workers if workers is not None else (os.cpu_count() or 1)
    with LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        log.info("local Dask cluster: %d worker processes at %s, dashboard %s", n_workers,
                 cluster.scheduler_address, cluster.dashboard_link)
        yield client


def run_trials(fn: Callable[[Spec, TrialSeed], Value], trial_specs: Sequence[Spec], root_seed: int,
               workers: Optional[int] = None, scheduler: Optional[str] = None,
               progress: Optional[ProgressCallback] = None,
               submit_order: Optional[Sequence[int]] = None,
               on_outcome: Optional[Callable[[TrialOutcome[Value]], None]] = None,
               skip: Optional[Collection[int]] = None) -> list[TrialOutcome[Value]]:
    """Run ``fn(spec, seed)`` for every spec not in ``skip``; outcomes in trial order (spec order), failed trials
    included, skipped ones left out; ``on_outcome`` sees each as it arrives (see the module).

    ``fn`` and the specs must pickle when the trials run on Dask (a module-level function does). ``submit_order``
    (a permutation of the trial indices) changes only the order the trials are handed out in. ``progress`` counts
    the trials run, out of those not skipped.
    """
    n = len(trial_specs)
    order = _validate(n, workers, scheduler, submit_order)
    skipped = set() if skip is None else {int(i) for i in skip}
    order = [i for i in order if i not in skipped]
    total = len(order)
    seeds = trial_seeds(root_seed, n)
    outcomes: list[Optional[TrialOutcome[Value]]] = [None] * n
    done = 0

    def arrived(outcome: TrialOutcome[Value]) -> None:
        nonlocal done
        outcomes[outcome.index] = outcome
        done += 1
        if on_outcome is not None:
            on_outcome(outcome)
        if progress is not None:
            progress(done, total)

    if scheduler is None and workers is not None and workers <= 1:
        for i in order:
            arrived(run_one(fn, trial_specs[i], seeds[i]))
    elif order:
        from distributed import as_completed

        with dask_client(workers, scheduler) as client:
            study = uuid.uuid4().hex[:12]
            futures = {client.submit(run_one, fn, trial_specs[i], seeds[i], pure=False, key=f"trial-{i}-{study}"): i
                       for i in order}
            for future in as_completed(list(futures)):
                i = futures[future]
                try:
                    outcome = future.result()
                except Exception as error:  # noqa: BLE001 - a lost worker (a crash in the core) fails one trial
                    outcome = TrialOutcome(index=i, seed=seeds[i], error=f"{type(error).__name__}: {error}")
                arrived(outcome)
    result = [outcome for outcome in outcomes if outcome is not None]
    for outcome in result:
        if not outcome.ok:
            log.warning("trial %d (seed %d) failed: %s", outcome.index, outcome.seed.value, outcome.error)
    return result
