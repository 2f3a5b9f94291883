"""The procedures' access to the tool in the emulated world, and to their raw-data sink.

``station_tool(st)``: the station's ToolMotion (``st.tool`` once the station builds one; until then one is built
here on the emulated world's parts and attached to its IMU, once per station). ``mount_tool(st, kind, ...)``:
``st.mount_tool`` when the station has it, else the same through the world's lock. On a hardware station there
is no emulated tool: the operator mounts the tool, and these return None / do nothing.
"""

from __future__ import annotations

import weakref
from typing import Any

import numpy as np

from tiptrack.emulators.tool_motion import ToolGeometry, ToolMotion, ToolMotionConfig, WristProgram

_BUILT: weakref.WeakKeyDictionary[Any, ToolMotion] = weakref.WeakKeyDictionary()


def station_tool(station: Any, seed: int = 1) -> ToolMotion | None:
    tool = getattr(station, "tool", None)
    if tool is not None:
        return tool
    emulator = getattr(station, "emulator", None)
    if emulator is None:
        return None
    if station in _BUILT:
        return _BUILT[station]
    bench = emulator.bench
    imu_config = bench.imu.config
    tool = ToolMotion(
        ToolMotionConfig(geometry=ToolGeometry.drawn(seed)),
        table=bench.table,
        stage=emulator.stage.physics if emulator.stage is not None else None,
        platform_from_imu=np.asarray(imu_config.mount.platform_from_imu, dtype=float),
        lever_arm_platform_m=np.asarray(imu_config.mount.lever_arm_m, dtype=float),
        lock=station.world.lock,
    )
    with station.world.lock:
        bench.imu.attach_tool(tool)
        cameras = getattr(emulator, "cameras", None)  # the emulated GigE cameras render this tool from now on
        if cameras is not None and cameras.pose_source is None:
            cameras.pose_source = tool.tool_frame_pose_source
    _BUILT[station] = tool
    return tool


def mount_tool(station: Any, kind: str, program: WristProgram | None = None, seed: int = 1) -> ToolMotion | None:
    mount = getattr(station, "mount_tool", None)
    if mount is not None:
        mount(kind, program=program, seed=seed)
        return getattr(station, "tool", None)
    tool = station_tool(station, seed)
    if tool is None:
        return None
    with station.world.lock:
        tool.mount(kind, station.clock.now_s(), program=program, seed=seed)
    return tool


def sink_writer(raw_sink: Any):  # noqa: ANN201
    """``write(stream, **columns)`` for either sink form: an object with ``append(stream, **columns)`` (the
    run's crash-safe sink) or a plain callable ``(name, arrays_dict)``."""
    append = getattr(raw_sink, "append", None)
    if append is not None:
        return lambda stream, **columns: append(stream, **columns)
    return lambda stream, **columns: raw_sink(stream, columns)
