"""The individuals control chart of one measurement (PNG through matplotlib's Agg canvas, no pyplot state)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from tiptrack.errors import InputError
from tiptrack.records.results_stats import IndividualsLimits


def individuals_chart(path: Path, name: str, unit: str, values: Sequence[float], labels: Sequence[str],
                      limits: IndividualsLimits, low: float | None = None, high: float | None = None) -> None:
    """Points in run order, the centre line, the control limits (mean +- 3 sigma from the moving range), the
    specification limits when the measurement has one set, and the points beyond a control limit in red."""
    figure = Figure(figsize=(10, 4.5), dpi=110)
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    index = list(range(1, len(values) + 1))
    axes.plot(index, values, marker="o", markersize=4, linewidth=0.8, color="tab:blue", label="value")
    if limits.outside:
        axes.plot([index[i] for i in limits.outside], [values[i] for i in limits.outside], "o", color="red",
                  markersize=6, label="beyond a control limit")
    axes.axhline(limits.mean, color="black", linewidth=1, label=f"mean {limits.mean:.4g}")
    for level, text in ((limits.ucl, "UCL"), (limits.lcl, "LCL")):
        axes.axhline(level, color="tab:red", linestyle="--", linewidth=1, label=f"{text} {level:.4g}")
    for level, text in ((low, "LSL"), (high, "USL")):
        if level is not None:
            axes.axhline(level, color="tab:orange", linestyle=":", linewidth=1.2, label=f"{text} {level:.4g}")
    axes.set_xlabel("run (oldest first)")
    axes.set_ylabel(f"{name} [{unit}]" if unit else name)
    axes.set_title(f"Individuals chart: {name} (n = {len(values)}, sigma = MRbar/1.128 = {limits.sigma:.4g})")
    axes.grid(True, alpha=0.3)
    axes.legend(loc="best", fontsize=8)
    if len(labels) <= 30:
        axes.set_xticks(index, labels, rotation=60, fontsize=6, ha="right")
    figure.tight_layout()
    try:
        figure.savefig(path, format="png")
    except OSError as error:
        raise InputError(f"cannot write the chart ({error.strerror})", where="--png", value=str(path)) from None
