#!/usr/bin/env python3
"""Factory acceptance: one batch of eight on the emulated fixture with the default production sequence, two
known-bad unit profiles among the eight and one unit's IMU port cut mid-batch, scored against each unit's truth.

The batch runs through the same runner as ``tiptrack run --batch`` (tiptrack.run.batch.run_batch with the default
registry and the factory's station opener); only two things are added here, outside the procedures: the cut
(the emulated station's fault injection, which the command line does not offer: ``DropBytes`` on the cut slot's
IMU port, armed when the lead pass starts the phase ``--cut-phase``, so that the port dies ``--cut-after-s``
of stream into it) and the truth (the emulator's, read here and nowhere in the procedures): each unit's IMU
calibration and thermal cycle, as its replay returned them, against its own unit's truth.

    .venv/bin/python tools/bench/bench_batch.py --out /tmp/batch8 [--seed 1] [--bad 2:gyro-scale-z-out,5:noisy-gyro-x]
        [--cut 7] [--cut-phase thermal_cycle] [--cut-after-s 600] [--phases self_check,imu_noise]
    .venv/bin/python tools/bench/bench_batch.py --rescore /tmp/batch8   # the thermal scale residual, leak split off

(A slot's cracked-tip profile moves that slot's tool; the tip calibration catches it, so a --phases without the
tool phases does not.)

Printed and written to OUT/acceptance.json: every unit's verdict and its failed measurements, the recovery
figures against truth of each unit that was calibrated (scale factor ppm, misalignment deg, accel bias mg, gyro
bias deg/s: the IMU calibration; the thermal cycle's compensated spread over the uncompensated one, bias and scale
factor per triad, as tools/bench/bench_thermal_cycle.py scores it), the station time per unit (the shared time
/ units + the unit's own phases) and the wall time. ``OUT/truth.pickle`` keeps what the scores were computed from.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import pickle
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "rig"))  # tiptrack_testing (not installed)

from tiptrack.emulators.faults import Direction, DropBytes  # noqa: E402
from tiptrack.run.batch import BatchSettings, run_batch  # noqa: E402
from tiptrack.run.batch_tape import RecordingStation, ReplayStation  # noqa: E402
from tiptrack.run.registry import default_registry  # noqa: E402
from tiptrack.station.factory import open_station  # noqa: E402
from tiptrack_testing.imu_calibration_truth import TruthRecorder, compare  # noqa: E402
from bench_thermal_cycle import GRID, score, true_matrices  # tools/bench (the script's own folder)  # noqa: E402
from tiptrack_testing.imu_calibration_truth import true_thermal_bias  # noqa: E402

log = logging.getLogger("bench_batch")
MIP_BYTES_PER_S = 6000.0  # the emulated MIP stream at 100 Hz, about (rig/tests/test_batch.py: 120 000 B ~ 20 s)
LIMITS = {"accel_scale_ppm": 100.0, "gyro_scale_ppm": 100.0, "accel_misalignment_deg": 0.01,
          "gyro_misalignment_deg": 0.01, "accel_bias_mg": 0.1, "gyro_bias_dps": 0.01}
THERMAL_LIMIT = 0.10
STATION_GOAL_S = 40 * 60.0


class Capture:
    """Wraps the shared phases' entries: the lead pass (truth recorders around the IMU calibration, the cut
    armed) and every unit's replay (its results kept by serial)."""

    def __init__(self, cut_slot: str | None, cut_phase: str, cut_after_s: float) -> None:
        self.station: Any = None
        self.units: dict[str, Any] = {}
        self.results: dict[str, dict[str, Any]] = {}
        self.configs: dict[str, dict[str, Any]] = {}
        self.truth_averages: dict[str, Any] = {}
        self.cut_slot, self.cut_phase, self.cut_after_s = cut_slot, cut_phase, cut_after_s
        self.cut_at_s: float | None = None

    def on_open(self, station: Any) -> None:
        self.station = station
        self.units = dict(station.emulator.bench.slot_imus)  # truth: the bench only

    def wrap(self, phase: Any) -> Any:
        def inner(station: Any, config: Any, progress: Any, **kwargs: Any) -> Any:
            return phase.call(station, config, progress, raw_sink=kwargs.get("raw_sink"),
                              resume_from=kwargs.get("resume_from"))

        def entry(station: Any, config: Any, progress: Any, **kwargs: Any) -> Any:
            if isinstance(station, RecordingStation):
                return self._lead(phase.name, inner, station, config, progress, kwargs)
            result = inner(station, config, progress, **kwargs)
            if isinstance(station, ReplayStation):
                serial = str(getattr(station, "serial", ""))
                self.results.setdefault(serial, {})[phase.name] = result
                self.configs.setdefault(serial, {})[phase.name] = config
            return result

        return replace(phase, entry=entry, load=None)

    def _lead(self, name: str, inner: Any, station: Any, config: Any, progress: Any, kwargs: dict[str, Any]) -> Any:
        if name == self.cut_phase and self.cut_slot is not None:
            skip = int(self.cut_after_s * MIP_BYTES_PER_S)
            self.station.inject(f"imu@{self.cut_slot}", DropBytes(count=10**13, skip=skip,
                                                                  direction=Direction.TO_HOST))
            self.cut_at_s = self.station.clock.now_ns() * 1e-9
            log.warning("slot %s: its IMU port loses every byte to the host after %d more bytes (%s)",
                        self.cut_slot, skip, name)
        if name != "imu_calibration":
            return inner(station, config, progress, **kwargs)
        recorders = {slot: TruthRecorder(unit) for slot, unit in self.units.items()}
        try:
            result = inner(station, config, progress, **kwargs)
        finally:
            try:
                span = getattr(result, "result", result).span_ns  # type: ignore[possibly-undefined]
            except Exception:  # noqa: BLE001 - the lead's fit failed: the whole phase's span instead
                span = None
            for slot, recorder in recorders.items():
                try:
                    self.truth_averages[slot] = recorder.stop(span)
                except ValueError as error:
                    log.warning("slot %s: no truth average: %s", slot, error)
        return result


def _failed(record: dict[str, Any]) -> list[str]:
    return [m["name"] for m in record.get("measurements", []) if m.get("outcome") == "FAIL"]


def _scores(capture: Capture, units: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for unit in units:
        serial, slot = unit["serial"], unit["slot"]
        physics = capture.units.get(slot)
        results = capture.results.get(serial, {})
        entry: dict[str, Any] = {}
        cal = results.get("imu_calibration")
        if cal is not None and slot in capture.truth_averages and physics is not None:
            try:
                worst = compare(getattr(cal, "result", cal).calibration, physics, capture.truth_averages[slot]).worst()
                entry["imu_calibration"] = worst
                entry["imu_calibration_within"] = {k: worst[k] <= LIMITS[k] for k in LIMITS}
            except Exception as error:  # noqa: BLE001 - a score that cannot be made is said, not fatal
                entry["imu_calibration_error"] = f"{type(error).__name__}: {error}"
        cycle = results.get("thermal_cycle")
        if cycle is not None and physics is not None:
            try:
                base = capture.configs[serial]["thermal_cycle"].calibration
                thermal = getattr(cycle, "result", cycle)
                s = score(thermal, physics, base)
                entry["thermal_cycle"] = {t: {k: s[t][k] for k in ("bias_fraction", "scale_fraction",
                                                                 "bias_fraction_axes", "scale_fraction_axes")}
                                          for t in ("gyro", "accel")}
                entry["thermal_within"] = all(s[t][k] <= THERMAL_LIMIT for t in ("gyro", "accel")
                                              for k in ("bias_fraction", "scale_fraction"))
                entry["thermal_stop"] = thermal.stop.reason if thermal.stop else ""
                entry["thermal_simulated_s"] = thermal.simulated_s
            except Exception as error:  # noqa: BLE001
                entry["thermal_error"] = f"{type(error).__name__}: {error}"
        out[serial] = entry
    return out


def rescore(folder: Path) -> int:
    """``--rescore OUT``: the thermal cycle's scale-factor residual of every unit that finished it, split into the
    tilt-axis leak (bench_thermal_cycle.tilt_axis_leak, on the unit's true matrices as kept in OUT/truth.pickle;
    the accelerometer from the statics and the spins, as the batch fits an off-axis slot with its lever arm) and the
    rest."""
    from bench_thermal_cycle import _vector_spread, model_matrices, tilt_axis_leak

    kept = pickle.loads((folder / "truth.pickle").read_bytes())
    slots = {u["serial"]: u["slot"] for u in json.loads((folder / "acceptance.json").read_text())["units"]}
    lines = ["| slot | serial | cycle SF % g / a | leak % g / a | without the leak % g / a |", "|---|---|---|---|---|"]
    for serial, results in sorted(kept["results"].items()):
        if "thermal_cycle" not in results:
            continue
        slot = slots[serial]
        truth, base = kept["truth"][slot], kept["configs"][serial]["thermal_cycle"].calibration
        result = results["thermal_cycle"].result
        matrices = {t: truth[f"{t}_matrices"] for t in ("gyro", "accel")}
        leak = tilt_axis_leak(None, base, "cycle", truth["grid_c"], matrices=matrices)
        cells: dict[str, list[str]] = {"sf": [], "leak": [], "rest": []}
        for triad in ("gyro", "accel"):
            true_scale = np.diagonal(matrices[triad], axis1=1, axis2=2) - 1.0
            residual = true_scale - (np.diagonal(model_matrices(result, base, triad), axis1=1, axis2=2) - 1.0)
            spread = _vector_spread(true_scale)
            cells["sf"].append(f"{100 * _vector_spread(residual) / spread:.1f}")
            cells["leak"].append(f"{100 * _vector_spread(leak[triad]) / spread:.1f}")
            cells["rest"].append(f"{100 * _vector_spread(residual - leak[triad]) / spread:.1f}")
        lines.append(f"| {slot} | {serial} | {' / '.join(cells['sf'])} | {' / '.join(cells['leak'])} "
                     f"| {' / '.join(cells['rest'])} |")
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


def _truth_snapshot(capture: Capture) -> dict[str, Any]:
    """What the scores need of each slot's truth, kept so that they can be recomputed without the emulator."""
    snap: dict[str, Any] = {}
    for slot, physics in capture.units.items():
        item: dict[str, Any] = {"grid_c": GRID}
        for triad in ("gyro", "accel"):
            item[f"{triad}_thermal_bias"] = true_thermal_bias(physics, triad, GRID)
            item[f"{triad}_matrices"] = true_matrices(physics, triad)
        item["parameters"] = physics.parameters.to_dict()
        snap[slot] = item
    return snap


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="a folder outside the repository, e.g. /tmp/batch8")
    parser.add_argument("--rescore", type=Path, help="no run: a finished OUT's thermal scale residual, leak split off")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--first-serial", type=int, default=801, help="the batch's serials: TT-000801.. by default")
    parser.add_argument("--bad", default="2:gyro-scale-z-out,5:noisy-gyro-x", help="slot:unit-profile,...")
    parser.add_argument("--cut", default="7", help="the slot whose IMU port is cut ('' for none)")
    parser.add_argument("--cut-phase", default="thermal_cycle", help="the shared phase in which the cut happens")
    parser.add_argument("--cut-after-s", type=float, default=600.0, help="seconds of IMU stream into that phase")
    parser.add_argument("--phases", default=None, help="comma-separated; default: the production sequence")
    args = parser.parse_args()
    if args.rescore is not None:
        return rescore(args.rescore)
    if args.out is None:
        parser.error("--out is required (or --rescore OUT)")
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    for handler in logging.getLogger().handlers:  # the units' run logs take the wire trace; stderr the warnings
        handler.setLevel(logging.WARNING)
    if args.out.exists():
        parser.error(f"--out {args.out} exists; pick another")
    args.out.mkdir(parents=True)
    bad = dict(item.split(":", 1) for item in args.bad.split(",") if item)
    lines = ["batch: ACCEPT-8", "units:"]
    for k in range(8):
        slot = str(k + 1)
        profile = f", unit: {bad[slot]}" if slot in bad else ""
        lines.append(f"  - {{serial: TT-{args.first_serial + k:06d}, slot: '{slot}'{profile}}}")
    batch_file = args.out / "batch.yaml"
    batch_file.write_text("\n".join(lines) + "\n")
    capture = Capture(args.cut or None, args.cut_phase, args.cut_after_s)
    registry = [capture.wrap(p) if p.name in ("imu_noise", "imu_calibration", "thermal_cycle", "thermal_soak",
                                              "thermal_ramp", "self_check") else p for p in default_registry()]
    phases = tuple(args.phases.split(",")) if args.phases else None
    wall0 = time.monotonic()
    outcome = run_batch(BatchSettings(batch=str(batch_file), out=args.out / "runs", seed=args.seed, phases=phases,
                                      operator_name="bench_batch"), registry, open_station, on_open=capture.on_open)
    wall_s = time.monotonic() - wall0
    document = outcome.document
    units = document["units"]
    try:
        with (args.out / "truth.pickle").open("wb") as handle:
            pickle.dump({"truth": _truth_snapshot(capture), "averages": capture.truth_averages,
                         "results": capture.results, "configs": capture.configs}, handle)
    except Exception as error:  # noqa: BLE001
        log.warning("truth.pickle not written: %s", error)
    scores = _scores(capture, units)
    rows = []
    for unit in units:
        record_path = unit.get("record")
        record = json.loads(Path(record_path).read_text()) if record_path and Path(record_path).is_file() else {}
        rows.append({"serial": unit["serial"], "slot": unit["slot"], "profile": unit.get("unit_profile"),
                     "outcome": unit["outcome"], "reason": unit.get("reason"), "phases": unit.get("phases"),
                     "failed": _failed(record), "station_time_s": unit.get("station_time_s"),
                     "tool_station_time_s": unit.get("tool_station_time_s"), **scores.get(unit["serial"], {})})
    summary = {"outcome": outcome.outcome, "wall_s": wall_s, "station_time_s": document.get("station_time_s"),
               "shared_fault": document.get("shared", {}).get("fault"),
               "dead_slots": document.get("shared", {}).get("dead_slots"), "cut_at_s": capture.cut_at_s,
               "station_safe": document.get("station_safe"), "units": rows,
               "station_time_goal_s": STATION_GOAL_S}
    (args.out / "acceptance.json").write_text(json.dumps(summary, indent=2, default=_jsonable) + "\n")
    out = [f"batch {document.get('batch')}: {outcome.outcome}; wall {wall_s:.0f} s; station time "
           f"{json.dumps(document.get('station_time_s'))}",
           "| slot | serial | profile | verdict | failed | station min "
           "| IMU cal worst (SF ppm a/g, mis deg a/g, bias mg / deg/s) | thermal % (bias g/a, SF g/a) |",
           "|" + "---|" * 8]
    for r in rows:
        cal = r.get("imu_calibration")
        cal_text = (f"{cal['accel_scale_ppm']:.0f}/{cal['gyro_scale_ppm']:.0f}, {cal['accel_misalignment_deg']:.4f}/"
                    f"{cal['gyro_misalignment_deg']:.4f}, {cal['accel_bias_mg']:.3f} / {cal['gyro_bias_dps']:.4f}"
                    if cal else r.get("imu_calibration_error", "-"))
        th = r.get("thermal_cycle")
        th_text = (f"{100 * th['gyro']['bias_fraction']:.1f}/{100 * th['accel']['bias_fraction']:.1f}, "
                   f"{100 * th['gyro']['scale_fraction']:.1f}/{100 * th['accel']['scale_fraction']:.1f}"
                   if th else r.get("thermal_error", "-"))
        minutes = (r["station_time_s"] or 0.0) / 60.0
        out.append(f"| {r['slot']} | {r['serial']} | {r['profile'] or '-'} | {r['outcome']} | "
                   f"{', '.join(r['failed'][:4]) or '-'} | {minutes:.1f} | {cal_text} | {th_text} |")
    sys.stdout.write("\n".join(out) + "\n")
    return 0


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return str(value)


if __name__ == "__main__":
    sys.exit(main())
