"""The fault scenarios of ``hydro-iso faults`` on the running node processes, with assertions
(each scenario's own pass/fail checks, plus the key figures named here)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hydro_iso.testing import faults

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def assert_ok(result: faults.ScenarioResult) -> None:
    assert result.ok, f"{result.name}: {result.failures}; measured {result.measured}"


@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="judges trip detection within periods and the ramp in ms of a realtime "
                          "loop")
def test_controller_stall_trips_after_the_timeout_and_resumes_bumplessly(
        tmp_path: Path, domain_id: int) -> None:
    r = faults.controller_stall(tmp_path, domain_id, stall_s=0.8)
    assert_ok(r)
    m = r.measured
    timeout_ms = 1e3 * faults.TIMEOUT_S
    assert timeout_ms <= m["detect_after_last_command_ms"] <= timeout_ms + 2.5
    assert m["safe_state_after_sigstop_ms"] <= 1e3 * (faults.TIMEOUT_S + faults.RAMP_S) + 2.0
    assert abs(m["current_step_at_resumption_a"]) <= 0.005


@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="judges detection and safe state in ms of a realtime loop")
def test_controller_killed_leaves_the_valve_at_zero(tmp_path: Path, domain_id: int) -> None:
    r = faults.controller_killed(tmp_path, domain_id)
    assert_ok(r)
    assert r.measured["valve_current_now_a"] == 0.0


@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="judges the fault report and recovery times of a realtime loop")
def test_silent_ground_sensor_fades_the_command_and_recovers(tmp_path: Path,
                                                             domain_id: int) -> None:
    r = faults.ground_stall(tmp_path, domain_id)
    assert_ok(r)
    assert r.measured["warn_after_sigstop_ms"] < 50 + 1e3 * 0.5 + 100  # timeout + spacing


@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="a realtime loop must keep running through the frozen interval")
def test_frozen_ground_sensor_is_reported(tmp_path: Path, domain_id: int) -> None:
    assert_ok(faults.ground_frozen(tmp_path, domain_id, frozen_s=0.6))


@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="judges the controller's reaction in ms and the resumed rate of a "
                          "realtime loop")
def test_plant_death_is_noticed_without_wind_up(tmp_path: Path, domain_id: int) -> None:
    r = faults.plant_killed(tmp_path, domain_id)
    assert_ok(r)
    assert not math.isnan(r.measured["controller_error_after_kill_ms"])
    assert r.measured["saturated_fraction_first_300"] <= 0.05


#: issue 9's acceptance figure for a controller restart.  Its windows hold no platform stall
#: (testing.stalls): before, it failed on this VM whenever the whole machine stopped for 20-30 ms
#: inside one (3 of 3 in a targeted run, 3 of 5 `hydro-iso faults` runs).  Passed 10 of 11
#: targeted runs since and every `hydro-iso faults` run, but inside the full suite's fresh-clone
#: CI it reran in 2 of 3 runs (cause not found, 2026-12-24): in the acceptance set (``-m
#: acceptance``) until it is
@pytest.mark.acceptance
@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="judges the isolation over a 1 s window of a realtime loop")
def test_controller_restart_starts_from_a_safe_command_and_isolates_again(
        tmp_path: Path, domain_id: int) -> None:
    r = faults.controller_restarted(tmp_path, domain_id)
    assert_ok(r)
    m = r.measured
    assert m["saturated_fraction_first_300"] <= 0.05
    assert m["isolation_after_restart_pct"] >= m["isolation_reference_pct"] - 5.0
    # the physics: offline, the same restart (restart-controller) gives 64.8-64.9 % from 0.5 s
    # after the first command, the undisturbed loop 62.7-64.0 % in any 1 s window
    assert 58.0 <= m["isolation_after_restart_pct"] <= 70.0


@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="judges the command count of a realtime loop over a time window")
def test_bad_messages_are_dropped_and_the_loop_runs_on(tmp_path: Path, domain_id: int) -> None:
    assert_ok(faults.bad_messages(tmp_path, domain_id, n=200))


@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="judges the loss in seconds and the plant rate of a realtime loop")
def test_recorder_killed_loses_at_most_one_flush_interval(tmp_path: Path) -> None:
    r = faults.recorder_killed(tmp_path, 230)  # 230-231: this module's own (recorder) domains
    assert_ok(r)
    assert r.measured["lost_s_max"] <= faults.FLUSH_INTERVAL_S + faults.LOSS_MARGIN_S
    assert r.measured["sequence_gaps"] == 0


#: acceptance set (``-m acceptance``): the recorder no longer hangs on a full disk (5 of 18 runs
#: were alive 10 s after the fill before 2026-12-24's fix) and stopped within the limit in 20
#: of 20 targeted scenario runs (0.72-1.43 s), but inside the full fresh-clone CI suite it failed
#: 3 attempts of 3 (the last 1.63 s, its ERROR 0.64 s after the fill, 30 platform stalls in the
#: scenario, 624 ms in all); the stop is now judged outside platform stalls, not yet seen in CI
@pytest.mark.acceptance
@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="judges the time to stop and the plant rate of a realtime loop")
def test_disk_full_stops_the_recorder_and_the_loop_runs_on(tmp_path: Path) -> None:
    try:
        r = faults.disk_full(tmp_path, 231)
    except RuntimeError as err:
        if "cannot mount" in str(err):
            pytest.skip(str(err))
        raise
    assert_ok(r)
    assert r.measured["recorder_exit_code"] == 1
    assert r.measured["recovered_messages"] == r.measured["messages_on_disk"] > 0
