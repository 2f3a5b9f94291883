"""Allan-deviation analysis of IMU output: read-outs in SI and engineering units, JSON and a log-log plot.

The computation is the C++ ``overlapping_allan_deviation`` (cumulative sums, log-spaced τ); this module turns
its result into a report: ARW °/√h, VRW mg/√Hz, bias instability °/s and mg (min ADEV / 0.664), rate random
walk °/s/√s and mg/√s where a +½ slope is resolved.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

G = 9.80665
DEG = math.pi / 180.0
AXES = ("x", "y", "z")

# Engineering units per sensor: (white density unit, factor), (bias unit, factor), (RRW unit, factor).
_UNITS = {
    "gyro": (("deg/sqrt(h)", 60.0 / DEG), ("deg/s", 1.0 / DEG), ("deg/s/sqrt(s)", 1.0 / DEG)),
    "accel": (("mg/sqrt(Hz)", 1e3 / G), ("mg", 1e3 / G), ("mg/sqrt(s)", 1e3 / G)),
}


@dataclass
class AxisReadout:
    """One axis' read-outs; *_si in rad/s- or m/s²-based SI, *_eng in the units of ``SensorAllan.units``."""

    axis: str
    white_noise_density_si: float
    white_noise_density_eng: float
    bias_instability_si: float
    bias_instability_eng: float
    bias_instability_tau_s: float
    rate_random_walk_resolved: bool
    rate_random_walk_si: float | None
    rate_random_walk_eng: float | None
    rate_random_walk_tau_s: float | None


@dataclass
class SensorAllan:
    sensor: str  # "gyro" or "accel"
    units: dict[str, str]
    tau_s: list[float]
    cluster_count: list[int]
    adev_si: list[list[float]]  # per axis, over tau
    adev_error_si: list[list[float]]
    readouts: list[AxisReadout] = field(default_factory=list)


def analyse(sensor: str, samples: np.ndarray, sample_rate_hz: float) -> SensorAllan:
    """ADEV and read-outs of N×3 rate (rad/s) or specific-force (m/s²) samples."""
    from tiptrack import _core

    (white_unit, white_k), (bias_unit, bias_k), (rrw_unit, rrw_k) = _UNITS[sensor]
    result = _core.overlapping_allan_deviation(np.asarray(samples, dtype=float), float(sample_rate_hz))
    readouts = []
    for axis, r in zip(AXES, result["readouts"]):
        rrw = r["rate_random_walk"]
        readouts.append(
            AxisReadout(
                axis=axis,
                white_noise_density_si=r["white_noise_density"],
                white_noise_density_eng=r["white_noise_density"] * white_k,
                bias_instability_si=r["bias_instability"],
                bias_instability_eng=r["bias_instability"] * bias_k,
                bias_instability_tau_s=r["bias_instability_tau"],
                rate_random_walk_resolved=bool(r["rate_random_walk_resolved"]),
                rate_random_walk_si=rrw,
                rate_random_walk_eng=None if rrw is None else rrw * rrw_k,
                rate_random_walk_tau_s=r["rate_random_walk_tau"],
            )
        )
    return SensorAllan(
        sensor=sensor,
        units={"white_noise_density": white_unit, "bias_instability": bias_unit, "rate_random_walk": rrw_unit},
        tau_s=result["tau"].tolist(),
        cluster_count=result["cluster_count"].tolist(),
        adev_si=result["adev"].T.tolist(),
        adev_error_si=result["adev_error"].T.tolist(),
        readouts=readouts,
    )


def to_json_dict(results: list[SensorAllan], source: str, sample_rate_hz: float, spec: str | None) -> dict[str, Any]:
    return {
        "source": source,
        "sample_rate_hz": sample_rate_hz,
        "spec": spec,
        "convention": "overlapping ADEV; white density = -1/2 line at tau = 1 s; "
        "bias instability = min ADEV / 0.664; RRW = ADEV*sqrt(3/tau) on a resolved +1/2 tail",
        "sensors": {r.sensor: asdict(r) for r in results},
    }


def plot(results: list[SensorAllan], path: Path, title: str) -> None:
    """Log-log ADEV per sensor (engineering units of the bias), with −½, 0 and +½ slope guides."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(6.2 * len(results), 4.6), squeeze=False)
    for ax, result in zip(axes[0], results):
        bias_k = _UNITS[result.sensor][1][1]
        tau = np.asarray(result.tau_s)
        for axis, adev, err, readout in zip(AXES, result.adev_si, result.adev_error_si, result.readouts):
            a = np.asarray(adev) * bias_k
            e = np.asarray(err) * bias_k
            (line,) = ax.loglog(tau, a, label=f"{axis}")
            ax.fill_between(tau, np.maximum(a - e, a * 1e-3), a + e, color=line.get_color(), alpha=0.15)
            ax.plot([readout.bias_instability_tau_s], [readout.bias_instability_si * 0.664 * bias_k], "o",
                    color=line.get_color(), ms=4)
        first = result.readouts[0]
        white = first.white_noise_density_si * bias_k
        ax.loglog(tau, white / np.sqrt(tau), "k--", lw=0.8, label="slope -1/2 (white)")
        ax.axhline(first.bias_instability_si * 0.664 * bias_k, color="k", ls=":", lw=0.8,
                   label="slope 0 (0.664 B)")
        if first.rate_random_walk_si is not None:
            ax.loglog(tau, first.rate_random_walk_si * bias_k * np.sqrt(tau / 3.0), "k-.", lw=0.8,
                      label="slope +1/2 (RRW)")
        ax.set_xlabel("averaging time tau [s]")
        ax.set_ylabel(f"Allan deviation [{result.units['bias_instability']}]")
        ax.set_title(f"{result.sensor}")
        ax.grid(True, which="both", alpha=0.3)
        ax.set_ylim(bottom=max(np.min(np.asarray(result.adev_si)) * bias_k * 0.3, 1e-12))
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
