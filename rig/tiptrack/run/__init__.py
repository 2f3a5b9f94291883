"""The production run (``tiptrack run``): phases registered as objects, run in order against an open station,
with a record rewritten at every phase boundary, crash-safe raw data, bounded teardown on every abort path,
and the calibration file, report and database row at the end. See docs/production-run.md."""

from tiptrack.run.phases import Aborted, Phase, PhaseContext

__all__ = ["Aborted", "Phase", "PhaseContext"]
