"""The one isolation formula (hydro_iso.core.isolation) against closed forms: the AC RMS of a
sine is A/sqrt(2) whatever its offset; a machine at 20 % of the reference amplitude, in or out
of phase, is 80 % isolated; no reference motion gives no figure."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_iso.core.isolation import ac_rms, isolation_pct_from_rms


def test_ac_rms_of_a_sine_on_an_offset() -> None:
    t = np.arange(10_000) / 10_000.0  # 10 whole periods of 10 Hz
    x = 3e-3 + 2e-6 * np.sin(2 * math.pi * 10.0 * t)
    assert ac_rms(x) == pytest.approx(2e-6 / math.sqrt(2), rel=1e-9)
    assert math.isnan(ac_rms([]))


@pytest.mark.parametrize("phase", [0.0, math.pi / 3, math.pi])
def test_twenty_percent_of_the_reference_is_eighty_percent_isolation(phase: float) -> None:
    t = np.arange(4000) / 1000.0
    ref = 1e-5 * np.sin(2 * math.pi * 5.0 * t)
    machine = 2e-6 * np.sin(2 * math.pi * 5.0 * t + phase) - 1e-3  # sag: not vibration
    assert isolation_pct_from_rms(ac_rms(machine), ac_rms(ref)) == pytest.approx(80.0, abs=1e-9)
    assert isolation_pct_from_rms(2.0, 1.0) == pytest.approx(-100.0)  # amplification


def test_no_reference_motion_gives_no_figure() -> None:
    assert math.isnan(isolation_pct_from_rms(1.0, 0.0))
    assert math.isnan(isolation_pct_from_rms(1.0, math.nan))
