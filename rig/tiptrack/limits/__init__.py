"""Product limits: one versioned file (rig/tiptrack/data/limits/tiptrack-limits.yaml, or ``--limits FILE``) with
every limit the phases judge their measurements by, checked against what the phases judge (``catalog``) when it
is loaded. The runner hands each phase its :class:`PhaseLimits`; the record keeps the file's version, SHA-256 and
path (docs/production-run.md, "Limits")."""

from tiptrack.limits.catalog import CATALOG, Declared
from tiptrack.limits.file import DEFAULT_LIMITS_PATH, load_limits, parse_limits
from tiptrack.limits.model import Limit, LimitsFile, PhaseLimits, UndeclaredLimit


def default_phase_limits(phase: str) -> PhaseLimits:
    """The shipped file's limits of ``phase``: a phase configuration's default outside the run (the run hands
    every phase the limits of the file it loaded)."""
    return load_limits().phase(phase)


__all__ = ["CATALOG", "DEFAULT_LIMITS_PATH", "Declared", "Limit", "LimitsFile", "PhaseLimits", "UndeclaredLimit",
           "default_phase_limits", "load_limits", "parse_limits"]
