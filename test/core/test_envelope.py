"""Feasibility: the blocked-port pressure cap and the envelope map against closed forms."""

from __future__ import annotations

import pytest

from hydro_iso.core.envelope import (
    blocked_load_pressure_pa,
    blocked_pressure_turbulent_pa,
    max_static_stroke_m,
)
from hydro_iso.core.params import PlantParams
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
