"""What the actuator can cancel: current, load pressure and stroke against ground amplitude and
frequency, the isolation reached and the limit that binds.

Limits (nonlinear plant, Eqs. 2-8): the valve current (+-20 mA), the load pressure the valve can
hold against the membrane spring (the blocked-port pressure of the underlapped valve at full
current, about 0.91 P_S, not P_S), the +-100 um end stops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.optimize

from hydro_iso.core.arrays import FloatArray
from hydro_iso.core.control import controller_tf, eval_poly
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams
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


LIMITS = ("current", "pressure", "stroke")


@dataclass(frozen=True)
class Envelope:
    """Steady-state needs of the linear closed loop to isolate a ground sine, per amplitude x
    frequency: peak current [A], load pressure [Pa] and stroke [m], their ratios to the limits,
    the binding limit ("" where none binds) and the linear isolation (NaN where a limit binds:
    the loop saturates there and the linear figure does not hold)."""

    freq_hz: FloatArray
    amplitude_m: FloatArray
    current_a: FloatArray  # (A, F)
    load_pressure_pa: FloatArray
    stroke_m: FloatArray
    usage: dict[str, FloatArray]  # limit -> need / limit, (A, F)
    binding: list[list[str]]
    isolation_pct: FloatArray
    limits: dict[str, float]

    def to_json(self) -> dict[str, Any]:
        return {"freq_hz": self.freq_hz.tolist(), "amplitude_m": self.amplitude_m.tolist(),
                "current_a": self.current_a.tolist(),
                "load_pressure_pa": self.load_pressure_pa.tolist(),
                "stroke_m": self.stroke_m.tolist(),
                "usage": {k: v.tolist() for k, v in self.usage.items()},
                "binding": self.binding, "isolation_pct": self.isolation_pct.tolist(),
                "limits": self.limits}


def envelope(prm: PlantParams, ctrl: ControllerParams, sensor: SensorParams, rate_hz: float,
             freq_hz: FloatArray, amplitude_m: FloatArray) -> Envelope:
    """Per unit ground motion the loop needs i = D z^-1 [C_e (u_c - K_tp y) + C_ff u_c] (the
    same polynomials the analysis and the nodes use), P_L from the plant's pressure response to
    i and to the ground, and the stroke y = T - 1; all scale with the amplitude (linear)."""
    from hydro_iso.core.identify import _frf
    from hydro_iso.core.lti import loop_response, sensor_chain

    f = np.asarray(freq_hz, dtype=float)
    amp = np.asarray(amplitude_m, dtype=float)
    dt = 1.0 / rate_hz
    resp = loop_response(prm, ctrl, sensor, rate_hz, f)
    y = resp.transmissibility - 1.0
    uc = sensor_chain(prm, sensor, rate_hz, f)
    zinv = np.exp(-2j * math.pi * f * dt)
    (eb, ea), (fb, fa) = controller_tf(ctrl, dt)
    ce = eval_poly(eb, zinv) / eval_poly(ea, zinv)
    cff = eval_poly(fb, zinv) / eval_poly(fa, zinv)
    i = prm.valve_driver_a_per_v * zinv * (ce * (uc - prm.transducer_v_per_m * y) + cff * uc)
    h = _frf(prm, rate_hz, f)
    p = h[1] * i + h[3]
    lim = {"current": min(prm.valve_max_current_a,
                          prm.valve_input_limit_v * prm.valve_driver_a_per_v,
                          ctrl.output_limit_v * prm.valve_driver_a_per_v),
           "pressure": blocked_load_pressure_pa(prm, prm.valve_max_current_a),
           "stroke": prm.stroke_limit_m}
    need = {"current": amp[:, None] * np.abs(i)[None, :],
            "pressure": amp[:, None] * np.abs(p)[None, :],
            "stroke": amp[:, None] * np.abs(y)[None, :]}
    usage = {k: need[k] / lim[k] for k in LIMITS}
    stack = np.stack([usage[k] for k in LIMITS])
    worst = np.argmax(stack, axis=0)
    binding = [[LIMITS[worst[a, j]] if stack[worst[a, j], a, j] > 1.0 else ""
                for j in range(f.size)] for a in range(amp.size)]
    iso = np.where(stack.max(axis=0) <= 1.0,
                   100.0 * (1.0 - np.abs(resp.transmissibility))[None, :], math.nan)
    return Envelope(f, amp, need["current"], need["pressure"], need["stroke"], usage, binding,
                    iso, lim)
