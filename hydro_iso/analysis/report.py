"""One analysis of a run: isolation, measured transmissibility, limit usage, timing, spectra.

:func:`analyze_signals` is what ``hydro-iso analyze`` prints.  Time ``t_s`` is measured from the
first ``/sim/ground`` sample; the steady-state window is ``t_s >= t_start_s`` (default: the
second half of the record, safely after the paper's 0.6 s settling time for any run longer
than ~1.5 s).  Isolation, transmissibility and spectra use the window; limit usage and timing
use the whole record (a saturation during the transient counts).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hydro_iso.analysis.isolation import Isolation, isolation
from hydro_iso.analysis.series import (
    ScalarSeries,
    SeriesError,
    Signals,
    align,
    sample_time_ns,
)
from hydro_iso.analysis.spectra import (
    BandSpectrum,
    VcAssessment,
    assess_vc,
    third_octave_velocity,
)
from hydro_iso.analysis.timing import TimingStats, loop_timing
from hydro_iso.analysis.transmissibility import (
    TransmissibilityEstimate,
    TransmissibilityPoint,
    estimate_transmissibility,
)
from hydro_iso.analysis.usage import DEFAULT_LIMITS, Limits, Usage, usage
from hydro_iso.core.arrays import FloatArray

DEFAULT_FREQS_HZ: tuple[float, ...] = (5.0, 20.0, 30.0)


@dataclass(frozen=True)
class Analysis:
    """Everything ``hydro-iso analyze`` reports about one run.

    Attributes:
        source: where the signals came from (bag path).
        fs_hz: sample rate of the aligned grid [Hz].
        duration_s: length of the aligned record [s].
        t_start_s: start of the steady-state window [s].
        stroke_measured: stroke from ``/joint_states`` (True) or machine - ground (False).
        isolation: steady-state isolation.
        transmissibility: H1 estimate ground -> machine over the window.
        transmissibility_points: the estimate at the requested frequencies.
        usage: stroke / current / load pressure against the limits.
        limits: the limits used.
        timing: per-topic period and latency statistics.
        ground_spectrum: one-third-octave RMS velocity of the ground over the window.
        machine_spectrum: the same for the machine.
        ground_vc: VC assessment of the ground spectrum.
        machine_vc: VC assessment of the machine spectrum.
    """

    source: str
    fs_hz: float
    duration_s: float
    t_start_s: float
    stroke_measured: bool
    isolation: Isolation
    transmissibility: TransmissibilityEstimate
    transmissibility_points: tuple[TransmissibilityPoint, ...]
    usage: Usage
    limits: Limits
    timing: Mapping[str, TimingStats]
    ground_spectrum: BandSpectrum
    machine_spectrum: BandSpectrum
    ground_vc: VcAssessment
    machine_vc: VcAssessment

    def to_json(self) -> dict[str, object]:
        """Plain floats, lists and strings (the full H1 arrays are left out)."""
        return {
            "source": self.source,
            "fs_hz": self.fs_hz,
            "duration_s": self.duration_s,
            "t_start_s": self.t_start_s,
            "stroke_measured": self.stroke_measured,
            "isolation": self.isolation.to_json(),
            "transmissibility": {
                "nperseg": self.transmissibility.nperseg,
                "n_averages": self.transmissibility.n_averages,
                "resolution_hz": self.transmissibility.resolution_hz,
                "points": [p.to_json() for p in self.transmissibility_points],
            },
            "usage": self.usage.to_json(),
            "limits": self.limits.to_json(),
            "timing": {topic: stats.to_json() for topic, stats in self.timing.items()},
            "spectra": {
                "ground": {**self.ground_spectrum.to_json(), **self.ground_vc.to_json()},
                "machine": {**self.machine_spectrum.to_json(), **self.machine_vc.to_json()},
            },
        }


def load_pressure_pa(a: ScalarSeries, b: ScalarSeries) -> FloatArray:
    """P_A - P_B at the chamber-A samples [Pa] (B interpolated when stamps differ)."""
    t_a = sample_time_ns(a.stamp_ns, a.log_time_ns)
    t_b = sample_time_ns(b.stamp_ns, b.log_time_ns)
    if t_a.shape == t_b.shape and np.array_equal(t_a, t_b):
        return a.value - b.value
    if len(b) < 2:
        raise SeriesError(f"{b.topic}: fewer than 2 samples to interpolate")
    order = np.argsort(t_b, kind="stable")
    t0 = int(t_a[0])
    p_b = np.interp(
        (t_a - t0).astype(np.float64), (t_b[order] - t0).astype(np.float64), b.value[order],
    )
    result: FloatArray = a.value - p_b
    return result


def signal_timing(signals: Signals) -> dict[str, TimingStats]:
    """Period/latency statistics of every recorded topic with at least 2 messages.

    Topics with a header use their stamps for the period and log - stamp for the latency;
    ``/valve/commands`` (no header) gets the period of its log times and no latency.
    """
    out: dict[str, TimingStats] = {}
    for series in (signals.actuator, signals.ground, signals.machine, signals.ground_accel_m_s2,
                   signals.pressure_a_pa, signals.pressure_b_pa, signals.valve_current_a):
        if series is None or len(series) < 2:
            continue
        if series.stamp_ns is None or not np.any(series.stamp_ns):
            out[series.topic] = loop_timing(series.log_time_ns)
        else:
            out[series.topic] = loop_timing(series.stamp_ns, series.log_time_ns)
    return out


MIN_NPERSEG = 8
"""Shortest Welch segment accepted (samples): below it there is no spectrum to read."""


def analyze_signals(
    signals: Signals,
    limits: Limits = DEFAULT_LIMITS,
    *,
    t_start_s: float | None = None,
    freqs_hz: Sequence[float] = DEFAULT_FREQS_HZ,
    uncontrolled_m: npt.ArrayLike | None = None,
    nperseg: int | None = None,
    band_range_hz: tuple[float, float] = (1.0, 100.0),
) -> Analysis:
    """Analyse one run.

    Args:
        signals: the recorded arrays.
        limits: stroke / current / supply-pressure limits.
        t_start_s: start of the steady-state window, seconds after the first ground sample;
            default half the record.
        freqs_hz: frequencies at which to read the measured transmissibility [Hz].
        uncontrolled_m: uncontrolled machine displacement [m] on the aligned grid (same
            length as ``align(signals).t_s``), used as the isolation reference when given;
            else the ground displacement is the reference.
        nperseg: Welch segment length for the transmissibility (default: automatic).
        band_range_hz: nominal centres of the lowest and highest one-third-octave bands [Hz].

    Raises:
        SeriesError: if the signals are too short, do not overlap, or the window is empty.
    """
    al = align(signals)
    duration = float(al.t_s[-1])
    t_start = 0.5 * duration if t_start_s is None else float(t_start_s)
    if not math.isfinite(t_start) or t_start < 0.0:
        raise SeriesError(f"steady-state start {t_start:g} s must be finite and >= 0")
    window = al.t_s >= t_start
    n_window = int(np.count_nonzero(window))
    if n_window < 16:
        raise SeriesError(
            f"steady-state window t >= {t_start:g} s holds fewer than 16 samples "
            f"(record is {duration:g} s long)"
        )
    nyquist = 0.5 * al.fs_hz
    for f in freqs_hz:
        if not (math.isfinite(f) and 0.0 < f < nyquist):
            raise SeriesError(
                f"transmissibility frequency {f:g} Hz must be above 0 and below the Nyquist "
                f"frequency {nyquist:g} Hz of this {al.fs_hz:g} Hz record")
    if nperseg is not None and not MIN_NPERSEG <= nperseg <= n_window:
        raise SeriesError(f"Welch segment length nperseg = {nperseg} must be {MIN_NPERSEG} to "
                          f"{n_window} (the samples of the steady-state window)")
    if uncontrolled_m is not None:
        ref = np.asarray(uncontrolled_m, dtype=np.float64)
        iso = isolation(al.machine_m, ref, al.t_s, t_start, reference="uncontrolled")
    else:
        iso = isolation(al.machine_m, al.ground_m, al.t_s, t_start, reference="ground")
    est = estimate_transmissibility(
        al.ground_m[window], al.machine_m[window], al.fs_hz, nperseg=nperseg,
    )
    points = est.at(list(freqs_hz))
    stroke = signals.actuator.position_m if signals.actuator is not None else al.stroke_m
    current = signals.valve_current_a.value if signals.valve_current_a is not None else None
    p_load = None
    if signals.pressure_a_pa is not None and signals.pressure_b_pa is not None:
        p_load = load_pressure_pa(signals.pressure_a_pa, signals.pressure_b_pa)
    f_lo, f_hi = band_range_hz
    g_spec = third_octave_velocity(al.ground_m[window], al.fs_hz, f_min_hz=f_lo, f_max_hz=f_hi)
    m_spec = third_octave_velocity(al.machine_m[window], al.fs_hz, f_min_hz=f_lo, f_max_hz=f_hi)
    return Analysis(
        source=signals.source, fs_hz=al.fs_hz, duration_s=duration, t_start_s=t_start,
        stroke_measured=al.stroke_measured, isolation=iso, transmissibility=est,
        transmissibility_points=points, usage=usage(stroke, current, p_load, limits),
        limits=limits, timing=signal_timing(signals), ground_spectrum=g_spec,
        machine_spectrum=m_spec, ground_vc=assess_vc(g_spec), machine_vc=assess_vc(m_spec),
    )
