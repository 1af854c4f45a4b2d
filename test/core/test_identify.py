"""Identification from an excitation run: perturbed plants recovered, unsupported data refused."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_iso.core import excitation as exc
from hydro_iso.core.identify import IdentifyError, identify
from hydro_iso.core.lti import passive_mode_hz
from hydro_iso.core.params import PlantParams, with_changes

P = PlantParams()
RATE = 1000.0
#: the issue's example plant, plus a K_Q that differs too
TRUE = with_changes(
    P, flow_pressure_coeff_m3_per_s_per_pa=0.6 * P.flow_pressure_coeff_m3_per_s_per_pa,
    load_stiffness_n_per_m=1.15 * P.load_stiffness_n_per_m, mass_kg=0.95 * P.mass_kg,
    flow_gain_m3_per_s_per_a=1.1 * P.flow_gain_m3_per_s_per_a)
MS = exc.Multisine(0.0004, 2.0, 450.0, 1.0)


def run_of(prm: PlantParams, ms: exc.Multisine, duration_s: float, kind: str = "linear",
           **kw: object) -> exc.OpenLoopRun:
    assert exc.check(ms, prm, RATE, duration_s) == []
    return exc.simulate_open_loop(prm, ms, duration_s, RATE, kind, **kw)  # type: ignore[arg-type]


def fit(run: exc.OpenLoopRun, **kw: object):  # type: ignore[no-untyped-def]
    # current[k] is applied during [t_k, t_k+1]: the command a controller sent at sample k-1
    return identify(np.roll(run.current_a, -1), run.stroke_m, run.load_pressure_pa, RATE, P,
                    run.ground_m, **kw)  # type: ignore[arg-type]


def rel(a: float, b: float) -> float:
    return abs(a / b - 1.0)


def test_linear_plant_is_recovered_exactly() -> None:
    ident = fit(run_of(TRUE, MS, 10.0))
    assert ident.delay_samples == 1
    got = {k: v.value for k, v in ident.parameters.items()}
    assert all(v.fitted for v in ident.parameters.values())
    # noise-free data from the model itself: the fit is exact (issue target: 5 %)
    assert rel(got["K_Q"], TRUE.flow_gain_m3_per_s_per_a) < 1e-4
    assert rel(got["K_ce"], TRUE.flow_pressure_coeff_m3_per_s_per_pa) < 1e-4
    assert rel(got["K_L"], TRUE.load_stiffness_n_per_m) < 1e-4
    assert rel(got["M"], TRUE.mass_kg) < 1e-4
    assert rel(got["c_total"], TRUE.total_damping_n_s_per_m) < 1e-4
    assert rel(ident.mode_hz, passive_mode_hz(TRUE)) < 1e-4
    assert ident.residual_rms_rel["stroke"] < 1e-6
    assert ident.coherence_min["stroke"] > 0.999
    assert ident.seconds < 30.0  # CPU; ~4-8 s on this (shared, loaded) machine
    # the written plant carries the fit; the mount damping takes what B does not
    assert rel(ident.plant.total_damping_n_s_per_m, TRUE.total_damping_n_s_per_m) < 1e-4


def test_noise_gives_intervals_that_cover_the_truth() -> None:
    run = run_of(TRUE, exc.Multisine(0.0004, 2.0, 450.0, 1.0), 10.0,
                 noise={"stroke_m": 2e-9, "pressure_pa": 2e3})
    ident = fit(run)
    for name, true in (("K_L", TRUE.load_stiffness_n_per_m), ("M", TRUE.mass_kg),
                       ("c_total", TRUE.total_damping_n_s_per_m)):
        p = ident.parameters[name]
        assert p.fitted and p.ci95_low <= true <= p.ci95_high, (name, p)
        assert p.ci95_high / p.ci95_low < 1.1  # tight: the mode is well excited
    ratio = TRUE.flow_gain_m3_per_s_per_a / TRUE.flow_pressure_coeff_m3_per_s_per_pa
    assert rel(ident.pressure_gain_pa_per_a, ratio) < 3 * ident.pressure_gain_ci95_rel + 1e-3


def test_nonlinear_plant_within_the_stated_tolerance() -> None:
    # the orifice valve at null has the configured K_Q/K_ce; 0.4 mA keeps P_L under 10 bar.
    # K_Q and K_ce apart rest on a few-per-cent pressure loading that the nonlinear plant's
    # pressure integration error masks: refused apart, their ratio kept (K_Q configured)
    ident = fit(run_of(TRUE, MS, 4.0, "nonlinear"))
    ratio = TRUE.flow_gain_m3_per_s_per_a / TRUE.flow_pressure_coeff_m3_per_s_per_pa
    assert rel(ident.pressure_gain_pa_per_a, ratio) < 0.01
    assert rel(ident.parameters["K_L"].value, TRUE.load_stiffness_n_per_m) < 0.01
    assert rel(ident.parameters["M"].value, TRUE.mass_kg) < 0.01
    assert rel(ident.mode_hz, passive_mode_hz(TRUE)) < 0.005
    assert rel(ident.parameters["c_total"].value, TRUE.total_damping_n_s_per_m) < 0.05
    assert rel(ident.parameters["w_n"].value, TRUE.valve_natural_freq_rad_s) < 0.01
    q = ident.parameters["K_Q"]
    assert q.fitted or "not supported" in q.refused
    kq, kce = q.value, ident.parameters["K_ce"].value
    assert rel(kq / kce, ratio) < 0.01  # whatever is written keeps the static gain
    assert ident.residual_rms_rel["pressure"] < 0.03


def test_band_without_the_static_gain_is_refused_with_the_reason() -> None:
    # 150-450 Hz: nothing below 0.3 x the mode, where K_Q/K_ce sets the static stroke
    ident = fit(run_of(TRUE, exc.Multisine(0.0004, 150.0, 450.0, 1.0), 4.0))
    for name in ("K_Q", "K_ce"):
        p = ident.parameters[name]
        assert not p.fitted and "no coherent energy in its band (static" in p.refused
        assert p.value == p.configured
    assert ident.parameters["K_L"].fitted and ident.parameters["w_n"].fitted


@pytest.mark.parametrize(("case", "message"), [
    ("short", "under three periods"),
    ("not_periodic", "not a periodic excitation"),
    ("saturated", "at the current limit"),
])
def test_unusable_data_is_refused(case: str, message: str) -> None:
    run = run_of(TRUE, MS, 4.0)
    cur, y, p = np.roll(run.current_a, -1), run.stroke_m, run.load_pressure_pa
    kw: dict[str, object] = {}
    if case == "short":
        cur, y, p = cur[:2500], y[:2500], p[:2500]
    elif case == "not_periodic":
        cur = cur + 1e-4 * np.random.default_rng(0).standard_normal(cur.size)
    else:
        kw["saturation"] = {"current": 0.02}
    with pytest.raises(IdentifyError, match=message):
        identify(cur, y, p, RATE, P, **kw)  # type: ignore[arg-type]


def test_excitation_check_names_the_limit() -> None:
    big = exc.Multisine(0.019, 2.0, 450.0, 1.0)
    bad = exc.check(big, TRUE, RATE, 10.0)
    assert any("load pressure" in b for b in bad)
    assert exc.check(exc.Multisine(0.03), TRUE, RATE, 10.0)[0].startswith("amplitude 30 mA")
    assert any("Nyquist" in b for b in exc.check(exc.Multisine(f_hi_hz=600.0), P, RATE, 10.0))
    assert math.isclose(float(np.max(np.abs(MS.evaluate(np.arange(0, 1, 1e-4))))), 0.0004,
                        rel_tol=1e-9)
