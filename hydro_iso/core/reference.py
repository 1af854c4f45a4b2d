"""Independent reference: the same closed loop with the plant integrated by scipy's Radau.

Used by the tests and the benchmark to check the fast sampled integrators.  The plant equations
are :meth:`NonlinearPlant.derivatives` (no pressure clamps, no end stops: use it where neither
engages) or the continuous linear matrices; the ground enters as the exact analytic motion.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy.integrate import solve_ivp

from hydro_iso.core.arrays import FloatArray
from hydro_iso.core.command import ControllerStep
from hydro_iso.core.control import Accelerometer
from hydro_iso.core.ground import GroundMotion
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams
from hydro_iso.core.plant import GroundSample, NonlinearPlant, continuous_matrices


def radau_closed_loop(ground: GroundMotion, duration_s: float, rate_hz: float,
                      plant_params: PlantParams, ctrl: ControllerParams | None,
                      sensor: SensorParams, plant_kind: Literal["linear", "nonlinear"],
                      rtol: float = 1e-8) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Returns (t_s, machine_m, stroke_m) at the sample instants, like :func:`simulate`."""
    dt = 1.0 / rate_hz
    n = round(duration_s * rate_hz)
    t = np.arange(n + 1) * dt
    gx, gv, ga = ground.evaluate(t)
    accel = Accelerometer(sensor, dt)
    step = ControllerStep(plant_params, ctrl, sensor, dt)
    if plant_kind == "nonlinear":
        nl = NonlinearPlant(plant_params, dt, 1)
        x = np.array(nl.initial_state(GroundSample(gx[0], gv[0], ga[0]))[:6])

        def rhs(tt: float, xx: FloatArray, i_a: float) -> FloatArray:
            g = ground.evaluate(tt)
            return nl.derivatives(xx, i_a, GroundSample(float(g[0][0]), float(g[1][0]), 0.0))

        def stroke(xx: FloatArray, k: int) -> float:
            return float(xx[4] - gx[k])

        xm_index = 4
        atol = np.array([1e-6, 1e-3, 1.0, 1.0, 1e-12, 1e-10])
    else:
        A, B = continuous_matrices(plant_params)
        x = np.array([0.0, 0.0, 0.0, gx[0], 0.0])

        def rhs(tt: float, xx: FloatArray, i_a: float) -> FloatArray:
            g = ground.evaluate(tt)
            out: FloatArray = A @ xx + B @ np.array([i_a, g[0][0], g[1][0]])
            return out

        def stroke(xx: FloatArray, k: int) -> float:
            return float(xx[3] - gx[k])

        xm_index = 3
        atol = np.array([1e-9, 1e-6, 1.0, 1e-12, 1e-10])
    machine = np.zeros(n)
    strokes = np.zeros(n)
    held = 0.0
    for k in range(n):
        machine[k] = x[xm_index]
        strokes[k] = stroke(x, k)
        new = step.update(accel.update(float(ga[k])), strokes[k])
        sol = solve_ivp(rhs, (t[k], t[k + 1]), x, method="Radau", rtol=rtol, atol=atol,
                        args=(held,))
        x = sol.y[:, -1]
        held = new
    return t[:n], machine, strokes
