"""Plant models against closed forms, limit cases and the Radau reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_iso.core.ground import GroundMotion, Sines
from hydro_iso.core.loop import simulate
from hydro_iso.core.lti import loop_response, passive_closed_form, passive_mode_hz
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams, with_changes
from hydro_iso.core.plant import (
    GROUND_AT_REST,
    GroundSample,
    LinearPlant,
    LinearState,
    NonlinearPlant,
    NonlinearState,
    ValveCalibration,
    orifice,
)
from hydro_iso.core.reference import radau_closed_loop

P = PlantParams()
S = SensorParams()


def hold(plant: LinearPlant | NonlinearPlant, current_a: float, n: int,
         ground: GroundSample = GROUND_AT_REST) -> tuple[float, ...]:
    state = plant.initial_state(ground)
    for _ in range(n):
        state = plant.step(state, current_a, ground, ground)
    return state


def test_paper_derived_constants() -> None:
    # mode ~142 Hz (Sec. 4), hydraulic pole ~1.3e5 rad/s, 0.64 um/mA, 9.8 um quasi-static limit
    assert P.natural_freq_rad_s / (2 * math.pi) == pytest.approx(141.85, abs=0.01)
    assert P.hydraulic_pole_rad_s == pytest.approx(1.259e5, rel=1e-3)
    assert P.static_stroke_m_per_a == pytest.approx(0.637e-3, rel=1e-3)
    assert P.max_static_stroke_m == pytest.approx(9.82e-6, rel=1e-3)
    assert passive_mode_hz(P) == pytest.approx(141.85, abs=0.5)


def test_valve_step_matches_eq1() -> None:
    """Flow response of the linear plant's valve to a current step vs the second-order Eq. 1."""
    dt = 1e-5
    plant = LinearPlant(P, dt)
    state = plant.initial_state()
    i0 = 1e-3
    flows = []
    for _ in range(1000):
        state = plant.step(state, i0, GROUND_AT_REST, GROUND_AT_REST)
        flows.append(state[0])
    wn, z = P.valve_natural_freq_rad_s, P.valve_damping_ratio
    t = dt * np.arange(1, 1001)
    wd = wn * math.sqrt(1 - z * z)
    ref = P.flow_gain_m3_per_s_per_a * (
        1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z / math.sqrt(1 - z * z) * np.sin(wd * t)))
    np.testing.assert_allclose(np.array(flows), ref * i0, rtol=0,
                               atol=1e-9 * P.flow_gain_m3_per_s_per_a * i0 * 1e6,
                               err_msg="valve flow does not follow Eq. 1")


@pytest.mark.parametrize("current_ma", [-1.0, 0.5, 1.0])
def test_static_stroke_per_ampere(current_ma: float) -> None:
    i = current_ma * 1e-3
    lin = LinearPlant(P, 1e-3)
    y_lin = lin.output(hold(lin, i, 400)).stroke_m
    assert y_lin == pytest.approx(P.static_stroke_m_per_a * i, rel=1e-5)
    # the nonlinear plant agrees at small current (its linearisation is the linear plant)
    nl = NonlinearPlant(P, 1e-3, 2)
    y_nl = nl.output(hold(nl, i, 400)).stroke_m
    assert y_nl == pytest.approx(y_lin, rel=0.01)


def test_typed_states_name_the_physics() -> None:
    """The named state fields at a static hold: force balance A_p P_L = K_L y on the stroke,
    the linear valve's flow all leakage (Q = K_ce P_L), the nonlinear spool at the current."""
    i, g = 1e-3, GroundSample(2e-6, 0.0, 0.0)
    lin = LinearPlant(P, 1e-3)
    s = hold(lin, i, 2000, g)
    assert isinstance(s, LinearState)
    y = s.x_machine_m - s.x_ground_m
    assert s.x_ground_m == g.x_m and s.v_ground_m_s == 0.0
    assert P.piston_area_m2 * s.load_pressure_pa == pytest.approx(
        P.load_stiffness_n_per_m * y, rel=1e-6)
    assert s.flow_m3_s == pytest.approx(
        P.flow_pressure_coeff_m3_per_s_per_pa * s.load_pressure_pa, rel=1e-6)
    assert abs(s.flow_rate_m3_s2) < 1e-9 * s.flow_m3_s * P.valve_natural_freq_rad_s
    nl = NonlinearPlant(P, 1e-3, 2)
    t = hold(nl, i, 2000, g)
    assert isinstance(t, NonlinearState)
    out = nl.output(t)
    assert (t.pressure_a_pa, t.pressure_b_pa) == (out.pressure_a_pa, out.pressure_b_pa)
    assert out.stroke_m == t.x_machine_m - t.x_ground_m
    assert P.piston_area_m2 * (t.pressure_a_pa - t.pressure_b_pa) == pytest.approx(
        P.load_stiffness_n_per_m * out.stroke_m, rel=1e-6)
    assert t.spool_a == pytest.approx(i, rel=1e-9) and abs(t.spool_rate_a_s) < 1e-9


def test_nonlinear_plant_shows_supply_pressure_limit() -> None:
    """20 mA would give 12.7 um on the linear plant; the orifice valve stops below A_p P_S/K_L."""
    nl = NonlinearPlant(P, 1e-3, 2)
    out = nl.output(hold(nl, P.valve_max_current_a, 500))
    assert out.stroke_m < P.max_static_stroke_m
    assert out.stroke_m > 0.85 * P.max_static_stroke_m
    assert P.cavitation_pressure_pa <= out.pressure_b_pa
    assert out.pressure_b_pa < out.pressure_a_pa <= P.supply_pressure_pa


def test_orifice_linearisation_gives_kq_and_kce() -> None:
    cal = ValveCalibration.from_params(P)
    ps2 = 0.5 * P.supply_pressure_pa

    def load_flow(spool: float, pl: float) -> float:
        qa, qb, _, _ = cal.chamber_flows(spool, ps2 + 0.5 * pl, ps2 - 0.5 * pl, P)
        return 0.5 * (qa - qb)

    di, dp = 1e-6, 100.0
    kq = (load_flow(di, 0.0) - load_flow(-di, 0.0)) / (2 * di)
    kce = -(load_flow(0.0, dp) - load_flow(0.0, -dp)) / (2 * dp)
    assert kq == pytest.approx(P.flow_gain_m3_per_s_per_a, rel=1e-6)
    assert kce == pytest.approx(P.flow_pressure_coeff_m3_per_s_per_pa, rel=1e-6)
    # underlap needed for the paper's K_ce at 210 bar: 2 P_S K_ce / K_Q = 30.8 mA (> 20 mA)
    assert cal.underlap_a == pytest.approx(P.valve_underlap_a, rel=0.01)


def test_orifice_regularisation() -> None:
    lam = 1e5
    g, dg = orifice(0.0, lam)
    assert g == 0.0 and dg == pytest.approx(1 / math.sqrt(lam))
    g, _ = orifice(1e8, lam)
    assert g == pytest.approx(math.sqrt(1e8), rel=1e-6)
    g_neg, _ = orifice(-1e8, lam)
    assert g_neg == -g
    h = 1.0
    for dp in (-3e5, 0.0, 2e4, 1e7):
        num = (orifice(dp + h, lam)[0] - orifice(dp - h, lam)[0]) / (2 * h)
        assert orifice(dp, lam)[1] == pytest.approx(num, rel=1e-5)


def test_passive_transmissibility_closed_form_and_eq15() -> None:
    f = np.geomspace(0.5, 400, 300)
    resp = loop_response(P, None, S, 2000.0, f)
    exact = passive_closed_form(P, f)
    # Hermite ground hold: error ~ (w dt)^4 / 720, 0.35 % at 400 Hz and 2 kHz
    np.testing.assert_allclose(resp.passive, exact, rtol=5e-3,
                               err_msg="sampled passive response vs closed form")
    # Eq. 15 (no hydraulics): the oil adds only A_p^2/K_ce = 1414 N s/m of damping
    s = 2j * np.pi * f
    c = P.total_damping_n_s_per_m
    eq15 = (c * s + P.load_stiffness_n_per_m) / (P.mass_kg * s * s + c * s
                                                 + P.load_stiffness_n_per_m)
    off_peak = np.abs(f - 142) > 30
    np.testing.assert_allclose(np.abs(exact[off_peak]), np.abs(eq15[off_peak]), rtol=5e-3)
    fine = np.linspace(135.0, 150.0, 3000)
    sf = 2j * np.pi * fine
    eq15_fine = (c * sf + P.load_stiffness_n_per_m) / (P.mass_kg * sf * sf + c * sf
                                                       + P.load_stiffness_n_per_m)
    ratio = np.max(np.abs(eq15_fine)) / np.max(np.abs(passive_closed_form(P, fine)))
    extra = P.piston_area_m2 ** 2 / P.flow_pressure_coeff_m3_per_s_per_pa
    assert ratio == pytest.approx((c + extra) / c, rel=0.01)


def test_zero_ground_motion_gives_zero_machine_motion() -> None:
    quiet = GroundMotion(())
    for kind in ("linear", "nonlinear"):
        run = simulate(quiet, 0.3, 1000.0, P, ControllerParams(), S, kind)  # type: ignore[arg-type]
        assert np.max(np.abs(run.machine_m)) == 0.0
        assert np.max(np.abs(run.current_a)) == 0.0


@pytest.mark.parametrize("kind", ["linear", "nonlinear"])
def test_closed_loop_matches_radau(kind: str) -> None:
    """Sampled integrators vs solve_ivp(Radau, rtol=1e-8) on the same closed loop.

    The amplitude keeps the valve within its linear range and the pressures away from the
    clamps, so both integrate identical equations; error < 1 % of the response RMS.
    """
    ground = GroundMotion((Sines((3e-6, 0.5e-6), (20.0, 55.0)),), 0.05)
    ctrl = ControllerParams()
    run = simulate(ground, 0.25, 1000.0, P, ctrl, S, kind)  # type: ignore[arg-type]
    _, xm, y = radau_closed_loop(ground, 0.25, 1000.0, P, ctrl, S, kind)  # type: ignore[arg-type]
    for name, ours, ref in (("machine", run.machine_m, xm), ("stroke", run.stroke_m, y)):
        err = np.sqrt(np.mean((ours - ref) ** 2)) / np.sqrt(np.mean(ref ** 2))
        assert err < 0.01, f"{kind} {name}: RMS error {err:.2%} of response RMS vs Radau"


def test_pressures_stay_physical_under_violent_input() -> None:
    """Bang-bang current at the mode frequency with a large ground motion: pressures stay in
    [cavitation, supply], the stroke within the end stops, nothing goes NaN."""
    nl = NonlinearPlant(with_changes(P, bulk_modulus_pa=1e9), 1e-3, 2)
    ground = GroundMotion((Sines((150e-6,), (40.0,)),), 0.0)
    t = np.arange(801) * 1e-3
    gx, gv, ga = ground.evaluate(t)
    state = nl.initial_state()
    for k in range(800):
        i = P.valve_max_current_a * (1 if (k // 3) % 2 else -1)
        state = nl.step(state, i, GroundSample(gx[k], gv[k], ga[k]),
                        GroundSample(gx[k + 1], gv[k + 1], ga[k + 1]))
        out = nl.output(state)
        assert all(math.isfinite(v) for v in state)
        assert P.cavitation_pressure_pa <= out.pressure_a_pa <= P.supply_pressure_pa
        assert P.cavitation_pressure_pa <= out.pressure_b_pa <= P.supply_pressure_pa
        assert abs(out.stroke_m) <= P.stroke_limit_m * (1 + 1e-12)
