"""Platform-stall detection (hydro_iso.testing.stalls): the interval arithmetic, and the canaries
end to end, a stall made by stopping them with SIGSTOP (which a canary cannot tell from the
machine stopping)."""

from __future__ import annotations

import os
import signal
import time

import pytest

from hydro_iso.testing.stalls import (
    LATE_NS,
    PlatformStalls,
    clean_window,
    last_clean_window,
    overlap,
    stalled_ns,
)

MS = 1_000_000


def test_overlap_keeps_only_the_times_every_cpu_was_late() -> None:
    assert overlap([[(0, 10), (20, 30)], [(5, 25)]]) == [(5, 10), (20, 25)]
    assert overlap([[(0, 10)], [(10, 20)]]) == []  # touching is not overlapping
    assert overlap([[(0, 10)], [(2, 4)], [(3, 8)]]) == [(3, 4)]
    assert overlap([[(30, 40), (0, 10)], [(0, 50)]]) == [(0, 10), (30, 40)]  # unsorted input
    assert overlap([]) == []


def test_clean_window_skips_stalls_and_their_settling_time() -> None:
    assert clean_window(0, 10, 100, [], 3) == 0
    assert clean_window(0, 10, 100, [(15, 17)], 3) == 0  # the stall is after the window
    assert clean_window(0, 10, 100, [(5, 7)], 3) == 10  # after the stall + 3 settling
    assert clean_window(0, 10, 100, [(5, 7), (12, 14), (40, 41)], 3) == 17
    assert clean_window(0, 10, 15, [(5, 7)], 3) is None  # no room before the end
    assert clean_window(20, 10, 100, [(5, 7)], 3) == 20  # stall long before the start
    assert clean_window(8, 10, 100, [(5, 7)], 3) == 10  # still settling at the start


def test_last_clean_window_ends_before_the_last_stall() -> None:
    assert last_clean_window(100, 10, 0, [], 3) == 90
    assert last_clean_window(100, 10, 0, [(95, 97)], 3) == 85
    assert last_clean_window(100, 10, 0, [(80, 82)], 3) == 90  # settled by 85
    assert last_clean_window(100, 10, 0, [(80, 88)], 3) == 70  # 91 + 10 > 100
    assert last_clean_window(100, 10, 75, [(80, 88)], 3) is None
    assert last_clean_window(100, 10, 0, [(120, 130)], 3) == 90  # after the end


def test_stalled_ns_sums_the_part_inside() -> None:
    assert stalled_ns(0, 100, [(10, 20), (90, 120), (200, 300)]) == 20
    assert stalled_ns(0, 100, []) == 0


def _stop_for(pids: list[int], seconds: float) -> tuple[int, int]:
    t0 = time.time_ns()
    for pid in pids:
        os.kill(pid, signal.SIGSTOP)
    time.sleep(seconds)
    for pid in pids:
        os.kill(pid, signal.SIGCONT)
    return t0, time.time_ns()


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs 2 CPUs")
def test_canaries_report_a_stall_of_every_cpu_and_not_of_one() -> None:
    mon = PlatformStalls()
    if not mon.running:
        mon.stop()
        pytest.skip(mon.reason)
    pids = [p.pid for p in mon._procs]
    time.sleep(0.2)
    all_a, all_b = _stop_for(pids, 0.1)  # "the machine" stops
    time.sleep(0.2)
    one_a, one_b = _stop_for(pids[:1], 0.1)  # one CPU's canary only
    time.sleep(0.2)
    stalls = mon.stop()
    seen = [(a, b) for a, b in stalls if a < all_b and b > all_a]
    assert len(seen) == 1, stalls
    a, b = seen[0]
    # the canaries' deadlines fall every 1 ms: the stall starts <= 1 ms (+ wake-up) after
    # SIGSTOP and ends when the last of them ran again
    assert 90 * MS <= b - a <= 100 * MS + LATE_NS + 50 * MS, (b - a) / MS
    assert not [(a, b) for a, b in stalls if a < one_b and b > one_a], stalls
    assert mon.stop() == stalls  # idempotent
