"""The bias wander of one triad as the unit class' spec models it, for the calibration fit.

The emulator and the spec (rig/tiptrack/data/imu_specs/*.yaml, loaded by the core) describe a triad's in-run bias as a
bank of first-order Gauss-Markov processes, equal sigma s and correlation times tau_j, plus a rate random walk
of density q ([u]/sqrt(s)). Per axis, independent of the others, with t, t' in seconds from the test's start:

    cov(b(t), b(t')) = sum_j s^2 exp(-|t - t'| / tau_j) + q^2 min(t, t')

(the walk starts at 0 at the start; its value there is part of the constant bias the fit estimates). The fit
needs three things from it (imu_calibration_estimation._solve_process):

* the covariance of the bias at the windows (K x K), which adds to the windows' own noise;
* the covariance of the bias' mean over the test's span [0, T] with its value at each window:
  GM: s^2 tau / T (2 - exp(-t / tau) - exp(-(T - t) / tau)); walk: q^2 / T (t^2 / 2 + t (T - t));
* the variance of that mean: GM: 2 s^2 tau / T (1 - tau / T (1 - exp(-T / tau))); walk: q^2 T / 3.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class BiasProcess:
    """``gm_sigma`` [u] of each process, ``gm_tau_s`` their correlation times, ``rate_random_walk`` [u]/sqrt(s)."""

    gm_sigma: float
    gm_tau_s: tuple[float, ...]
    rate_random_walk: float

    @staticmethod
    def from_spec(triad: Any) -> BiasProcess:
        """From a loaded spec's triad (``tiptrack._core.TriadSpec`` or its ``to_dict()``), SI units."""
        d = triad if isinstance(triad, dict) else triad.to_dict()
        return BiasProcess(gm_sigma=float(d["gauss_markov_sigma"]),
                           gm_tau_s=tuple(float(t) for t in d["gauss_markov_tau"]),
                           rate_random_walk=float(d["rate_random_walk"]))

    @property
    def states(self) -> int:
        """States per axis in a recursive filter: one per Gauss-Markov process, one for the walk."""
        return len(self.gm_tau_s) + 1

    def covariance(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)
        lag = np.abs(t[:, None] - t[None, :])
        out = sum(self.gm_sigma**2 * np.exp(-lag / tau) for tau in self.gm_tau_s)
        return np.asarray(out) + self.rate_random_walk**2 * np.minimum(t[:, None], t[None, :])

    def mean_covariance(self, t_s: np.ndarray, span_s: float) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)
        big_t = float(span_s)
        out = np.zeros_like(t)
        for tau in self.gm_tau_s:
            out += self.gm_sigma**2 * tau / big_t * (2.0 - np.exp(-t / tau) - np.exp(-(big_t - t) / tau))
        return out + self.rate_random_walk**2 / big_t * (0.5 * t**2 + t * (big_t - t))

    def mean_variance(self, span_s: float) -> float:
        big_t = float(span_s)
        gm = sum(2.0 * self.gm_sigma**2 * tau / big_t * (1.0 - tau / big_t * (1.0 - np.exp(-big_t / tau)))
                 for tau in self.gm_tau_s)
        return float(gm + self.rate_random_walk**2 * big_t / 3.0)

    def transition(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Per axis: the state transition (diagonal) and process noise (diagonal) over dt for the states
        [GM_1 .. GM_J, walk]."""
        phi = np.array([np.exp(-dt_s / tau) for tau in self.gm_tau_s] + [1.0])
        q = np.array([self.gm_sigma**2 * (1.0 - p * p) for p in phi[:-1]] + [self.rate_random_walk**2 * dt_s])
        return phi, q

    def initial_variance(self) -> np.ndarray:
        return np.array([self.gm_sigma**2] * len(self.gm_tau_s) + [0.0])
