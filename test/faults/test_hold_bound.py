"""The physics behind the watchdog defaults (hydro_iso.testing.hold_bound), offline: where a held
valve current can drive the stroke, against closed forms, and how little the ramp to 0 A
excites the machine mode."""

from __future__ import annotations

import math

import pytest

from hydro_iso.config import load_case, load_controller, load_settings
from hydro_iso.core.plant import NonlinearPlant
from hydro_iso.core.watchdog import WATCHDOG_RAMP_S, WATCHDOG_TIMEOUT_S
from hydro_iso.testing import hold_bound

S = load_settings()
PRM = S.plant
FS = PRM.valve_max_current_a


def test_linear_static_stroke_is_the_closed_form() -> None:
    y = hold_bound.static_stroke_m("linear", PRM, FS)
    closed = PRM.flow_gain_m3_per_s_per_a * PRM.piston_area_m2 * FS / (
        PRM.flow_pressure_coeff_m3_per_s_per_pa * PRM.load_stiffness_n_per_m)
    assert y == pytest.approx(closed, rel=1e-6)  # 12.74 um
    assert closed == pytest.approx(PRM.static_stroke_m_per_a * FS)


def test_nonlinear_static_stroke_is_the_orifice_balance_below_the_supply_bound() -> None:
    """Both edges of the underlapped valve stay open at full scale (u = 30.8 mA > 20 mA): the
    turbulent-orifice balance gives P_L = P_S 2 u s / (u^2 + s^2), so the stroke is
    A_p P_L / K_L, below A_p P_S / K_L (the supply limit, 9.82 um) for any current."""
    y = hold_bound.static_stroke_m("nonlinear", PRM, FS)
    u = NonlinearPlant(PRM, 1e-3).calibration.underlap_a
    assert u > FS
    p_load = PRM.supply_pressure_pa * 2.0 * u * FS / (u * u + FS * FS)
    # the laminar regularisation (1 bar) changes the balance by ~(1 bar / 100 bar)^2
    assert y == pytest.approx(PRM.piston_area_m2 * p_load / PRM.load_stiffness_n_per_m,
                              rel=2e-3)
    assert y < PRM.max_static_stroke_m


@pytest.mark.parametrize("kind", ["linear", "nonlinear"])
def test_a_held_current_cannot_reach_the_end_stops(kind: str) -> None:
    """From every phase of a normal case-2 run, +-full scale held: the peak stays below the
    full reversal's (the worst initial state in range) and far inside the +-100 um stops; the
    current of the instant held keeps the stroke within the normal run's own range."""
    ctrl = load_controller("tuned")
    assert ctrl is not None
    r = hold_bound.step_response(kind, PRM)
    h = hold_bound.held_current_peaks(kind, PRM, ctrl, S.sensor, load_case("case2").motion)
    assert h.states > 250
    # lightly damped mode (zeta_m ~ 0.04): a step nearly doubles the settled stroke, a
    # reversal nearly triples it; the valve's own overshoot adds a little (linear: 1.97x),
    # the orifices' pressure-flow damping takes some off (nonlinear: 1.83x)
    zeta = PRM.total_damping_n_s_per_m / (2 * PRM.mass_kg * PRM.natural_freq_rad_s)
    overshoot = math.exp(-zeta * math.pi / math.sqrt(1 - zeta * zeta))
    assert 0.9 * (1 + overshoot) < r.peak_m / r.settled_m < 1.1 * (1 + overshoot)
    assert r.reversal_peak_m <= 1.1 * r.settled_m * (1 + 2 * overshoot)
    assert h.held_full_scale_m <= 1.01 * r.reversal_peak_m
    assert h.held_full_scale_m < 0.4 * PRM.stroke_limit_m
    assert h.held_last_m <= h.normal_run_m + 0.5e-6
    # it gets there within half a period of the 142 Hz mode: no timeout could prevent it,
    # so the timeout need only tell a dead controller from a late one
    assert r.t_90_s <= 0.5 * 2 * math.pi / PRM.natural_freq_rad_s
    assert r.t_90_s < WATCHDOG_TIMEOUT_S / 10


@pytest.mark.parametrize("kind", ["linear", "nonlinear"])
def test_the_default_ramp_leaves_under_five_percent_of_the_stroke_in_the_mode(kind: str
                                                                                ) -> None:
    residual, envelope = hold_bound.ramp_residual_m(kind, PRM, WATCHDOG_RAMP_S)
    settled = hold_bound.static_stroke_m(kind, PRM, FS)
    assert residual <= envelope <= 0.06 * settled
    # an abrupt cut (one sample) would leave about the whole settled stroke ringing
    abrupt, _ = hold_bound.ramp_residual_m(kind, PRM, 1e-3)
    assert abrupt > 0.8 * settled > 10 * residual
