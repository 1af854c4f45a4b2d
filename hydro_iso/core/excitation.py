"""Test signals for plant identification: a periodic multisine valve current, checked against
the actuator's limits before it is sent, and its offline twin (the open-loop plant driven by it).

The plant is open-loop stable (the leakage K_ce makes stroke per current a type-0 response), so
the excitation drives the valve directly, with no stabilising loop.  A multisine with Schroeder
phases (low crest factor) on the lines k / period of a band gives, once the start transient has
died out, exact (leakage-free) spectra at its lines over whole periods; the period-to-period
scatter gives the noise.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from hydro_iso.core.arrays import ComplexArray, FloatArray
from hydro_iso.core.envelope import blocked_load_pressure_pa
from hydro_iso.core.ground import GroundMotion
from hydro_iso.core.params import PlantParams
from hydro_iso.core.plant import GroundSample, LinearPlant, NonlinearPlant, Plant


class ExcitationError(ValueError):
    """An excitation that the actuator cannot take or the identification cannot use."""


@dataclass(frozen=True)
class Multisine:
    """i(t) = A sum_k sin(2 pi f_k t + phi_k) / norm with f_k = k / period in [f_lo, f_hi],
    Schroeder phases phi_k = -pi k (k - 1) / K, scaled so that max |i| = ``amplitude_a``."""

    amplitude_a: float = 0.003
    f_lo_hz: float = 2.0
    f_hi_hz: float = 400.0
    period_s: float = 1.0
    lines_per_octave: float = 12.0  # log-spaced subset of the k / period grid (0 = every line)

    def lines_hz(self) -> FloatArray:
        k_lo = max(1, math.ceil(self.f_lo_hz * self.period_s))
        k_hi = math.floor(self.f_hi_hz * self.period_s)
        if k_hi < k_lo:
            raise ExcitationError(f"no multisine line between {self.f_lo_hz:g} and "
                                  f"{self.f_hi_hz:g} Hz with a {self.period_s:g} s period")
        ks = np.arange(k_lo, k_hi + 1)
        if self.lines_per_octave > 0:
            n = max(2, round(math.log2(k_hi / k_lo) * self.lines_per_octave) + 1)
            ks = np.unique(np.round(np.geomspace(k_lo, k_hi, n)).astype(int))
        out: FloatArray = ks / self.period_s
        return out

    def _phases(self) -> FloatArray:
        k = np.arange(1, self.lines_hz().size + 1)
        out: FloatArray = -math.pi * k * (k - 1) / k.size
        return out

    def _norm(self) -> float:
        t = np.arange(0.0, self.period_s, 1e-4)
        return float(np.max(np.abs(self._unit(t))))

    def _unit(self, t: FloatArray) -> FloatArray:
        f, ph = self.lines_hz(), self._phases()
        out: FloatArray = np.sin(2.0 * math.pi * f[:, None] * t[None, :] + ph[:, None]).sum(0)
        return out

    def evaluate(self, t_s: FloatArray) -> FloatArray:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        out: FloatArray = self.amplitude_a * self._unit(t) / self._norm()
        return out

    def line_amplitude_a(self) -> float:
        return self.amplitude_a / self._norm()

    def to_json(self) -> dict[str, Any]:
        return {**asdict(self), "lines": int(self.lines_hz().size)}


def check(ms: Multisine, prm: PlantParams, rate_hz: float, duration_s: float) -> list[str]:
    """Reasons the excitation is not acceptable (empty: acceptable).  The stroke and load
    pressure are predicted with the linear plant at every line, summed in magnitude (a bound on
    the peak)."""
    from hydro_iso.core.identify import plant_frf  # the same sampled model the fit uses

    bad = []
    if ms.amplitude_a > prm.valve_max_current_a:
        bad.append(f"amplitude {ms.amplitude_a * 1e3:g} mA exceeds the valve's "
                   f"{prm.valve_max_current_a * 1e3:g} mA")
    if ms.f_hi_hz >= 0.5 * rate_hz:
        bad.append(f"band edge {ms.f_hi_hz:g} Hz is not below the Nyquist frequency "
                   f"{0.5 * rate_hz:g} Hz")
    if abs(ms.period_s * rate_hz - round(ms.period_s * rate_hz)) > 1e-9:
        bad.append(f"period {ms.period_s:g} s is not a whole number of samples at "
                   f"{rate_hz:g} Hz")
    if duration_s < 3.0 * ms.period_s:
        bad.append(f"duration {duration_s:g} s is under three periods ({3 * ms.period_s:g} s): "
                   "one to settle, two to average")
    if bad:
        return bad
    f = ms.lines_hz()
    h_y, h_p = plant_frf(prm, rate_hz, f)
    a, ph = ms.line_amplitude_a(), ms._phases()
    # the steady-state waveforms over one period, at the sample instants
    tt = np.arange(round(ms.period_s * rate_hz)) / rate_hz
    arg = 2.0 * math.pi * f[:, None] * tt[None, :] + ph[:, None]

    def peak(h: ComplexArray) -> float:
        return float(np.max(np.abs(a * (np.abs(h)[:, None]
                                        * np.sin(arg + np.angle(h)[:, None])).sum(0))))

    stroke, pressure = peak(h_y), peak(h_p)
    if stroke > 0.5 * prm.stroke_limit_m:
        bad.append(f"predicted stroke up to {stroke * 1e6:.1f} um exceeds half the end stops "
                   f"({prm.stroke_limit_m * 0.5e6:g} um)")
    p_cap = blocked_load_pressure_pa(prm, prm.valve_max_current_a)
    if pressure > 0.5 * p_cap:
        bad.append(f"predicted load pressure up to {pressure / 1e5:.0f} bar exceeds half what "
                   f"the valve can hold ({p_cap / 1e5:.0f} bar): the plant would not be linear")
    return bad


@dataclass(frozen=True)
class OpenLoopRun:
    """Sampled signals of an excitation run; ``current_a[k]`` is applied during [t_k, t_k+1]."""

    t_s: FloatArray
    current_a: FloatArray
    stroke_m: FloatArray
    load_pressure_pa: FloatArray
    ground_m: FloatArray
    rate_hz: float


def simulate_open_loop(prm: PlantParams, ms: Multisine, duration_s: float, rate_hz: float,
                       kind: str = "linear", ground: GroundMotion | None = None,
                       noise: dict[str, float] | None = None, seed: int = 0,
                       substeps: int = 16) -> OpenLoopRun:
    """The plant driven by the excitation (offline twin of the excitation node), with optional
    white measurement noise (``{"stroke_m": .., "pressure_pa": ..}`` RMS).  The nonlinear
    plant's chamber pressures need many sub-steps at high frequency (with 4 they lag the linear
    model by 6 deg at 160 Hz and 45 deg at 450 Hz, with 16 by 1 and 5 deg), hence 16."""
    dt = 1.0 / rate_hz
    n = round(duration_s * rate_hz)
    t = np.arange(n + 1) * dt
    cur = ms.evaluate(t)
    plant: Plant = (LinearPlant(prm, dt) if kind == "linear"
                    else NonlinearPlant(prm, dt, substeps))
    if ground is not None:
        gx, gv, ga = ground.evaluate(t)
    else:
        gx = gv = ga = np.zeros_like(t)
    state = plant.initial_state(GroundSample(float(gx[0]), float(gv[0]), float(ga[0])))
    y, p = np.empty(n), np.empty(n)
    for k in range(n):
        out = plant.output(state)
        y[k], p[k] = out.stroke_m, out.pressure_a_pa - out.pressure_b_pa
        state = plant.step(state, float(cur[k]), GroundSample(gx[k], gv[k], ga[k]),
                           GroundSample(gx[k + 1], gv[k + 1], ga[k + 1]))
    rng = np.random.default_rng(seed)
    if noise:
        y = y + noise.get("stroke_m", 0.0) * rng.standard_normal(n)
        p = p + noise.get("pressure_pa", 0.0) * rng.standard_normal(n)
    return OpenLoopRun(t[:n], cur[:n], y, p, gx[:n], rate_hz)
