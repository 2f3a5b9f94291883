"""The standard prompts of the production run, each with its text and, where it helps, its picture.

The picture of a fixture orientation shows which IMU axis lies along each axis of the rate table's inner
platform (x: the tilt axis; z: up at tilt 0, the azimuth axis), or, where the IMU's axes do not line up with the
platform's, each IMU axis' direction in platform axes.
"""

from __future__ import annotations

import numpy as np

from tiptrack.devices.interfaces import Prompt

DEFAULT_TIMEOUT_S = 600.0
_AXES = "xyz"


def _imu_axis_along(platform_from_imu: np.ndarray, platform_axis: int) -> str | None:
    """'+x', '-z', ... : the IMU axis along ``platform_axis``, or None when none lies along it."""
    row = platform_from_imu[platform_axis]
    i = int(np.argmax(np.abs(row)))
    if abs(abs(row[i]) - 1.0) > 1e-6:
        return None
    return ("+" if row[i] > 0 else "-") + _AXES[i]


def fixture_picture(name: str, platform_from_imu: np.ndarray) -> str:
    """Text art of the IMU on the table's inner platform in orientation ``name``."""
    m = np.asarray(platform_from_imu, dtype=float)
    along = [_imu_axis_along(m, j) for j in range(3)]
    lines = [f"Fixture orientation {name}: the IMU on the rate table's inner platform (tilt 0)", ""]
    if all(a is not None for a in along):
        x, y, z = (f"IMU {a}" for a in along)
        lines += [
            "            platform +z (up)",
            f"                 ^   {z}",
            "                 |",
            f"                 +--------> platform +y   {y}",
            "                /",
            "               /",
            f"   platform +x (tilt axis)   {x}",
        ]
    else:
        lines += ["   The IMU's axes do not line up with the platform's; each IMU axis points along",
                  "   (platform x = tilt axis, y, z = up):"]
        for i in range(3):
            v = m[:, i]
            lines.append(f"   IMU +{_AXES[i]}  ->  ({v[0]:+.3f}, {v[1]:+.3f}, {v[2]:+.3f})")
    lines += ["", "   " + "    ".join(f"IMU +{_AXES[i]} -> platform {_platform_direction(m[:, i])}" for i in range(3))]
    return "\n".join(lines)


def _platform_direction(v: np.ndarray) -> str:
    i = int(np.argmax(np.abs(v)))
    if abs(abs(v[i]) - 1.0) <= 1e-6:
        return ("+" if v[i] > 0 else "-") + _AXES[i]
    return "(" + ", ".join(f"{c:+.2f}" for c in v) + ")"


def mount_imu(name: str, platform_from_imu: np.ndarray, timeout_s: float = DEFAULT_TIMEOUT_S) -> Prompt:
    m = np.asarray(platform_from_imu, dtype=float)
    return Prompt(
        action="mount_imu",
        text=(f"Turn the IMU fixture on the rate table to orientation {name}, as drawn, and clamp it. The table "
              "is at rest with its tilt at 0. Press Enter when it is clamped."),
        parameters={"mounting": name, "platform_from_imu": m.tolist()},
        picture=fixture_picture(name, m),
        timeout_s=timeout_s,
    )


_MOVE_TEXT = {
    "table": "Put the tool in the IMU fixture on the rate table, inside the chamber, and close the chamber door.",
    "pivot": ("Take the tool to the stage and put its tip in the divot on the carriage; hold the tool upright "
              "and still."),
    "stage": ("Clamp the tool in the stage's tool holder. From Enter on it is held still for 2 s, then moved by "
              "the holder's wrist."),
}


def move_tool(place: str, timeout_s: float = DEFAULT_TIMEOUT_S) -> Prompt:
    if place not in _MOVE_TEXT:
        raise ValueError(f"unknown place {place!r}; choose {', '.join(_MOVE_TEXT)}")
    return Prompt(action="move_tool", text=_MOVE_TEXT[place] + " Press Enter when it is there.",
                  parameters={"place": place}, timeout_s=timeout_s)


PIVOT_PICTURE = "\n".join([
    "   Pivot the tool about its tip, the tip staying in the divot:",
    "",
    "        \\   |   /      a slow cone of about +-20 deg, about 2 s a turn,",
    "         \\  |  /       with a turn about the tool's own axis now and then",
    "          \\ | /",
    "           \\|/",
    "      ======V======   the divot",
])


def seat_tool(place: str, pivot_s: float, timeout_s: float = DEFAULT_TIMEOUT_S) -> Prompt:
    if place != "pivot":
        raise ValueError(f"a tool is seated at the pivot only, got {place!r}")
    return Prompt(
        action="seat_tool",
        text=(f"Seat the tip firmly in the divot. Press Enter, keep the tool still for 2 s, then pivot it about "
              f"its tip as drawn for about {pivot_s:.0f} s, until the run says it is done."),
        parameters={"place": place, "still_s": 2.0, "pivot_s": float(pivot_s)},
        picture=PIVOT_PICTURE,
        timeout_s=timeout_s,
    )


def scan_serial(timeout_s: float = DEFAULT_TIMEOUT_S) -> Prompt:
    return Prompt(action="scan_serial", text="Scan the serial label on the tool (or type it and press Enter).",
                  timeout_s=timeout_s)


def confirm(text: str, timeout_s: float = DEFAULT_TIMEOUT_S) -> Prompt:
    return Prompt(action="confirm", text=text + " Press Enter to confirm.", timeout_s=timeout_s)
