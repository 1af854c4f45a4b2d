"""injected_band_ratio against closed forms: sines in and out of the 63-400 Hz bands, white
noise of known variance, and scaling."""

from __future__ import annotations

import numpy as np
import pytest

from hydro_iso.analysis.spectra import INJECTED_BAND_HZ, band_edges_hz, injected_band_ratio

FS = 1000.0
T = np.arange(round(30 * FS)) / FS  # 30 s, as a bench section


def _sine(amp: float, f: float) -> np.ndarray:
    return amp * np.sin(2 * np.pi * f * T)


def test_a_sine_in_the_band_counts_its_rms_and_one_outside_does_not() -> None:
    ref = _sine(1e-6, 100.0)  # RMS 0.707 um/s in the band
    # the isolation band's motion (5 Hz) is far outside: the ratio sees only the 100 Hz line
    run = _sine(1e-6, 100.0) + _sine(1e-3, 5.0)
    assert injected_band_ratio(run, ref, FS) == pytest.approx(1.0, rel=1e-3)
    # a 200 Hz line of 3 um/s amplitude on top: sqrt(1 + 9) times the reference's RMS
    run = ref + _sine(3e-6, 200.0)
    assert injected_band_ratio(run, ref, FS) == pytest.approx(np.sqrt(10.0), rel=1e-3)
    # a line above the top band edge (446.7 Hz) is not counted
    assert injected_band_ratio(ref + _sine(3e-6, 480.0), ref, FS) == pytest.approx(1.0, rel=2e-3)


def test_white_noise_gives_the_band_share_of_its_variance() -> None:
    rng = np.random.default_rng(3)
    lo, hi = band_edges_hz(np.array([1000.0 * 10 ** (x / 10) for x in (-12, -4)]))
    width = hi[1] - lo[0]  # 56.2 .. 446.7 Hz
    ref = _sine(1e-6, 100.0)
    sigma = 2e-6
    run = rng.normal(0.0, sigma, T.size)
    expected = sigma * np.sqrt(width / (FS / 2)) / (1e-6 / np.sqrt(2))
    assert injected_band_ratio(run, ref, FS) == pytest.approx(expected, rel=0.03)


def test_scaling_and_errors() -> None:
    rng = np.random.default_rng(4)
    ref = rng.normal(0.0, 1e-6, T.size)
    assert injected_band_ratio(3.0 * ref, ref, FS) == pytest.approx(3.0, rel=1e-9)
    assert INJECTED_BAND_HZ == (63.0, 400.0)
    with pytest.raises(ValueError, match="no velocity"):
        injected_band_ratio(ref, np.zeros_like(ref), FS)
