"""The closed loop as one sequence of step functions, run offline in one Python loop.

The same steps run in the ROS nodes (ground emulator -> controller -> plant):

at sample k (t_k = k T):
  1. the plant reports its output at t_k (stroke, pressures, ...);
  2. the ground sensor samples the ground acceleration at t_k;
  3. the controller computes u_v[k] from the ground sample and the stroke;
  4. the plant advances from t_k to t_{k+1} with the current of the PREVIOUS command
     u_v[k-1] held (one sample of computation delay, as on hardware).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np

from hydro_iso.core.control import PID, Accelerometer, CommandGenerator
from hydro_iso.core.ground import GroundMotion
from hydro_iso.core.params import (
    ControllerParams,
    PlantParams,
    SensorParams,
    check_rate,
    with_changes,
)
from hydro_iso.core.plant import GroundSample, LinearPlant, NonlinearPlant, Plant

FloatArray = np.ndarray
PlantKind = Literal["linear", "nonlinear"]


def make_plant(kind: PlantKind, params: PlantParams, dt_s: float, substeps: int = 2) -> Plant:
    if kind == "linear":
        return LinearPlant(params, dt_s)
    if kind == "nonlinear":
        return NonlinearPlant(params, dt_s, substeps)
    raise ValueError(f"plant kind {kind!r}: expected 'linear' or 'nonlinear'")


class ControllerStep:
    """What the controller node does per feedback sample: command generator -> PID -> current.

    The accelerometer model runs where the sensor is (the ground emulator); this step takes the
    measured acceleration.
    """

    def __init__(self, plant: PlantParams, ctrl: ControllerParams | None, sensor: SensorParams,
                 dt_s: float) -> None:
        """``dt_s`` is the control period; the command generator runs at the sensor's own
        ``accel_rate_hz``, once per ground sample (:meth:`update_ground`)."""
        self.plant = plant
        self.cmdgen = CommandGenerator(sensor, plant.transducer_v_per_m,
                                       1.0 / sensor.accel_rate_hz)
        self.pid = PID(ctrl, dt_s) if ctrl is not None else None
        self.command_v = 0.0
        self.feedback_v = 0.0
        self.output_v = 0.0

    def update(self, measured_accel_m_s2: float, stroke_m: float) -> float:
        """Returns the valve current [A] to apply from the next sample on."""
        self.update_ground(measured_accel_m_s2)
        return self.update_feedback(stroke_m)

    def update_ground(self, measured_accel_m_s2: float) -> float:
        """One ground-sensor sample [m/s^2] -> command u_c [V]; call once per sensor sample
        (the command generator double-integrates, so a repeated or skipped sample drifts)."""
        self.command_v = self.cmdgen.update(measured_accel_m_s2)
        return self.command_v

    def update_feedback(self, stroke_m: float) -> float:
        """One feedback sample: PID on the newest command; returns the valve current [A] to
        apply from the next sample on."""
        self.feedback_v = self.plant.transducer_v_per_m * stroke_m
        if self.pid is None:
            self.output_v = 0.0
        else:
            self.output_v = self.pid.update(self.command_v, self.feedback_v)
        return self.plant.valve_driver_a_per_v * self.output_v


@dataclass(frozen=True)
class SimResult:
    """Sampled signals of one closed-loop run (index k = sample at t_k)."""

    t_s: FloatArray
    ground_m: FloatArray
    ground_velocity_m_s: FloatArray
    ground_accel_m_s2: FloatArray
    command_v: FloatArray
    feedback_v: FloatArray
    output_v: FloatArray
    current_a: FloatArray  # current applied during [t_k, t_k+1]
    stroke_m: FloatArray
    machine_m: FloatArray
    machine_velocity_m_s: FloatArray
    pressure_a_pa: FloatArray
    pressure_b_pa: FloatArray
    force_n: FloatArray
    at_end_stop: FloatArray
    pid_saturated: FloatArray
    rate_hz: float

    @property
    def load_pressure_pa(self) -> FloatArray:
        out: FloatArray = self.pressure_a_pa - self.pressure_b_pa
        return out

    def arrays(self) -> dict[str, Any]:
        return {k: v for k, v in asdict(self).items() if isinstance(v, np.ndarray)}


def simulate(ground: GroundMotion, duration_s: float, rate_hz: float, plant_params: PlantParams,
             ctrl: ControllerParams | None, sensor: SensorParams,
             plant_kind: PlantKind = "linear", substeps: int = 2) -> SimResult:
    """Run the closed loop offline (``ctrl=None``: passive mount, zero valve current)."""
    check_rate(rate_hz, plant_params)
    dt = 1.0 / rate_hz
    # offline, the ground is sampled at the loop rate
    sensor = with_changes(sensor, accel_rate_hz=rate_hz)
    n = round(duration_s * rate_hz)
    t = np.arange(n + 1) * dt
    gx, gv, ga = ground.evaluate(t)
    plant = make_plant(plant_kind, plant_params, dt, substeps)
    accel = Accelerometer(sensor, dt)
    step = ControllerStep(plant_params, ctrl, sensor, dt)
    state = plant.initial_state(GroundSample(float(gx[0]), float(gv[0]), float(ga[0])))
    rows: list[tuple[float, ...]] = []
    append = rows.append
    held_a = 0.0
    gxl, gvl, gal = gx.tolist(), gv.tolist(), ga.tolist()
    g_next = GroundSample(gxl[0], gvl[0], gal[0])
    for k in range(n):
        g_now = g_next
        g_next = GroundSample(gxl[k + 1], gvl[k + 1], gal[k + 1])
        out = plant.output(state)
        new_a = step.update(accel.update(g_now.a_m_s2), out.stroke_m)
        append((step.command_v, step.feedback_v, step.output_v, held_a, out.stroke_m,
                out.x_machine_m, out.v_machine_m_s, out.pressure_a_pa, out.pressure_b_pa,
                out.force_n, out.at_end_stop,
                step.pid.saturated if step.pid is not None else False))
        state = plant.step(state, held_a, g_now, g_next)
        held_a = new_a
    cols = np.array(rows, dtype=float).reshape(n, 12).T
    c = list(cols)
    return SimResult(t[:n], gx[:n], gv[:n], ga[:n], command_v=c[0], feedback_v=c[1],
                     output_v=c[2], current_a=c[3], stroke_m=c[4], machine_m=c[5],
                     machine_velocity_m_s=c[6], pressure_a_pa=c[7], pressure_b_pa=c[8],
                     force_n=c[9], at_end_stop=c[10], pid_saturated=c[11], rate_hz=rate_hz)


@dataclass(frozen=True)
class Summary:
    """The figures ``hydro-iso simulate`` reports."""

    isolation_pct: float
    rms_controlled_m: float
    rms_uncontrolled_m: float
    max_stroke_m: float
    max_current_a: float
    max_load_pressure_pa: float
    saturated: dict[str, float]  # limit -> fraction of steady-state samples at that limit
    stable: bool
    steady_start_s: float

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def rms(x: FloatArray) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean((x - x.mean()) ** 2))) if x.size else math.nan


def summarize(run: SimResult, passive: SimResult, plant: PlantParams, steady_start_s: float
              ) -> Summary:
    """Isolation = 100 (1 - RMS(controlled machine) / RMS(uncontrolled machine)) over the
    steady-state window t >= ``steady_start_s`` (means removed), same ground for both runs.

    ``stable`` (a time-domain judgement, beside the closed-loop poles): finite, not growing over
    the window, at most twice the passive motion, and not a limit cycle against the current
    limit (more motion than passive while the valve is saturated over half the time).
    """
    w = run.t_s >= steady_start_s
    rc, ru = rms(run.machine_m[w]), rms(passive.machine_m[w])
    finite = bool(np.all(np.isfinite(run.machine_m)))
    # stable: finite, and the machine motion does not grow over the steady window
    half = int(w.sum()) // 2
    tail = run.machine_m[w]
    growing = half > 10 and rms(tail[half:]) > 2.0 * rms(tail[:half]) + 1e-12
    at_stop = run.at_end_stop[w] > 0.5
    cur_lim = plant.valve_input_limit_v * plant.valve_driver_a_per_v
    sat = {
        "stroke": float(np.mean(at_stop | (np.abs(run.stroke_m[w])
                                           >= plant.stroke_limit_m * (1 - 1e-9)))),
        "current": float(np.mean(np.abs(run.current_a[w]) >= cur_lim * (1 - 1e-9))),
        "pressure": float(np.mean(
            (np.maximum(run.pressure_a_pa[w], run.pressure_b_pa[w])
             >= plant.supply_pressure_pa * (1 - 1e-6))
            | (np.minimum(run.pressure_a_pa[w], run.pressure_b_pa[w])
               <= plant.cavitation_pressure_pa * (1 - 1e-6)))),
    }
    stable = (finite and not growing and rc <= 2.0 * ru + 1e-12
              and not (rc > ru and sat["current"] > 0.5))
    return Summary(
        # no isolation figure for an unstable loop (NaN; the RMS figures stay)
        isolation_pct=100.0 * (1.0 - rc / ru) if ru > 0 and stable else math.nan,
        rms_controlled_m=rc, rms_uncontrolled_m=ru,
        max_stroke_m=float(np.max(np.abs(run.stroke_m))),
        max_current_a=float(np.max(np.abs(run.current_a))),
        max_load_pressure_pa=float(np.max(np.abs(run.load_pressure_pa))),
        saturated=sat,
        stable=stable,
        steady_start_s=steady_start_s,
    )


def command_step(plant_params: PlantParams, ctrl: ControllerParams, rate_hz: float,
                 duration_s: float, step_v: float, plant_kind: PlantKind = "linear"
                 ) -> tuple[FloatArray, FloatArray]:
    """Feedback u_f [V] after a step of ``step_v`` in the command u_c at t = 0 (no ground
    motion): the tracking step response whose figures the paper lists in Tab. 2."""
    dt = 1.0 / rate_hz
    n = round(duration_s * rate_hz)
    plant = make_plant(plant_kind, plant_params, dt)
    pid = PID(ctrl, dt)
    state = plant.initial_state()
    rest = GroundSample(0.0, 0.0, 0.0)
    held = 0.0
    fb = np.zeros(n)
    for k in range(n):
        fb[k] = plant_params.transducer_v_per_m * plant.output(state).stroke_m
        out_v = pid.update(step_v, fb[k])
        state = plant.step(state, held, rest, rest)
        held = plant_params.valve_driver_a_per_v * out_v
    return np.arange(n) * dt, fb
