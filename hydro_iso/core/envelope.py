"""What the actuator can cancel: current, load pressure and stroke against ground amplitude and
frequency, the isolation reached and the limit that binds.

Limits (nonlinear plant, Eqs. 2-8): the valve current (+-20 mA), the load pressure the valve can
hold against the membrane spring (the blocked-port pressure of the underlapped valve at full
current, about 0.91 P_S, not P_S), the +-100 um end stops.
"""

from __future__ import annotations

import math

import scipy.optimize

from hydro_iso.core.params import PlantParams
from hydro_iso.core.plant import ValveCalibration, orifice


def blocked_load_pressure_pa(prm: PlantParams, current_a: float) -> float:
    """Load pressure P_a - P_b with both ports blocked (no flow) at a held spool ``current_a``.

    The calibrated valve is underlapped by u = 2 P_S K_ce / K_Q (equivalent amperes), so all
    four edges stay open and the pressure it can hold is below P_S: in the turbulent limit
    (p_lam -> 0) P_L / P_S = 2 u i / (u^2 + i^2) for |i| <= u (0.913 at 20 mA).  Chamber B
    mirrors chamber A (P_b = P_S - P_a), so one root in P_a gives it.
    """
    cal = ValveCalibration.from_params(prm)
    u, i = cal.underlap_a, max(-cal.underlap_a, min(cal.underlap_a, current_a))
    ps, lam = prm.supply_pressure_pa, prm.laminar_pressure_pa
    if i == 0.0:
        return 0.0

    def flow_a(pa: float) -> float:
        return (u + i) * orifice(ps - pa, lam)[0] - (u - i) * orifice(pa, lam)[0]

    pa = scipy.optimize.brentq(flow_a, 0.0, ps, xtol=1e-6 * ps)
    return float(2.0 * pa - ps)


def blocked_pressure_turbulent_pa(prm: PlantParams, current_a: float) -> float:
    """The closed form 2 u i / (u^2 + i^2) P_S of :func:`blocked_load_pressure_pa`."""
    u = prm.valve_underlap_a
    i = max(-u, min(u, current_a))
    return 2.0 * u * i / (u * u + i * i) * prm.supply_pressure_pa if i else 0.0


def max_static_stroke_m(prm: PlantParams) -> float:
    """The most the valve at full current deflects the membrane spring quasi-statically:
    A_p P_L,blocked(i_max) / K_L (8.96 um for the defaults; A_p P_S / K_L = 9.8 um is the bound
    of a critically centred valve)."""
    return (prm.piston_area_m2 * blocked_load_pressure_pa(prm, prm.valve_max_current_a)
            / prm.load_stiffness_n_per_m)


def _finite(x: float) -> float:
    return x if math.isfinite(x) else math.nan
