"""Monte-Carlo triangulation on the thesis rig with one bad camera, and the semicircle-versus-line coverage figure.

    PYTHONPATH=build/dev-cam/py .venv/bin/python tools/bench/bench_triangulation.py --frames 20000 \
        --coverage-figure docs/figures/vision_coverage.png

Prints p95 / RMS 3-D errors (mm) of the thesis pair average and of the robust N-view method, clean and with one
camera corrupted by 15 px in 10 % of frames, and the coverage fractions of the semicircle and the line."""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from tiptrack import _core
from tiptrack.vision import triangulation_mc
from tiptrack.vision.coverage_plot import coverage, plot_coverage
from tiptrack.vision.rig_presets import rig_preset, thesis_workspace


def coverage_figures(figure: Path | None) -> dict[str, dict[str, float]]:
    workspace = thesis_workspace(0.5)
    options = _core.thesis_layout_options()
    slant = 0.25 / (0.5 * options.camera.height / options.camera.K[1, 1])
    options.radius, options.height = slant * math.cos(options.tilt), slant * math.sin(options.tilt)
    items = {
        "thesis preset": coverage(rig_preset("thesis"), workspace),
        "thesis line": coverage(rig_preset("thesis-line"), workspace),
        "arc at 0.54 m": coverage(_core.make_arc_rig(options), workspace),
        "line at 0.54 m": coverage(
            _core.make_line_rig(options, _core.arc_baseline(options.radius, options.spacing)), workspace
        ),
    }
    if figure:
        figure.parent.mkdir(parents=True, exist_ok=True)
        plot_coverage(items, figure)
    return {name: c.summary() for name, c in items.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=2008)
    parser.add_argument("--sigma-px", type=float, default=0.5)
    parser.add_argument("--coverage-figure", type=Path)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()

    rig = _core.thesis_rig()
    start = time.perf_counter()
    result = triangulation_mc.run(
        rig, np.asarray(_core.thesis_workspace_centre()), frames=args.frames, seed=args.seed, sigma_px=args.sigma_px
    )
    elapsed = time.perf_counter() - start
    p95, rms = result.p95_mm(), result.rms_mm()
    print(f"{args.frames} frames, sigma {args.sigma_px} px, camera 2 +15 px in 10 % of frames ({elapsed:.1f} s)")
    print(f"{'method/run':<20} {'p95 mm':>8} {'RMS mm':>8}")
    for key in p95:
        print(f"{key:<20} {p95[key]:8.3f} {rms[key]:8.3f}")
    ratio = p95["robust/corrupted"] / p95["robust/clean"]
    print(f"robust p95 corrupted/clean = {ratio:.3f} (limit 3); bad camera rejected in {100 * result.bad_rejected:.1f} %")
    cov = coverage_figures(args.coverage_figure)
    for name, summary in cov.items():
        print(f"coverage {name:<16} >=2 {100 * summary['fraction_at_least_2']:5.1f} %  >=3 {100 * summary['fraction_at_least_3']:5.1f} %")
    if args.json:
        args.json.write_text(json.dumps({"p95_mm": p95, "rms_mm": rms, "ratio": ratio, "coverage": cov}, indent=2))


if __name__ == "__main__":
    main()
