"""The station as procedures and the runner see it: its clock, its devices by protocol, its operator and
fixture, its geometry and its accuracy reference. Nothing here says whether the devices are on a bench or on
the emulated world: only the station factory (factory.py) knows, and it builds the same drivers for both
(docs/architecture.md).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

from tiptrack.clock import Clock
from tiptrack.devices.interfaces import (
    CameraSet,
    Chamber,
    Fixture,
    ImuSource,
    Operator,
    RateTable,
    Stage,
    TipReference,
)
from tiptrack.frames import StagePlacement
from tiptrack.station.config import GeometrySection
from tiptrack.station.report import SafeReport, SelfCheckReport


@runtime_checkable
class Station(Protocol):
    """A station's devices are None where it has none (a station without a stage). ``reference`` is the
    accuracy trial's reference (None: the station has none)."""

    @property
    def name(self) -> str: ...

    clock: Clock
    imu: ImuSource | None
    table: RateTable | None
    chamber: Chamber | None
    stage: Stage | None
    cameras: CameraSet | None
    operator: Operator
    fixture: Fixture
    reference: TipReference | None

    @property
    def geometry(self) -> GeometrySection: ...

    def stage_placement(self) -> StagePlacement:
        """The stage in the navigation frame, as the station file gives it (nominal, with
        ``geometry.stage_placement``'s uncertainty)."""

    def camera_rig(self) -> Any:
        """The camera rig (a ``_core.CameraRig``), from the station file's preset or calibration file."""

    def self_check(self) -> SelfCheckReport: ...

    def safe(self) -> SafeReport: ...

    def close(self) -> SafeReport | None: ...
