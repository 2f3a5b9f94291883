"""The gauge R&R charts as PNG files (matplotlib's Agg canvas, no pyplot state): components of variation, value
by part per appraiser, and the range chart by appraiser (R-bar and UCL_R = D4 R-bar)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from tiptrack.analysis.msa import GaugeRR, Study
from tiptrack.analysis.msa_constants import d2, d2_star_single
from tiptrack.errors import InputError


def _save(figure: Figure, path: Path) -> Path:
    figure.tight_layout()
    try:
        figure.savefig(path, format="png")
    except OSError as error:
        raise InputError(f"cannot write the chart ({error.strerror})", where="--plots", value=str(path)) from None
    return path


def _figure() -> Figure:
    figure = Figure(figsize=(9, 4.5), dpi=100)
    FigureCanvasAgg(figure)
    return figure


def components_chart(path: Path, name: str, result: GaugeRR) -> Path:
    figure = _figure()
    axes = figure.add_subplot()
    shown = [c for c in result.components if c.name != "TV"]
    x = np.arange(len(shown))
    series = [("% contribution", [c.percent_contribution for c in shown]),
              ("% study variation", [c.percent_study_variation for c in shown])]
    if result.tolerance is not None:
        series.append(("% tolerance", [c.percent_tolerance or 0.0 for c in shown]))
    width = 0.8 / len(series)
    for n, (label, heights) in enumerate(series):
        axes.bar(x + (n - (len(series) - 1) / 2) * width, heights, width, label=label)
    axes.set_xticks(x, [c.name for c in shown])
    axes.axhline(10.0, color="tab:green", linestyle=":", linewidth=1)
    axes.axhline(30.0, color="tab:red", linestyle=":", linewidth=1)
    axes.set_ylabel("%")
    axes.set_title(f"Components of variation: {name} ({result.method})")
    axes.legend(fontsize=8)
    return _save(figure, path)


def by_part_chart(path: Path, name: str, study: Study) -> Path:
    figure = _figure()
    axes = figure.add_subplot()
    x = np.arange(len(study.parts))
    for j, appraiser in enumerate(study.appraisers):
        offset = (j - (len(study.appraisers) - 1) / 2) * 0.8 / len(study.appraisers)
        cell = study.values[:, j, :]
        axes.plot(np.repeat(x + offset, cell.shape[1]), cell.ravel(), "o", markersize=3, alpha=0.6)
        axes.plot(x + offset, cell.mean(axis=1), "-", marker="s", markersize=4, label=appraiser)
    axes.set_xticks(x, study.parts, rotation=60, fontsize=7, ha="right")
    axes.set_xlabel("unit (part)")
    axes.set_ylabel(name)
    axes.set_title(f"{name} by unit, per station (points: repeats; line: mean)")
    axes.legend(title="station", fontsize=8)
    return _save(figure, path)


def range_chart(path: Path, name: str, study: Study) -> Path:
    figure = _figure()
    axes = figure.add_subplot()
    ranges = study.values.max(axis=2) - study.values.min(axis=2)
    p, o, r = study.shape
    r_bar = float(ranges.mean())
    # D4 = 1 + 3 d3/d2 with d3 = sqrt(d2*^2 - d2^2) for one subgroup of r readings
    d2_r = d2(r)
    ucl = r_bar * (1.0 + 3.0 * np.sqrt(max(d2_star_single(r) ** 2 - d2_r**2, 0.0)) / d2_r)
    for j, appraiser in enumerate(study.appraisers):
        axes.plot(j * p + np.arange(p), ranges[:, j], marker="o", markersize=4, label=appraiser)
    axes.axhline(r_bar, color="black", linewidth=1, label=f"R-bar {r_bar:.4g}")
    axes.axhline(ucl, color="tab:red", linestyle="--", linewidth=1, label=f"UCL {ucl:.4g}")
    axes.set_xticks(np.arange(o * p), list(study.parts) * o, rotation=60, fontsize=6, ha="right")
    axes.set_xlabel("unit (part), grouped by station")
    axes.set_ylabel(f"range of {r} repeats")
    axes.set_title(f"Range chart by station: {name}")
    axes.legend(fontsize=8)
    return _save(figure, path)


def write_charts(folder: Path, name: str, study: Study, result: GaugeRR) -> list[Path]:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise InputError(f"cannot create the folder ({error.strerror})", where="--plots", value=str(folder)) from None
    stem = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)
    return [components_chart(folder / f"{stem}-components.png", name, result),
            by_part_chart(folder / f"{stem}-by-unit.png", name, study),
            range_chart(folder / f"{stem}-range.png", name, study)]
