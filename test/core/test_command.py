"""The command path and its supervision (core.command) against closed forms and hand computations:
every branch (duplicate, out of order, late, gap fill, restart, range, pinned, frozen, silent,
feedback lost / resumed / stale)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_iso.core.command import (
    GROUND_CATCH_UP_PERIODS,
    GROUND_QUEUE_DEPTH,
    QUEUE_DEPTH,
    StartupHighpass,
    SupervisedController,
    Supervision,
    homogeneous_response,
    sample_stamp_ns,
)
from hydro_iso.core.control import CommandGenerator
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams, with_changes

T_NS = 1_000_000
T = 1e-3
PLANT = PlantParams()
K = PLANT.transducer_v_per_m
# constant 0.1 Hz corner, no ramp-in: the plain generator
OFF = SensorParams(restart_highpass_hz=0.0, restart_ramp_s=0.0)


def stamps(n: int, k0: int = 0) -> list[int]:
    return [sample_stamp_ns(k, 1000.0) for k in range(k0, k0 + n)]


def path_of(sensor: SensorParams = OFF, sup: Supervision | None = None,
            ctrl: ControllerParams | None = None) -> SupervisedController:
    return SupervisedController(PLANT, ctrl, sensor, sup)


# -- the (re)start high-pass -------------------------------------------------------------------


def test_schedule_starts_at_restart_corner_and_relaxes_to_highpass() -> None:
    sens = SensorParams()
    g = StartupHighpass(sens)
    w0, wh = 2 * math.pi * sens.restart_highpass_hz, 2 * math.pi * sens.highpass_hz
    assert g.corner_rad_s(0.0) == pytest.approx(w0, rel=1e-12)
    assert g.corner_rad_s(sens.restart_relax_s) == pytest.approx(wh, rel=1e-12)
    assert g.corner_rad_s(sens.restart_relax_s * (1 - 1e-9)) == pytest.approx(wh, rel=1e-6)
    assert g.corner_rad_s(100.0) == wh
    # w = c / (tau + tau0): w * (tau + tau0) is constant
    for tau in (0.01, 0.1, 1.0):
        assert g.corner_rad_s(tau) * (tau + g.tau0) == pytest.approx(g.c, rel=1e-12)


def test_startup_highpass_matches_euler_cauchy_closed_form() -> None:
    """Zero input, initial velocity v0 at the restart: x(tau) of the closed form.  The
    trapezoidal rule is second order: error ~ (w T)^2 / 12 of the amplitude, w <= 126 rad/s."""
    sens = SensorParams()
    g = StartupHighpass(sens)
    v0 = 1.26e-3  # the case-2 ground velocity amplitude [m/s]
    g.restart(0.0, v0)
    g.first(0.0)
    xs, ref = [], []
    for k in range(1, 2001):
        xs.append(g.step(0.0, T))
        ref.append(homogeneous_response(k * T, v0, g.w0, g.c, g.zeta))
    xs_a, ref_a = np.array(xs), np.array(ref)
    peak = np.abs(ref_a).max()
    assert 0.3 * v0 / g.w0 < peak < v0 / g.w0  # ~ v0 / w0 (0.54 v0 / w0): the start-up error
    assert np.abs(xs_a - ref_a).max() < 2e-3 * peak
    # it has decayed: 0.5 s after the restart below 3 % of its peak (2.4 %: a power law)
    assert np.abs(ref_a[500:]).max() < 0.03 * peak


def test_relaxed_generator_is_the_tustin_biquad() -> None:
    """After the relaxation (or with the schedule off) the stamped trapezoidal integrator is
    the Tustin CommandGenerator that the frequency-domain analysis uses."""
    rng = np.random.default_rng(1)
    a = rng.standard_normal(3000) * 1e-3
    a[0] = 0.0  # from rest (the biquad's zero state: no acceleration before the first sample)
    ref = CommandGenerator(OFF, K, T)
    c = path_of()
    out = []
    for s, v in zip(stamps(3000), a, strict=True):
        c.ground(s, v)
        c.feedback(s, 0.0, s)
        out.append(c.command_v)
    expected = [ref.update(v) for v in a]
    assert np.allclose(out, expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max())


# -- ground samples ------------------------------------------------------------------------------


def feed(c: SupervisedController, ks: list[int], a: list[float]) -> list[float]:
    """Ground sample k then feedback sample k, for each k; the commands."""
    out = []
    for k, v in zip(ks, a, strict=True):
        s = sample_stamp_ns(k, 1000.0)
        c.ground(s, v)
        c.feedback(s, 0.0, s)
        out.append(c.command_v)
    return out


def test_duplicate_and_out_of_order_samples_are_dropped_and_counted() -> None:
    a = [0.1, 0.2, -0.1, 0.05, 0.3]
    ref = feed(path_of(), list(range(5)), a)
    c = path_of()
    s = stamps(5)
    c.ground(s[0], a[0])
    assert c.ground(s[0], 9.9) == "duplicate stamp"  # pending duplicate
    c.feedback(s[0], 0.0, s[0])
    assert c.ground(s[0], 9.9) == "duplicate stamp"  # duplicate of the integrated one
    c.ground(s[2], a[2])  # before s[1]: waits, sorted
    c.ground(s[1], a[1])
    c.feedback(s[1], 0.0, s[1])
    c.feedback(s[2], 0.0, s[2])
    assert c.command_v == ref[2]
    assert "out of order" in c.ground(s[1] - 1, 5.0)  # older than the newest integrated
    c.ground(s[3], a[3])
    c.feedback(s[3], 0.0, s[3])
    assert c.command_v == ref[3]
    assert (c.counts.duplicates, c.counts.out_of_order, c.counts.lost) == (2, 1, 0)


def test_one_lost_sample_is_interpolated() -> None:
    """Sample 2 lost: the same as feeding its linear interpolation (a1 + a3) / 2."""
    a = [0.1, 0.2, 0.6, -0.3, 0.05]
    ref = feed(path_of(), [0, 1, 2, 3, 4], [a[0], a[1], (a[1] + a[3]) / 2, a[3], a[4]])
    c = path_of()
    got = [*feed(c, [0, 1], a[:2]), math.nan]
    s2 = sample_stamp_ns(2, 1000.0)
    c.feedback(s2, 0.0, s2)  # late: no ground sample for 2 yet
    got += feed(c, [3, 4], a[3:])
    assert got[3:] == pytest.approx(ref[3:], rel=1e-12)
    assert (c.counts.lost, c.counts.filled, c.counts.late, c.counts.restarts) == (1, 1, 1, 0)


def test_late_sample_gets_the_predicted_command() -> None:
    """No ground sample at the feedback stamp: u = -K (x + v dt + a dt^2 / 2)."""
    c = path_of()
    feed(c, [0, 1, 2], [0.1, 0.3, 0.2])
    g = c.path.gen
    x, v, a = g.x_m, g.v_m_s, g.a_prev
    s3 = sample_stamp_ns(3, 1000.0)
    c.feedback(s3, 0.0, s3)
    assert c.command_v == pytest.approx(-K * (x + v * T + 0.5 * a * T * T), rel=1e-12)
    assert c.counts.late == 1


def test_long_gap_restarts_from_rest_bumplessly() -> None:
    """Two lost samples (more than gap_fill_samples = 1): restart from rest; the old command
    fades out linearly over ground_fade_s (no jump), the generator starts from 0."""
    sens = with_changes(OFF, gap_fill_samples=1.0)
    c = path_of(sens)
    x_amp, w = 1e-6, 2 * math.pi * 20  # x = X (1 - cos w t): from rest, bounded
    feed(c, list(range(200)), [x_amp * w * w * math.cos(w * k * T) for k in range(200)])
    before = c.command_v
    out = feed(c, [202, 203, 204], [0.0, 0.0, 0.0])  # 200 and 201 lost; the ground now at rest
    assert c.counts.restarts == 1 and c.counts.lost == 2
    fade_step = abs(before) * T / c.sup.ground_fade_s
    # first sample after the restart: the generator at rest (first sample), the residual whole
    assert out[0] == pytest.approx(before, rel=1e-12)
    assert out[1] == pytest.approx(before - math.copysign(fade_step, before), rel=1e-9)
    assert out[2] == pytest.approx(before - math.copysign(2 * fade_step, before), rel=1e-9)
    assert c.path.gen.x_m == 0.0  # rest, fed zeros


def test_silent_sensor_fades_the_command_to_zero_and_is_reported() -> None:
    sup = Supervision(ground_timeout_periods=5.0, ground_fade_s=0.01)
    c = path_of(sup=sup)
    feed(c, list(range(100)), [0.5 + 1e-3 * k for k in range(100)])
    last = c.command_v
    outs = []
    for k in range(100, 120):  # feedback only
        s = sample_stamp_ns(k, 1000.0)
        c.feedback(s, 0.0, s)
        outs.append(c.command_v)
    # predicted for gap_fill_samples + 1 = 2 periods, then faded from that value over 10 ms
    assert c.counts.late == 2 and c.counts.held == 18
    assert outs[2] == pytest.approx(outs[1], rel=1e-12)
    assert outs[2 + 10] == pytest.approx(0.0, abs=1e-12) and outs[-1] == 0.0
    assert last != 0.0
    assert c.path.fault == "silent" and c.path.faults == 1
    assert any("silent" in text for _, text in c.events)


def test_frozen_sensor_stops_the_generator_exact_zeros_do_not_count() -> None:
    sup = Supervision(ground_frozen_samples=20)
    c = path_of(sup=sup)
    feed(c, list(range(50)), [0.0] * 50)  # an emulated ground at rest: not frozen
    assert c.path.fault == ""
    feed(c, list(range(50, 80)), [0.2] * 30)
    assert c.path.fault == "frozen"
    x_frozen = c.path.gen.x_m
    feed(c, list(range(80, 90)), [0.2] * 10)
    assert c.path.gen.x_m == x_frozen  # not fed while frozen
    feed(c, [90, 91], [0.1, 0.15])  # values change: restarted from rest
    assert c.path.fault == "" and c.counts.restarts == 1


def test_command_out_of_physical_range_restarts() -> None:
    """A constant acceleration integrates without bound: |u_c| passes K_tp * stroke_limit_m,
    the generator restarts (WARN)."""
    c = path_of()
    gen = []
    for k in range(400):
        s = sample_stamp_ns(k, 1000.0)
        c.ground(s, 0.5 + 1e-6 * k)
        c.feedback(s, 0.0, s)
        gen.append(c.path.generator_v)
    limit = K * PLANT.stroke_limit_m
    # x = a t^2 / 2 reaches 100 um after sqrt(2e-4 / 0.5) = 20 ms: restarted every ~20 ms
    assert 15 <= c.counts.range_restarts <= 20
    assert max(abs(u) for u in gen) <= limit
    assert any("stroke limit" in text for _, text in c.events)


def test_pinned_output_restarts_the_command_generator() -> None:
    """The PID output at its limit for longer than pinned_limit_s (here 50 ms): a restart; the
    kept residual is at most the command the feedforward can pass unsaturated."""
    ctrl = ControllerParams(pinned_limit_s=0.05)
    c = path_of(ctrl=ctrl)
    n = 0
    for k in range(200):  # a stroke stuck far off: the output saturates
        s = sample_stamp_ns(k, 1000.0)
        c.ground(s, 0.0)
        c.feedback(s, 50e-6, s)
        n += c.saturated
    assert c.counts.range_restarts == 3  # every 51 saturated samples (0.05 s / 1 ms)
    assert any("at its limit" in text for _, text in c.events)
    assert c.path.residual_limit_v == pytest.approx(ctrl.output_limit_v / ctrl.feedforward_gain)


# -- feedback ----------------------------------------------------------------------------------


def test_feedback_lost_resets_the_pid_and_resumption_ramps_the_command_in() -> None:
    ctrl = ControllerParams()
    sup = Supervision(feedback_timeout_periods=10.0, ground_fade_s=0.01)
    c = path_of(SensorParams(restart_ramp_s=0.01), sup, ctrl)
    rng = np.random.default_rng(3)
    for k in range(500):
        s = sample_stamp_ns(k, 1000.0)
        c.ground(s, 0.1 * math.sin(2 * math.pi * 20 * k * T) + 0.01 * rng.standard_normal())
        c.feedback(s, 0.0, s)
    assert c.pid is not None and c.pid.integral != 0.0
    for k in range(500, 520):  # ground only, the plant silent; the timer checks each period
        s = sample_stamp_ns(k, 1000.0)
        c.ground(s, 0.1 * math.sin(2 * math.pi * 20 * k * T))
        c.check(s)
    assert c.feedback_sup.lost and c.pid.integral == 0.0
    assert c.path.pending == 0  # integrated as they came: the generator is current
    s = sample_stamp_ns(520, 1000.0)
    c.ground(s, 0.1 * math.sin(2 * math.pi * 20 * 520 * T))
    current = c.feedback(s, 0.0, s)
    assert c.counts.reinitialisations == 1
    assert c.command_v == 0.0  # starts from 0 V ...
    assert current is not None and abs(current) < 1e-12  # ... and so does the valve
    gen = c.path.generator_v
    for k in range(521, 531):  # ramped in over restart_ramp_s = 10 samples
        s = sample_stamp_ns(k, 1000.0)
        c.ground(s, 0.1 * math.sin(2 * math.pi * 20 * k * T))
        c.feedback(s, 0.0, s)
    assert c.command_v == pytest.approx(c.path.generator_v, abs=1e-3 * abs(gen) + 1e-12)


def test_stale_feedback_is_not_answered() -> None:
    c = path_of(ctrl=ControllerParams())
    s = sample_stamp_ns(0, 1000.0)
    assert c.feedback(s, 0.0, s + 51 * T_NS) is None  # older than 50 periods
    assert c.counts.stale_feedback == 1 and c.feedback_sup.lost
    s1 = sample_stamp_ns(1, 1000.0)
    assert c.feedback(s1, 0.0, s1) is not None
    assert c.counts.reinitialisations == 1


def test_queue_constants_match_the_nodes() -> None:
    from hydro_iso.nodes import qos

    assert QUEUE_DEPTH == qos.SAMPLE_DEPTH
    assert GROUND_QUEUE_DEPTH > 200
    # a caught-up backlog is neither lost in the controller's queue nor called silent
    assert GROUND_CATCH_UP_PERIODS < GROUND_QUEUE_DEPTH
    assert Supervision().ground_timeout_periods >= GROUND_CATCH_UP_PERIODS


def test_restart_ramps_the_new_command_in() -> None:
    """After a restart the generator's command is scaled by 0, 1/n, 2/n, ... (n = ramp /
    period) while the old one's residual fades."""
    sens = with_changes(OFF, restart_ramp_s=0.004)
    c = path_of(sens)
    feed(c, list(range(10)), [0.0] * 10)
    feed(c, [13, 14, 15, 16, 17, 18], [0.3, 0.1, -0.2, 0.4, 0.1, 0.0])
    ref = path_of(OFF)  # the same samples from rest, unramped
    raw = feed(ref, [13, 14, 15, 16, 17, 18], [0.3, 0.1, -0.2, 0.4, 0.1, 0.0])
    assert c.counts.restarts == 1
    # the residual of the old command was 0 (ground at rest): the command is the ramp alone
    assert c.command_v == pytest.approx(raw[-1], rel=1e-12)
    c2 = path_of(sens)
    feed(c2, list(range(10)), [0.0] * 10)
    got = feed(c2, [13, 14, 15, 16], [0.3, 0.1, -0.2, 0.4])
    assert got == pytest.approx([0.0, 0.25 * raw[1], 0.5 * raw[2], 0.75 * raw[3]], rel=1e-12)


def test_without_schedule_and_ramp_the_loop_is_the_plain_generator_and_pid() -> None:
    """restart_highpass_hz = 0 and restart_ramp_s = 0: simulate equals a loop written from the
    plain Tustin CommandGenerator and the PID (the formulation before the supervised path), to
    rounding (trapezoidal state space vs biquad: 1e-9 of the motion)."""
    from hydro_iso.config import load_case
    from hydro_iso.core.control import PID
    from hydro_iso.core.loop import simulate
    from hydro_iso.core.plant import GroundSample, LinearPlant

    ctrl, case = ControllerParams(), load_case("case2", 1.0)
    n = 1000
    t = np.arange(n + 1) * T
    gx, gv, ga = case.motion.evaluate(t)
    plant, gen, pid = LinearPlant(PLANT, T), CommandGenerator(OFF, K, T), PID(ctrl, T)
    state, held, machine = plant.initial_state(GroundSample(gx[0], gv[0], ga[0])), 0.0, []
    for k in range(n):
        out = plant.output(state)
        machine.append(out.x_machine_m)
        new = PLANT.valve_driver_a_per_v * pid.update(gen.update(float(ga[k])), K * out.stroke_m)
        state = plant.step(state, held, GroundSample(gx[k], gv[k], ga[k]),
                           GroundSample(gx[k + 1], gv[k + 1], ga[k + 1]))
        held = new
    run = simulate(case.motion, 1.0, 1000.0, PLANT, ctrl, OFF, "linear")
    ref = np.array(machine)
    assert np.max(np.abs(run.machine_m - ref)) < 1e-9 * np.std(ref) + 1e-18
