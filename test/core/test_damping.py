"""Active damping: the machine-acceleration feedback in the time domain (the core step) against
the linear model (transmissibility, closed-loop poles), the filter against its closed form, the
machine acceleration against Newton on the plant, and ``tune --active-damping``."""

from __future__ import annotations

import math
import re
from dataclasses import replace

import numpy as np
import pytest
import scipy.signal

from hydro_iso.config import PACKAGE_ROOT, load_controller
from hydro_iso.core.control import eval_poly
from hydro_iso.core.damping import MachineAccelParams, MachineDamping, damping_tf, machine_accel
from hydro_iso.core.ground import Chirp, GroundMotion, Sines
from hydro_iso.core.loop import simulate
from hydro_iso.core.lti import closed_loop_poles, frequency_grid, loop_response, report
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams
from hydro_iso.core.plant import GroundSample, LinearPlant, NonlinearPlant
from hydro_iso.core.tune import DEFAULT_SET, DampingTargets, design_points, perturbed, tune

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


def test_shaping_section_closed_form_and_cascade() -> None:
    """The shaping section behind the band-pass: unity at DC, prewarped Tustin exact at its pole
    frequency, (1 - w_p^2/w_z^2 + 2j zeta_z w_p/w_z) / (2j zeta_p) there; the identity while
    zeros = poles; the cascade in the time step is damping_tf's D(z) H(z)."""
    dt = 1.0 / RATE
    shaped = replace(DAMPED, damping_zero_hz=60.0, damping_zero_ratio=0.3, damping_pole_hz=400.0,
                     damping_pole_ratio=0.6)
    b, a = damping_tf(shaped, dt)
    b0, a0 = damping_tf(DAMPED, dt)

    def h(zinv: complex) -> complex:
        z = np.array([zinv])
        return complex((eval_poly(b, z) / eval_poly(a, z) * eval_poly(a0, z)
                        / eval_poly(b0, z))[0])

    sb, sa = MachineDamping(shaped, dt).sections[1].polys()
    assert np.sum(sb) / np.sum(sa) == pytest.approx(1.0, rel=1e-12)  # DC
    wz, wp = 2 * math.pi * 60.0, 2 * math.pi * 400.0
    want = (1.0 - (wp / wz) ** 2 + 2j * 0.3 * wp / wz) / (2j * 0.6)
    assert abs(h(np.exp(-1j * wp * dt)) / want - 1.0) < 1e-9
    x = np.random.default_rng(4).standard_normal(500)
    f = MachineDamping(shaped, dt)
    assert len(f.sections) == 2 and len(MachineDamping(DAMPED, dt).sections) == 1
    np.testing.assert_allclose([f.update(v) for v in x], scipy.signal.lfilter(b, a, x),
                               rtol=1e-9, atol=1e-12)
    # a live change of the section restarts the filter with the new one
    f.set_params(DAMPED)
    assert len(f.sections) == 1 and f.sections[0].s1 == 0.0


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


@pytest.mark.parametrize(("preset", "freq_hz"), [
    ("", 142.0), ("tuned_damped", 90.0), ("tuned_damped", 142.0), ("tuned_damped", 200.0)])
def test_simulated_damped_loop_equals_the_linear_model(preset: str, freq_hz: float) -> None:
    """Whole periods of a sine after the transient: the core step (SupervisedController with
    the damping filter, the machine accelerometer on Newton's acceleration) gives the complex
    transmissibility of lti.loop_response to 0.5 % and 0.5 deg; for the band-pass alone and
    for the preset (band-pass and shaping section)."""
    ctrl = load_controller(preset) if preset else DAMPED
    assert ctrl is not None
    motion = GroundMotion((Sines((1e-6,), (freq_hz,)),), ramp_s=0.05)
    run = simulate(motion, 3.0, RATE, P, ctrl, S, "linear")
    got = _amplitude_ratio(run, freq_hz)
    want = complex(loop_response(P, ctrl, S, RATE, np.array([freq_hz])).transmissibility[0])
    assert abs(got) == pytest.approx(abs(want), rel=5e-3)
    assert abs(np.angle(got / want, deg=True)) < 0.5
    # and the damping really acts: without it the mode is far less damped
    undamped = complex(loop_response(P, replace(ctrl, damping_gain_v_per_m_s2=0.0), S, RATE,
                                     np.array([freq_hz])).transmissibility[0])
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
    """Gain 0 is today's loop bit for bit, whatever the filter's other parameters."""
    motion = GroundMotion((Sines((1e-6,), (142.0,)),), ramp_s=0.05)
    off = replace(TUNED, damping_hz=300.0, damping_ratio=3.0, damping_zero_hz=60.0,
                  damping_pole_hz=400.0)
    a = simulate(motion, 0.3, RATE, P, TUNED, S, "nonlinear")
    b = simulate(motion, 0.3, RATE, P, off, S, "nonlinear",
                 machine_sensor=MachineAccelParams(machine_accel_noise_m_s2=1.0).sensor())
    np.testing.assert_array_equal(a.current_a, b.current_a)
    np.testing.assert_array_equal(loop_response(P, off, S, RATE, np.array([142.0])).loop_gain,
                                  loop_response(P, TUNED, S, RATE, np.array([142.0])).loop_gain)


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
    # the damping targets: the peak met (5.6), the amplification at the edge (1.503
    # against 1.5, the verdict says so), the nominal isolation within 3 points of the start's
    # the damping bounded by the current the PI alone needs per ground motion (its gain near
    # Nyquist: unbounded, the search bought phase there with 13.7 mA/um at 480 Hz); the issue's
    # targets are then missed at 1 kHz and the verdict names what is missed.  Which design the
    # search ends on depends on the last bits of its arithmetic: with BLAS single-threaded (as
    # hydro_iso sets it) peak 5.53, amplification 1.64; with 2 BLAS threads 6.37 and 1.59
    assert res.max_current_a_per_m == pytest.approx(alone["worst_current_a_per_m"])
    assert d.worst_current_a_per_m <= res.max_current_a_per_m * (1.0 + 1e-5)
    assert d.worst_peak < 0.25 * alone["worst_peak"]
    assert res.check["worst_peak"] <= 1.05 * d.worst_peak
    for f in ("5", "20"):
        assert d.nominal_iso_pct[f] >= res.baseline["nominal_iso_pct"][f] - 3.0 - 1e-3
    assert res.targets_met == (d.worst_peak <= 6.0 and d.worst_amplification <= 1.5)
    if not res.targets_met:
        assert "NOT" in res.verdict
        missed = res.verdict.split("; the trade-off")[0]  # (the trade-off names both figures)
        assert ("peak" in missed) == (d.worst_peak > 6.0), res.verdict
        assert ("amplification" in missed) == (d.worst_amplification > 1.5), res.verdict


def test_tune_cli_damping_targets_need_the_option(capsys: pytest.CaptureFixture[str]) -> None:
    from hydro_iso.cli import main

    assert main(["tune", "--peak", "5"]) == 2
    assert "--peak, --max-amplification and --max-current are targets of" in \
        capsys.readouterr().err
    assert main(["tune", "--active-damping", "--peak", "0.5"]) == 2
    assert "peak 0.5 must exceed 1" in capsys.readouterr().err


HEADER = re.compile(r"Peak \|T\|: worst ([\d.]+), nominal ([\d.]+); worst \|T\|/\|T passive\| "
                    r"in 50-150 Hz ([\d.]+)")


@pytest.mark.parametrize(("preset", "rate", "peak_target", "start", "delays"), [
    ("tuned_damped", 1000.0, 6.0, "tuned", (0, 1)),
    ("tuned_damped_2khz", 2000.0, 5.0, "tuned_2khz", (0, 1))])
def test_damped_presets_meet_the_targets_on_their_set(preset: str, rate: float,
                                                      peak_target: float, start: str,
                                                      delays: tuple[int, ...]) -> None:
    """The presets checked with lti's own path (loop_response on report()'s 1500-point grid,
    closed_loop_poles), not tune's: over K_L +-20 %, M +-10 % (the 9 corners and 40 fresh
    interior points) and every extra sample of command delay in ``delays`` (the realtime loop:
    a command that misses the next sample instant is one) stable, min|1+L| >= 0.5, worst peak
    and amplification within the issue's targets (2 % for the finer grid; where the header's
    verdict says one is missed, its figure), worst-case isolation 90 / 60 %, nominal isolation
    within 3 points of the start preset's; and their header's figures are these."""
    ctrl, base = load_controller(preset), load_controller(start)
    assert ctrl is not None and base is not None and ctrl.control_rate_hz == rate
    text = (PACKAGE_ROOT / "config" / "controllers" / f"{preset}.yaml").read_text()
    m = HEADER.search(text)
    assert m is not None
    head_worst, head_nominal, head_amp = map(float, m.groups())
    assert f"extra delay {delays[0]}-{delays[-1]} samples" in text.split("# Set:")[1]
    unc = dict(DEFAULT_SET, K_ce=(1.0, 1.0), K_Q=(1.0, 1.0))
    pts = design_points(P, unc, 40, 7)
    f = frequency_grid(rate)
    band = (f >= 50.0) & (f <= 150.0)
    peaks, amps, rds, iso = [], [], [], []
    for n in delays:
        for fac in pts:
            prm = perturbed(P, fac)
            poles = closed_loop_poles(prm, ctrl, rate, extra_delay_samples=n)
            assert np.max(np.abs(poles)) < 1.0, (n, fac)
            r = loop_response(prm, ctrl, S, rate, f, extra_delay_samples=n)
            mag = np.abs(r.transmissibility)
            peaks.append(mag.max())
            amps.append(np.max(mag[band] / np.abs(r.passive[band])))
            rds.append(np.min(np.abs(1.0 + r.loop_gain)))
            at = loop_response(prm, ctrl, S, rate, np.array([5.0, 20.0]),
                               extra_delay_samples=n).transmissibility
            iso.append(100.0 * (1.0 - np.abs(at)))
    assert min(rds) >= 0.5 - 0.005  # (tune's 300-point grid against this 1500-point one)
    verdict = text.split("# Verdict:")[1].splitlines()[0]
    for head, target, word, got in ((head_worst, peak_target, "peak", peaks),
                                    (head_amp, 1.5, "amplification", amps)):
        if head > target:  # missed (1 kHz): the verdict must say so
            assert "NOT" in verdict and word in verdict
        assert max(got) <= 1.02 * max(head, target)
    assert np.min(iso, axis=0)[0] >= 90.0 and np.min(iso, axis=0)[1] >= 60.0
    nominal, default = report(P, ctrl, S, rate), report(P, base, S, rate)
    for k in ("5", "20"):
        assert nominal.iso_pct_at[k] >= default.iso_pct_at[k] - 3.0 - 0.01
    # the damping stays out of the isolation band (DampingTargets.max_share): its part of the
    # loop gain at 5 and 20 Hz, L - L(damping off), is at most 5 % of the PI's part
    for fac in pts[:9]:
        prm, ft = perturbed(P, fac), np.array([5.0, 20.0])
        whole = loop_response(prm, ctrl, S, rate, ft).loop_gain
        pi = loop_response(prm, replace(ctrl, damping_gain_v_per_m_s2=0.0), S, rate,
                           ft).loop_gain
        assert np.all(np.abs(whole - pi) <= 0.05 * np.abs(pi) * (1 + 1e-6)), fac
    # the header (tune's 300-point grid over its design points) says the same
    assert peaks[0] == pytest.approx(head_nominal, rel=0.02)
    assert max(peaks) == pytest.approx(head_worst, rel=0.03)
    assert max(amps) == pytest.approx(head_amp, rel=0.03)
    # and the nonlinear plant follows: a 0.5 um sweep through the mode's band neither saturates
    # the valve nor limit-cycles (it did at 497 Hz, 20 mA, before the current bound)
    sweep = GroundMotion((Chirp(0.5e-6, 40.0, 250.0, 3.0),), ramp_s=0.1)
    run = simulate(sweep, 3.0, rate, P, ctrl, S, "nonlinear")
    assert np.max(np.abs(run.current_a)) < 0.1 * P.valve_max_current_a
