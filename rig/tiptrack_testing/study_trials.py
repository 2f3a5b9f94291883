"""Trial functions for the study-engine tests (rig/tests/test_study_engine.py): module-level, so that they pickle
to Dask workers by reference."""

from __future__ import annotations

from tiptrack.studies.engine import TrialSeed


def draw(spec: int, seed: TrialSeed) -> tuple[int, int, float]:
    """The trial's integer seed, its spec and a draw from its generator."""
    return seed.value, spec, float(seed.rng().normal())


def fail_on_three(spec: int, seed: TrialSeed) -> tuple[int, int, float]:
    """As :func:`draw`, but the spec 3 raises."""
    if spec == 3:
        raise RuntimeError(f"trial spec {spec} refused")
    return draw(spec, seed)
