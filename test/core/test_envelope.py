"""Feasibility: the blocked-port pressure cap and the envelope map against closed forms."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hydro_iso.cli import main
from hydro_iso.core.envelope import (
    blocked_load_pressure_pa,
    blocked_pressure_turbulent_pa,
    envelope,
    max_static_stroke_m,
)
from hydro_iso.core.lti import report
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams
from hydro_iso.core.plant import GROUND_AT_REST, NonlinearPlant

P = PlantParams()


def test_blocked_pressure_closed_form_and_the_nonlinear_plant() -> None:
    pb = blocked_load_pressure_pa(P, 0.020)
    # turbulent closed form 2 u i / (u^2 + i^2) P_S; the 1 bar laminar regularisation moves it
    # by less than p_lam / P_S
    assert pb == pytest.approx(blocked_pressure_turbulent_pa(P, 0.020),
                               rel=P.laminar_pressure_pa / P.supply_pressure_pa)
    assert pb / P.supply_pressure_pa == pytest.approx(0.913, abs=0.001)
    # the nonlinear plant holding 20 mA settles where the ports carry no flow: stroke
    # A_p P_L / K_L (the ~9 um cap; not A_p P_S / K_L = 9.8 um)
    plant = NonlinearPlant(P, 1e-3, 4)
    state = plant.initial_state()
    for _ in range(400):
        state = plant.step(state, 0.020, GROUND_AT_REST, GROUND_AT_REST)
    out = plant.output(state)
    assert out.stroke_m == pytest.approx(max_static_stroke_m(P), rel=1e-3)
    assert out.pressure_a_pa - out.pressure_b_pa == pytest.approx(pb, rel=1e-3)
    assert max_static_stroke_m(P) < P.max_static_stroke_m


def test_envelope_against_the_hand_computed_needs(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    env = envelope(P, ControllerParams(), SensorParams(), 1000.0,
                   np.array([1.0, 5.0, 20.0, 142.0]), np.array([1e-6, 10e-6, 20e-6]))
    # far below the mode the stroke must cancel the ground: i = x / (K_Q A_p / (K_ce K_L)) and
    # P_L = K_L x / A_p (docs/controller.md: 20 um needs 31.4 mA and 428 bar)
    i_static = 20e-6 / P.static_stroke_m_per_a
    p_static = 20e-6 * P.load_stiffness_n_per_m / P.piston_area_m2
    assert env.current_a[2, 0] == pytest.approx(i_static, rel=0.01)
    assert env.load_pressure_pa[2, 0] == pytest.approx(p_static, rel=0.01)
    assert env.stroke_m[2, 0] == pytest.approx(20e-6, rel=0.01)
    # the binding limit is the largest need / limit: pressure (430/192) before current (31/20)
    assert env.binding[2][0] == "pressure" and env.binding[0][0] == ""
    # where nothing binds the isolation is the transmissibility's; none where a limit binds
    rep = report(P, ControllerParams(), SensorParams(), 1000.0)
    assert env.isolation_pct[0, 1] == pytest.approx(rep.iso_pct_at["5"], abs=1e-6)
    assert np.isnan(env.isolation_pct[2, 1])
    # the cap near 9 um: 8 um at 5 Hz is feasible, 10 um is not (pressure)
    assert env.usage["pressure"][1, 1] > 1.0
    png = tmp_path / "env.png"
    assert main(["envelope", "--freqs", "1", "200", "12", "--amplitudes", "1e-7", "5e-5", "10",
                 "--plot", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["limits"]["pressure"] == pytest.approx(blocked_load_pressure_pa(P, 0.02))
    assert png.stat().st_size > 10_000
    assert main(["envelope", "--freqs", "1", "600", "5"]) == 2
    assert "Nyquist" in capsys.readouterr().err
