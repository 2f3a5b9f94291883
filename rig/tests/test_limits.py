"""The product limits file: the shipped file covers every measurement each phase judges (each phase's own
measurement code run on stand-in results), a bad file is refused naming the file, the field and the value, a
tightened limit turns a phase's PASS into FAIL, the run records the file's version and SHA-256, a limit in a
phase's code that the file does not declare makes the phase an ERROR, and ``tiptrack limits`` lists the file."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
import yaml

from tiptrack.errors import InputError
from tiptrack.limits import CATALOG, DEFAULT_LIMITS_PATH, LimitsFile, PhaseLimits, UndeclaredLimit, load_limits
from tiptrack.records.measurements import measurement_from_dict
from tiptrack.run.phases import Phase, PhaseContext
from tiptrack.run.registry import default_registry
from tiptrack_testing.stand_in_station import StandInStation, stand_in_opener

SERIAL = "TT-000314"


def shipped() -> dict[str, Any]:
    return yaml.safe_load(DEFAULT_LIMITS_PATH.read_text())


def write_limits(path: Path, edit: Callable[[dict[str, Any]], Any]) -> Path:
    document = shipped()
    edit(document)
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


# ------------------------------------------------------------------------------- each phase's measurement code
def _imu_calibration(limits: PhaseLimits) -> list[dict[str, Any]]:
    from tiptrack.procedures.imu_calibration import ImuCalibrationResult

    triad = SimpleNamespace(scale_factor=np.full(3, 1e-3), bias=np.full(3, 1e-3), asymmetry=np.zeros(3),
                            nonlinearity=np.zeros(3), misalignment=np.full((3, 3), 1e-3))
    names = [f"M{a}{b}" for a in "xyz" for b in "xyz"] + [f"b{a}" for a in "xyz"]
    fit = SimpleNamespace(names=names, sigma=lambda: np.full(len(names), 1e-5), condition_number=10.0,
                          reduced_chi2=1.0, rls_vs_batch_sigma=1e-4)
    result = ImuCalibrationResult(
        calibration=SimpleNamespace(accel=triad, gyro=triad, g_sensitivity=np.zeros((3, 3)), temperature_c=25.0),
        fit=SimpleNamespace(accel=fit, gyro=fit), windows=[], holdout=[],
        validation=SimpleNamespace(accel_rms_mg=0.4, gyro_rms_dps=0.04), simulated_s=1.0, wall_s=1.0, limits=limits)
    return result.to_record()


def _thermal(kind: str) -> Callable[[PhaseLimits], list[dict[str, Any]]]:
    def build(limits: PhaseLimits) -> list[dict[str, Any]]:
        from tiptrack.procedures.thermal import ThermalResult

        class Result(ThermalResult):
            def residual_summary(self) -> dict[str, float]:
                return {f"{t}_{k}": 0.01 for t in ("gyro", "accel") for k in (
                    "bias_spread", "bias_residual_spread", "scale_residual_rms_ppm", "bias_residual_rms")}

        term = SimpleNamespace(order=1, coefficients=[0.0, 1e-5], hysteresis=0.0)
        triad = SimpleNamespace(bias=[term] * 3, scale=[term] * 3)
        steps = [SimpleNamespace(temperature_c=t, skipped_windows=0) for t in (-20.0, 20.0, 60.0)]
        return Result(kind=kind, steps=steps,
                      model=SimpleNamespace(gyro=triad, accel=triad), calibration=None, simulated_s=1.0, wall_s=1.0,
                      limits=limits).to_record()
    return build


def _thermal_cycle(limits: PhaseLimits) -> list[dict[str, Any]]:
    from tiptrack.procedures.imu_calibration_model import ImuCalibration
    from tiptrack.procedures.thermal_cycle import CycleResult, SliceResult, fit_cycle_model, stop_check, CycleConfig

    rng = np.random.default_rng(2)
    slices = []
    for k, (t, rate) in enumerate([(t, 0.075) for t in np.linspace(23, 62, 10)] +
                                  [(t, -0.05) for t in np.linspace(62, -22, 20)] +
                                  [(t, 0.075) for t in np.linspace(-22, 21, 10)]):
        d = t - 25.0
        slices.append(SliceResult(
            name=f"slice {k}", temperature_c=float(t), temperature_rate_c_s=rate,
            gyro_bias=np.full(3, 1.7e-4 * d) + rng.normal(0, 2e-5, 3),
            accel_bias=np.full(3, 1.5e-3 * d) + rng.normal(0, 2e-4, 3),
            gyro_scale=np.full(3, 5e-5 * d) + rng.normal(0, 2e-5, 3),
            accel_scale=np.full(3, 5e-5 * d) + rng.normal(0, 2e-5, 3), start_s=k, end_s=k + 1.0,
            gyro_misalignment=rng.normal(0, 2e-5, 3), accel_misalignment=rng.normal(0, 2e-5, 3)))
    model = fit_cycle_model(slices, CycleConfig(limits=limits).model)
    return CycleResult(kind="cycle", steps=slices, model=model.thermal, calibration=ImuCalibration(), simulated_s=1.0,
                       wall_s=1.0, limits=limits, cycle_model=model,
                       stop=stop_check(slices, CycleConfig(limits=limits, min_slices=6))).to_record()


def _tip_calibration(limits: PhaseLimits, sigma_m: float = 0.3e-3, vision: bool = True) -> list[dict[str, Any]]:
    from tiptrack.procedures.tip_calibration import SurveyedDivot, TipCalibrationConfig, TipCalibrationResult

    config = TipCalibrationConfig(limits=limits)
    imu = SimpleNamespace(tip_offset_b=np.array([0.0, 0.0, 0.2]), sigma_m=np.full(3, sigma_m), residual_rms_m_s2=0.1)
    if not vision:
        return TipCalibrationResult(imu=imu, vision=None, vision_rho_m=None, tip_marker_pivot_n=None,
                                    config=config).to_record()
    return TipCalibrationResult(
        imu=imu, vision=SimpleNamespace(pivot_n=np.zeros(3), radius_m=0.1, residual_rms_m=0.1e-3),
        vision_rho_m=0.2 - config.imu_to_shaft_marker_m, tip_marker_pivot_n=np.full(3, 1e-5), config=config,
        vision_rho_sigma_m=1e-5, tip_marker_sigma_m=1e-5, divot=SurveyedDivot(np.zeros(3), 1e-4)).to_record()


def _registration(limits: PhaseLimits) -> list[dict[str, Any]]:
    from tiptrack.procedures.registration import RegistrationConfig, RegistrationResult

    fit = SimpleNamespace(sigma=np.full(12, 1e-5), tip_residuals_m=np.full((10, 3), 1e-5), inliers=np.arange(9),
                          axis_residuals_rad=np.zeros(4), gravity_residuals_rad=np.zeros(4), reduced_chi2=1.0,
                          rejected=[3], tracker_tip_sigma_m=1e-5, accel_bias_b=np.zeros(3),
                          accel_bias_sigma_b=np.full(3, 1e-4), tracker_axis_sigma_rad=1e-4,
                          registration=SimpleNamespace(origin_n=np.zeros(3), tip_w=np.zeros(3)))
    return RegistrationResult(fit=fit, config=RegistrationConfig(limits=limits), frames_per_pose=10,
                              single_frame_sigma_m=1e-5, poses=[object()] * 10, centre_tip_sigma_m=1e-5).to_record()


def _accuracy_trial(limits: PhaseLimits) -> list[dict[str, Any]]:
    from tiptrack.procedures.accuracy_trial import AccuracyTrialConfig, AccuracyTrialResult, TrialRun

    runs = [TrialRun(label=label, tip_rms_m=0.2e-3, attitude_rms_deg=0.2, tip_max_m=0.5e-3, alarm_s=0.5,
                     error_1mm_s=None, unalarmed_over_limit=0, fixes=100, gravity_error_mg=0.5,
                     gyro_scale=SimpleNamespace(excited=[True, True, False], error_pct=np.array([0.1, -0.1, math.nan]),
                                                sigma_pct=np.array([0.05, 0.05, math.nan])),
                     lever_arm=SimpleNamespace(error_b=np.full(3, 0.1e-3), sigma_b=np.full(3, 0.05e-3)),
                     budget=SimpleNamespace(expanded_tip_m=0.05e-3, expanded_attitude_deg=0.05,
                                            to_record=lambda prefix: []))
            for label in ("planar 20 fps", "planar 5 fps")]
    return AccuracyTrialResult(runs=runs, config=AccuracyTrialConfig(limits=limits)).to_record()


def _static_accuracy(limits: PhaseLimits) -> list[dict[str, Any]]:
    from tiptrack.procedures.static_accuracy import StaticAccuracyConfig, StaticAccuracyResult

    budget = SimpleNamespace(expanded_tip_m=0.05e-3, to_record=lambda prefix: [])
    errors = np.random.default_rng(3).normal(0.0, 0.1e-3, (4, 3))
    return StaticAccuracyResult(config=StaticAccuracyConfig(limits=limits), keys=np.array([0, 0, 1, 1]),
                                errors_n=errors, budget=budget, centre_keys=(0, 1)).to_record()


def _builtin(run: Callable[..., Any], config_type: Any, **settings: Any) -> Callable[[PhaseLimits], Any]:
    def build(limits: PhaseLimits) -> list[dict[str, Any]]:
        return run(StandInStation(), config_type(limits=limits, **settings), lambda f, m: None).to_record()
    return build


def measurement_code() -> dict[str, Callable[[PhaseLimits], list[dict[str, Any]]]]:
    from tiptrack.run import builtin_phases as b

    return {
        "table_check": _builtin(b.run_table_check, b.TableCheckConfig, record_s=1.0),
        "chamber_steps": _builtin(b.run_chamber_steps, b.ChamberStepsConfig, record_s=1.0, hold_s=1.0),
        "imu_noise": _builtin(b.run_imu_noise, b.ImuNoiseConfig, duration_s=30.0),
        "imu_calibration": _imu_calibration, "thermal_soak": _thermal("soak"), "thermal_ramp": _thermal("ramp"),
        "thermal_cycle": _thermal_cycle,
        "tip_calibration": _tip_calibration, "registration": _registration, "accuracy_trial": _accuracy_trial,
        "static_accuracy": _static_accuracy,
    }


def test_the_shipped_file_covers_every_measurement_the_phases_judge() -> None:
    limits = load_limits()
    assert limits.version and limits.sha256 == hashlib.sha256(DEFAULT_LIMITS_PATH.read_bytes()).hexdigest()
    phases = [p.name for p in default_registry()]
    assert list(CATALOG) == phases  # every phase has its (possibly empty) declarations, in run order
    code = measurement_code()
    assert set(code) == {name for name in phases if CATALOG[name]}  # every phase that judges is exercised here
    for phase, build in code.items():
        phase_limits = limits.phase(phase)
        produced = build(phase_limits)
        judged = [m["name"] for m in produced if m.get("low") is not None or m.get("high") is not None]
        assert judged or phase == "static_accuracy", phase
        undeclared = [name for name in judged if phase_limits.declaring(name) is None]
        assert not undeclared, (phase, undeclared)
        for limit in phase_limits.limits:
            assert any(limit.matches(m["name"]) for m in produced), (phase, limit.name, "never produced")
        outcomes = {m.name: m.outcome for m in (measurement_from_dict(m, phase) for m in produced)}
        assert not [n for n, o in outcomes.items() if o == "FAIL"], (phase, outcomes)


def test_every_phase_configuration_carries_the_run_s_limits(tmp_path: Path) -> None:
    tightened = load_limits(write_limits(tmp_path / "limits.yaml", lambda d: d.__setitem__("version", "tight")))
    context = PhaseContext(station=None, seed=1, tool_serial=SERIAL, limits=tightened)
    for phase in default_registry():
        context.phase = phase.name
        config = phase.make_config(context)
        config = getattr(config, "config", config)  # the ramp's job wraps its configuration
        if CATALOG[phase.name]:
            assert config.limits == tightened.phase(phase.name), phase.name


# -------------------------------------------------------------------------------------------- the verdict
def test_a_tightened_limit_turns_a_pass_into_a_fail(tmp_path: Path) -> None:
    def sigma_outcomes(limits: LimitsFile) -> set[str]:
        produced = _tip_calibration(limits.phase("tip_calibration"), sigma_m=0.3e-3, vision=False)
        return {m.outcome for m in (measurement_from_dict(m, "tip_calibration") for m in produced)
                if m.name.startswith("tip.imu.sigma_")}

    def tighten(document: dict[str, Any]) -> None:
        document["version"] = "1.0-tight"
        document["phases"]["tip_calibration"]["tip.imu.sigma_{axis}"].update(high=0.2, marginal=0.04)

    assert sigma_outcomes(load_limits()) == {"PASS"}
    tight = load_limits(write_limits(tmp_path / "tight.yaml", tighten))
    assert sigma_outcomes(tight) == {"FAIL"}


def _stand_in_run(tmp_path: Path, phases: list[Phase], limits: Path | None, name: str = "out") -> dict[str, Any]:
    from tiptrack.run.runner import RunSettings, run_production

    settings = RunSettings(tool_serial=SERIAL, out=tmp_path / name, limits=limits, operator_name="carol")
    outcome = run_production(settings, phases, stand_in_opener())
    return json.loads((outcome.folder / "record.json").read_text())


def _tip_phase(**entry: Any) -> Phase:
    """The registry's tip calibration phase (its own configuration factory), its result a stand-in's."""
    tip = next(p for p in default_registry() if p.name == "tip_calibration")

    def run(station: Any, config: Any, progress: Any) -> Any:
        from tiptrack.procedures.tip_calibration import TipCalibrationResult

        imu = SimpleNamespace(tip_offset_b=np.array([0.0, 0.0, 0.2]), sigma_m=np.full(3, 0.3e-3), residual_rms_m_s2=0.1)
        return TipCalibrationResult(imu=imu, vision=None, vision_rho_m=None, tip_marker_pivot_n=None, config=config)

    return dataclasses.replace(tip, entry=entry.get("entry", run), load=None, needs=())


def test_the_run_judges_by_its_limits_file_and_records_its_version_and_checksum(tmp_path: Path) -> None:
    def tighten(document: dict[str, Any]) -> None:
        document["version"] = "1.0-tight"
        document["phases"]["tip_calibration"]["tip.imu.sigma_{axis}"]["high"] = 0.2

    default = _stand_in_run(tmp_path, [_tip_phase()], None, "default")
    assert default["outcome"] == "PASS", default["reason"]
    assert default["limits"] == load_limits().provenance()
    assert default["traceability"]["limits_version"] == load_limits().version

    path = write_limits(tmp_path / "tight.yaml", tighten)
    tight = _stand_in_run(tmp_path, [_tip_phase()], path, "tight")
    assert tight["outcome"] == "FAIL" and "tip.imu.sigma_x" in tight["reason"]
    assert tight["limits"] == {"version": "1.0-tight", "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
                               "path": str(path.resolve())}
    sigma = next(m for m in tight["measurements"] if m["name"] == "tip.imu.sigma_x")
    assert sigma["high"] == 0.2 and sigma["outcome"] == "FAIL"


def test_a_limit_the_file_does_not_declare_makes_the_phase_an_error(tmp_path: Path) -> None:
    def hard_coded(station: Any, config: Any, progress: Any) -> Any:
        return SimpleNamespace(to_record=lambda: [{"name": "tip.imu.offset_x", "value": 0.1, "unit": "mm",
                                                   "high": 0.5}])

    record = _stand_in_run(tmp_path, [_tip_phase(entry=hard_coded)], None)
    assert record["outcome"] == "ERROR" and "tip.imu.offset_x" in record["reason"], record["reason"]
    assert "does not declare" in record["reason"]
    with pytest.raises(UndeclaredLimit, match="does not declare"):
        load_limits().phase("tip_calibration").measure("tip.imu.offset_{axis}", 0.1, "mm", axis="x")
    with pytest.raises(UndeclaredLimit, match="'deg'"):
        load_limits().phase("tip_calibration").measure("tip.imu.sigma_{axis}", 0.1, "deg", axis="x")


# -------------------------------------------------------------------------------------------- refusals
def _tip(document: dict[str, Any]) -> dict[str, Any]:
    return document["phases"]["tip_calibration"]


@pytest.mark.parametrize(("case", "edit", "field", "value"), [
    ("missing measurement", lambda d: _tip(d).pop("tip.vision.sphere_residual_rms"), "phases.tip_calibration",
     "tip.vision.sphere_residual_rms"),
    ("unknown measurement", lambda d: _tip(d).__setitem__("tip.imu.wobble", _tip(d)["tip.imu.sigma_{axis}"]),
     "phases.tip_calibration", "tip.imu.wobble"),
    ("unknown phase", lambda d: d["phases"].__setitem__("warp_drive", {}), "phases", "warp_drive"),
    ("wrong unit", lambda d: _tip(d)["tip.imu.sigma_{axis}"].__setitem__("unit", "um"),
     'phases.tip_calibration["tip.imu.sigma_{axis}"].unit', "um"),
    ("low above high", lambda d: _tip(d)["tip.imu_vs_vision.axial_length"].__setitem__("low", 2.0),
     'phases.tip_calibration["tip.imu_vs_vision.axial_length"].low', 2.0),
    ("not a number", lambda d: _tip(d)["tip.imu.sigma_{axis}"].__setitem__("high", "lots"),
     'phases.tip_calibration["tip.imu.sigma_{axis}"].high', "lots"),
    ("negative band", lambda d: _tip(d)["tip.imu.sigma_{axis}"].__setitem__("marginal", -0.1),
     'phases.tip_calibration["tip.imu.sigma_{axis}"].marginal', -0.1),
    ("no limit", lambda d: _tip(d)["tip.imu.sigma_{axis}"].__setitem__("high", None),
     'phases.tip_calibration["tip.imu.sigma_{axis}"].high', None),
    ("a limit the code needs", lambda d: d["phases"]["accuracy_trial"]["trial.{run}.tip_rms"].__setitem__(
        "high", None), 'phases.accuracy_trial["trial.{run}.tip_rms"].high', None),
    ("unknown field", lambda d: _tip(d)["tip.imu.sigma_{axis}"].__setitem__("hihg", 0.4),
     'phases.tip_calibration["tip.imu.sigma_{axis}"].hihg', 0.4),
    ("version not a string", lambda d: d.__setitem__("version", 1.1), "version", 1.1),
    ("no version", lambda d: d.pop("version"), "version", None),
])
def test_a_bad_limits_file_is_refused_naming_the_file_the_field_and_the_value(
        tmp_path: Path, case: str, edit: Callable[[dict[str, Any]], Any], field: str, value: Any) -> None:
    path = write_limits(tmp_path / "limits.yaml", edit)
    with pytest.raises(InputError) as refused:
        load_limits(path)
    message = str(refused.value)
    assert message.startswith(f"{path.resolve()}: {field}:"), message
    if value is not None:
        assert f"(got {value!r})" in message, message


def test_a_measurement_given_twice_is_refused(tmp_path: Path) -> None:
    text = DEFAULT_LIMITS_PATH.read_text()
    entry = "    tip.imu.sigma_{axis}:\n"
    path = tmp_path / "twice.yaml"
    path.write_text(text.replace(entry, entry + "      unit: mm\n      high: 0.4\n      description: x\n" + entry, 1))
    with pytest.raises(InputError, match=r"twice \(got 'tip.imu.sigma_\{axis\}'\)") as refused:
        load_limits(path)
    assert str(path) in str(refused.value)


# ------------------------------------------------------------------------------------------ tiptrack limits
def tiptrack(*arguments: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "tiptrack.cli", *arguments], capture_output=True, text=True,
                          timeout=60, env={"PATH": "/usr/bin:/bin", "COLUMNS": "200"})


def test_tiptrack_limits_lists_every_limit_as_a_table_or_json(tmp_path: Path) -> None:
    table = tiptrack("limits")
    assert table.returncode == 0, table.stderr
    limits = load_limits()
    assert f"limits {limits.version}" in table.stdout and limits.sha256[:12] in table.stdout
    for phase in limits.phases:
        for limit in phase.limits:
            assert limit.name in table.stdout, limit.name

    one = tiptrack("limits", "--phase", "registration", "--json")
    document = json.loads(one.stdout)
    assert document["version"] == limits.version and list(document["phases"]) == ["registration"]
    poses = next(m for m in document["phases"]["registration"] if m["name"] == "registration.poses")
    assert poses == {"name": "registration.poses", "unit": "", "low": 8.0, "high": None, "marginal": None,
                     "description": poses["description"]} and poses["description"]

    path = write_limits(tmp_path / "mine.yaml", lambda d: _tip(d)["tip.imu.sigma_{axis}"].__setitem__("unit", "um"))
    refused = tiptrack("limits", "--limits", str(path))
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert f"{path.resolve()}: phases.tip_calibration" in refused.stderr and "(got 'um')" in refused.stderr
    assert tiptrack("limits", "--phase", "warp").returncode == 2
