"""The run's own phases, which drive the station directly: the self-check (always first: every device answers,
and the tool on the bench is the one the run is for: the operator scans its label), a short rate-table check,
and a short resumable chamber step test (the framework's own resumable phase; the hil tests use it to exercise
abort and resume without a full thermal soak). Their limits are the limits file's (tiptrack.limits), handed in
through each configuration's ``limits``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from tiptrack.devices.errors import DeviceError
from tiptrack.errors import TipTrackError
from tiptrack.limits import PhaseLimits, default_phase_limits
from tiptrack.operators import prompts
from tiptrack.run.phases import ProgressCallback
from tiptrack.station.protocol import Station


@dataclass
class PhaseResult:
    """A plain result: measurements, and optionally calibration sections and plot data."""

    measurements: list[dict[str, Any]] = field(default_factory=list)
    calibration: dict[str, Any] = field(default_factory=dict)
    report: dict[str, Any] = field(default_factory=dict)

    def to_record(self) -> list[dict[str, Any]]:
        return self.measurements

    def to_calibration(self) -> dict[str, Any]:
        return self.calibration

    def to_report(self) -> dict[str, Any]:
        return self.report

    def add(self, name: str, value: Any, unit: str = "", low: float | None = None, high: float | None = None,
            marginal: float | None = None, abort: bool = False) -> None:
        self.measurements.append({"name": name, "value": value, "unit": unit, "low": low, "high": high,
                                  "marginal": marginal, "abort": abort})

    def judge(self, limits: PhaseLimits, name: str, value: Any, unit: str, **parts: str) -> None:
        """A measurement judged by the limits file's limit ``name`` (its placeholders filled from ``parts``)."""
        self.measurements.append(limits.measure(name, value, unit, **parts))


# ----------------------------------------------------------------------------------------------- self-check
@dataclass(frozen=True)
class SelfCheckConfig:
    tool_serial: str = ""  # the tool the run is for: the scanned label must match it ("" = no scan)


def run_self_check(station: Station, config: SelfCheckConfig, progress: ProgressCallback) -> PhaseResult:
    """Every device answers with its identity and has an empty error queue, and the operator scans the tool's
    label, which must be the run's serial (either failure stops the run)."""
    config = config or SelfCheckConfig()
    progress(0.1, "asking every device who it is")
    report = station.self_check()
    result = PhaseResult()
    if config.tool_serial:
        progress(0.5, "the operator scans the tool's label")
        scanned = station.operator.prompt(prompts.scan_serial(station.prompt_timeout_s)).value.strip()
        result.add("the scanned tool is the run's", scanned == config.tool_serial, abort=True)
        result.add("tool serial scanned", scanned)
    for check in report.devices:
        result.add(f"{check.device} answers and reports no error", check.ok, abort=True)
        if check.identity is not None:
            result.add(f"{check.device} identity",
                       f"{check.identity.model} fw {check.identity.firmware}".strip())
        for problem in (*check.errors, *check.problems):
            result.add(f"{check.device} problem", str(problem))
    progress(1.0, "all devices answered" if report.ok else "a device failed its self-check")
    return result


# ----------------------------------------------------------------------------------------------- rate table
@dataclass(frozen=True)
class TableCheckConfig:
    angle_deg: float = 90.0
    rate_dps: float = 60.0
    imu_rate_hz: float = 50.0
    record_s: float = 4.0
    move_timeout_s: float = 60.0
    limits: PhaseLimits = field(default_factory=lambda: default_phase_limits("table_check"))


def run_table_check(station: Station, config: TableCheckConfig, progress: ProgressCallback,
                    raw_sink: Any = None) -> PhaseResult:
    """Each table axis to +angle and back (read-back against the command); then azimuth at a constant rate
    with the IMU streaming (its integrated z rate against the command), the IMU data recorded raw."""
    table, imu, clock = station.table, station.imu, station.clock
    if table is None or imu is None:
        raise TipTrackError("the table check needs the station's rate table and IMU")
    config = config or TableCheckConfig()
    result = PhaseResult()
    axes = tuple(table.axes)
    steps = 2 * len(axes) + 2
    done = 0
    for axis in axes:
        table.motor_on(axis)
        for target in (config.angle_deg, 0.0):
            progress(done / steps, f"axis {axis} to {target:g} deg")
            table.move_to(axis, target)
            table.wait_done(axis, config.move_timeout_s)
            reached = table.position_deg(axis)
            result.judge(config.limits, "table axis {axis} at {angle} deg: position error", abs(reached - target),
                         "deg", axis=str(axis), angle=f"{target:g}")
            done += 1
    progress(done / steps, f"azimuth at {config.rate_dps:g} deg/s")
    table.spin(axes[0], config.rate_dps)
    clock.sleep(2.0)
    imu.start_stream(config.imu_rate_hz)
    count = int(round(config.record_s * config.imu_rate_hz))
    chunk = max(1, int(round(config.imu_rate_hz)))
    dtheta_z = []
    read = 0
    while read < count:
        batch = imu.read(min(chunk, count - read))
        if raw_sink is not None:
            raw_sink.append("imu", t_ns=batch.t_ns, dtheta=batch.dtheta, dvel=batch.dvel)
        dtheta_z.append(batch.dtheta[:, 2])
        read += len(batch)
        progress((done + read / count) / steps, f"recording the IMU at {config.rate_dps:g} deg/s")
    imu.stop_stream()
    table.stop(axes[0])
    table.wait_done(axes[0], config.move_timeout_s)
    measured = float(np.degrees(np.concatenate(dtheta_z).sum() / (count / config.imu_rate_hz)))
    result.judge(config.limits, "IMU z rate at constant azimuth rate: error", abs(measured - config.rate_dps), "deg/s")
    result.judge(config.limits, "IMU samples missing", float(imu.statistics.missing_samples), "")
    for axis in axes:
        table.motor_off(axis)
    progress(1.0, "table check done")
    return result


# ------------------------------------------------------------------------------------------- chamber steps
@dataclass(frozen=True)
class ChamberStepsConfig:
    targets_c: tuple[float, ...] = (24.5, 26.0, 27.5)
    ramp_c_per_min: float = 5.0
    tolerance_c: float = 0.5  # how close the chamber must hold before a step records (the PV limit is the file's)
    hold_s: float = 10.0
    timeout_s: float = 1800.0
    imu_rate_hz: float = 50.0
    record_s: float = 4.0
    limits: PhaseLimits = field(default_factory=lambda: default_phase_limits("chamber_steps"))


def run_chamber_steps(station: Station, config: ChamberStepsConfig, progress: ProgressCallback,
                      resume_from: dict[str, Any] | None = None, raw_sink: Any = None) -> PhaseResult:
    """Step the chamber through a few set points; at each, wait until stable, record the IMU (raw), and
    checkpoint the step. Resumed, it starts at the first step the checkpoint does not hold."""
    chamber, imu = station.chamber, station.imu
    if chamber is None or imu is None:
        raise TipTrackError("the chamber step test needs the station's chamber and IMU")
    config = config or ChamberStepsConfig()
    steps: list[dict[str, Any]] = list((resume_from or {}).get("steps", []))
    if steps:
        done_targets = [s["target_c"] for s in steps]
        if list(config.targets_c[:len(steps)]) != done_targets:
            raise TipTrackError(f"the checkpoint's steps {done_targets} are not this test's {list(config.targets_c)}")
    total = len(config.targets_c)
    for index in range(len(steps), total):
        target = config.targets_c[index]
        progress(index / total, f"step {index + 1}/{total}: ramp to {target:g} degC")
        chamber.ramp_to(target, config.ramp_c_per_min)
        try:
            pv = chamber.wait_stable(target, config.tolerance_c, config.hold_s, config.timeout_s)
        except DeviceError:
            raise
        progress((index + 0.7) / total, f"step {index + 1}/{total}: recording at {target:g} degC")
        imu.start_stream(config.imu_rate_hz)
        count = int(round(config.record_s * config.imu_rate_hz))
        batch = imu.read(count)
        imu.stop_stream()
        if raw_sink is not None:
            raw_sink.append(f"step{index:02d}/imu", t_ns=batch.t_ns, dtheta=batch.dtheta, dvel=batch.dvel)
        gyro_mean = (batch.dtheta.sum(axis=0) / (count / config.imu_rate_hz)).tolist()
        steps.append({"target_c": target, "pv_c": float(pv), "gyro_mean_rad_s": gyro_mean,
                      "t_ns": int(batch.t_ns[-1])})
        if raw_sink is not None:
            raw_sink.event("steps", index=index, target_c=target, pv_c=float(pv))
            raw_sink.checkpoint({"steps": steps})
    chamber.safe()
    result = PhaseResult()
    for step in steps:
        result.judge(config.limits, "chamber at {target} degC: PV error", abs(step["pv_c"] - step["target_c"]),
                     "degC", target=f"{step['target_c']:g}")
    result.add("steps completed", float(len(steps)))
    result.judge(config.limits, "steps missing", float(total - len(steps)), "")
    result.report["chamber_steps"] = {"target_c": [s["target_c"] for s in steps], "pv_c": [s["pv_c"] for s in steps]}
    progress(1.0, "chamber steps done")
    return result


# ---------------------------------------------------------------------------------------------- IMU noise
@dataclass(frozen=True)
class ImuNoiseConfig:
    duration_s: float = 300.0
    imu_rate_hz: float = 100.0
    limits: PhaseLimits = field(default_factory=lambda: default_phase_limits("imu_noise"))


def run_imu_noise(station: Station, config: ImuNoiseConfig, progress: ProgressCallback,
                  raw_sink: Any = None) -> PhaseResult:
    """The IMU at rest on the stopped table: a static recording (raw), its overlapping Allan deviation, and the
    white-noise densities (ARW, VRW) against the limits file; bias instability recorded."""
    from tiptrack.allan_analysis import analyse

    imu, table = station.imu, station.table
    if imu is None:
        raise TipTrackError("the IMU noise test needs the station's IMU")
    config = config or ImuNoiseConfig()
    if table is not None:
        for axis in table.axes:
            table.stop(axis)
    total = int(round(config.duration_s * config.imu_rate_hz))
    chunk = int(round(config.imu_rate_hz))
    imu.start_stream(config.imu_rate_hz)
    rates, forces = [], []
    read = 0
    while read < total:
        batch = imu.read(min(chunk, total - read))
        dt = 1.0 / config.imu_rate_hz
        rates.append(batch.dtheta / dt)
        forces.append(batch.dvel / dt)
        if raw_sink is not None:
            raw_sink.append("imu", t_ns=batch.t_ns, dtheta=batch.dtheta, dvel=batch.dvel)
        read += len(batch)
        progress(0.95 * read / total, f"static recording {read / config.imu_rate_hz:.0f}/{config.duration_s:g} s")
    imu.stop_stream()
    progress(0.97, "Allan deviation")
    gyro = analyse("gyro", np.concatenate(rates), config.imu_rate_hz)
    accel = analyse("accel", np.concatenate(forces), config.imu_rate_hz)
    result = PhaseResult()
    for sensor in (gyro, accel):
        for r in sensor.readouts:
            result.judge(config.limits, f"imu_noise.{sensor.sensor}.white_noise_density.{{axis}}",
                         r.white_noise_density_eng, sensor.units["white_noise_density"], axis=r.axis)
            result.add(f"imu_noise.{sensor.sensor}.bias_instability.{r.axis}", r.bias_instability_eng,
                       sensor.units["bias_instability"])
    result.judge(config.limits, "imu_noise.samples_missing", float(imu.statistics.missing_samples), "")
    result.report["allan"] = {"tau_s": gyro.tau_s, "gyro_adev": np.asarray(gyro.adev_si).T.tolist(),
                              "accel_adev": np.asarray(accel.adev_si).T.tolist()}
    progress(1.0, "IMU noise done")
    return result
