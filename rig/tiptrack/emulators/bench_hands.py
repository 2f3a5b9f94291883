"""What the emulated operator's hands do in the emulated world: the public interface through which an operator
prompt's action is carried out (the backdoor's ``operator`` op), never a private attribute.

    hands = BenchHands(world, imu, tool, cameras, tool_serial="TT-000001", seed=1)
    hands.act("mount_imu", {"mounting": "X", "platform_from_imu": [[0, 0, 1], [1, 0, 0], [0, 1, 0]]})
    hands.act("move_tool", {"place": "pivot"})     # the tip in the divot, still
    hands.act("seat_tool", {"place": "pivot"})     # still for 2 s, then pivoted about the tip
    hands.act("scan_serial", {})                   # -> {"answer": "TT-000001"}

Each action happens at once, between two world steps (under the world's lock), and ``act`` returns the answer
the emulated operator gives: ``done``, the scanned label, or what a test asked for with ``behave`` (``abort``:
the operator aborts; ``ignore``: no answer, the prompt times out). The actions:

* ``mount_imu``: the IMU turned on its fixture on the table's inner platform (``ImuPhysics.remount``) and the
  tool's table pose with it (``ToolMotion.remount_on_table``); on a multi-slot fixture every slot's unit turns
  with it (``fixture_imus``).
* ``move_tool`` to ``table`` (in the IMU fixture, out of the cameras' view), ``pivot`` (the tip in the divot,
  the tool upright and still) or ``stage`` (clamped in the stage's wrist: from then on it moves only as the
  stage's drives move it, tool_motion.py "Kinematics on the stage").
* ``seat_tool`` at ``pivot``: still for 2 s from the answer, then the pivoting program (a hand pivoting a pen,
  tool_motion.WristProgram.pivoting).
* ``scan_serial``: the label on the tool in the world (with a ``slot``, on that slot's tool); ``confirm``: done; with a ``slot`` parameter (a
  multi-slot fixture, ``slot_tools``), the tool in hand goes back to its slot and that slot's tool is taken: the
  later actions move it.

The cameras render the tool while it is at the pivot or on the stage (in their view), nothing while it is on the
table inside the chamber.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from tiptrack.emulators.tool_motion import ToolMotion, WristProgram
from tiptrack.emulators.world import World

ACTIONS = ("mount_imu", "move_tool", "seat_tool", "scan_serial", "confirm")
BEHAVIOURS = ("answer", "abort", "ignore")
STILL_S = 2.0  # the tool is held still this long after a seat in the divot


class BenchHands:
    def __init__(self, world: World, imu: Any, tool: ToolMotion, cameras: Any = None, tool_serial: str = "",
                 seed: int = 1) -> None:
        self.world = world
        self.imu = imu
        self.tool = tool
        self.cameras = cameras
        self.tool_serial = tool_serial
        self.seed = seed
        # the other slots' units of a multi-slot fixture: the fixture turns as one, every unit with it
        self.fixture_imus: list[Any] = []
        # a multi-slot fixture's tools by slot, (IMU, tool) each: ``confirm`` with a ``slot`` takes that one in hand
        self.slot_tools: dict[str, tuple[Any, ToolMotion]] = {}
        self._fixture_units: list[tuple[Any, ToolMotion]] = [(imu, tool)]
        self.slot_labels: dict[str, str] = {}  # the label on each slot's tool (what ``scan_serial`` reads there)
        self.log: list[dict[str, Any]] = []  # every action carried out: {t_ns, action, parameters, answer}
        self._behaviours: dict[str, deque[str]] = {}

    # ------------------------------------------------------------------------------------------ for tests
    def behave(self, action: str, behaviour: str, count: int = 1) -> None:
        """The next ``count`` prompts of ``action`` are answered with ``behaviour`` (``abort``, ``ignore``) instead of
        being carried out; ``answer`` clears what was queued for the action."""
        if action not in ACTIONS:
            raise ValueError(f"unknown action {action!r}; known: {', '.join(ACTIONS)}")
        if behaviour not in BEHAVIOURS:
            raise ValueError(f"unknown behaviour {behaviour!r}; known: {', '.join(BEHAVIOURS)}")
        queue = self._behaviours.setdefault(action, deque())
        if behaviour == "answer":
            queue.clear()
            return
        queue.extend([behaviour] * int(count))

    # -------------------------------------------------------------------------------------------- actions
    def act(self, action: str, parameters: dict[str, Any] | None = None) -> dict[str, Any]:
        """Carry out one prompt's action; returns {"answer": "done" | label | "abort" | None (ignored)}."""
        if action not in ACTIONS:
            raise ValueError(f"unknown action {action!r}; known: {', '.join(ACTIONS)}")
        parameters = dict(parameters or {})
        queued = self._behaviours.get(action)
        if queued:
            behaviour = queued.popleft()
            answer: str | None = "abort" if behaviour == "abort" else None
        else:
            with self.world.lock:
                answer = getattr(self, f"_{action}")(parameters)
        self.log.append({"t_ns": self.world.clock.now_ns(), "action": action, "parameters": parameters,
                         "answer": answer})
        return {"answer": answer}

    def _mount_imu(self, parameters: dict[str, Any]) -> str:
        matrix = np.asarray(parameters.get("platform_from_imu"), dtype=float)
        if matrix.shape != (3, 3) or not np.allclose(matrix @ matrix.T, np.eye(3), atol=1e-9):
            raise ValueError(f"mount_imu: platform_from_imu must be a 3 x 3 rotation, got {parameters.get('platform_from_imu')!r}")
        if self.tool.mount_kind != "table":  # the IMU is turned in its fixture: the tool is on the table
            self.tool.mount("table", self.world.clock.now_s())
            self._show(False)
        units = list(self.slot_tools.values()) or self._fixture_units
        for imu, tool in units:
            imu.remount(matrix)
            tool.remount_on_table(matrix)
        if not self.slot_tools:
            for unit in self.fixture_imus:
                unit.remount(matrix)
        return "done"

    def _move_tool(self, parameters: dict[str, Any]) -> str:
        place = parameters.get("place")
        now = self.world.clock.now_s()
        if place == "table":
            self.tool.mount("table", now)
        elif place == "pivot":
            self.tool.mount("pivot", now, program=WristProgram())  # still: no oscillation
        elif place == "stage":
            self.tool.mount("stage", now)  # clamped in the wrist: the drives move it
        else:
            raise ValueError(f"move_tool: unknown place {place!r}; choose table, pivot or stage")
        self._show(place != "table")
        return "done"

    def _seat_tool(self, parameters: dict[str, Any]) -> str:
        if parameters.get("place") != "pivot":
            raise ValueError(f"seat_tool: only at the pivot, got {parameters.get('place')!r}")
        if self.tool.mount_kind != "pivot":
            raise ValueError("seat_tool: the tool is not at the pivot (move it there first)")
        self.tool.mount("pivot", self.world.clock.now_s(), program=WristProgram.pivoting(static_s=STILL_S))
        self._show(True)
        return "done"

    def _scan_serial(self, parameters: dict[str, Any]) -> str:
        slot = parameters.get("slot")
        if slot is not None and str(slot) in self.slot_labels:  # the label on that slot's tool
            return self.slot_labels[str(slot)]
        return self.tool_serial

    def _confirm(self, parameters: dict[str, Any]) -> str:
        slot = parameters.get("slot")
        if slot is not None and str(slot) in self.slot_tools:  # take that slot's tool out of the fixture
            if self.tool.mount_kind != "table":
                self.tool.mount("table", self.world.clock.now_s())  # the one in hand back into its slot
            self._show(False)
            self.imu, self.tool = self.slot_tools[str(slot)]
        return "done"

    def _show(self, visible: bool) -> None:
        if self.cameras is not None:
            self.cameras.pose_source = self.tool.tool_frame_pose_source if visible else None
