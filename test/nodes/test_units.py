"""Pure parts of the node layer: message conversion, deadlines, the controller's supervisors
(the plant's command hold / watchdog: test/faults/test_command_hold.py)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from hydro_iso.core.plant import GroundSample
from hydro_iso.nodes import convert, wire
from hydro_iso.nodes.timing import DeadlineLoop

MS = 1_000_000


def _cdr(msg: object) -> bytes:
    from rclpy.serialization import serialize_message

    return bytes(serialize_message(msg))


def test_command_roundtrip_carries_the_feedback_stamp() -> None:
    msg = convert.command_msg(0.0123, 1_700_000_000_123_456_789)
    assert list(msg.data) == [0.0123]
    assert wire.command_value(_cdr(msg)) == (0.0123, 1_700_000_000_123_456_789)
    plain = convert.command_msg(0.5)
    assert wire.command_value(_cdr(plain)) == (0.5, None)
    with pytest.raises(convert.ConversionError, match="empty data"):
        wire.command_value(_cdr(type(msg)()))


def test_ground_and_imu_messages_follow_the_contract() -> None:
    g = GroundSample(1e-5, 2e-3, -0.3)
    stamp, back = wire.ground_sample(_cdr(convert.ground_msg(1_234_567_890, g)))
    assert (stamp, back) == (1_234_567_890, g)
    imu = convert.imu_msg(5, -0.3)
    assert imu.orientation_covariance[0] == -1.0
    assert wire.imu_accel(_cdr(imu)) == (5, -0.3)
    with pytest.raises(convert.ConversionError, match="no joint named 'ground'"):
        wire.ground_sample(_cdr(convert.joint_msg(0, "machine", 0.0, 0.0, 0.0)))


def test_deadline_loop_keeps_absolute_deadlines() -> None:
    starts: list[int] = []

    def tick(k: int, deadline_ns: int) -> bool:
        starts.append(deadline_ns)
        if k == 5:
            time.sleep(0.0035)  # an overrun: the next samples catch up on the same grid
        return k < 199

    loop = DeadlineLoop(MS, tick, spin_ns=50_000)
    loop.start()
    deadline = time.monotonic() + 5.0
    while loop.running and time.monotonic() < deadline:
        time.sleep(0.01)
    assert loop.error is None and len(starts) == 200
    np.testing.assert_array_equal(np.diff(starts), MS)  # no drift, no skipped sample
    assert loop.stats.overruns >= 1
    assert abs(loop.stats.snapshot().rate_hz - 1000.0) < 50.0


def test_the_deadline_thread_runs_above_the_rest_of_its_process() -> None:
    """Under SCHED_FIFO the loop's thread takes its process's priority + 1 (it must preempt
    its own executor and middleware threads on a shared CPU); at normal scheduling nothing
    changes."""
    import os
    import threading

    seen: list[tuple[int, int]] = []

    def tick(k: int, deadline_ns: int) -> bool:
        seen.append((os.sched_getscheduler(0), os.sched_getparam(0).sched_priority))
        return False

    def run_loop(priority: int) -> None:
        if priority:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        loop = DeadlineLoop(MS, tick, spin_ns=0, freeze_gc=False)
        loop.start()
        loop._thread.join(5.0)

    run_loop(0)
    assert seen == [(os.SCHED_OTHER, 0)]
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pytest.skip("SCHED_FIFO not permitted here")
    seen.clear()
    owner = threading.Thread(target=run_loop, args=(12,))  # FIFO only in that thread
    owner.start()
    owner.join(5.0)
    assert seen == [(os.SCHED_FIFO, 13)]


def test_feedback_supervisor_and_fade() -> None:
    from hydro_iso.core.command import Fade, FeedbackSupervisor

    fb = FeedbackSupervisor(MS, timeout_periods=50)
    assert not fb.arrived(0, 0) and not fb.check(49 * MS)
    assert fb.check(51 * MS) and fb.lost and not fb.check(60 * MS)  # reported once
    assert fb.arrived(60 * MS, 60 * MS) and not fb.lost  # resumed: re-initialise
    assert not fb.arrived(61 * MS, 61 * MS)
    assert fb.arrived(200 * MS, 62 * MS)  # stamps jumped: samples missed

    fade = Fade(1e-3, duration_s=0.01)
    fade.start(-1.0)
    values = [fade.next() for _ in range(12)]
    np.testing.assert_allclose(values[:11], -1.0 + 0.1 * np.arange(11), atol=1e-12)
    assert values[-1] == 0.0


def test_qos_conversion_to_the_bag_type_and_back() -> None:
    """nodes.qos is the one rclpy <-> bag.qos.Qos conversion (recorder and player)."""
    from rclpy.duration import Duration

    from hydro_iso.bag.qos import INFINITE_NS, Qos
    from hydro_iso.nodes import qos

    lockstep = qos.from_rclpy(qos.sample_qos(lockstep=True))
    assert (lockstep.history, lockstep.depth, lockstep.reliability, lockstep.durability) == (
        "keep_last", qos.LOCKSTEP_DEPTH, "reliable", "transient_local")
    for profile in (qos.sample_qos(), qos.command_qos(), qos.clock_qos(), qos.progress_qos()):
        assert qos.to_rclpy(qos.from_rclpy(profile), profile.depth) == profile
    timed = qos.sample_qos()
    timed.deadline = Duration(nanoseconds=5_000_000)
    assert qos.from_rclpy(timed).deadline_ns == 5_000_000
    assert qos.to_rclpy(qos.from_rclpy(timed), 10) == timed
    # what a bag may hold that rclpy cannot request: unknown policies and infinite durations
    # fall back to rclpy's defaults
    from rclpy.qos import HistoryPolicy, QoSProfile

    odd = qos.to_rclpy(Qos(reliability="unknown", durability="system_default", liveliness="x",
                           deadline_ns=INFINITE_NS), 3)
    assert odd == QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=3)
