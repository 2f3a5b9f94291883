"""The station as procedures and the runner see it: its clock, its devices by protocol, its operator and
fixture, and its geometry (the accuracy reference is the stage's encoders through the registration: the
procedures build it, procedures/reference_model.py). Nothing here says whether the devices are on a bench or on
the emulated world: only the station factory (factory.py) knows, and it builds the same drivers for both
(docs/architecture.md).
"""

from __future__ import annotations

from collections.abc import Callable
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
)
from tiptrack.frames import StagePlacement
from tiptrack.stage_kinematics import StageKinematics
from tiptrack.station.config import GeometrySection, StationConfig
from tiptrack.station.report import SafeReport, SelfCheckReport


@runtime_checkable
class Station(Protocol):
    """A station's devices are None where it has none (a station without a stage)."""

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

    @property
    def geometry(self) -> GeometrySection: ...

    @property
    def prompt_timeout_s(self) -> float:
        """How long an operator prompt waits for its answer (run time)."""

    def stage_placement(self) -> StagePlacement:
        """The stage in the navigation frame, as the station file gives it (nominal, with
        ``geometry.stage_placement``'s uncertainty)."""

    def stage_kinematics(self) -> StageKinematics:
        """The reference stage's kinematics (its travel, the wrist's centre, its certificate's error terms)."""

    def stage_encoder_steps(self) -> dict[str, float]:
        """Each stage axis' encoder step (SI)."""

    def camera_rig(self) -> Any:
        """The camera rig (a ``_core.CameraRig``), from the station file's preset or calibration file."""

    def self_check(self) -> SelfCheckReport: ...

    def safe(self) -> SafeReport: ...

    def close(self) -> SafeReport | None: ...


class StationOpener(Protocol):
    """What opens a station from its file (tiptrack.station.factory.open_station): handed to the runner by the
    command line, so that the run itself never builds devices or an emulated world."""

    def __call__(self, config: StationConfig, *, require_ok: bool = True, seed: int = 1, speed: float | None = None,
                 operator: str | None = None, tool_serial: str = "",
                 prompt_log: Callable[[dict[str, Any]], None] | None = None) -> Station: ...
