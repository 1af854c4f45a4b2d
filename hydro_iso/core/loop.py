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
from typing import Any

import numpy as np

from hydro_iso.core.arrays import FloatArray
from hydro_iso.core.command import (
    GROUND_QUEUE_DEPTH,
    QUEUE_DEPTH,
    SupervisedController,
    Supervision,
    sample_stamp_ns,
)
from hydro_iso.core.control import PID, Accelerometer
from hydro_iso.core.damping import MachineAccelParams, machine_accel
from hydro_iso.core.damping import enabled as damping_enabled
from hydro_iso.core.ground import GroundMotion
from hydro_iso.core.injection import Fault, FaultPlan
from hydro_iso.core.isolation import ac_rms, isolation_pct_from_rms
from hydro_iso.core.params import (
    ControllerParams,
    PlantParams,
    SensorParams,
    check_rate,
    with_changes,
)
from hydro_iso.core.plant import GroundSample, PlantKind, make_plant
from hydro_iso.core.watchdog import WATCHDOG_RAMP_S, WATCHDOG_TIMEOUT_S, CommandHold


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
             plant_kind: PlantKind = "linear", substeps: int = 2,
             faults: tuple[Fault, ...] | list[Fault] = (),
             supervision: Supervision | None = None,
             watchdog_timeout_s: float = WATCHDOG_TIMEOUT_S,
             watchdog_ramp_s: float = WATCHDOG_RAMP_S,
             machine_sensor: SensorParams | None = None) -> SimResult:
    """Run the closed loop offline (``ctrl=None``: passive mount, zero valve current).

    Sample k is stamped k / rate; the controller is a :class:`SupervisedController` fed as the
    lockstep nodes feed it (ground sample k, then feedback sample k).  ``faults``
    (:mod:`hydro_iso.core.injection`) change which samples reach it, when, and which
    processes run; with faults the valve current goes through the realtime plant's
    :class:`~hydro_iso.core.watchdog.CommandHold` (``watchdog_timeout_s``, ``watchdog_ramp_s``;
    a new one per plant process), so a stalled or dead controller trips and ramps to 0 A, and
    the commands resume bumplessly, as on the node.  Without faults the plant applies the
    command answering the previous sample, as in lockstep.  With active damping
    (``ctrl.damping_gain_v_per_m_s2``) the controller also gets the machine acceleration
    through ``machine_sensor`` (default: the plant node's default machine accelerometer,
    ideal)."""
    check_rate(rate_hz, plant_params)
    dt = 1.0 / rate_hz
    # offline, the ground is sampled at the loop rate
    sensor = with_changes(sensor, accel_rate_hz=rate_hz)
    n = round(duration_s * rate_hz)
    t = np.arange(n + 1) * dt
    gx, gv, ga = ground.evaluate(t)
    plant = make_plant(plant_kind, plant_params, dt, substeps)
    accel = Accelerometer(sensor, dt)
    damped = damping_enabled(ctrl)
    maccel = Accelerometer(machine_sensor or MachineAccelParams().sensor(), dt)
    macc: dict[int, float] = {}  # feedback stamp -> measured machine acceleration
    plan = FaultPlan(faults, rate_hz)

    def new_controller() -> SupervisedController:
        return SupervisedController(plant_params, ctrl, sensor, supervision)

    period_ns = sample_stamp_ns(1, rate_hz)

    def new_hold(first_stamp_ns: int) -> CommandHold:  # a plant process's, from its start
        h = CommandHold(period_ns, watchdog_timeout_s * rate_hz, watchdog_ramp_s,
                        plant_params.valve_max_current_a)
        h.start_run(first_stamp_ns)
        return h

    ctl: SupervisedController | None = None if 0 in plan.absent else new_controller()
    state = plant.initial_state(GroundSample(float(gx[0]), float(gv[0]), float(ga[0])))
    rows: list[tuple[float, ...]] = []
    append = rows.append
    latest_a = 0.0  # the newest command the plant has received
    gxl, gvl, gal = gx.tolist(), gv.tolist(), ga.tolist()
    measured: list[float] = []
    g_in: dict[int, list[tuple[int, float]]] = {}  # delivery period -> ground samples
    held_g: list[tuple[int, float]] = []  # queued while the controller is stopped
    held_f: list[tuple[int, float]] = []
    # delay-command: period -> commands (current, arrival, answered stamp) reaching the plant
    in_flight: dict[int, list[tuple[float, int, int]]] = {}
    g_next = GroundSample(gxl[0], gvl[0], gal[0])
    if not plan.faults and ctl is not None:  # the fault-free loop: the same calls, fewer checks
        for k in range(n):
            g_now = g_next
            g_next = GroundSample(gxl[k + 1], gvl[k + 1], gal[k + 1])
            stamp = sample_stamp_ns(k, rate_hz)
            applied_a = latest_a
            out = plant.output(state)
            ctl.ground(stamp, accel.update(g_now.a_m_s2))
            answer = ctl.feedback(stamp, out.stroke_m, stamp,
                                  maccel.update(machine_accel(plant_params, out))
                                  if damped else None)
            if answer is not None:
                latest_a = answer
            append((ctl.command_v, ctl.feedback_v, ctl.output_v, applied_a, out.stroke_m,
                    out.x_machine_m, out.v_machine_m_s, out.pressure_a_pa, out.pressure_b_pa,
                    out.force_n, out.at_end_stop, ctl.saturated))
            state = plant.step(state, applied_a, g_now, g_next)
        n_faulty = 0
    else:
        n_faulty = n
    hold = new_hold(0)
    for k in range(n_faulty):
        g_now = g_next
        g_next = GroundSample(gxl[k + 1], gvl[k + 1], gal[k + 1])
        stamp = sample_stamp_ns(k, rate_hz)
        if k in plan.plant_starts:  # a new plant process: from rest on the moving ground
            state = plant.initial_state(g_now)
            hold = new_hold(stamp)
        plant_up = k not in plan.plant_down
        # the hold latches what arrived before this sample; commands arrive mid-period
        applied_a = hold.latch(stamp) if plant_up else 0.0
        delay = plan.command_delay(k)
        arrival_ns = stamp + period_ns // 2 + delay * period_ns
        out = plant.output(state)
        measured.append(accel.update(g_now.a_m_s2))
        value = measured[plan.frozen_source(k)]
        for d in plan.ground_delivery(k):
            g_in.setdefault(d, []).append((stamp, value))
        ground_now = g_in.pop(k, [])
        feedback_now = [(stamp, out.stroke_m)] if plant_up else []
        if damped and plant_up:
            macc[stamp] = maccel.update(machine_accel(plant_params, out))
        if k in plan.controller_starts:
            ctl = new_controller()
            held_g, held_f = [], []
        if k in plan.absent:
            ctl = None
        elif k in plan.stalled:
            held_g += ground_now
            held_f += feedback_now
        elif ctl is not None:
            if held_g or held_f:  # the stall is over: the newest samples of each queue
                ground_now = held_g[-GROUND_QUEUE_DEPTH:] + ground_now
                feedback_now = held_f[-QUEUE_DEPTH:] + feedback_now
                held_g, held_f = [], []
            if len(ground_now) == 1 and len(feedback_now) == 1:
                ctl.ground(*ground_now[0])
                answer = ctl.feedback(*feedback_now[0], stamp, macc.pop(feedback_now[0][0], None))
                if answer is not None:
                    in_flight.setdefault(k + delay, []).append(
                        (answer, arrival_ns, feedback_now[0][0]))
            else:  # in stamp order, a ground sample before the feedback of its stamp
                msgs = sorted([(s, 0, v) for s, v in ground_now]
                              + [(s, 1, v) for s, v in feedback_now])
                for s, kind, v in msgs:
                    if kind == 0:
                        ctl.ground(s, v)
                    else:
                        answer = ctl.feedback(s, v, stamp, macc.pop(s, None))
                        if answer is not None:
                            in_flight.setdefault(k + delay, []).append((answer, arrival_ns, s))
            ctl.check(stamp)
            ctl.drain_events()
        # what reaches the plant in this period (latched at the next sample instant)
        for answer, arrival, answers in in_flight.pop(k, []):
            hold.command(answer, arrival, answers)
        if ctl is None:
            append((0.0, 0.0, 0.0, applied_a, out.stroke_m, out.x_machine_m, out.v_machine_m_s,
                    out.pressure_a_pa, out.pressure_b_pa, out.force_n, out.at_end_stop, False))
        else:
            append((ctl.command_v, ctl.feedback_v, ctl.output_v, applied_a, out.stroke_m,
                    out.x_machine_m, out.v_machine_m_s, out.pressure_a_pa, out.pressure_b_pa,
                    out.force_n, out.at_end_stop, ctl.saturated))
        state = plant.step(state, applied_a, g_now, g_next)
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


def summarize(run: SimResult, passive: SimResult, plant: PlantParams, steady_start_s: float
              ) -> Summary:
    """Isolation = 100 (1 - RMS(controlled machine) / RMS(uncontrolled machine)) over the
    steady-state window t >= ``steady_start_s`` (means removed), same ground for both runs.

    ``stable`` (a time-domain judgement, beside the closed-loop poles): finite, not growing over
    the window, at most twice the passive motion, and not a limit cycle against the current
    limit (more motion than passive while the valve is saturated over half the time).
    """
    w = run.t_s >= steady_start_s
    rc, ru = ac_rms(run.machine_m[w]), ac_rms(passive.machine_m[w])
    finite = bool(np.all(np.isfinite(run.machine_m)))
    # stable: finite, and the machine motion does not grow over the steady window
    half = int(w.sum()) // 2
    tail = run.machine_m[w]
    growing = half > 10 and ac_rms(tail[half:]) > 2.0 * ac_rms(tail[:half]) + 1e-12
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
        isolation_pct=isolation_pct_from_rms(rc, ru) if stable else math.nan,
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
