"""The plant's command hold and watchdog (core.watchdog.CommandHold), without ROS: hand-computed
sequences for the hold, the trip and ramp, bumpless resumption from the safe state (after a
trip, a deactivation and at the start), and which late commands are taken."""

from __future__ import annotations

import numpy as np
import pytest

from hydro_iso.core.watchdog import WATCHDOG_RAMP_S, WATCHDOG_TIMEOUT_S, CommandHold

MS = 1_000_000
TAU_MS = 0.2 * 50.0  # resumption offset time constant: ramp_s / 5


def resumed(hold: CommandHold, command_a: float, ks: range, answers: bool = False
            ) -> list[float]:
    """Latched currents for one command per sample k (received at k ms)."""
    out = []
    for k in ks:
        hold.command(command_a, k * MS, k * MS if answers else None)
        out.append(hold.latch(k * MS))
    return out


def test_first_command_after_the_start_is_approached_from_zero() -> None:
    hold = CommandHold(MS, timeout_periods=2.0, ramp_s=0.05, full_scale_a=0.02)
    assert hold.latch(0) == 0.0  # nothing received yet: 0 A
    got = resumed(hold, -0.02, range(1, 11))  # a wound-up controller's first commands
    expected = -0.02 + 0.02 * np.exp(-np.arange(1, 11) / TAU_MS)
    np.testing.assert_allclose(got, expected, rtol=1e-12)
    assert hold.resumptions == 1 and hold.trips == 0
    assert hold.resume_step_a == pytest.approx(expected[0])  # -1.9 mA, not -20 mA


def test_hold_ramps_to_zero_after_the_timeout_and_resumes_bumplessly() -> None:
    hold = CommandHold(MS, timeout_periods=2.0, ramp_s=0.05, full_scale_a=0.02)
    hold.latch(-200 * MS)
    resumed(hold, 0.01, range(-199, 0))  # converged on the command (the approach: above)
    hold.command(0.01, 0)
    assert [hold.latch(k * MS) for k in range(3)] == [0.01, 0.01, 0.01]
    ramp = [hold.latch(k * MS) for k in range(3, 30)]
    step = 0.02 * 1e-3 / 0.05  # full scale per ramp_s, per 1 ms sample
    np.testing.assert_allclose(ramp[:25], 0.01 - step * np.arange(1, 26), atol=1e-15)
    assert ramp[-1] == 0.0 and hold.tripped and hold.trips == 1
    assert hold.safe_at_ns == 27 * MS and hold.current_at_trip_a == 0.01
    # resumption is bumpless: the offset from the safe state decays with tau = ramp_s / 5
    follow = resumed(hold, -0.005, range(30, 45))
    expected = -0.005 + 0.005 * np.exp(-np.arange(1, 16) / TAU_MS)
    assert not hold.tripped
    np.testing.assert_allclose(follow, expected, rtol=1e-9)
    assert hold.resume_step_a == pytest.approx(expected[0])
    hold.command(0.003, 45 * MS)
    assert hold.latch(45 * MS) == pytest.approx(0.003 + (follow[-1] + 0.005) * np.exp(-0.1))
    # the plant's log keeps each trip (lossless, unlike a subscriber to /diagnostics)
    assert hold.events == [{"tripped_at_ns": 3 * MS, "after_command_ns": 3 * MS,
                            "current_a": 0.01, "safe_at_ns": 27 * MS,
                            "resumed_at_ns": 30 * MS, "resume_step_a": hold.resume_step_a}]


def test_ramp_follows_the_clock_and_stops_at_zero_when_the_loop_stops() -> None:
    hold = CommandHold(MS, timeout_periods=2.0, ramp_s=0.05, full_scale_a=0.02)
    hold.latch(-200 * MS)
    resumed(hold, 0.02, range(-199, 0))
    hold.command(0.02, 0)
    hold.latch(1 * MS)
    assert hold.latch(2 * MS) == 0.02 and not hold.tripped  # 2 periods old: not stale yet
    assert hold.latch(12 * MS) == pytest.approx(0.02 - 0.02 * 10e-3 / 0.05)  # 10 ms late
    assert hold.tripped and hold.trip_after_command_ns == 12 * MS
    hold.command(0.5, 14 * MS)  # over range: clamped to 0.02, approached from 0.016
    before = 0.02 - 0.02 * 10e-3 / 0.05
    first = 0.02 + (before - 0.02) * np.exp(-2.0 / 10.0)
    assert hold.latch(14 * MS) == pytest.approx(first)
    assert hold.clamped == 1 and hold.resume_step_a == pytest.approx(first - before)
    hold.command(0.5, 120 * MS)
    assert hold.latch(120 * MS) == pytest.approx(0.02, abs=1e-6)  # converged
    hold.force_zero()
    assert hold.output_a == 0.0
    hold.command(0.01, 125 * MS)
    assert hold.latch(125 * MS) == 0.0  # disabled: ignored


def test_a_late_command_is_held_until_the_timeout_not_two_periods() -> None:
    """At the default 0.1 s, a 40 ms scheduler gap (the worst seen) holds the command."""
    periods = WATCHDOG_TIMEOUT_S / 1e-3
    hold = CommandHold(MS, timeout_periods=periods, ramp_s=WATCHDOG_RAMP_S)
    hold.latch(0)
    resumed(hold, 0.015, range(1, 200))  # converged on 15 mA
    assert hold.output_a == pytest.approx(0.015, abs=1e-9)
    held = [hold.latch(k * MS) for k in range(200, 240)]  # 40 ms without a command
    assert held == [0.015] * 40 and hold.trips == 0
    assert [hold.latch(k * MS) for k in range(240, 300)] == [0.015] * 60  # up to 100 ms old
    assert hold.latch(300 * MS) == pytest.approx(0.015 - 0.02 * 1e-3 / 0.05)  # 101 ms: trips
    assert hold.trips == 1 and hold.trip_after_command_ns == 101 * MS


def test_deactivation_ramps_down_and_reactivation_resumes_bumplessly() -> None:
    hold = CommandHold(MS, timeout_periods=100.0, ramp_s=0.05, full_scale_a=0.02)
    hold.latch(0)
    resumed(hold, 0.01, range(1, 300))
    hold.disable()
    down = [hold.latch(k * MS) for k in range(300, 330)]
    np.testing.assert_allclose(down[:24], 0.01 - 0.0004 * np.arange(1, 25), atol=1e-15)
    assert down[-1] == 0.0 and hold.trips == 0  # not a watchdog trip
    hold.command(0.01, 330 * MS)  # ignored while disabled
    assert hold.latch(330 * MS) == 0.0
    hold.enable()
    back = resumed(hold, 0.01, range(331, 336))
    np.testing.assert_allclose(back, 0.01 - 0.01 * np.exp(-np.arange(1, 6) / TAU_MS))
    assert hold.resumptions == 2


def test_newest_command_is_taken_stale_duplicates_and_other_runs_dropped() -> None:
    hold = CommandHold(MS, timeout_periods=100.0)
    # before the first sample: a labelled command cannot answer a sample of this run
    assert "before this plant's first sample" in hold.command(0.01, 0, 5 * MS)
    hold.run_start_ns = 10 * MS
    assert "before this plant's first sample" in hold.command(0.01, 0, 9 * MS)
    assert hold.command(0.004, 1, 12 * MS) == ""
    assert "duplicate or out of order" in hold.command(0.02, 2, 12 * MS)
    assert "duplicate or out of order" in hold.command(0.02, 3, 11 * MS)
    assert hold.newest_a == 0.004 and hold.received_ns == 1
    # late (it answers a sample 60 ms back) but the newest: taken
    assert hold.command(0.006, 80 * MS, 20 * MS) == "" and hold.newest_a == 0.006
    assert hold.command(-0.003, 81 * MS) == ""  # unlabelled: taken as it comes
    assert hold.newest_a == -0.003 and hold.answers_ns == 20 * MS


def test_a_stall_of_the_plant_itself_does_not_trip_the_watchdog() -> None:
    """The plant publishes nothing for 1 s (its own stall): the controller had nothing to
    answer, so the time counts only from the first sample after its newest command."""
    hold = CommandHold(MS, timeout_periods=100.0, ramp_s=0.05)
    hold.latch(0)
    resumed(hold, 0.01, range(1, 200))
    hold.command(0.01, 199 * MS + MS // 2)  # the answer to the sample of 199 ms
    assert hold.latch(1200 * MS) == 0.01 and hold.trips == 0  # 1 s later: not stale
    assert [hold.latch(k * MS) for k in range(1201, 1301)] == [0.01] * 100
    assert hold.latch(1301 * MS) < 0.01 and hold.trips == 1  # 101 ms unanswered: trips
    assert hold.trip_after_command_ns == 1301 * MS - (199 * MS + MS // 2)


def test_bumpless_resumption_towards_full_scale_stays_within_full_scale() -> None:
    """The first command (-10 mA, approached from 0 A: offset +10 mA) is followed at once by a
    full-scale one: newest + decaying offset never exceeds full scale (found by hypothesis:
    0.02 A + 7e-8 A)."""
    hold = CommandHold(MS, timeout_periods=100.0, ramp_s=0.05, full_scale_a=0.02)
    outs = resumed(hold, -0.01, range(2)) + resumed(hold, 0.02, range(2, 300))
    assert max(abs(o) for o in outs) <= 0.02
    assert outs[2] == 0.02 and outs[-1] == 0.02
