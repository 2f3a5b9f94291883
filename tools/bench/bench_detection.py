"""Detection time per frame: the thesis pipeline written with OpenCV's Python API against
the C++ detectors, on the same rendered frames, as ratios from one run.

    .venv/bin/python tools/bench/bench_detection.py --bench build/dev-detect/tools/bench/bench_detection \
        --frames 500 --repeat 5 [--json out/detection_timing.json]

Runs `bench_detection timing --save DIR` (C++: renders camera 1 of the thesis rig on hand-3d, times the sub-pixel
and thesis detectors on the 21×21 tracking window and on the full frame, one thread, best of --repeat passes,
and saves the frames, windows and its estimates), then times the Python/cv2 thesis pipeline below on the same
frames and windows (cv2.setNumThreads(1), best of --repeat passes), checks that it gives the C++ estimates, and
prints both with the ratios Python / C++.

The pipeline (thesis §3.2, §3.3.4; core/include/tiptrack/vision/detect_thesis.hpp has the derivations): 3×3 mean,
unsharp mask v = u + λ(u − ¼ Σ 4-neighbours) (eq. 3.9–3.10, λ = 1), contrast stretch of the [1 %, 99 %]
percentiles to [0, 255], Sobel magnitude (eq. 3.11–3.12), recursive threshold from 80 % of the maximum lowered
5 % a step, opening then closing (3×3), 8-connected outer boundaries; the boundary that encloses the tip (the
bright local maximum of the 3×3 mean nearest the window centre) gives the estimate, the mean of its pixels.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

UNSHARP_LAMBDA = 1.0
SATURATION = 0.01
INITIAL_THRESHOLD = 0.80
THRESHOLD_STEP = 0.05
MIN_THRESHOLD = 0.05
MIN_BOUNDARY_PIXELS = 6
MIN_GRADIENT_SNR = 6.0
KERNEL = np.ones((3, 3), np.uint8)
UNSHARP = np.array(
    [[0, -UNSHARP_LAMBDA / 4, 0], [-UNSHARP_LAMBDA / 4, 1 + UNSHARP_LAMBDA, -UNSHARP_LAMBDA / 4], [0, -UNSHARP_LAMBDA / 4, 0]],
    np.float32,
)


@dataclass(frozen=True)
class ThesisResult:
    found: bool
    x: float = float("nan")
    y: float = float("nan")
    threshold: float = float("nan")


def bright_peak_nearest_centre(averaged: np.ndarray) -> tuple[tuple[int, int], list[tuple[int, int]]]:
    """The tip: bright (≥ median + max(5·1.4826·MAD, 3 DN)) local maximum of the 3×3 mean nearest the centre."""
    median = int(np.partition(averaged.ravel(), averaged.size // 2)[averaged.size // 2])
    deviations = np.abs(averaged.astype(np.int16) - median).ravel()
    mad = int(np.partition(deviations, deviations.size // 2)[deviations.size // 2])
    level = median + max(5.0 * 1.4826 * mad, 3.0)
    local_max = (averaged == cv2.dilate(averaged, KERNEL, borderType=cv2.BORDER_CONSTANT, borderValue=0)) & (averaged >= level)
    ys, xs = np.nonzero(local_max)
    peaks = list(zip(xs.tolist(), ys.tolist()))
    if not peaks:
        j, i = np.unravel_index(int(np.argmax(averaged)), averaged.shape)
        return (int(i), int(j)), peaks
    ci, cj = 0.5 * (averaged.shape[1] - 1), 0.5 * (averaged.shape[0] - 1)
    d = (xs - ci) ** 2 + (ys - cj) ** 2
    k = int(np.argmin(d))
    return (int(xs[k]), int(ys[k])), peaks


def thesis_pipeline(image: np.ndarray, window: tuple[int, int, int, int]) -> ThesisResult:
    x0, y0, w, h = window
    source = image[y0 : y0 + h, x0 : x0 + w]
    # 1. 3×3 mean.
    averaged = cv2.blur(source, (3, 3), borderType=cv2.BORDER_REPLICATE)
    tip, peaks = bright_peak_nearest_centre(averaged)
    # 2. Unsharp masking (eq. 3.9–3.10).
    sharpened = cv2.filter2D(averaged.astype(np.float32), cv2.CV_32F, UNSHARP, borderType=cv2.BORDER_REPLICATE)
    # 3. Contrast stretch of the [1 %, 99 %] percentiles to [0, 255].
    n = sharpened.size
    lo_k = int(SATURATION * (n - 1))
    hi_k = n - 1 - lo_k
    ordered = np.partition(sharpened.ravel(), [lo_k, hi_k])
    low, high = float(ordered[lo_k]), float(ordered[hi_k])
    if not high - low > 1e-3:
        return ThesisResult(False)
    alpha = 255.0 / (high - low)
    adjusted = np.clip(sharpened * np.float32(alpha) + np.float32(-low * alpha), 0.0, 255.0).astype(np.float32)
    # 4. Sobel gradient magnitude (eq. 3.11–3.12).
    gx = cv2.Sobel(adjusted, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.Sobel(adjusted, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
    magnitude = cv2.magnitude(gx, gy)
    max_magnitude = float(magnitude.max())
    median_magnitude = float(np.partition(magnitude.ravel(), n // 2)[n // 2])
    if not max_magnitude > MIN_GRADIENT_SNR * max(median_magnitude, 1e-6):
        return ThesisResult(False)
    # 5–7. Recursive threshold, opening then closing, 8-connected outer boundary enclosing the tip.
    fraction = INITIAL_THRESHOLD
    tip_point = (float(tip[0]), float(tip[1]))
    while fraction >= MIN_THRESHOLD - 1e-12:
        edges = cv2.compare(magnitude, fraction * max_magnitude, cv2.CMP_GT)
        opened = cv2.morphologyEx(edges, cv2.MORPH_OPEN, KERNEL, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        closed = cv2.morphologyEx(opened, cv2.MORPH_CLOSE, KERNEL, borderType=cv2.BORDER_CONSTANT, borderValue=0)
        contours, _ = cv2.findContours(closed, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        for contour in contours:
            if len(contour) < MIN_BOUNDARY_PIXELS or cv2.pointPolygonTest(contour, tip_point, False) < 0:
                continue
            mean = contour.reshape(-1, 2).mean(axis=0)
            for px, py in peaks:  # blend: the boundary also encloses another bright peak
                if (px - tip[0]) ** 2 + (py - tip[1]) ** 2 > 4 and cv2.pointPolygonTest(contour, (float(px), float(py)), False) >= 0:
                    return ThesisResult(False)
            return ThesisResult(True, x0 + float(mean[0]), y0 + float(mean[1]), fraction)
        fraction *= 1.0 - THRESHOLD_STEP
    return ThesisResult(False)


def best_time_us(repeat: int, frames: np.ndarray, windows: list[tuple[int, int, int, int]]) -> tuple[float, list[ThesisResult]]:
    best = float("inf")
    results: list[ThesisResult] = []
    for _ in range(repeat):
        start = time.perf_counter()
        results = [thesis_pipeline(frames[f], windows[f]) for f in range(len(frames))]
        best = min(best, (time.perf_counter() - start) / len(frames) * 1e6)
    return best, results


def agreement(python: list[ThesisResult], cpp: list[list[float] | None]) -> dict[str, float]:
    both = [(r, c) for r, c in zip(python, cpp) if r.found and c is not None]
    same_found = sum(1 for r, c in zip(python, cpp) if r.found == (c is not None))
    differences = [float(np.hypot(r.x - c[0], r.y - c[1])) for r, c in both]
    return {
        "same_found_fraction": same_found / len(cpp),
        "both_found": len(both),
        "identical_fraction": sum(1 for d in differences if d < 1e-6) / max(len(both), 1),
        "max_difference_px": max(differences, default=0.0),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bench", type=Path, required=True, help="the C++ bench_detection executable")
    parser.add_argument("--frames", type=int, default=500)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--json", type=Path, help="write the figures here")
    args = parser.parse_args()
    if not args.bench.is_file():
        raise SystemExit(f"--bench: no such executable: {args.bench}")
    cv2.setNumThreads(1)
    with tempfile.TemporaryDirectory() as tmp:
        run = subprocess.run(
            [str(args.bench), "timing", "--frames", str(args.frames), "--repeat", str(args.repeat), "--seed", str(args.seed), "--save", tmp],
            check=True, capture_output=True, text=True,
        )
        print(run.stdout, end="")
        frames = np.load(Path(tmp) / "frames.npy")
        windows = [tuple(int(v) for v in row) for row in np.load(Path(tmp) / "windows.npy")]
        truth = np.load(Path(tmp) / "truth.npy")
        unhidden = np.load(Path(tmp) / "unhidden.npy").astype(bool)
        cpp = json.loads((Path(tmp) / "cpp.json").read_text())
    height, width = frames.shape[1:]
    full = [(0, 0, width, height)] * len(frames)
    roi_us, roi = best_time_us(args.repeat, frames, windows)
    full_us, full_results = best_time_us(max(1, args.repeat // 2), frames, full)
    errors = [float(np.hypot(r.x - truth[f, 0], r.y - truth[f, 1])) for f, r in enumerate(roi) if r.found and unhidden[f]]
    cpp_us = cpp["us_per_frame"]
    figures = {
        "frames": len(frames),
        "python_thesis_roi_us": roi_us,
        "python_thesis_full_us": full_us,
        "cpp_thesis_roi_us": cpp_us["thesis_roi"],
        "cpp_thesis_full_us": cpp_us["thesis_full"],
        "cpp_subpixel_roi_us": cpp_us["subpixel_roi"],
        "cpp_subpixel_full_us": cpp_us["subpixel_full"],
        "python_thesis_roi_rms_px": float(np.sqrt(np.mean(np.square(errors)))) if errors else float("nan"),
        "python_thesis_roi_found": sum(r.found for r in roi),
        "python_thesis_full_found": sum(r.found for r in full_results),
        "roi_agreement_with_cpp": agreement(roi, cpp["thesis_roi"]),
        "full_agreement_with_cpp": agreement(full_results, cpp["thesis_full"]),
    }
    print(f"Python/cv2 thesis pipeline on the same {len(frames)} frames, one thread, best of {args.repeat} passes")
    print(f"  {'region':<12} {'Python us':>10} {'C++ thesis us':>14} {'ratio':>7} {'C++ sub-pixel us':>17} {'ratio':>8}")
    for region, py_us, key in (("ROI 21x21", roi_us, "roi"), ("full frame", full_us, "full")):
        thesis_us, sub_us = cpp_us[f"thesis_{key}"], cpp_us[f"subpixel_{key}"]
        print(f"  {region:<12} {py_us:>10.1f} {thesis_us:>14.1f} {py_us / thesis_us:>7.2f} {sub_us:>17.2f} {py_us / sub_us:>8.1f}")
    print(f"  Python thesis ROI: found {figures['python_thesis_roi_found']}, RMS {figures['python_thesis_roi_rms_px']:.4f} px on unhidden tips")
    print(f"  agreement with the C++ thesis detector: ROI {figures['roi_agreement_with_cpp']}, full frame {figures['full_agreement_with_cpp']}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
