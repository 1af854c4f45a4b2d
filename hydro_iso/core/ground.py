"""Ground (bridge support) motion with consistent displacement, velocity and acceleration.

Every motion is analytic, so x, v = x' and a = x'' agree exactly at any instant; the
samples a node publishes at its own rate are the same numbers an offline run uses.  All motions
start from rest through a smooth (quintic) fade-in of ``ramp_s`` (a sine switched on at full
amplitude would hand the accelerometer's double integrator a velocity step and a drift).

Paper cases (Sec. 5): case 1 = 20 um at 5 Hz; case 2 = 10 um at 20 Hz overlaid with random
vibration of at most 1 um (band 1-50 Hz, the floor-vibration band the paper cites).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hydro_iso.core.arrays import FloatArray


class GroundSpecError(ValueError):
    """A ground-motion description is invalid."""


@dataclass(frozen=True)
class Sines:
    """Sum of sines: x = sum A_k sin(2 pi f_k t + phi_k)."""

    amplitudes_m: tuple[float, ...]
    frequencies_hz: tuple[float, ...]
    phases_rad: tuple[float, ...] = ()

    def evaluate(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        t = np.asarray(t_s, dtype=float)
        amp = np.asarray(self.amplitudes_m, dtype=float)[:, None]
        w = 2.0 * math.pi * np.asarray(self.frequencies_hz, dtype=float)[:, None]
        ph = (np.asarray(self.phases_rad, dtype=float) if self.phases_rad
              else np.zeros(len(self.amplitudes_m)))[:, None]
        arg = w * t[None, :] + ph
        s, c = np.sin(arg), np.cos(arg)
        return ((amp * s).sum(0), (amp * w * c).sum(0), (-amp * w * w * s).sum(0))


def random_band(max_amplitude_m: float, band_hz: tuple[float, float], seed: int,
                duration_s: float, n_components: int = 64) -> Sines:
    """Seeded band-limited random motion: equal-amplitude sines on a log-spaced grid in the band
    with random phases, scaled so that max |x| over ``duration_s`` equals ``max_amplitude_m``."""
    lo, hi = band_hz
    if not 0.0 < lo < hi:
        raise GroundSpecError(f"random band_hz = {band_hz} must satisfy 0 < lo < hi")
    rng = np.random.default_rng(seed)
    f = np.geomspace(lo, hi, n_components) * (1.0 + 0.01 * rng.uniform(-1, 1, n_components))
    ph = rng.uniform(0.0, 2.0 * math.pi, n_components)
    unit = Sines(tuple(np.ones(n_components).tolist()), tuple(f.tolist()), tuple(ph.tolist()))
    t = np.arange(0.0, max(duration_s, 1.0 / lo), 0.02 / hi)
    peak = float(np.max(np.abs(unit.evaluate(t)[0])))
    scale = max_amplitude_m / peak
    amps = tuple(np.full(n_components, scale).tolist())
    return Sines(amps, unit.frequencies_hz, unit.phases_rad)


@dataclass(frozen=True)
class Chirp:
    """Linear swept sine from f0 to f1 over ``sweep_s``: x = A sin(2 pi (f0 t + k t^2 / 2))."""

    amplitude_m: float
    f0_hz: float
    f1_hz: float
    sweep_s: float

    def evaluate(self, t_s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        t = np.asarray(t_s, dtype=float)
        k = (self.f1_hz - self.f0_hz) / self.sweep_s
        phase = 2.0 * math.pi * (self.f0_hz * t + 0.5 * k * t * t)
        w = 2.0 * math.pi * (self.f0_hz + k * t)  # instantaneous rad/s
        dw = 2.0 * math.pi * k
        a_ = self.amplitude_m
        s, c = np.sin(phase), np.cos(phase)
        return a_ * s, a_ * w * c, a_ * (dw * c - w * w * s)


Motion = Sines | Chirp


@dataclass(frozen=True)
class GroundMotion:
    """Sum of motions with a quintic fade-in of ``ramp_s`` starting at t = 0."""

    parts: tuple[Motion, ...]
    ramp_s: float = 0.1
    name: str = ""
    description: str = ""
    meta: Mapping[str, Any] = field(default_factory=dict)

    def evaluate(self, t_s: FloatArray | float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Displacement [m], velocity [m/s], acceleration [m/s^2] at the times ``t_s`` [s]."""
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        x = np.zeros_like(t)
        v = np.zeros_like(t)
        a = np.zeros_like(t)
        for part in self.parts:
            px, pv, pa = part.evaluate(t)
            x += px
            v += pv
            a += pa
        if self.ramp_s > 0.0:
            # quintic smoothstep: w, w', w'' continuous at both ends (no jerk in a)
            r = self.ramp_s
            u = np.clip(t / r, 0.0, 1.0)
            inside = (t > 0.0) & (t < r)
            w = u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
            dw = np.where(inside, 30.0 * u * u * (1.0 - u) ** 2 / r, 0.0)
            ddw = np.where(inside, 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (r * r), 0.0)
            x, v, a = w * x, dw * x + w * v, ddw * x + 2.0 * dw * v + w * a
        return x, v, a

    def zero(self) -> bool:
        return not self.parts


def from_dict(spec: Mapping[str, Any], duration_s: float = 10.0) -> GroundMotion:
    """Build a motion from a case preset (the mapping read from ``config/cases/*.yaml``)."""
    parts: list[Motion] = []
    comps: Sequence[Mapping[str, Any]] = spec.get("components", []) or []
    for i, comp in enumerate(comps):
        kind = comp.get("type")
        try:
            if kind == "sine":
                parts.append(Sines((float(comp["amplitude_m"]),), (float(comp["frequency_hz"]),),
                                   (float(comp.get("phase_rad", 0.0)),)))
            elif kind == "random":
                lo, hi = comp.get("band_hz", (1.0, 50.0))
                parts.append(random_band(float(comp["max_amplitude_m"]), (float(lo), float(hi)),
                                         int(comp.get("seed", 0)),
                                         float(comp.get("duration_s", duration_s))))
            elif kind == "chirp":
                parts.append(Chirp(float(comp["amplitude_m"]), float(comp["f0_hz"]),
                                   float(comp["f1_hz"]), float(comp["sweep_s"])))
            else:
                raise GroundSpecError(f"component {i}: unknown type {kind!r} "
                                      "(sine, random, chirp)")
        except KeyError as err:
            raise GroundSpecError(f"component {i} ({kind}): missing key {err}") from err
    for part in parts:
        amps = part.amplitudes_m if isinstance(part, Sines) else (part.amplitude_m,)
        if not all(math.isfinite(a) and a >= 0.0 for a in amps):
            raise GroundSpecError(f"amplitudes must be finite and >= 0, got {amps}")
    return GroundMotion(tuple(parts), float(spec.get("ramp_s", 0.1)), str(spec.get("name", "")),
                        str(spec.get("description", "")), dict(spec))
