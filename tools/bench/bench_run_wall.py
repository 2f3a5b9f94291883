"""Two production-run records side by side: wall time per phase, verdicts, and the measurements' differences.

    .venv/bin/python tools/bench/bench_run_wall.py /tmp/speed/baseline /tmp/speed/after \
        [--time-log /tmp/speed/baseline.log --time-log /tmp/speed/after.log] [--json OUT]

Each argument is a run's output folder (the `--out` of `tiptrack run`; its single SERIAL/record.json is used) or a
record.json. The `--time-log` files are `/usr/bin/time -v` outputs of the two runs (their "Elapsed (wall clock)"
line is the process' whole wall time, imports and teardown included).

A measurement is "same" when both values are equal (numbers within 1e-12 relative), else its absolute and
relative difference is listed; measurements named `*.wall_time` are wall times, not figures, and are listed
apart. The exit code is 0 when every phase has the same verdict and every non-wall measurement is the same, 1
otherwise (the differences are printed either way).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import re
import sys
from datetime import datetime
from pathlib import Path
from typing import Any

logger = logging.getLogger("bench_run_wall")


def load_record(path: Path) -> dict[str, Any]:
    """The record of a run folder (DIR/SERIAL/record.json) or a record.json itself."""
    if path.is_dir():
        found = sorted(path.glob("*/record.json")) or sorted(path.glob("record.json"))
        if len(found) != 1:
            raise SystemExit(f"{path}: expected one SERIAL/record.json, found {len(found)}")
        path = found[0]
    return json.loads(path.read_text())


def _utc(stamp: str | None) -> datetime | None:
    return None if stamp is None else datetime.fromisoformat(stamp.replace("Z", "+00:00"))


def phase_walls(record: dict[str, Any]) -> dict[str, tuple[str, float | None, float | None]]:
    """phase -> (outcome, wall s from its start and end stamps, run time s)."""
    out: dict[str, tuple[str, float | None, float | None]] = {}
    for phase in record["phases"]:
        start, end = _utc(phase.get("start")), _utc(phase.get("end"))
        wall = None if start is None or end is None else (end - start).total_seconds()
        out[phase["name"]] = (phase["outcome"], wall, phase.get("run_time_s"))
    return out


def elapsed_from_time_log(path: Path) -> float | None:
    """The "Elapsed (wall clock) time" of a `/usr/bin/time -v` output, in s."""
    match = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): ([0-9:.]+)", path.read_text())
    if match is None:
        return None
    seconds = 0.0
    for part in match.group(1).split(":"):
        seconds = seconds * 60 + float(part)
    return seconds


def _key(m: dict[str, Any]) -> tuple[str, str]:
    return (str(m.get("phase")), str(m["name"]))


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
            return True
        return abs(a - b) <= 1e-12 * max(abs(a), abs(b), 1e-300)
    return a == b


def compare(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """The differences of two records (see the module docstring)."""
    walls_a, walls_b = phase_walls(a), phase_walls(b)
    phases = []
    for name in walls_a.keys() | walls_b.keys():
        oa, wa, ra = walls_a.get(name, ("absent", None, None))
        ob, wb, rb = walls_b.get(name, ("absent", None, None))
        phases.append(dict(phase=name, outcome_a=oa, outcome_b=ob, wall_a=wa, wall_b=wb, run_time_a=ra, run_time_b=rb))
    order = [p["name"] for p in a["phases"]]
    phases.sort(key=lambda p: order.index(p["phase"]) if p["phase"] in order else len(order))
    ma = {_key(m): m for m in a["measurements"]}
    mb = {_key(m): m for m in b["measurements"]}
    same, differ, walls, only = 0, [], [], []
    for key in sorted(ma.keys() | mb.keys()):
        if key not in ma or key not in mb:
            only.append(dict(phase=key[0], name=key[1], side="a" if key in ma else "b"))
            continue
        va, vb = ma[key]["value"], mb[key]["value"]
        if key[1].endswith("wall_time"):
            walls.append(dict(phase=key[0], name=key[1], a=va, b=vb))
            continue
        if _same(va, vb) and ma[key].get("outcome") == mb[key].get("outcome"):
            same += 1
            continue
        row: dict[str, Any] = dict(phase=key[0], name=key[1], a=va, b=vb, outcome_a=ma[key].get("outcome"),
                                   outcome_b=mb[key].get("outcome"))
        if isinstance(va, (int, float)) and isinstance(vb, (int, float)) and not isinstance(va, bool):
            row["abs"] = vb - va
            row["rel"] = (vb - va) / abs(va) if va else math.inf
            ua = ma[key].get("uncertainty")
            if isinstance(ua, (int, float)) and ua:
                row["in_uncertainty"] = (vb - va) / ua
        differ.append(row)
    verdicts_same = a["outcome"] == b["outcome"] and all(p["outcome_a"] == p["outcome_b"] for p in phases)
    return dict(outcome_a=a["outcome"], outcome_b=b["outcome"], verdicts_same=verdicts_same, phases=phases,
                measurements_same=same, measurements_differ=differ, wall_measurements=walls, only_in_one=only)


def _fmt(x: Any) -> str:
    if isinstance(x, float):
        return f"{x:.6g}"
    return str(x)


def report(result: dict[str, Any], elapsed: tuple[float | None, float | None]) -> str:
    lines = [f"outcome: {result['outcome_a']} | {result['outcome_b']}"]
    if elapsed[0] is not None or elapsed[1] is not None:
        ratio = elapsed[1] / elapsed[0] if elapsed[0] and elapsed[1] else None
        lines.append(f"process wall (time -v): {_fmt(elapsed[0])} s | {_fmt(elapsed[1])} s"
                     + (f"  (b/a {ratio:.3f})" if ratio else ""))
    lines.append(f"{'phase':<18} {'verdict a':<10} {'verdict b':<10} {'wall a s':>9} {'wall b s':>9} {'b/a':>6} "
                 f"{'run time s':>11}")
    total_a = total_b = 0.0
    for p in result["phases"]:
        wa, wb = p["wall_a"], p["wall_b"]
        total_a += wa or 0.0
        total_b += wb or 0.0
        ratio = f"{wb / wa:.2f}" if wa and wb else ""
        lines.append(f"{p['phase']:<18} {p['outcome_a']:<10} {p['outcome_b']:<10} {_fmt(wa):>9} {_fmt(wb):>9} "
                     f"{ratio:>6} {_fmt(p['run_time_a']):>11}")
    lines.append(f"{'phases total':<40} {total_a:>9.1f} {total_b:>9.1f} "
                 f"{(total_b / total_a if total_a else math.nan):>6.2f}")
    lines.append(f"verdicts the same: {result['verdicts_same']}; measurements the same: {result['measurements_same']}, "
                 f"different: {len(result['measurements_differ'])}, in one record only: {len(result['only_in_one'])}")
    for row in result["measurements_differ"]:
        extra = "".join(f" {k} {_fmt(row[k])}" for k in ("abs", "rel", "in_uncertainty") if k in row)
        lines.append(f"  {row['phase']}: {row['name']}: {_fmt(row['a'])} | {_fmt(row['b'])} "
                     f"({row['outcome_a']} | {row['outcome_b']}){extra}")
    for row in result["only_in_one"]:
        lines.append(f"  only in {row['side']}: {row['phase']}: {row['name']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("a", type=Path, help="the first run (baseline): its --out folder or record.json")
    parser.add_argument("b", type=Path, help="the second run (after)")
    parser.add_argument("--time-log", type=Path, action="append", default=[],
                        help="the /usr/bin/time -v output of run a, then of run b")
    parser.add_argument("--json", type=Path, help="write the comparison as JSON here")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    result = compare(load_record(args.a), load_record(args.b))
    logs = [elapsed_from_time_log(p) for p in args.time_log] + [None, None]
    result["elapsed_a_s"], result["elapsed_b_s"] = logs[0], logs[1]
    logger.info("%s", report(result, (logs[0], logs[1])))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=1, default=str))
    return 0 if result["verdicts_same"] and not result["measurements_differ"] else 1


if __name__ == "__main__":
    sys.exit(main())
