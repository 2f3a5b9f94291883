"""The ``Fixture`` of a station without a motorized one: every move of the tool and every turn of the IMU
fixture is an operator prompt (tiptrack.operators.prompts), answered by whoever the station's operator is."""

from __future__ import annotations

import numpy as np

from tiptrack.devices.interfaces import Operator, TOOL_PLACES
from tiptrack.operators import prompts


class OperatorFixture:
    def __init__(self, operator: Operator, timeout_s: float = prompts.DEFAULT_TIMEOUT_S,
                 pivot_s: float = 60.0) -> None:
        self.operator = operator
        self.timeout_s = timeout_s
        self.pivot_s = pivot_s
        self.place: str | None = None  # where the tool was last put (None: not known yet)
        self._mounting: str | None = None

    @property
    def mounting(self) -> str | None:
        return self._mounting

    def mount_imu(self, mounting: str, platform_from_imu: np.ndarray) -> None:
        self.operator.prompt(prompts.mount_imu(mounting, platform_from_imu, self.timeout_s))
        self._mounting = mounting
        self.place = "table"

    def move_tool(self, place: str) -> None:
        if place not in TOOL_PLACES:
            raise ValueError(f"unknown place {place!r}; choose {', '.join(TOOL_PLACES)}")
        self.operator.prompt(prompts.move_tool(place, self.timeout_s))
        self.place = place
        self._mounting = None  # out of the IMU fixture (or put back in it some way): not known until turned

    def seat_tool(self, place: str) -> None:
        self.operator.prompt(prompts.seat_tool(place, self.pivot_s, self.timeout_s))
        self.place = place
