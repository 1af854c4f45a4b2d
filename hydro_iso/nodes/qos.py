# mypy: disable-error-code="no-untyped-call"
"""QoS of every topic, chosen once (see the README topic table for the reasons).

* Sample streams (``/joint_states``, ``/ground/imu``, ``/sim/*``, pressures): RELIABLE,
  KEEP_LAST 10, VOLATILE.  (Writers keeping 1000 samples, so that a recorder starved of CPU
  could get its lost datagrams retransmitted, were tried and taken back: at load 4-6 the loop's
  isolation in the 1 kHz bench fell to 12.6 and 0.4 % in two of three runs, likely the
  retransmissions' cost in the plant's SCHED_FIFO middleware threads.)  On one host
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
LOCKSTEP_DEPTH = 1000


def sample_qos(lockstep: bool = False) -> QoSProfile:
    """Sensor and state streams."""
    if lockstep:
        return _lockstep()
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=SAMPLE_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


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
