"""Stability verdicts of a time response: is the motion forced by the ground, or self-sustained?

The closed-loop poles (:func:`hydro_iso.core.lti.closed_loop_poles`) judge the linearised loop.
A nonlinear plant can hold an unstable linearisation in a bounded limit cycle (pressure and
current limits), and then a run looks "bounded" and even "isolating" (42 % for a ~90 Hz limit
cycle with K_ce x0.5, K_L x0.8 and the tuned gains). The free-decay test settles it physically:
the same run continues after the ground motion has been faded out to rest (quintic fade, so the
accelerometer's double integrator sees consistent motion and ends near rest); a loop that is
stable about its rest point decays (the slowest lightly damped pole, the machine mode at
zeta ~0.04-0.08, loses a factor e^-8 or more in 0.25 s), a limit cycle or a divergence does not.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np

from hydro_iso.core.arrays import FloatArray
from hydro_iso.core.ground import GroundMotion
from hydro_iso.core.loop import SimResult

#: fade-out of the ground, settle time, then the window the residual motion is measured over [s]
FADE_S = 0.1
SETTLE_S = 0.15
WINDOW_S = 0.25
#: residual / forced RMS above which the motion counts as self-sustained.  A stable loop leaves
#: < 1e-3 (e^-8 of the mode) plus the command generator's slow 0.1 Hz tail, which the quadratic
#: detrend removes; a limit cycle keeps a ratio of order 1.
SELF_SUSTAINED_RATIO = 0.05


@dataclass(frozen=True)
class FadedOut(GroundMotion):
    """``source`` until ``stop_s``, then faded to rest over ``fade_s`` (quintic, like the
    fade-in), then at rest (x, v and a continuous)."""

    source: GroundMotion = field(default_factory=lambda: GroundMotion(()))
    stop_s: float = 0.0
    fade_s: float = FADE_S

    def evaluate(self, t_s: FloatArray | float) -> tuple[FloatArray, FloatArray, FloatArray]:
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        x, v, a = self.source.evaluate(t)
        r = self.fade_s
        u = np.clip((t - self.stop_s) / r, 0.0, 1.0)
        inside = (u > 0.0) & (u < 1.0)
        w = 1.0 - u**3 * (10.0 - 15.0 * u + 6.0 * u * u)
        dw = np.where(inside, -30.0 * u * u * (1.0 - u) ** 2 / r, 0.0)
        ddw = np.where(inside, -60.0 * u * (1.0 - u) * (1.0 - 2.0 * u) / (r * r), 0.0)
        return w * x, dw * x + w * v, ddw * x + 2.0 * dw * v + w * a


def tail_s() -> float:
    """Extra simulated time the free-decay test needs after the run."""
    return FADE_S + SETTLE_S + WINDOW_S


@dataclass(frozen=True)
class FreeDecay:
    """Residual machine motion after the ground came to rest, against the forced motion."""

    residual_rms_m: float
    forced_rms_m: float
    ratio: float
    self_sustained: bool
    frequency_hz: float  # dominant frequency of the residual (NaN if it decayed)

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def _detrended_rms(t: FloatArray, x: FloatArray) -> float:
    if x.size < 4 or not np.all(np.isfinite(x)):
        return math.inf
    tc = t - t.mean()
    coef = np.polyfit(tc, x, 2)
    return float(np.sqrt(np.mean((x - np.polyval(coef, tc)) ** 2)))


def free_decay(run: SimResult, stop_s: float, steady_start_s: float) -> FreeDecay:
    """Judge a run simulated on ``FadedOut(motion, stop_s)`` for ``stop_s + tail_s()``."""
    t, xm = run.t_s, run.machine_m
    w0 = t >= stop_s + FADE_S + SETTLE_S
    forced = (t >= steady_start_s) & (t < stop_s)
    resid = _detrended_rms(t[w0], xm[w0])
    xf = xm[forced]
    forced_rms = float(np.sqrt(np.mean((xf - xf.mean()) ** 2))) if xf.size else math.nan
    ratio = resid / forced_rms if forced_rms > 0.0 else math.inf
    sustained = not (ratio <= SELF_SUSTAINED_RATIO)  # NaN and inf count as sustained
    freq = math.nan
    if sustained and np.all(np.isfinite(xm[w0])) and w0.sum() > 8:
        seg = xm[w0] - xm[w0].mean()
        spec = np.abs(np.fft.rfft(seg * np.hanning(seg.size)))
        f = np.fft.rfftfreq(seg.size, 1.0 / run.rate_hz)
        freq = float(f[1 + int(np.argmax(spec[1:]))])
    return FreeDecay(resid, forced_rms, ratio, sustained, freq)


def truncate(run: SimResult, n: int) -> SimResult:
    """The first ``n`` samples of a run (the run before the free-decay tail)."""
    return replace(run, **{k: v[:n] for k, v in run.arrays().items()})
