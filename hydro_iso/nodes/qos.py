# mypy: disable-error-code="no-untyped-call"
"""QoS of every topic, chosen once (see the README topic table for the reasons).

* Sample streams (``/joint_states``, ``/ground/imu``, ``/sim/*``, pressures): RELIABLE,
  KEEP_LAST 10 for the readers, KEEP_LAST :data:`SAMPLE_WRITER_DEPTH` (1000) for the realtime
  writers (what a starved reliable reader can still get retransmitted), VOLATILE.  On one host
  a reliable writer costs no extra latency while nothing is lost, and a recorder gets complete
  series; KEEP_LAST keeps a slow reader from ever blocking the 1 kHz writer (it loses the
  oldest samples instead).  A best-effort reader (e.g. ``ros2 topic echo --qos-reliability
  best_effort``) still matches.
* ``/valve/commands``: RELIABLE, KEEP_LAST 1: only the newest command matters to the plant,
  which holds it between samples.
* Lockstep: every loop topic and ``/clock`` become RELIABLE, KEEP_LAST 1000, TRANSIENT_LOCAL,
  so no handshake message is lost, not even one sent before the peer's reader matched (late
  joiners get the history).  The plant never runs more than two samples ahead of the slowest
  node; the depth is for a recorder, which lags behind a lockstep run (it paces the loop to
  ~700 steps/s and the plant waits at exit until its samples are acknowledged).  10000 would
  cost a factor 3 in lockstep speed (Fast DDS), 1000 costs nothing measurable.
* ``/diagnostics``: RELIABLE, KEEP_LAST 10 (the ROS default, as diagnostic_aggregator expects).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

SAMPLE_DEPTH = 10
#: History of a realtime sample writer [samples]: what a reliable reader that was starved of CPU
#: (the recorder behind three SCHED_FIFO loop nodes on 2 cores) can still get retransmitted.
#: With the writers at 10, 1 kHz bench runs at load 8-9 lost 5083 and 420 samples in the
#: recorder; at 1000 (1 s), 2 and 0.  Costs memory only (~0.2 MB per topic): a KEEP_LAST writer
#: overwrites its oldest sample, it never blocks.
SAMPLE_WRITER_DEPTH = 1000
LOCKSTEP_DEPTH = 1000


def sample_qos(lockstep: bool = False) -> QoSProfile:
    """Sensor and state streams."""
    if lockstep:
        return _lockstep()
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SAMPLE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def sample_writer_qos(lockstep: bool = False) -> QoSProfile:
    """Writers of the sample streams: :func:`sample_qos` with a history of
    :data:`SAMPLE_WRITER_DEPTH` in realtime."""
    profile = sample_qos(lockstep)
    if not lockstep:
        profile.depth = SAMPLE_WRITER_DEPTH
    return profile


def command_qos(lockstep: bool = False) -> QoSProfile:
    """``/valve/commands``."""
    if lockstep:
        return _lockstep()
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def clock_qos() -> QoSProfile:
    """``/clock`` published by the lockstep plant (rclpy's time source matches it too)."""
    return _lockstep()


def diagnostics_qos() -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def _lockstep() -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOCKSTEP_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
