"""Measured transmissibility (H1 estimate) and step-response figures of merit.

The H1 estimate of the transmissibility from ground motion ``x_in`` to machine motion ``x_out``
is ``H1(f) = G_xy(f) / G_xx(f)`` with Welch-averaged cross and auto spectra (Hann window, 50 %
overlap); the magnitude-squared coherence ``|G_xy|^2 / (G_xx G_yy)`` says how much of the output
is linearly explained by the input at each frequency.  Where the input has no energy (a 5 Hz
sine says nothing about 30 Hz) the coherence is low and the estimate meaningless; every summary
carries the coherence, and the 1-sigma random error of ``|H1|`` from Bendat & Piersol (Random
Data, 4th ed., eq. 9.73): ``sqrt(1 - gamma^2) / (|gamma| sqrt(2 n_d))`` for ``n_d`` averages.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import signal

from hydro_iso.analysis.series import SeriesError
from hydro_iso.core.arrays import ComplexArray, FloatArray

#: Input level [dB re the input auto-spectrum's maximum] below which a bin is taken to carry
#: only window leakage from excited frequencies (Hann sidelobes: -31 dB, then -18 dB/octave).
MIN_INPUT_LEVEL_DB = -40.0


@dataclass(frozen=True)
class TransmissibilityPoint:
    """The estimate read at one frequency (linear interpolation between bins).

    Attributes:
        freq_hz: frequency [Hz].
        magnitude: |T| [m/m].
        magnitude_db: 20 log10 |T| [dB].
        phase_deg: arg T [deg], in (-180, 180].
        coherence: magnitude-squared coherence [0..1].
        relative_error: 1-sigma random error of |T| relative to |T| (Bendat & Piersol) [-].
        input_level_db: input auto-spectrum here relative to its maximum [dB].  Far below 0
            (a 5 Hz sine read at 30 Hz: about -50 dB) the input has no energy of its own at
            this frequency and the estimate only reflects window leakage, even when the
            coherence is high.
    """

    freq_hz: float
    magnitude: float
    magnitude_db: float
    phase_deg: float
    coherence: float
    relative_error: float
    input_level_db: float

    def to_json(self) -> dict[str, float]:
        return {
            "freq_hz": self.freq_hz, "magnitude": self.magnitude,
            "magnitude_db": self.magnitude_db, "phase_deg": self.phase_deg,
            "coherence": self.coherence, "relative_error": self.relative_error,
            "input_level_db": self.input_level_db,
        }


def _db10(value: float, reference: float) -> float:
    """10 log10(value / reference) [dB]; -inf for a zero value."""
    if value <= 0.0 or reference <= 0.0:
        return float("-inf")
    return float(10.0 * np.log10(value / reference))


def h1_relative_error(coherence: npt.ArrayLike, n_averages: int) -> FloatArray:
    """1-sigma random error of ``|H1|`` relative to ``|H1|`` [-] (Bendat & Piersol, eq. 9.73).

    ``sqrt(1 - gamma^2) / (|gamma| sqrt(2 n_d))``; infinite where the coherence is zero.
    """
    g2 = np.clip(np.asarray(coherence, dtype=np.float64), 0.0, 1.0)
    with np.errstate(divide="ignore"):
        err: FloatArray = np.sqrt(1.0 - g2) / (np.sqrt(g2) * np.sqrt(2.0 * max(n_averages, 1)))
    return err


@dataclass(frozen=True)
class TransmissibilityEstimate:
    """H1 transmissibility estimate from input/output records.

    Attributes:
        freq_hz: frequencies of the bins [Hz], 0 .. fs/2.
        h1: complex H1 = G_xy / G_xx [m/m] at ``freq_hz``.
        coherence: magnitude-squared coherence at ``freq_hz`` [0..1].
        input_psd: one-sided input auto-spectrum G_xx [m^2/Hz] at ``freq_hz``.
        fs_hz: sample rate [Hz].
        nperseg: Welch segment length [samples].
        n_averages: number of (50 % overlapping) segments averaged.
    """

    freq_hz: FloatArray
    h1: ComplexArray
    coherence: FloatArray
    input_psd: FloatArray
    fs_hz: float
    nperseg: int
    n_averages: int

    def input_level_db(self) -> FloatArray:
        """Input auto-spectrum relative to its maximum over the non-DC bins [dB]."""
        peak = float(np.max(self.input_psd[1:])) if self.input_psd.size > 1 else 0.0
        with np.errstate(divide="ignore"):
            level: FloatArray = 10.0 * np.log10(self.input_psd / peak) if peak > 0 else (
                np.full(self.input_psd.shape, -np.inf))
        return level

    def valid(self, min_coherence: float = 0.8,
              min_input_db: float = MIN_INPUT_LEVEL_DB) -> npt.NDArray[np.bool_]:
        """Bins where the estimate means something: coherence >= ``min_coherence`` and input
        level >= ``min_input_db`` (high coherence alone can be leakage); never the DC bin."""
        ok: npt.NDArray[np.bool_] = (self.coherence >= min_coherence) & (
            self.input_level_db() >= min_input_db)
        ok[0] = False
        return ok

    @property
    def resolution_hz(self) -> float:
        """Bin spacing [Hz]."""
        return self.fs_hz / self.nperseg

    def at(self, freqs_hz: Sequence[float]) -> tuple[TransmissibilityPoint, ...]:
        """|T|, phase and coherence at ``freqs_hz`` [Hz], interpolated linearly between bins.

        Magnitude and unwrapped phase are interpolated separately (not real and imaginary
        parts), so a point between two bins of equal |T| keeps that |T|.  The DC bin is left
        out (the segments are detrended, so it carries no information): below the first bin
        the first bin's value is returned.
        """
        freq = self.freq_hz[1:]
        mag = np.abs(self.h1[1:])
        phase = np.unwrap(np.angle(self.h1[1:]))
        coh = self.coherence[1:]
        err = h1_relative_error(coh, self.n_averages)
        psd = self.input_psd[1:]
        peak = float(np.max(psd))
        points = []
        for f in freqs_hz:
            if not 0.0 <= f <= self.freq_hz[-1]:
                raise SeriesError(f"{f} Hz is outside 0..{self.freq_hz[-1]} Hz")
            m = float(np.interp(f, freq, mag))
            p = float(np.interp(f, freq, phase))
            p_wrapped = float(np.degrees(np.angle(np.exp(1j * p))))
            with np.errstate(divide="ignore"):
                m_db = float(20.0 * np.log10(m))
            points.append(TransmissibilityPoint(
                freq_hz=float(f), magnitude=m, magnitude_db=m_db, phase_deg=p_wrapped,
                coherence=float(np.interp(f, freq, coh)),
                relative_error=float(np.interp(f, freq, err)),
                input_level_db=_db10(float(np.interp(f, freq, psd)), peak),
            ))
        return tuple(points)

    def to_json(self) -> dict[str, object]:
        return {
            "fs_hz": self.fs_hz, "nperseg": self.nperseg, "n_averages": self.n_averages,
            "freq_hz": self.freq_hz.tolist(),
            "magnitude": np.abs(self.h1).tolist(),
            "phase_deg": np.degrees(np.angle(self.h1)).tolist(),
            "coherence": self.coherence.tolist(),
        }


def default_nperseg(n_samples: int, fs_hz: float) -> int:
    """Welch segment length: the largest power of two giving >= 4 averages and at most 2 s
    of data at ``fs_hz`` (0.5 Hz bins), and at least 64 samples (or the whole record when it
    is shorter).  Resolution matters more than averages here: a sine between the DC bin and
    the first bin cannot be read."""
    target = min(n_samples * 2 // 5, int(2 * fs_hz))  # 4 averages at 50 % overlap: 2.5 nperseg
    nperseg = 64
    while nperseg * 2 <= target:
        nperseg *= 2
    return min(nperseg, n_samples)


def estimate_transmissibility(
    x_in: npt.ArrayLike, x_out: npt.ArrayLike, fs_hz: float, nperseg: int | None = None,
) -> TransmissibilityEstimate:
    """H1 estimate of the transmissibility from ``x_in`` to ``x_out``.

    Args:
        x_in: input motion (ground displacement) [m], uniformly sampled at ``fs_hz``.
        x_out: output motion (machine displacement) [m], same samples.
        fs_hz: sample rate [Hz].
        nperseg: Welch segment length [samples]; default :func:`default_nperseg`.  Longer
            segments give finer resolution (fs/nperseg) but fewer averages.

    Raises:
        SeriesError: on arrays of different shapes or shorter than 16 samples.
    """
    x = np.asarray(x_in, dtype=np.float64)
    y = np.asarray(x_out, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1:
        raise SeriesError(f"x_in {x.shape} and x_out {y.shape} must be equal 1-D shapes")
    if x.size < 16:
        raise SeriesError(f"{x.size} samples are too few for a spectral estimate")
    seg = default_nperseg(x.size, fs_hz) if nperseg is None else min(int(nperseg), x.size)
    overlap = seg // 2
    f, g_xx = signal.welch(x, fs=fs_hz, nperseg=seg, noverlap=overlap)
    _, g_xy = signal.csd(x, y, fs=fs_hz, nperseg=seg, noverlap=overlap)
    _, g_yy = signal.welch(y, fs=fs_hz, nperseg=seg, noverlap=overlap)
    with np.errstate(divide="ignore", invalid="ignore"):
        h1 = np.where(g_xx > 0, g_xy / g_xx, np.nan + 0j)
        coh = np.where(g_xx * g_yy > 0, np.abs(g_xy) ** 2 / (g_xx * g_yy), 0.0)
    n_avg = (x.size - overlap) // (seg - overlap)
    return TransmissibilityEstimate(
        freq_hz=np.asarray(f, dtype=np.float64), h1=np.asarray(h1, dtype=np.complex128),
        coherence=np.clip(np.asarray(coh, dtype=np.float64), 0.0, 1.0),
        input_psd=np.asarray(g_xx, dtype=np.float64), fs_hz=float(fs_hz),
        nperseg=seg, n_averages=int(n_avg),
    )


@dataclass(frozen=True)
class StepInfo:
    """Step-response figures of merit, as MATLAB's ``stepinfo`` (paper Tab. 2).

    Times are measured from ``t_s[0]`` (the step instant); percentages are relative to the
    step amplitude ``|y_final - y_initial|``.

    Attributes:
        rise_time_s: time from 10 % to 90 % of the step [s].
        settling_time_s: time after which ``|y - y_final|`` stays within 2 % of the step [s].
        overshoot_pct: peak excursion beyond ``y_final`` [%].
        undershoot_pct: worst excursion below ``y_initial`` (opposite to the step) [%].
        peak: peak absolute value of ``y`` [unit of y].
        peak_time_s: time of the peak [s].
        y_final: final value used [unit of y].
    """

    rise_time_s: float
    settling_time_s: float
    overshoot_pct: float
    undershoot_pct: float
    peak: float
    peak_time_s: float
    y_final: float

    def to_json(self) -> dict[str, float]:
        return {
            "rise_time_s": self.rise_time_s, "settling_time_s": self.settling_time_s,
            "overshoot_pct": self.overshoot_pct, "undershoot_pct": self.undershoot_pct,
            "peak": self.peak, "peak_time_s": self.peak_time_s, "y_final": self.y_final,
        }


def _first_crossing(t: FloatArray, e: FloatArray) -> float:
    """First time the (rising) normalised response ``e`` reaches 0, interpolated [s]."""
    idx = np.flatnonzero(e >= 0.0)
    if idx.size == 0:
        return float("nan")
    k = int(idx[0])
    if k == 0:
        return float(t[0])
    return float(t[k - 1] + (t[k] - t[k - 1]) * (-e[k - 1]) / (e[k] - e[k - 1]))


def step_info(
    t_s: npt.ArrayLike,
    y: npt.ArrayLike,
    *,
    y_final: float | None = None,
    y_initial: float | None = None,
    settling_threshold: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
) -> StepInfo:
    """Rise time, settling time, overshoot and peak of a step response.

    Args:
        t_s: sample times [s], increasing; the step is applied at ``t_s[0]``.
        y: response samples.
        y_final: steady-state value; default ``y[-1]``.
        y_initial: value before the step; default ``y[0]``.
        settling_threshold: settling band as a fraction of the step amplitude (0.02 = 2 %).
        rise_limits: fractions of the step between which the rise time is measured.

    Crossing instants are interpolated linearly between samples.  A first-order lag with
    time constant tau gives rise time ``tau ln 9 = 2.197 tau`` and 2 % settling time
    ``tau ln 50 = 3.912 tau``.  Rise and settling are NaN if never reached.

    Raises:
        SeriesError: on fewer than 2 samples, mismatched shapes or a zero step.
    """
    t = np.asarray(t_s, dtype=np.float64)
    v = np.asarray(y, dtype=np.float64)
    if t.shape != v.shape or t.size < 2:
        raise SeriesError(f"t {t.shape} and y {v.shape}: need equal shapes, >= 2 samples")
    y_inf = float(v[-1]) if y_final is None else float(y_final)
    y0 = float(v[0]) if y_initial is None else float(y_initial)
    step = y_inf - y0
    if step == 0.0:
        raise SeriesError("y_final equals y_initial: no step")
    rel = (v - y0) / step  # 0 before, 1 after the step, whatever the sign of the step
    t_rel = t - t[0]
    t_lo = _first_crossing(t_rel, rel - rise_limits[0])
    t_hi = _first_crossing(t_rel, rel - rise_limits[1])
    err = np.abs(rel - 1.0)
    outside = np.flatnonzero(err > settling_threshold)
    if outside.size == 0:
        settling = 0.0
    elif int(outside[-1]) == v.size - 1:
        settling = float("nan")
    else:
        k = int(outside[-1])
        e0, e1 = err[k] - settling_threshold, err[k + 1] - settling_threshold
        settling = float(t_rel[k] + (t_rel[k + 1] - t_rel[k]) * e0 / (e0 - e1))
    k_peak = int(np.argmax(np.abs(v)))
    return StepInfo(
        rise_time_s=t_hi - t_lo, settling_time_s=settling,
        overshoot_pct=100.0 * max(0.0, float(np.max(rel)) - 1.0),
        undershoot_pct=100.0 * max(0.0, -float(np.min(rel))),
        peak=float(np.abs(v[k_peak])), peak_time_s=float(t_rel[k_peak]), y_final=y_inf,
    )


def unity_crossing_hz(
    freq_hz: npt.ArrayLike,
    transmissibility: npt.ArrayLike,
    coherence: npt.ArrayLike | None = None,
    *,
    min_coherence: float = 0.9,
    f_min_hz: float = 0.0,
) -> float:
    """Upper edge of the isolation band: the lowest frequency above ``f_min_hz`` where |T|
    rises through 1 (0 dB) [Hz], interpolated in log |T| between bins.

    Works for a model curve (``coherence`` None) and for a measured estimate, where bins with
    coherence below ``min_coherence`` are skipped.  The paper's Fig. 5 puts it at ~30 Hz.
    NaN if |T| never goes from below to above 1.
    """
    f = np.asarray(freq_hz, dtype=np.float64)
    mag = np.abs(np.asarray(transmissibility))
    keep = (f >= f_min_hz) & np.isfinite(mag) & (mag > 0)
    if coherence is not None:
        keep &= np.asarray(coherence, dtype=np.float64) >= min_coherence
    f, log_mag = f[keep], np.log(mag[keep])
    for k in range(1, f.size):
        if log_mag[k - 1] < 0.0 <= log_mag[k]:
            frac = -log_mag[k - 1] / (log_mag[k] - log_mag[k - 1])
            return float(f[k - 1] + frac * (f[k] - f[k - 1]))
    return float("nan")
