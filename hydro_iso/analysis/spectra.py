"""One-third-octave RMS velocity spectra and the generic vibration criteria (VC curves).

Bands follow IEC 61260-1:2014 with the base-10 ratio ``G = 10^(3/10)``: exact mid-band
frequencies ``f_m = 1000 * 10^(x/10)`` Hz for integer ``x`` (1 Hz, 1.2589 Hz, ..., 19.953 Hz,
...), band edges ``f_m * 10^(-+1/20)``.  The band RMS velocity is the square root of the
velocity power spectral density integrated over the band; the PSD is a Welch estimate (Hann
window), of the velocity record or of the displacement record times ``(2 pi f)^2``.  Each PSD
bin ``[f_k - df/2, f_k + df/2]`` contributes in proportion to its overlap with the band, so the
band powers add up to the total power.  A band narrower than four bins (the Hann main lobe) is
flagged as not resolved: its power is smeared into the neighbouring bands (still counted, and
still assessed against the criteria, but read it with care); record longer to resolve it.

Vibration criteria: the generic VC curves of Ungar & Gordon (1983, "Vibration challenges in
microelectronics manufacturing", Shock and Vibration Bulletin 53) and C. G. Gordon (1991,
"Generic criteria for vibration-sensitive equipment", Proc. SPIE 1619; revised 1999, Proc. SPIE
3786), as adopted by IEST-RP-CC012: RMS velocity in one-third-octave bands, flat from 8 to
80 Hz at VC-A 50, VC-B 25, VC-C 12.5, VC-D 6.25, VC-E 3.12 um/s.  As originally defined, VC-A
and VC-B follow a constant-acceleration line below 8 Hz (velocity limit rising as 8 Hz / f,
VC-A 100 um/s at 4 Hz) down to 4 Hz, and VC-C to VC-E stay flat down to 1 Hz.  The ISO-based
building curves shown with them (from ISO 2631-2:1989 / BS 6472: workshop 800, office 400,
residential day 200, operating theatre 100 um/s) are flat from 8 to 80 Hz and follow constant
acceleration from 1 to 8 Hz.  Levels and corner frequencies were taken from those sources as
commonly tabulated; check them against the primary documents before a contractual use.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import signal

from hydro_iso.analysis.series import SeriesError
from hydro_iso.core.arrays import FloatArray

_NOMINAL = ("1", "1.25", "1.6", "2", "2.5", "3.15", "4", "5", "6.3", "8")


def third_octave_centres_hz(f_min_hz: float = 1.0, f_max_hz: float = 100.0) -> FloatArray:
    """Exact base-10 one-third-octave mid-band frequencies in ``[f_min_hz, f_max_hz]`` [Hz].

    A band is included when its nominal centre lies in the range (within 1 %), e.g. 1..100 Hz
    gives the 21 bands 1, 1.25, ..., 80, 100 Hz.
    """
    x_lo = int(np.ceil(10.0 * np.log10(f_min_hz / 1000.0) - 0.05))
    x_hi = int(np.floor(10.0 * np.log10(f_max_hz / 1000.0) + 0.05))
    x = np.arange(x_lo, x_hi + 1, dtype=np.float64)
    centres: FloatArray = 1000.0 * 10.0 ** (x / 10.0)
    return centres


def nominal_label(centre_hz: float) -> str:
    """IEC 61260 nominal name of an exact base-10 mid-band frequency, e.g. 19.953 -> "20"."""
    x = round(float(np.log10(centre_hz / 1000.0)) * 10.0)
    decade, idx = divmod(x + 30, 10)  # x = -30 is 1 Hz
    mantissa = _NOMINAL[idx]
    value = float(mantissa) * 10.0 ** decade
    return f"{value:g}"


def nominal_hz(freq_hz: npt.ArrayLike) -> FloatArray:
    """Nominal values of exact base-10 band centres (7.943 -> 8.0) [Hz]; other
    frequencies (more than 1 % from a band centre) are returned unchanged."""
    f = np.atleast_1d(np.asarray(freq_hz, dtype=np.float64))
    out = f.copy()
    for i, fi in enumerate(f):
        if fi > 0:
            exact = 1000.0 * 10.0 ** (round(10.0 * np.log10(fi / 1000.0)) / 10.0)
            if abs(fi / exact - 1.0) < 0.01:
                out[i] = float(nominal_label(exact))
    return out.reshape(np.shape(freq_hz))


def band_edges_hz(centres_hz: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Lower and upper edges ``f_m * 10^(-1/20)``, ``f_m * 10^(1/20)`` of each band [Hz]."""
    c = np.asarray(centres_hz, dtype=np.float64)
    return c * 10.0 ** (-1.0 / 20.0), c * 10.0 ** (1.0 / 20.0)


@dataclass(frozen=True)
class BandSpectrum:
    """One-third-octave band RMS velocity.

    Attributes:
        centre_hz: exact mid-band frequencies [Hz].
        lower_hz: lower band edges [Hz].
        upper_hz: upper band edges [Hz].
        rms_m_s: RMS velocity in each band [m/s].
        resolved: False for bands narrower than 4 PSD bins (value unreliable).
        resolution_hz: PSD bin spacing [Hz].
    """

    centre_hz: FloatArray
    lower_hz: FloatArray
    upper_hz: FloatArray
    rms_m_s: FloatArray
    resolved: npt.NDArray[np.bool_]
    resolution_hz: float

    @property
    def total_rms_m_s(self) -> float:
        """RMS velocity over all bands together [m/s]."""
        return float(np.sqrt(np.sum(self.rms_m_s**2)))

    def to_json(self) -> dict[str, object]:
        return {
            "centre_hz": self.centre_hz.tolist(),
            "nominal_hz": [nominal_label(c) for c in self.centre_hz],
            "rms_m_s": self.rms_m_s.tolist(),
            "resolved": self.resolved.tolist(),
            "resolution_hz": self.resolution_hz,
            "total_rms_m_s": self.total_rms_m_s,
        }


def band_power(
    freq_hz: FloatArray, psd: FloatArray, lower_hz: FloatArray, upper_hz: FloatArray,
) -> FloatArray:
    """Integral of a one-sided PSD over each band [PSD unit * Hz].

    Bin ``k`` is taken to cover ``[f_k - df/2, f_k + df/2]`` (uniform bins, ``f_0 = 0``) and
    contributes ``psd_k`` times its overlap with the band.
    """
    df = float(freq_hz[1] - freq_hz[0])
    lo_bin = freq_hz - df / 2.0
    hi_bin = freq_hz + df / 2.0
    overlap = np.clip(
        np.minimum(hi_bin[None, :], upper_hz[:, None])
        - np.maximum(lo_bin[None, :], lower_hz[:, None]),
        0.0, None,
    )
    power: FloatArray = overlap @ psd
    return power


def third_octave_velocity(
    x: npt.ArrayLike,
    fs_hz: float,
    *,
    kind: str = "displacement",
    f_min_hz: float = 1.0,
    f_max_hz: float = 100.0,
    nperseg: int | None = None,
) -> BandSpectrum:
    """One-third-octave band RMS velocity of a uniformly sampled record.

    Args:
        x: displacement [m] (``kind="displacement"``) or velocity [m/s] (``"velocity"``).
        fs_hz: sample rate [Hz].
        kind: what ``x`` is; a displacement PSD is turned into a velocity PSD by (2 pi f)^2.
        f_min_hz: lowest nominal band centre [Hz].
        f_max_hz: highest nominal band centre [Hz]; bands above fs/2 are dropped.
        nperseg: Welch segment length [samples]; default the whole record (finest
            resolution, which the 0.23 Hz wide 1 Hz band needs).

    A sine of displacement amplitude A at a band centre f gives ``A 2 pi f / sqrt(2)`` in that
    band.  The record is linearly detrended per segment.

    Raises:
        SeriesError: on an unknown ``kind`` or fewer than 16 samples.
    """
    a = np.asarray(x, dtype=np.float64)
    if kind not in ("displacement", "velocity"):
        raise SeriesError(f"kind must be 'displacement' or 'velocity', not {kind!r}")
    if a.ndim != 1 or a.size < 16:
        raise SeriesError(f"need a 1-D record of >= 16 samples, got shape {a.shape}")
    seg = a.size if nperseg is None else min(int(nperseg), a.size)
    f, p = signal.welch(a, fs=fs_hz, window="hann", nperseg=seg, detrend="linear")
    f = np.asarray(f, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    if kind == "displacement":
        p = p * (2.0 * np.pi * f) ** 2
    centres = third_octave_centres_hz(f_min_hz, f_max_hz)
    lower, upper = band_edges_hz(centres)
    inside = upper <= fs_hz / 2.0
    centres, lower, upper = centres[inside], lower[inside], upper[inside]
    df = float(f[1] - f[0])
    return BandSpectrum(
        centre_hz=centres, lower_hz=lower, upper_hz=upper,
        rms_m_s=np.sqrt(band_power(f, p, lower, upper)),
        resolved=(upper - lower) >= 4.0 * df, resolution_hz=df,
    )


@dataclass(frozen=True)
class VibrationCriterion:
    """A criterion curve: RMS velocity limit per one-third-octave band.

    The limit is ``velocity_m_s`` from ``f_corner_hz`` to ``f_high_hz`` and follows constant
    acceleration below (``velocity_m_s * f_corner_hz / f``) down to ``f_low_hz``; undefined
    (NaN) outside ``[f_low_hz, f_high_hz]``.

    Attributes:
        name: "VC-A", "ISO office", ...
        velocity_m_s: flat RMS velocity level [m/s].
        f_low_hz: lowest band where the curve is defined [Hz].
        f_corner_hz: below this, constant acceleration [Hz]; equal to ``f_low_hz`` for none.
        f_high_hz: highest band where the curve is defined [Hz].
    """

    name: str
    velocity_m_s: float
    f_low_hz: float
    f_corner_hz: float
    f_high_hz: float = 80.0

    def limit_m_s(self, freq_hz: npt.ArrayLike) -> FloatArray:
        """Limit at band centres ``freq_hz`` [m/s]; NaN outside the defined range."""
        f = nominal_hz(freq_hz)  # the 8 Hz band's exact centre is 7.943 Hz
        level = self.velocity_m_s * np.maximum(1.0, self.f_corner_hz / f)
        defined = (f >= self.f_low_hz) & (f <= self.f_high_hz)
        out: FloatArray = np.where(defined, level, np.nan)
        return out

    def to_json(self) -> dict[str, object]:
        return {
            "name": self.name, "velocity_m_s": self.velocity_m_s, "f_low_hz": self.f_low_hz,
            "f_corner_hz": self.f_corner_hz, "f_high_hz": self.f_high_hz,
        }


UM_S = 1e-6
#: Criterion curves from the loosest to the strictest (see the module docstring for sources).
VC_CURVES: tuple[VibrationCriterion, ...] = (
    VibrationCriterion("ISO workshop", 800 * UM_S, 1.0, 8.0),
    VibrationCriterion("ISO office", 400 * UM_S, 1.0, 8.0),
    VibrationCriterion("ISO residential day", 200 * UM_S, 1.0, 8.0),
    VibrationCriterion("ISO operating theatre", 100 * UM_S, 1.0, 8.0),
    VibrationCriterion("VC-A", 50 * UM_S, 4.0, 8.0),
    VibrationCriterion("VC-B", 25 * UM_S, 4.0, 8.0),
    VibrationCriterion("VC-C", 12.5 * UM_S, 1.0, 1.0),
    VibrationCriterion("VC-D", 6.25 * UM_S, 1.0, 1.0),
    VibrationCriterion("VC-E", 3.12 * UM_S, 1.0, 1.0),
)


@dataclass(frozen=True)
class CriterionCheck:
    """A band spectrum against one criterion.

    Attributes:
        name: criterion name.
        met: True if every assessed band is at or below the limit.
        worst_ratio: max over assessed bands of band RMS / limit [-].
        worst_band_hz: exact centre of that band [Hz].
        n_bands: bands assessed (inside the curve's range).
        n_unresolved: of which narrower than 4 PSD bins (see :class:`BandSpectrum`).
    """

    name: str
    met: bool
    worst_ratio: float
    worst_band_hz: float
    n_bands: int
    n_unresolved: int

    def to_json(self) -> dict[str, object]:
        return {
            "name": self.name, "met": self.met, "worst_ratio": self.worst_ratio,
            "worst_band_hz": self.worst_band_hz, "n_bands": self.n_bands,
            "n_unresolved": self.n_unresolved,
        }


@dataclass(frozen=True)
class VcAssessment:
    """Which criterion a spectrum meets.

    ``vc_class`` is the strictest criterion that is met together with every looser one (the
    curves do not all cover the same bands, so meeting VC-A alone, assessed from 4 Hz, is not
    enough if a 2 Hz band fails the office curve); None if even the loosest fails.  Below
    4 Hz, where VC-A and VC-B are undefined, motion is judged by the ISO curves and VC-C..E
    only: 150 um/s at 2 Hz meets VC-B.
    """

    vc_class: str | None
    checks: tuple[CriterionCheck, ...]

    def to_json(self) -> dict[str, object]:
        return {"vc_class": self.vc_class, "checks": [c.to_json() for c in self.checks]}


def assess_vc(
    spectrum: BandSpectrum, curves: Sequence[VibrationCriterion] = VC_CURVES,
) -> VcAssessment:
    """Check a band spectrum against ``curves`` (ordered loosest to strictest).

    Every band inside a curve's frequency range is assessed, resolved or not (dropping an
    unresolved band would hide its energy); a curve with no band in range is not met.
    """
    checks = []
    vc_class: str | None = None
    all_met = True
    for curve in curves:
        limit = curve.limit_m_s(spectrum.centre_hz)
        use = np.isfinite(limit)
        if not np.any(use):
            checks.append(CriterionCheck(curve.name, False, float("nan"), float("nan"), 0, 0))
            all_met = False
            continue
        ratio = np.where(use, spectrum.rms_m_s / np.where(use, limit, 1.0), -np.inf)
        k = int(np.argmax(ratio))
        met = bool(ratio[k] <= 1.0)
        checks.append(CriterionCheck(
            curve.name, met, float(ratio[k]), float(spectrum.centre_hz[k]),
            int(np.count_nonzero(use)), int(np.count_nonzero(use & ~spectrum.resolved)),
        ))
        all_met = all_met and met
        if all_met:
            vc_class = curve.name
    return VcAssessment(vc_class=vc_class, checks=tuple(checks))


def vc_curve_table(
    centres_hz: npt.ArrayLike, curves: Sequence[VibrationCriterion] = VC_CURVES,
) -> dict[str, FloatArray]:
    """Limits of each curve at ``centres_hz`` [m/s] (NaN outside its range), for plotting."""
    return {c.name: c.limit_m_s(centres_hz) for c in curves}


INJECTED_BAND_HZ: tuple[float, float] = (63.0, 400.0)
"""Nominal one-third-octave centres of the band :func:`injected_band_ratio` looks at: above the
machine's isolation band and the ground spectrum of the cases (so an exact loop leaves almost
nothing there), below the 1 kHz loop's Nyquist frequency; edges 56.2-446.7 Hz."""


def injected_band_ratio(
    v_realtime_m_s: npt.ArrayLike, v_reference_m_s: npt.ArrayLike, fs_hz: float,
    band_hz: tuple[float, float] = INJECTED_BAND_HZ,
) -> float:
    """RMS velocity in ``band_hz`` of a realtime run over the same of its reference run.

    The reference is the same case (ground, controller, plant, rate) run exactly (lockstep,
    which equals the offline simulation); what the realtime run has more in the band is
    vibration the emulated loop injects (late or missing commands, watchdog transients), not
    physics.  1 means none; the records should cover the same steady-state window.  Welch
    PSD with 1 s Hann segments (1 Hz bins: the 63 Hz band is 14 bins wide), band powers summed
    over the one-third-octave bands whose nominal centres lie in ``band_hz``.

    Raises:
        SeriesError: a record shorter than 16 samples; ValueError: the reference has no
        power in the band (nothing to compare with).
    """
    lo, hi = band_hz
    nperseg = max(16, round(fs_hz))

    def rms(v: npt.ArrayLike) -> float:
        return third_octave_velocity(v, fs_hz, kind="velocity", f_min_hz=lo, f_max_hz=hi,
                                     nperseg=nperseg).total_rms_m_s

    ref = rms(v_reference_m_s)
    if not ref > 0.0:
        raise ValueError(f"the reference run has no velocity in {lo:g}-{hi:g} Hz")
    return rms(v_realtime_m_s) / ref
