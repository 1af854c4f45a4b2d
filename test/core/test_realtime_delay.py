"""The realtime loop's extra command delay and the machine accelerometer's response in the
linear model (lti: z^-N on the command path, the sensor's filter in the damping's), checked
against the time-domain loop (simulate with ``delay-command@0:N`` and a machine accelerometer
of finite bandwidth), and in tune's uncertainty set (against lti.report point by point)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hydro_iso.config import load_controller
from hydro_iso.core.ground import GroundMotion, Sines
from hydro_iso.core.injection import FaultSpecError, parse_fault
from hydro_iso.core.loop import SimResult, simulate
from hydro_iso.core.lti import closed_loop_poles, loop_response, report
from hydro_iso.core.params import ControllerParams, MachineAccelParams, PlantParams, SensorParams
from hydro_iso.core.tune import (
    DEFAULT_SET,
    PlantSet,
    TuneError,
    design_points,
    evaluate,
    parse_uncertainty,
    perturbed,
    point_delay,
    point_sensor,
)

P = PlantParams()
S = SensorParams()
RATE = 1000.0
IDEAL = MachineAccelParams().sensor()
#: tuned_damped as designed before the realtime delay was in tune's set (8e0b01e): 0 extra
#: samples only; a fixed controller for the checks below
OLD_DAMPED = ControllerParams(
    kp=0.07734560156623477, ki_per_s=11660.723199678017, notch_hz=97.31558310751223,
    notch_width_hz=92.85201630695484, notch_depth=6.143788318826094e-09,
    feedforward_gain=78.91734902454692, feedforward_lead_s=0.0006537869456368435,
    damping_gain_v_per_m_s2=0.3327712168562297, damping_hz=438.7795066199265,
    damping_ratio=38.516205189912846, damping_zero_hz=138.58191702220566,
    damping_zero_ratio=0.5098084550251093, damping_pole_hz=379.90133078374527,
    damping_pole_ratio=0.5710947011962889)


def _ratio(run: SimResult, f: float, t0: float = 1.0) -> complex:
    """Complex machine / ground amplitude over whole periods after ``t0``."""
    w = run.t_s >= t0
    ph = np.exp(-2j * math.pi * f * run.t_s[w])
    return complex(np.sum(run.machine_m[w] * ph) / np.sum(run.ground_m[w] * ph))


def _preset(name: str) -> ControllerParams:
    if name == "old_damped":
        return OLD_DAMPED
    ctrl = load_controller(name)
    assert ctrl is not None
    return ctrl


@pytest.mark.parametrize(("preset", "delay", "freq_hz"), [
    ("tuned", 1, 90.0), ("tuned", 1, 142.0), ("tuned", 2, 142.0),
    ("tuned_damped", 1, 90.0), ("tuned_damped", 1, 142.0), ("tuned_damped", 1, 200.0),
    ("old_damped", 1, 142.0)])
def test_extra_delay_in_lti_is_the_delayed_command_in_the_time_domain(
        preset: str, delay: int, freq_hz: float) -> None:
    """The time-domain loop with every command reaching the plant ``delay`` periods later
    (``delay-command@0:N``: the plant's command hold, the controller object of the nodes) gives
    lti's complex transmissibility with ``extra_delay_samples=N`` to 0.5 % and 0.5 deg (the
    residual is the command generator's slowly relaxing high-pass after its start: 4e-4 at
    90 Hz, 2e-5 at 142 Hz after 1 s, as for the undelayed loop in test_damping); and the delay
    matters far more than that (so the check could fail)."""
    ctrl = _preset(preset)
    motion = GroundMotion((Sines((1e-6,), (freq_hz,)),), ramp_s=0.05)
    run = simulate(motion, 3.0, RATE, P, ctrl, S, "linear",
                   faults=[parse_fault(f"delay-command@0:{delay}")])
    got = _ratio(run, freq_hz)
    f = np.array([freq_hz])
    want = complex(loop_response(P, ctrl, S, RATE, f,
                                 extra_delay_samples=delay).transmissibility[0])
    assert abs(got) == pytest.approx(abs(want), rel=5e-3)
    assert abs(np.angle(got / want, deg=True)) < 0.5
    undelayed = complex(loop_response(P, ctrl, S, RATE, f).transmissibility[0])
    assert abs(want / undelayed - 1.0) > 0.05


def test_extra_delay_is_z_inverse_on_the_loop_gain() -> None:
    """Closed form: the loop broken at the valve current gets exactly z^-N (|L| unchanged,
    -360 N f / rate degrees), for the undamped and the damped loop."""
    f = np.geomspace(1.0, 490.0, 50)
    zinv = np.exp(-2j * math.pi * f / RATE)
    for name in ("tuned", "tuned_damped"):
        ctrl = _preset(name)
        l0 = loop_response(P, ctrl, S, RATE, f).loop_gain
        for n in (1, 2):
            ln = loop_response(P, ctrl, S, RATE, f, extra_delay_samples=n).loop_gain
            np.testing.assert_allclose(ln, l0 * zinv ** n, rtol=1e-12)


def test_poles_with_extra_delay_predict_the_time_domain() -> None:
    """The damped preset designed without delay in the set is stable with one extra sample
    (min|1+L| 0.19) and unstable with two (the Nyquist curve encircles -1 although min|1+L| is
    0.46: only the poles tell); the delayed time-domain loop (output limit out of the way)
    decays and grows accordingly."""
    ctrl = replace(OLD_DAMPED, output_limit_v=1e3)
    rho = {n: float(np.max(np.abs(closed_loop_poles(P, ctrl, RATE, extra_delay_samples=n))))
           for n in (0, 1, 2)}
    assert rho[0] < 1.0 and rho[1] < 1.0 < rho[2]
    assert report(P, ctrl, S, RATE, extra_delay_samples=2).stable is False
    motion = GroundMotion((Sines((1e-6,), (20.0,)),), ramp_s=0.05)
    amp = {}
    for n in (1, 2):
        run = simulate(motion, 1.5, RATE, P, ctrl, S, "linear",
                       faults=[parse_fault(f"delay-command@0:{n}")])
        amp[n] = float(np.max(np.abs(run.machine_m[-100:])))
    assert amp[1] < 2e-6 and amp[2] > 100.0 * amp[1]


def test_delay_command_spec() -> None:
    assert str(parse_fault("delay-command@0.5:2")) == "delay-command@0.5:2"
    assert str(parse_fault("delay-command@0")) == "delay-command@0:1"  # default one sample
    for bad in ("delay-command@0:0", "delay-command@0:1.5"):
        with pytest.raises(FaultSpecError, match="whole number of samples"):
            parse_fault(bad)


def test_delay_command_from_a_later_time_changes_nothing_before_it() -> None:
    """The loop is the fault-free loop until T (bit for bit), and differs after it."""
    ctrl = _preset("tuned_damped")
    motion = GroundMotion((Sines((1e-6,), (142.0,)),), ramp_s=0.05)
    a = simulate(motion, 0.6, RATE, P, ctrl, S, "nonlinear")
    b = simulate(motion, 0.6, RATE, P, ctrl, S, "nonlinear",
                 faults=[parse_fault("delay-command@0.4:1")])
    k = 400
    np.testing.assert_array_equal(a.current_a[:k + 1], b.current_a[:k + 1])
    # the command computed at sample 400 reaches the plant one period later
    assert b.current_a[k + 1] == a.current_a[k]
    assert not np.array_equal(a.machine_m[k + 5:], b.machine_m[k + 5:])


@pytest.mark.parametrize("bandwidth_hz", [300.0, 450.0])
def test_machine_accelerometer_bandwidth_in_lti_is_the_sensor_in_the_time_domain(
        bandwidth_hz: float) -> None:
    """The damped loop with a Butterworth machine accelerometer: lti's transmissibility with
    ``machine_sensor`` against simulate with the same sensor at 142 Hz (0.5 %, 0.5 deg); an
    ideal sensor given explicitly is the default bit for bit; a gain error scales the damping."""
    ctrl = _preset("tuned_damped")
    sensor = replace(IDEAL, accel_bandwidth_hz=bandwidth_hz)
    motion = GroundMotion((Sines((1e-6,), (142.0,)),), ramp_s=0.05)
    run = simulate(motion, 3.0, RATE, P, ctrl, S, "linear", machine_sensor=sensor)
    f = np.array([142.0])
    want = complex(loop_response(P, ctrl, S, RATE, f, machine_sensor=sensor).transmissibility[0])
    got = _ratio(run, 142.0)
    assert abs(got) == pytest.approx(abs(want), rel=5e-3)
    assert abs(np.angle(got / want, deg=True)) < 0.5
    ideal = loop_response(P, ctrl, S, RATE, f).transmissibility[0]
    assert abs(want / ideal - 1.0) > 0.05  # the sensor's lag is visible at the mode
    np.testing.assert_array_equal(loop_response(P, ctrl, S, RATE, f, machine_sensor=IDEAL)
                                  .loop_gain, loop_response(P, ctrl, S, RATE, f).loop_gain)
    half = replace(IDEAL, accel_sensitivity=0.5)
    np.testing.assert_allclose(
        loop_response(P, ctrl, S, RATE, f, machine_sensor=half).loop_gain,
        loop_response(P, replace(ctrl, damping_gain_v_per_m_s2=0.5
                                 * ctrl.damping_gain_v_per_m_s2), S, RATE, f).loop_gain,
        rtol=1e-12)


def test_uncertainty_spec_realtime_entries() -> None:
    unc = parse_uncertainty("K_ce=1:1,delay_samples=0:2,machine_accel_hz=300:inf")
    assert unc["delay_samples"] == (0.0, 2.0) and unc["machine_accel_hz"] == (300.0, math.inf)
    assert "delay_samples" not in parse_uncertainty("")  # default: no extra delay
    assert parse_uncertainty("machine_accel_hz=inf:inf")["machine_accel_hz"] == (math.inf,
                                                                                 math.inf)
    for bad, msg in (("delay_samples=0:1.5", "whole samples"),
                     ("delay_samples=1:0", "whole samples"),
                     ("delay_samples=0:9", "whole samples"),
                     ("machine_accel_hz=0:inf", "bandwidths"),
                     ("machine_accel_hz=450:300", "bandwidths"),
                     ("delay=0:1", "unknown")):
        with pytest.raises(TuneError, match=msg):
            parse_uncertainty(bad)
    unc = dict(DEFAULT_SET, K_ce=(1.0, 1.0), K_Q=(1.0, 1.0), delay_samples=(0.0, 1.0),
               machine_accel_hz=(300.0, math.inf))
    pts = design_points(P, unc, 3, 1)
    # (9 corners + 3 interior) at 2 delays x 2 sensors, the nominal level first
    assert len(pts) == 12 * 4
    assert pts[0] == {"K_ce": 1.0, "K_Q": 1.0, "K_L": 1.0, "M": 1.0, "delay_samples": 0.0,
                      "machine_accel_hz": math.inf}
    assert {(p["delay_samples"], p["machine_accel_hz"]) for p in pts} == {
        (0.0, math.inf), (1.0, math.inf), (0.0, 300.0), (1.0, 300.0)}
    assert len(design_points(P, unc, 3, 1, corners=False)) == 3 * 4


def test_tune_set_with_delay_and_sensor_agrees_with_report() -> None:
    """tune's vectorised evaluation (poles grouped by delay and sensor, z^-N on its grid, the
    sensor in the measured acceleration) against lti.report one point at a time: stability at
    every point; min|1+L| (tune's 300-point grid against report's 1500) to 0.01 for the
    undamped preset, whose Nyquist curve is smooth; |T| at the targets to 1e-9."""
    unc = dict(DEFAULT_SET, K_ce=(1.0, 1.0), K_Q=(1.0, 1.0), delay_samples=(0.0, 2.0),
               machine_accel_hz=(300.0, math.inf))
    pts = design_points(P, unc, 2, 5)
    ps = PlantSet.build(P, S, pts, RATE, [5.0, 20.0], machine_sensor=IDEAL)
    for name in ("tuned", "old_damped", "tuned_damped"):
        ctrl = _preset(name)
        fg = evaluate(ctrl, ps)
        unstable = {0: 0, 1: 0, 2: 0}
        for i, fac in enumerate(pts):
            kw = {"extra_delay_samples": point_delay(fac), "machine_sensor": point_sensor(IDEAL,
                                                                                       fac)}
            rep = report(perturbed(P, fac), ctrl, S, RATE, **kw)  # type: ignore[arg-type]
            assert rep.stable == fg.stable[i], (name, fac)
            unstable[point_delay(fac)] += not rep.stable
            if name == "tuned":
                assert fg.min_return_difference[i] == pytest.approx(
                    rep.min_return_difference, abs=0.01), fac
            t = loop_response(perturbed(P, fac), ctrl, S, RATE, np.array([5.0, 20.0]),
                              **kw).transmissibility  # type: ignore[arg-type]
            np.testing.assert_allclose(fg.abs_t[i], np.abs(t), rtol=1e-9)
        if name == "old_damped":  # designed without delay: it fails with one extra sample
            assert unstable[1] > 0
        if name == "tuned_damped":  # designed with 0 and 1 extra samples: holds there
            assert unstable[0] == unstable[1] == 0


def test_transmissibility_cli_extra_delay(capsys: pytest.CaptureFixture[str]) -> None:
    """``transmissibility --extra-delay N`` is lti.report with N extra samples; bad N: exit 2."""
    import json

    from hydro_iso.cli import main

    assert main(["transmissibility", "--controller", "tuned", "--extra-delay", "1",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    want = report(P, _preset("tuned"), S, RATE, extra_delay_samples=1)
    assert out["extra_delay_samples"] == 1
    assert out["min_return_difference"] == pytest.approx(want.min_return_difference, rel=1e-12)
    assert out["iso_pct_at"]["20"] == pytest.approx(want.iso_pct_at["20"], rel=1e-12)
    assert out["iso_pct_at"]["20"] < report(P, _preset("tuned"), S, RATE).iso_pct_at["20"] - 5
    assert main(["transmissibility", "--extra-delay", "-1"]) == 2
    assert "--extra-delay -1" in capsys.readouterr().err
