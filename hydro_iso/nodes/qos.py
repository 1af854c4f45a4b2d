# mypy: disable-error-code="no-untyped-call"
"""QoS of every topic, chosen once (the README topic table; the reasons: docs/realtime.md).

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
* ``/recorder/progress`` (the recorder's lockstep flow control to the plant): as
  ``/valve/commands``, only the newest matters.

The one conversion between rclpy profiles and the bag layer's pure-data
:class:`~hydro_iso.bag.qos.Qos` (what a bag stores per publisher) is here too:
:func:`from_rclpy` (the recorder, offered profiles) and :func:`to_rclpy` (the player's
publishers, the recorder's subscriptions).
"""

from __future__ import annotations

from typing import Any

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from hydro_iso.bag.qos import INFINITE_NS, Qos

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


def progress_qos() -> QoSProfile:
    """``/recorder/progress``: the newest recorded ``/clock`` (the plant waits for it)."""
    return command_qos()


def diagnostics_qos() -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def _lockstep() -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOCKSTEP_DEPTH,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def from_rclpy(profile: QoSProfile) -> Qos:
    """The bag layer's :class:`Qos` of an rclpy (offered) profile; durations saturate at
    :data:`~hydro_iso.bag.qos.INFINITE_NS`."""

    def ns(duration: Any) -> int:
        value = int(duration.nanoseconds)
        return INFINITE_NS if value >= INFINITE_NS else value

    return Qos(
        history=HistoryPolicy(profile.history).name.lower(),
        depth=int(profile.depth),
        reliability=ReliabilityPolicy(profile.reliability).name.lower(),
        durability=DurabilityPolicy(profile.durability).name.lower(),
        deadline_ns=ns(profile.deadline),
        lifespan_ns=ns(profile.lifespan),
        liveliness=LivelinessPolicy(profile.liveliness).name.lower(),
        liveliness_lease_duration_ns=ns(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )


def to_rclpy(qos: Qos, depth: int) -> QoSProfile:
    """An rclpy KEEP_LAST ``depth`` profile with the policies of ``qos`` (unknown or system
    default -> rclpy's default; infinite or zero durations -> none)."""
    profile = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth)
    if qos.reliability in ("reliable", "best_effort"):
        profile.reliability = ReliabilityPolicy[qos.reliability.upper()]
    if qos.durability in ("volatile", "transient_local"):
        profile.durability = DurabilityPolicy[qos.durability.upper()]
    if qos.liveliness in ("automatic", "manual_by_topic"):
        profile.liveliness = LivelinessPolicy[qos.liveliness.upper()]
    if 0 < qos.deadline_ns < INFINITE_NS:
        profile.deadline = Duration(nanoseconds=qos.deadline_ns)
    if 0 < qos.lifespan_ns < INFINITE_NS:
        profile.lifespan = Duration(nanoseconds=qos.lifespan_ns)
    if 0 < qos.liveliness_lease_duration_ns < INFINITE_NS:
        profile.liveliness_lease_duration = Duration(nanoseconds=qos.liveliness_lease_duration_ns)
    return profile
