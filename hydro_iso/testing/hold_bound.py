"""What a held valve command can do to the stroke: the physics behind the watchdog defaults.

The plant holds the newest command (as a DAC and a valve driver do) until the watchdog
timeout.  Whether that is safe depends on where a held current can drive the stroke: this
module answers it from the plant models of :mod:`hydro_iso.core.plant` (linear and nonlinear),
with no ROS, so the README's figures and ``test/faults/test_hold_bound.py`` come from one place.

* :func:`static_stroke_m`: the stroke a current settles at (closed form for the linear plant:
  K_Q A_p i / (K_ce K_L); the nonlinear one is bounded by A_p P_S / K_L, the most the supply
  pressure can deflect the membrane spring).
* :func:`held_current_peaks`: from states of a normal closed-loop run (case 2, tuned
  controller), the current is held at +full scale, -full scale, or at its value then, with the
  ground moving on; the peak |stroke| over the hold.
* :func:`step_response`: from rest (or from the opposite full scale) to full scale: peak,
  settled value, and the time to reach a fraction of it.
* :func:`ramp_residual_m`: the oscillation a ramp from full scale to 0 A over ``ramp_s``
  leaves in the 142 Hz machine mode, against its closed-form envelope: a ramp of duration T
  leaves at most 2 / (w_m T) of the stroke change in an undamped mode w_m, times the valve's
  gain |G_v(j w_m)| at that frequency (second order, w_n, zeta).

``python -m hydro_iso.testing.hold_bound`` prints the figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hydro_iso.core.command import ControllerStep
from hydro_iso.core.control import Accelerometer
from hydro_iso.core.ground import GroundMotion
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams
from hydro_iso.core.plant import GROUND_AT_REST, GroundSample, Plant, make_plant

RATE_HZ = 1000.0


def _plant(kind: str, params: PlantParams, substeps: int = 2) -> Plant:
    return make_plant(kind, params, 1.0 / RATE_HZ, substeps)  # type: ignore[arg-type]


def _hold(plant: Plant, state: tuple[float, ...], current_a: float, n: int,
          ground: list[GroundSample] | None = None, k0: int = 0) -> np.ndarray:
    """Strokes [m] of ``n`` samples with ``current_a`` held from ``state`` (ground at rest,
    or ``ground[k0:]``)."""
    out = np.empty(n)
    x = state
    for j in range(n):
        g0, g1 = ((ground[k0 + j], ground[k0 + j + 1]) if ground is not None
                  else (GROUND_AT_REST, GROUND_AT_REST))
        x = plant.step(x, current_a, g0, g1)
        out[j] = plant.output(x).stroke_m
    return out


def static_stroke_m(kind: str, params: PlantParams, current_a: float,
                    settle_s: float = 0.5) -> float:
    """The stroke [m] the current settles at from rest (mean of the last 50 ms)."""
    plant = _plant(kind, params)
    y = _hold(plant, plant.initial_state(), current_a, round(settle_s * RATE_HZ))
    return float(y[-round(0.05 * RATE_HZ):].mean())


@dataclass(frozen=True)
class StepResponse:
    """A full-scale current step (held) from rest or from the opposite full scale."""

    settled_m: float
    peak_m: float
    reversal_peak_m: float  # from steady -full scale to +full scale
    t_50_s: float  # first time the stroke reached 50 % of the settled value
    t_90_s: float


def step_response(kind: str, params: PlantParams, hold_s: float = 0.4) -> StepResponse:
    plant = _plant(kind, params)
    fs = params.valve_max_current_a
    n = round(hold_s * RATE_HZ)
    y = _hold(plant, plant.initial_state(), fs, n)
    settled = float(y[-round(0.05 * RATE_HZ):].mean())
    x = plant.initial_state()
    for _ in range(n):
        x = plant.step(x, -fs, GROUND_AT_REST, GROUND_AT_REST)
    rev = _hold(plant, x, fs, n)
    t = (np.arange(n) + 1) / RATE_HZ
    return StepResponse(settled, float(y.max()), float(rev.max()),
                        float(t[np.argmax(y >= 0.5 * settled)]),
                        float(t[np.argmax(y >= 0.9 * settled)]))


@dataclass(frozen=True)
class HeldPeaks:
    """Peak |stroke| [m] over a hold from states of a normal run (worst over the states)."""

    normal_run_m: float  # the run itself, for scale
    held_full_scale_m: float  # +-full scale held (a full-scale command at the stall)
    held_last_m: float  # the current of that instant held (what a stall holds)
    states: int


def held_current_peaks(kind: str, params: PlantParams, ctrl: ControllerParams,
                       sensor: SensorParams, motion: GroundMotion, run_s: float = 3.0,
                       every_s: float = 0.011, hold_s: float = 0.1) -> HeldPeaks:
    """Run the closed loop for ``run_s``; every ``every_s`` (incommensurate with the 20 Hz
    motion, so every phase of it is visited) hold +-full scale and the current of that
    instant for ``hold_s`` (3 decay times of the machine mode) while the ground moves on;
    the worst peaks."""
    dt = 1.0 / RATE_HZ
    plant = _plant(kind, params)
    n, nh = round(run_s * RATE_HZ), round(hold_s * RATE_HZ)
    t = np.arange(n + nh + 2) * dt
    gx, gv, ga = motion.evaluate(t)
    ground = [GroundSample(float(a), float(b), float(c)) for a, b, c in zip(gx, gv, ga,
                                                                           strict=True)]
    accel = Accelerometer(sensor, dt)
    step = ControllerStep(params, ctrl, sensor, dt)
    state, held = plant.initial_state(ground[0]), 0.0
    every = max(round(every_s * RATE_HZ), 1)
    fs = params.valve_max_current_a
    normal = full = last = 0.0
    count = 0
    for k in range(n):
        y = plant.output(state).stroke_m
        normal = max(normal, abs(y))
        new = step.update(accel.update(ground[k].a_m_s2), y)
        if k % every == 0:
            count += 1
            for current in (fs, -fs):
                full = max(full, float(np.abs(_hold(plant, state, current, nh, ground, k)).max()))
            last = max(last, float(np.abs(_hold(plant, state, held, nh, ground, k)).max()))
        state = plant.step(state, held, ground[k], ground[k + 1])
        held = new
    return HeldPeaks(normal, full, last, count)


def ramp_residual_m(kind: str, params: PlantParams, ramp_s: float,
                    settle_s: float = 0.4) -> tuple[float, float]:
    """(residual oscillation amplitude [m] after a ramp from full scale to 0 A over
    ``ramp_s`` (the DAC's 1 ms staircase), its envelope |G_v(j w_m)| 2 / (w_m T) times the
    stroke change) for the lightly damped machine mode w_m = sqrt(K_L / M)."""
    plant = _plant(kind, params)
    fs = params.valve_max_current_a
    x = plant.initial_state()
    for _ in range(round(settle_s * RATE_HZ)):
        x = plant.step(x, fs, GROUND_AT_REST, GROUND_AT_REST)
    y0 = plant.output(x).stroke_m
    nr = round(ramp_s * RATE_HZ)
    for j in range(nr):
        x = plant.step(x, fs * (1.0 - (j + 1) / nr), GROUND_AT_REST, GROUND_AT_REST)
    after = _hold(plant, x, 0.0, round(0.1 * RATE_HZ))
    wm = params.natural_freq_rad_s
    wn, z = params.valve_natural_freq_rad_s, params.valve_damping_ratio
    valve_gain = wn * wn / abs(complex(wn * wn - wm * wm, 2.0 * z * wn * wm))
    return float(np.abs(after).max()), abs(y0) * valve_gain * 2.0 / (wm * ramp_s)


def main() -> None:
    from hydro_iso.config import load_case, load_controller, load_settings

    s = load_settings()
    prm = s.plant
    ctrl = load_controller("tuned")
    assert ctrl is not None
    case = load_case("case2")
    fs = prm.valve_max_current_a
    print(f"full scale {fs * 1e3:g} mA; end stops +-{prm.stroke_limit_m * 1e6:g} um; machine "
          f"mode {prm.natural_freq_rad_s / (2 * math.pi):.1f} Hz")
    print(f"closed forms: K_Q A_p i/(K_ce K_L) = {prm.static_stroke_m_per_a * fs * 1e6:.2f} um,"
          f" A_p P_S/K_L = {prm.max_static_stroke_m * 1e6:.2f} um")
    for kind in ("linear", "nonlinear"):
        r = step_response(kind, prm)
        h = held_current_peaks(kind, prm, ctrl, s.sensor, case.motion)
        res, res_cf = ramp_residual_m(kind, prm, 0.05)
        print(f"{kind}: settled {r.settled_m * 1e6:.2f} um, step peak {r.peak_m * 1e6:.2f} um,"
              f" reversal peak {r.reversal_peak_m * 1e6:.2f} um, 50 %/90 % after "
              f"{r.t_50_s * 1e3:.0f}/{r.t_90_s * 1e3:.0f} ms; from {h.states} states of case 2:"
              f" normal max {h.normal_run_m * 1e6:.2f} um, held +-FS peak "
              f"{h.held_full_scale_m * 1e6:.2f} um, held last peak {h.held_last_m * 1e6:.2f} um;"
              f" 50 ms ramp residual {res * 1e6:.3f} um (envelope {res_cf * 1e6:.3f} um)")


if __name__ == "__main__":
    main()
