"""Honest verdicts: min |1 + L| against closed forms, poles, free decay of a limit cycle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_iso.core.ground import GroundMotion, Sines
from hydro_iso.core.loop import simulate, summarize
from hydro_iso.core.lti import closed_loop_poles, margins, report
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams, with_changes
from hydro_iso.core.stability import FadedOut, free_decay, tail_s, truncate

P = PlantParams()
C = ControllerParams()
S = SensorParams()
RATE = 1000.0
#: the issue's limit cycle: K_ce x0.5, K_L x0.8, tuned gains, nonlinear plant
LC_PLANT = with_changes(P, flow_pressure_coeff_m3_per_s_per_pa=0.5 * 7.15e-11,
                        load_stiffness_n_per_m=0.8 * 6.8e8)


def test_min_return_difference_of_a_delay_loop_is_one_minus_gain() -> None:
    # L = a e^{-j w T}: the Nyquist curve is a circle of radius a about 0, so min|1+L| = 1 - a
    # (at the -180 deg crossings, w T = pi), GM = -20 log10 a, PM = infinite (|L| < 1)
    f = np.linspace(1.0, 499.0, 20001)
    a = 0.4
    mg = margins(a * np.exp(-2j * math.pi * f / 200.0), f)  # T = 5 ms: -180 deg at 100 Hz
    assert mg.min_return_difference == pytest.approx(1.0 - a, abs=1e-6)
    assert mg.min_return_difference_hz % 200.0 == pytest.approx(100.0, abs=0.1)
    assert mg.gain_margin_db == pytest.approx(-20.0 * math.log10(a), abs=1e-3)


def test_min_return_difference_bounds_gm_and_pm_of_the_tuned_loop() -> None:
    rep = report(P, C, S, RATE)
    rd = rep.min_return_difference
    # |1 + L| at the phase crossover is 1 - 1/GM and at the gain crossover 2 sin(PM/2)
    assert rd <= 1.0 - 10.0 ** (-rep.gain_margin_db / 20.0) + 1e-3
    assert rd <= 2.0 * math.sin(math.radians(rep.phase_margin_deg) / 2.0) + 1e-3
    assert rd == pytest.approx(0.588, abs=0.005)  # the independent review's 0.59


def test_unstable_loop_has_no_isolation_figure() -> None:
    rep = report(P, with_changes(C, kp=0.981, ki_per_s=64776.0, notch_hz=0.0,
                                 feedforward_gain=0.0, feedforward_lead_s=0.0), S, RATE)
    assert rep.stable is False
    assert all(math.isnan(v) for v in rep.iso_pct_at.values())
    assert math.isnan(rep.peak) and math.isnan(rep.band_hz)
    # and min|1+L| alone does not prove stability: these gains keep the Nyquist curve 0.95
    # away from -1 but encircle it
    assert rep.min_return_difference > 0.9


def test_faded_out_ground_is_consistent_and_ends_at_rest() -> None:
    src = GroundMotion((Sines((1e-5,), (20.0,)),))
    g = FadedOut((), source=src, stop_s=1.0, fade_s=0.1)
    t = np.linspace(0.0, 1.3, 130001)
    x, v, a = g.evaluate(t)
    dt = t[1] - t[0]
    assert np.max(np.abs(np.gradient(x, dt) - v)) < 1e-4 * np.max(np.abs(v))
    assert np.max(np.abs(np.gradient(v, dt) - a)) < 1e-4 * np.max(np.abs(a))
    late = t >= 1.1
    assert np.all(v[late] == 0.0) and np.all(a[late] == 0.0) and np.all(x[late] == 0.0)
    early = t < 1.0
    x0, _, _ = src.evaluate(t[early])
    assert np.array_equal(x[early], x0)


def _judge(plant: PlantParams, kind: str) -> tuple[bool, float, object]:
    motion = GroundMotion((Sines((1e-5,), (20.0,)),))
    dur = 1.5
    full = simulate(FadedOut((), source=motion, stop_s=dur), dur + tail_s(), RATE, plant, C, S,
                    kind)  # type: ignore[arg-type]
    passive = simulate(motion, dur, RATE, plant, None, S, kind)  # type: ignore[arg-type]
    summ = summarize(truncate(full, round(dur * RATE)), passive, plant, 0.75)
    return summ.stable, summ.isolation_pct, free_decay(full, dur, 0.75)


def test_limit_cycle_is_bounded_but_self_sustained() -> None:
    # the linearisation at rest is unstable (|z| 1.046 at ~86 Hz); the nonlinear plant holds
    # it in a bounded oscillation that the time-domain summary alone calls stable
    z = closed_loop_poles(LC_PLANT, C, RATE)
    k = int(np.argmax(np.abs(z)))
    assert abs(z[k]) > 1.0
    pole_hz = abs(float(np.angle(z[k]))) * RATE / (2.0 * math.pi)
    bounded, _, decay = _judge(LC_PLANT, "nonlinear")
    assert bounded  # what `simulate` used to report as "stable" (with 42 % isolation)
    assert decay.self_sustained and decay.ratio > 0.5  # type: ignore[attr-defined]
    # the oscillation is the unstable pole's, within its amplitude-dependent shift
    assert decay.frequency_hz == pytest.approx(pole_hz, rel=0.15)  # type: ignore[attr-defined]


def test_stable_loop_decays_to_rest() -> None:
    for kind in ("linear", "nonlinear"):
        stable, iso, decay = _judge(P, kind)
        assert stable and not decay.self_sustained  # type: ignore[attr-defined]
        # the mode (zeta >= 0.037) loses more than e^-8 over the 0.4 s after the fade
        assert decay.ratio < 1e-3  # type: ignore[attr-defined]
        assert 50.0 < iso < 100.0
