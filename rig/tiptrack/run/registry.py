"""The phases of ``tiptrack run``, in order. The production sequence (``default=True``): the self-check, the IMU
noise at rest (Allan deviation), the IMU calibration on the rate table, the thermal calibration cycle, the tip
calibration, the registration of the stage (the accuracy reference) and the accuracy trial against it. The run's
own short table and chamber checks, the thermal soak and ramp (qualification tests) and the static accuracy test
are selectable with ``--phases``.

Every configuration carries its phase's limits from the run's limits file (``context.limits``).

A procedure module is imported only when its phase runs (``load``, or inside the adapter of
:mod:`tiptrack.run.adapters`), so a missing or broken procedure makes that phase ERROR with the reason instead
of breaking the command.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

from tiptrack.run import adapters
from tiptrack.run import builtin_phases as builtin
from tiptrack.run.phases import Phase, PhaseContext


def _entry(module: str, name: str) -> Callable[[], Callable[..., Any]]:
    def load() -> Callable[..., Any]:
        return getattr(importlib.import_module(module), name)
    return load


def _from_calibration(module: str, cls: str, phase: str) -> Callable[[PhaseContext], Any]:
    """``cls.from_calibration(sections, limits)`` of the procedure module: its configuration for the tool's
    calibration sections so far (the earlier phases', or the ``--calibration`` file's) and the phase's limits."""

    def make(context: PhaseContext) -> Any:
        return getattr(importlib.import_module(module), cls).from_calibration(context.calibration,
                                                                              context.limits.phase(phase))
    return make


def default_registry() -> list[Phase]:
    p = "tiptrack.procedures"
    return [
        Phase("self_check", "station self-check and the tool's label", entry=builtin.run_self_check,
              make_config=lambda c: builtin.SelfCheckConfig(tool_serial=c.tool_serial), stop_on_fail=True),
        Phase("table_check", "rate-table and IMU check", entry=builtin.run_table_check,
              make_config=lambda c: builtin.TableCheckConfig(limits=c.limits.phase("table_check")), default=False,
              needs=("turntable", "imu")),
        Phase("chamber_steps", "short chamber step test (resumable)", entry=builtin.run_chamber_steps,
              make_config=lambda c: builtin.ChamberStepsConfig(limits=c.limits.phase("chamber_steps")),
              resumable=True, default=False, needs=("chamber", "imu")),
        Phase("imu_noise", "IMU noise at rest (Allan deviation)", entry=builtin.run_imu_noise,
              make_config=lambda c: builtin.ImuNoiseConfig(limits=c.limits.phase("imu_noise")), needs=("imu",)),
        Phase("imu_calibration", "IMU calibration on the rate table", entry=adapters.run_imu_calibration,
              make_config=adapters.imu_calibration_config, stop_on_fail=True,
              needs=("turntable", "imu")),
        # qualification tests (--phases): the soak (hours of dwell at 11 set points) and the fixed-length ramp
        Phase("thermal_soak", "thermal soak (steps, calibration at each; qualification)", entry=adapters.run_soak,
              make_config=adapters.soak_config, resumable=True, default=False,
              needs=("turntable", "chamber", "imu")),
        Phase("thermal_ramp", "thermal ramp (continuous cycle; restarts on resume; qualification)",
              entry=adapters.run_ramp, make_config=adapters.ramp_config, default=False,
              needs=("turntable", "chamber", "imu")),
        # the production thermal calibration: one heat-cool cycle that stops on the data (procedures/thermal_cycle.py)
        Phase("thermal_cycle", "thermal calibration cycle (bias, scale, misalignment; restarts on resume)",
              entry=adapters.run_thermal_cycle, make_config=adapters.thermal_cycle_config,
              needs=("turntable", "chamber", "imu")),
        Phase("tip_calibration", "tip (lever-arm) calibration",
              load=_entry(f"{p}.tip_calibration", "run_tip_calibration"),
              make_config=_from_calibration(f"{p}.tip_calibration", "TipCalibrationConfig", "tip_calibration"),
              stop_on_fail=True, needs=("stage", "imu")),
        Phase("registration", "stage-to-world registration and the tool's mount (the reference)",
              load=_entry(f"{p}.registration", "run_registration"),
              make_config=_from_calibration(f"{p}.registration", "RegistrationConfig", "registration"),
              stop_on_fail=True, needs=("stage", "imu", "cameras")),
        Phase("accuracy_trial", "end-to-end accuracy trial against the stage's encoders",
              load=_entry(f"{p}.accuracy_trial", "run_accuracy_trial"),
              make_config=_from_calibration(f"{p}.accuracy_trial", "AccuracyTrialConfig", "accuracy_trial"),
              needs=("stage", "imu", "cameras")),
        Phase("static_accuracy", "static accuracy over a grid of points and orientations (ASTM F2554 style)",
              load=_entry(f"{p}.static_accuracy", "run_static_accuracy"),
              make_config=_from_calibration(f"{p}.static_accuracy", "StaticAccuracyConfig", "static_accuracy"),
              default=False, needs=("stage", "imu", "cameras")),
    ]
