"""Active damping: the machine-acceleration feedback in the time domain (the core step) against
the linear model (transmissibility, closed-loop poles), the filter against its closed form, the
machine acceleration against Newton on the plant, and ``tune --active-damping``."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import scipy.signal

from hydro_iso.core.control import eval_poly
from hydro_iso.core.damping import MachineAccelParams, MachineDamping, damping_tf, machine_accel
from hydro_iso.core.ground import GroundMotion, Sines
from hydro_iso.core.loop import simulate
from hydro_iso.core.lti import closed_loop_poles, loop_response, report
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams
from hydro_iso.core.plant import GroundSample, LinearPlant, NonlinearPlant
from hydro_iso.core.tune import DEFAULT_SET, DampingTargets, tune

P = PlantParams()
S = SensorParams()
TUNED = ControllerParams()
#: a hand-picked band-pass on the default PI: broad, centred above the mode
DAMPED = replace(TUNED, damping_gain_v_per_m_s2=0.2, damping_hz=300.0, damping_ratio=2.0)
RATE = 1000.0


def test_bandpass_closed_form_and_implementation() -> None:
    dt = 1.0 / RATE
    b, a = damping_tf(DAMPED, dt)
    # prewarped Tustin: exactly the gain with zero phase at the centre, zero at DC and Nyquist
    zc = np.exp(-2j * math.pi * DAMPED.damping_hz * dt)
    d_c = complex(eval_poly(b, np.array([zc]))[0] / eval_poly(a, np.array([zc]))[0])
    assert abs(d_c - DAMPED.damping_gain_v_per_m_s2) < 1e-12
    for zinv in (1.0, -1.0):
        assert abs(eval_poly(b, np.array([zinv + 0j]))[0]) < 1e-12
    # the filter object is the same polynomial pair
    x = np.random.default_rng(3).standard_normal(500)
    f = MachineDamping(DAMPED, dt)
    np.testing.assert_allclose([f.update(v) for v in x], scipy.signal.lfilter(b, a, x),
                               rtol=1e-10, atol=1e-14)
    assert not np.any(damping_tf(TUNED, dt)[0])  # off: D = 0


def test_machine_accel_is_newton_on_the_plant() -> None:
    """Against the nonlinear plant's own right-hand side, and a central difference of the
    machine velocity of the linear plant."""
    nl = NonlinearPlant(P, 1e-3, 4)
    g = GroundSample(2e-6, 1e-3, 0.3)
    state = nl.initial_state(g)
    for _ in range(30):
        state = nl.step(state, 3e-3, g, g)
    out = nl.output(state)
    assert machine_accel(P, out) == pytest.approx(
        float(nl.derivatives(state, 3e-3, g)[5]), rel=1e-9)
    dt = 1e-6
    lin = LinearPlant(P, dt)
    rest = GroundSample(0.0, 0.0, 0.0)
    s = lin.initial_state()
    outs = []
    for _ in range(402):
        s = lin.step(s, 2e-3, rest, rest)
        outs.append(lin.output(s))
    fd = (outs[401].v_machine_m_s - outs[399].v_machine_m_s) / (2 * dt)
    assert machine_accel(P, outs[400]) == pytest.approx(fd, rel=1e-5)


def _amplitude_ratio(run: object, f: float) -> complex:
    t = run.t_s  # type: ignore[attr-defined]
    w = t >= 1.0
    ph = np.exp(-2j * math.pi * f * t[w])
    return complex(np.sum(run.machine_m[w] * ph)  # type: ignore[attr-defined]
                   / np.sum(run.ground_m[w] * ph))  # type: ignore[attr-defined]


@pytest.mark.parametrize("freq_hz", [90.0, 142.0, 200.0])
def test_simulated_damped_loop_equals_the_linear_model(freq_hz: float) -> None:
    """Whole periods of a sine after the transient: the core step (SupervisedController with
    the damping filter, the machine accelerometer on Newton's acceleration) gives the complex
    transmissibility of lti.loop_response to 0.5 % and 0.5 deg."""
    motion = GroundMotion((Sines((1e-6,), (freq_hz,)),), ramp_s=0.05)
    run = simulate(motion, 3.0, RATE, P, DAMPED, S, "linear")
    got = _amplitude_ratio(run, freq_hz)
    want = complex(loop_response(P, DAMPED, S, RATE, np.array([freq_hz])).transmissibility[0])
    assert abs(got) == pytest.approx(abs(want), rel=5e-3)
    assert abs(np.angle(got / want, deg=True)) < 0.5
    # and the damping really acts: without it the mode is far less damped
    undamped = complex(loop_response(P, TUNED, S, RATE, np.array([freq_hz])).transmissibility[0])
    if freq_hz == 142.0:
        assert abs(undamped) > 1.5 * abs(want)


def test_damping_cuts_the_nominal_peak_and_keeps_the_isolation() -> None:
    before, after = report(P, TUNED, S, RATE), report(P, DAMPED, S, RATE)
    assert after.stable and after.peak < 0.5 * before.peak
    for f in ("5", "20"):
        assert after.iso_pct_at[f] == pytest.approx(before.iso_pct_at[f], abs=0.5)


def test_poles_with_damping_predict_the_time_domain() -> None:
    """A gain of the wrong sign destabilises the mode: the poles say so, and the simulated loop
    (output limit out of the way) grows; the right sign decays."""
    bad = replace(DAMPED, damping_gain_v_per_m_s2=-0.2, output_limit_v=1e3)
    good = replace(DAMPED, output_limit_v=1e3)
    assert np.max(np.abs(closed_loop_poles(P, bad, RATE))) > 1.0
    assert np.max(np.abs(closed_loop_poles(P, good, RATE))) < 1.0
    motion = GroundMotion((Sines((1e-6,), (20.0,)),), ramp_s=0.05)
    runs = {k: simulate(motion, 1.0, RATE, P, c, S, "linear") for k, c in (("bad", bad),
                                                                          ("good", good))}
    amp = {k: float(np.max(np.abs(r.machine_m[-100:]))) for k, r in runs.items()}
    assert amp["good"] < 2e-6 and amp["bad"] > 100.0 * amp["good"]


def test_damping_off_changes_nothing() -> None:
    motion = GroundMotion((Sines((1e-6,), (142.0,)),), ramp_s=0.05)
    a = simulate(motion, 0.3, RATE, P, TUNED, S, "nonlinear")
    b = simulate(motion, 0.3, RATE, P, TUNED, S, "nonlinear",
                 machine_sensor=MachineAccelParams(machine_accel_noise_m_s2=1.0).sensor())
    np.testing.assert_array_equal(a.current_a, b.current_a)


def test_tune_designs_the_damping_and_reports_the_peak() -> None:
    """On the review's set (K_L +-20 %, M +-10 %): the damped design cuts the worst-case peak
    of the PI designed without damping by more than half, keeps the isolation targets (90 %,
    60 %, which the undamped PI meets) and the margin at every design point and in the fresh
    check, and its nominal peak is report()'s."""
    unc = dict(DEFAULT_SET, K_ce=(1.0, 1.0), K_Q=(1.0, 1.0))
    res = tune(P, S, TUNED, rate_hz=RATE, uncertainty=unc, n_interior=3, n_check=30,
               tradeoff_margins=(), damping=DampingTargets(6.0, 1.5))
    d, alone = res.design, res.undamped
    assert d.ctrl.damping_gain_v_per_m_s2 != 0.0
    assert d.feasible and res.check["all_stable"] and res.check["worst_rd"] >= 0.5 - 1e-3
    assert d.worst_peak < 0.5 * alone["worst_peak"], (d, alone)
    for f, target in (("5", 90.0), ("20", 60.0)):
        assert alone["worst_iso_pct"][f] >= target
        assert d.worst_iso_pct[f] >= target - 1.0
    nominal = report(P, d.ctrl, S, RATE)
    assert nominal.stable
    assert nominal.peak == pytest.approx(d.nominal_peak, rel=0.05)  # report's finer grid
    if not res.targets_met:
        assert "peak" in res.verdict or "%" in res.verdict


def test_tune_cli_damping_targets_need_the_option(capsys: pytest.CaptureFixture[str]) -> None:
    from hydro_iso.cli import main

    assert main(["tune", "--peak", "5"]) == 2
    assert "--peak and --max-amplification are targets of --active-damping" in \
        capsys.readouterr().err
    assert main(["tune", "--active-damping", "--peak", "0.5"]) == 2
    assert "peak 0.5 must exceed 1" in capsys.readouterr().err
