"""Coverage of a workspace by a rig: numbers (fractions seen by >= 2 and >= 3 cameras) and a heat-map figure of
horizontal slices (matplotlib, Agg)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tiptrack import _core
from tiptrack.vision.rig_presets import Workspace


@dataclass(frozen=True)
class Coverage:
    counts: np.ndarray  # [iz, iy, ix], cameras seeing each cell centre
    workspace: Workspace
    fraction_at_least_2: float
    fraction_at_least_3: float
    mean_count: float

    def summary(self) -> dict[str, float]:
        return {
            "fraction_at_least_2": self.fraction_at_least_2,
            "fraction_at_least_3": self.fraction_at_least_3,
            "mean_count": self.mean_count,
            "points": int(self.counts.size),
        }


def coverage(rig: _core.CameraRig, workspace: Workspace, cells: int = 21, min_depth_m: float = 0.05) -> Coverage:
    result = _core.compute_coverage(
        rig, workspace.minimum, workspace.maximum, (cells, cells, cells), min_depth=min_depth_m
    )
    return Coverage(
        counts=np.asarray(result["counts"]),
        workspace=workspace,
        fraction_at_least_2=float(result["fraction_at_least_2"]),
        fraction_at_least_3=float(result["fraction_at_least_3"]),
        mean_count=float(result["mean_count"]),
    )


def plot_coverage(items: dict[str, Coverage], path: Path, slices: int = 3) -> None:
    """One row per rig, ``slices`` horizontal slices (bottom, middle, top) of the camera count."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = len(items)
    figure, axes = plt.subplots(rows, slices, figsize=(3.2 * slices, 2.9 * rows), squeeze=False)
    vmax = max(int(c.counts.max()) for c in items.values())
    image = None
    for row, (name, cov) in enumerate(items.items()):
        nz = cov.counts.shape[0]
        levels = np.linspace(0, nz - 1, slices).round().astype(int)
        lo, hi = cov.workspace.minimum, cov.workspace.maximum
        for column, iz in enumerate(levels):
            z = lo[2] + (hi[2] - lo[2]) * (iz + 0.5) / nz
            axis = axes[row][column]
            image = axis.imshow(
                cov.counts[iz], origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), vmin=0, vmax=vmax, cmap="viridis"
            )
            axis.set_title(f"{name}: z = {z:.2f} m", fontsize=8)
            axis.set_xlabel("x (m)", fontsize=7)
            axis.set_ylabel("y (m)", fontsize=7)
            axis.tick_params(labelsize=6)
        axes[row][0].text(
            0.02, 0.02, f">=2: {100 * cov.fraction_at_least_2:.1f} %\n>=3: {100 * cov.fraction_at_least_3:.1f} %",
            transform=axes[row][0].transAxes, fontsize=7, color="white", va="bottom",
        )
    figure.colorbar(image, ax=axes, label="cameras seeing the point", shrink=0.8)
    figure.savefig(path, dpi=120)
    plt.close(figure)
