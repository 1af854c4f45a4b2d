"""Message objects for every topic of :mod:`hydro_iso.contract`, and the contract's checks.

The nodes publish and subscribe serialized CDR (:mod:`hydro_iso.nodes.wire`: one encoder and one
reader per message on the production path).  This module builds the same messages as rclpy
objects, for the tools that publish typed messages (the fault scenarios' bad messages, the plant
contract checker's commands) and as the reference the tests compare the wire bytes with; and it
holds the checks the wire readers apply (:func:`checked`, :func:`joint_from_fields`,
:class:`Limits`).  Times are int nanoseconds (``stamp_ns``); all other values are SI as in the
contract.

The valve command carries, besides ``data = [current A]``, the stamp of the ``/joint_states``
sample it was computed from in ``layout.dim[0].label = "actuator@<stamp_ns>"``.  A plain
forward-command controller ignores the layout; the plant uses it to pair commands with samples
in lockstep and to measure the end-to-end control latency in realtime.

The readers validate what the topic contract promises and raise :class:`ConversionError`
otherwise: non-finite values, array lengths that do not match the joint names (JointState:
``position`` as long as ``name``; ``velocity`` / ``effort`` empty or as long), an invalid stamp
(``nanosec >= 1e9``, negative) and magnitudes no sensor of this machine can produce
(:class:`Limits`: e.g. a stroke of more than 10 mm where the actuator has 100 um).  Stamps
against the node's clock (from the past / future) are checked by the nodes, which know their
clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu, JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from hydro_iso import contract
from hydro_iso.core.plant import GroundSample, PlantOutput

NS_PER_S = 1_000_000_000


class ConversionError(ValueError):
    """A message does not follow the topic contract; the message says what is wrong."""


@dataclass(frozen=True)
class Limits:
    """Largest plausible magnitude per quantity (SI); beyond it a message is absurd and dropped.

    Generous on purpose (about 100x what the machine can do): they catch unit errors and
    garbage, not saturation (the plant clamps the current to the valve's full scale).
    """

    current_a: float = 1.0
    accel_m_s2: float = 1000.0
    stroke_m: float = 0.01
    velocity_m_s: float = 100.0
    force_n: float = 1e8
    ground_m: float = 1.0


LIMITS = Limits()


class Command(NamedTuple):
    """A valve command: current [A] and the feedback stamp it answers [ns] (None: unknown)."""

    current_a: float
    answers_stamp_ns: int | None


class Joint(NamedTuple):
    """One joint of a JointState: position [m], velocity [m/s], effort [N or m/s^2]."""

    stamp_ns: int
    position: float
    velocity: float
    effort: float


def to_time(stamp_ns: int) -> Time:
    """``builtin_interfaces/Time`` from int nanoseconds."""
    sec, nsec = divmod(int(stamp_ns), NS_PER_S)
    return Time(sec=sec, nanosec=nsec)


def from_time(stamp: Time) -> int:
    """Int nanoseconds from a ``builtin_interfaces/Time``."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def checked(what: str, value: float, limit: float) -> float:
    """``value`` if finite and ``|value| <= limit``; raises :class:`ConversionError`."""
    v = float(value)
    if not math.isfinite(v):
        raise ConversionError(f"{what} = {v} is not finite")
    if abs(v) > limit:
        raise ConversionError(f"{what} = {v:g} is absurd (|{what}| > {limit:g})")
    return v


def clock_msg(stamp_ns: int) -> Clock:
    return Clock(clock=to_time(stamp_ns))


def imu_msg(stamp_ns: int, accel_m_s2: float, frame_id: str = "ground") -> Imu:
    """``/ground/imu``: vertical acceleration [m/s^2]; no orientation, no angular rate."""
    msg = Imu()
    msg.header.stamp = to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.linear_acceleration.z = float(accel_m_s2)
    msg.orientation_covariance[0] = -1.0
    msg.angular_velocity_covariance[0] = -1.0
    return msg


def joint_msg(stamp_ns: int, joint: str, position: float, velocity: float,
              effort: float) -> JointState:
    """A one-joint JointState."""
    msg = JointState()
    msg.header.stamp = to_time(stamp_ns)
    msg.name = [joint]
    msg.position = [float(position)]
    msg.velocity = [float(velocity)]
    msg.effort = [float(effort)]
    return msg


def joint_from_fields(joint: str, name: Sequence[str], position: Sequence[float],
                      velocity: Sequence[float], effort: Sequence[float],
                      stamp_ns: Callable[[], int],
                      limits: tuple[float, float, float] | None = None) -> Joint:
    """The contract's checks of a JointState, on its fields (message object or decoded CDR):
    ``joint`` named exactly once, array lengths, then the stamp (``stamp_ns()``, checked by the
    caller), then finite values within ``limits``."""
    names = list(name)
    if names.count(joint) != 1:
        raise ConversionError(f"no joint named {joint!r} exactly once (names: {names[:8]})")
    i = names.index(joint)
    n = len(names)
    if len(position) != n:
        raise ConversionError(f"{len(position)} positions for {n} joint names")
    for field_name, values in (("velocity", velocity), ("effort", effort)):
        if len(values) not in (0, n):
            raise ConversionError(f"{len(values)} {field_name} values for {n} joint names")
    lim = limits or (LIMITS.stroke_m, LIMITS.velocity_m_s, LIMITS.force_n)
    stamp = stamp_ns()

    def at(seq: Sequence[float], what: str, limit: float) -> float:
        return checked(f"{joint}.{what}", seq[i], limit) if len(seq) else 0.0

    return Joint(stamp, at(position, "position", lim[0]), at(velocity, "velocity", lim[1]),
                 at(effort, "effort", lim[2]))


def actuator_msg(stamp_ns: int, out: PlantOutput) -> JointState:
    """``/joint_states``: stroke [m], stroke velocity [m/s], piston force [N]."""
    return joint_msg(stamp_ns, contract.ACTUATOR_JOINT, out.stroke_m, out.stroke_velocity_m_s,
                     out.force_n)


def machine_msg(stamp_ns: int, out: PlantOutput) -> JointState:
    """``/sim/machine``: absolute machine displacement [m] and velocity [m/s]."""
    return joint_msg(stamp_ns, contract.MACHINE_JOINT, out.x_machine_m, out.v_machine_m_s, 0.0)


def ground_msg(stamp_ns: int, g: GroundSample) -> JointState:
    """``/sim/ground``: true ground displacement [m], velocity [m/s], effort = accel [m/s^2]."""
    return joint_msg(stamp_ns, contract.GROUND_JOINT, g.x_m, g.v_m_s, g.a_m_s2)


def pressure_msg(stamp_ns: int, pressure_pa: float, frame_id: str) -> FluidPressure:
    """``/actuator/pressure_a|b``: chamber pressure [Pa, gauge]."""
    msg = FluidPressure()
    msg.header.stamp = to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.fluid_pressure = float(pressure_pa)
    return msg


def command_msg(current_a: float, answers_stamp_ns: int | None = None) -> Float64MultiArray:
    """``/valve/commands``: ``data = [current A]``, labelled with the feedback stamp."""
    label = contract.ACTUATOR_JOINT
    if answers_stamp_ns is not None:
        label = f"{label}@{int(answers_stamp_ns)}"
    msg = Float64MultiArray(data=[float(current_a)])
    msg.layout.dim = [MultiArrayDimension(label=label, size=1, stride=1)]
    return msg


