"""What the accuracy trial makes the reference stage do: a path of the carriage with a hand-like wobble and
physiological tremor of the wrist, as set-points for every axis at any instant (the stage follows them in
cyclic synchronous position mode, one set-point per axis per SYNC).

* the **path** (stage frame, m): ``planar``, the thesis' pre-designed planar path (a figure of eight on a plane,
  0.15 x 0.10 m, 20 s period), or ``3d``, a Lissajous curve in x, y and z (0.12 x 0.10 x 0.08 m, periods
  20/15/12 s), about the travel's centre;
* the **wobble** of the wrist (roll and pitch, rad): a slow hand-like sway, per axis a sum of three sinusoids with
  frequencies log-uniform in 0.1-0.6 Hz whose amplitudes add up to ``wobble_rad`` (5 deg), about the base
  attitude (``base_roll_rad`` 15 deg, so that the tool's axis is seen from the side);
* the **tremor**: the same in 2.5-17 Hz, +-0.1 deg on the wrist and +-0.2 mm on each linear axis (the amplitudes
  of physiological tremor);

all faded in by a quintic smoothstep over ``ramp_s`` after ``static_s`` still (the levelling and the first fix;
the path runs on the eased time, so the carriage too starts from rest smoothly), and drawn from the procedure's
own ``seed`` (the motion is the trial's choice, not the tool's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

PATHS = ("planar", "3d")


def path_point(name: str, t_s: float | np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Carriage set-point (stage axes, m) of a path at time t (s from the path's start): (3,) or (n, 3)."""
    t = np.asarray(t_s, dtype=float)
    w = 2.0 * math.pi
    if name == "planar":
        offset = np.stack([0.075 * np.sin(w * t / 20.0), 0.05 * np.sin(2 * w * t / 20.0), np.zeros_like(t)], axis=-1)
    elif name == "3d":
        offset = np.stack([0.06 * np.sin(w * t / 20.0), 0.05 * np.sin(w * t / 15.0 + 0.5),
                           0.04 * np.sin(w * t / 12.0 + 1.0)], axis=-1)
    else:
        raise ValueError(f"unknown path {name!r}; choose {' or '.join(PATHS)}")
    return np.asarray(centre, dtype=float) + offset


def eased_time(t_s: np.ndarray, start_s: float, ramp_s: float) -> np.ndarray:
    """The time that runs at the smoothstep's rate: 0 until start_s, then the integral of the smoothstep (so a
    path driven by it starts from rest with no jump in velocity or acceleration): ramp (u^6 - 3u^5 + 2.5u^4) over
    the ramp, then ramp / 2 plus the time after it."""
    t = np.asarray(t_s, dtype=float)
    if ramp_s <= 0:
        return np.maximum(t - start_s, 0.0)
    u = np.clip((t - start_s) / ramp_s, 0.0, 1.0)
    return ramp_s * (u**6 - 3 * u**5 + 2.5 * u**4) + np.maximum(t - start_s - ramp_s, 0.0)


def smoothstep(t_s: np.ndarray, start_s: float, ramp_s: float) -> np.ndarray:
    """Quintic 6u^5 - 15u^4 + 10u^3 from 0 at start_s to 1 at start_s + ramp_s (C2: no jump in acceleration)."""
    if ramp_s <= 0:
        return (np.asarray(t_s) >= start_s).astype(float)
    u = np.clip((np.asarray(t_s, dtype=float) - start_s) / ramp_s, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u * u)


@dataclass(frozen=True)
class Sinusoids:
    """Per channel a sum of sinusoids: amplitudes, frequencies (Hz) and phases, each (channels, k)."""

    amplitudes: np.ndarray
    frequencies_hz: np.ndarray
    phases: np.ndarray

    @classmethod
    def drawn(cls, rng: np.random.Generator, channels: int, bound: float, low_hz: float, high_hz: float,
              components: int = 3) -> Sinusoids:
        """Frequencies log-uniform in [low_hz, high_hz], random phases, amplitudes summing to ``bound`` per
        channel (so |value| <= bound)."""
        weights = rng.dirichlet(np.ones(components), size=channels)
        freqs = np.exp(rng.uniform(math.log(low_hz), math.log(high_hz), size=(channels, components)))
        return cls(weights * bound, freqs, rng.uniform(0.0, 2.0 * math.pi, size=(channels, components)))

    def __call__(self, t_s: np.ndarray) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        arg = 2.0 * math.pi * t[:, None, None] * self.frequencies_hz[None] + self.phases[None]
        return (self.amplitudes[None] * np.sin(arg)).sum(axis=-1)


@dataclass(frozen=True)
class HandMotion:
    """Set-points for x, y, z (m, stage frame), roll and pitch (rad) at times from the motion's start."""

    path: str
    centre_m: tuple[float, float, float] = (0.15, 0.15, 0.15)
    seed: int = 1
    static_s: float = 2.0
    ramp_s: float = 1.0
    base_roll_rad: float = math.radians(15.0)
    base_pitch_rad: float = 0.0
    wobble_rad: float = math.radians(5.0)
    wobble_hz: tuple[float, float] = (0.1, 0.6)
    tremor_rad: float = math.radians(0.1)
    tremor_m: float = 0.2e-3
    tremor_hz: tuple[float, float] = (2.5, 17.0)
    stop_s: float = math.inf  # from here on the motion fades out over ramp_s and the path comes to rest
    _programs: dict[str, Sinusoids] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.path not in PATHS:
            raise ValueError(f"unknown path {self.path!r}; choose {' or '.join(PATHS)}")
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, 0x7A11]))
        self._programs["wrist"] = Sinusoids.drawn(rng, 2, self.wobble_rad, *self.wobble_hz)
        self._programs["wrist_tremor"] = Sinusoids.drawn(rng, 2, self.tremor_rad, *self.tremor_hz)
        self._programs["tremor"] = Sinusoids.drawn(rng, 3, self.tremor_m, *self.tremor_hz)

    @property
    def axes(self) -> tuple[str, ...]:
        return ("x", "y", "z", "roll", "pitch")

    def start(self) -> dict[str, float]:
        """Where the stage is parked before the motion starts."""
        p = path_point(self.path, 0.0, np.asarray(self.centre_m))
        return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2]), "roll": self.base_roll_rad,
                "pitch": self.base_pitch_rad}

    def setpoints(self, t_s: np.ndarray | float) -> dict[str, np.ndarray]:
        """Every axis' set-point at ``t_s`` (s from the motion's start; still until static_s, faded in after)."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        fade = smoothstep(t, self.static_s, self.ramp_s)
        path_time = eased_time(t, self.static_s, self.ramp_s)
        if math.isfinite(self.stop_s):  # the mirror image at the end: the path slows to rest, the sway dies out
            fade = fade * (1.0 - smoothstep(t, self.stop_s, self.ramp_s))
            at_stop = float(eased_time(np.array([self.stop_s]), self.static_s, self.ramp_s)[0])
            # the path time then runs at the rate 1 - smoothstep: its integral, min(after, ramp) - ramp P(u)
            after = np.clip(t - self.stop_s, 0.0, self.ramp_s)
            u = after / self.ramp_s if self.ramp_s > 0 else np.ones_like(after)
            slowed = at_stop + after - self.ramp_s * (u**6 - 3 * u**5 + 2.5 * u**4)
            path_time = np.where(t > self.stop_s, slowed, path_time)
        carriage = path_point(self.path, path_time, np.asarray(self.centre_m))
        carriage = carriage + fade[:, None] * self._programs["tremor"](t)
        wrist = fade[:, None] * (self._programs["wrist"](t) + self._programs["wrist_tremor"](t))
        return {"x": carriage[:, 0], "y": carriage[:, 1], "z": carriage[:, 2],
                "roll": self.base_roll_rad + wrist[:, 0], "pitch": self.base_pitch_rad + wrist[:, 1]}
