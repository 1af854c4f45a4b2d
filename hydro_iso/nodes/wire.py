"""The codec of the nodes' topics: serialized (CDR) messages built and read in one place.

In rclpy 7.1.6 building a message object and ``publish(msg)`` costs 38-76 us per call and
converting a received message to Python 19-44 us; ``publish(raw_bytes)`` and
``create_subscription(..., raw=True)`` skip both.  The functions here produce and read those
bytes with precompiled :class:`struct.Struct` layouts (:mod:`hydro_iso.bag.cdr`, shared with
the bag reader), for exactly the content :mod:`~hydro_iso.nodes.convert` builds:

=======================  ================================  =====================================
topic                    encoder                           reader
=======================  ================================  =====================================
``/ground/imu``          :func:`imu_bytes`                 :func:`imu_accel`
``/joint_states``        :func:`actuator_bytes`            :func:`joint_values`
``/sim/ground``          :func:`ground_bytes`              :func:`ground_sample`
``/sim/machine``         :func:`machine_bytes`             :func:`joint_values`
``/actuator/pressure_*`` :func:`pressure_bytes`            :func:`pressure_value`
``/valve/commands``      :func:`command_bytes`             :func:`command_value`
``/clock``               :func:`clock_bytes`               :func:`clock_ns`
=======================  ================================  =====================================

The bytes equal rmw_fastrtps' ``serialize_message`` of the :mod:`convert` message (same length;
alignment padding, which rmw_fastrtps leaves uninitialised, is zero here), so raw publishing is
invisible on the wire: plain subscribers and the recorder get the same messages.  The readers
apply the contract's checks (:mod:`convert`'s ``checked`` / ``joint_from_fields``) and raise
:class:`~hydro_iso.nodes.convert.ConversionError`; bytes that are no valid CDR of the type
(truncated, another encapsulation, absurd lengths) raise its subclass :class:`WireError`, so a
callback's ``except convert.ConversionError`` covers both.  Times are int nanoseconds.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import Final, TypeVar

from hydro_iso import contract
from hydro_iso.bag import cdr
from hydro_iso.core.plant import GroundSample, PlantOutput
from hydro_iso.nodes.convert import (
    LIMITS,
    NS_PER_S,
    Command,
    ConversionError,
    Joint,
    Limits,
    checked,
    joint_from_fields,
)

__all__ = [
    "WireError",
    "actuator_bytes",
    "clock_bytes",
    "clock_ns",
    "command_bytes",
    "command_value",
    "ground_bytes",
    "ground_sample",
    "header_stamp_ns",
    "imu_accel",
    "imu_bytes",
    "joint_bytes",
    "joint_values",
    "machine_bytes",
    "pressure_bytes",
    "pressure_value",
]


class WireError(ConversionError):
    """The bytes are not a valid little-endian CDR encoding of the topic's type."""


_NO_COVARIANCE: Final = (-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # element 0 = -1: unknown
_ZERO_COVARIANCE: Final = (0.0,) * 9
_CLOCK: Final = struct.Struct("<4siI")  # rosgraph_msgs/Clock: encapsulation, sec, nanosec
_CLOCK_HEADER: Final = b"\x00\x01\x00\x00"


_F = TypeVar("_F")


def _decoded(decoder: Callable[[bytes], _F], what: str, data: bytes) -> _F:
    try:
        return decoder(data)
    except cdr.CdrError as err:
        raise WireError(f"malformed {what}: {err}") from err


def _checked_stamp(data: bytes) -> int:
    """Int ns of the serialized header stamp; raises :class:`ConversionError` for a negative
    ``sec`` or ``nanosec >= 1e9`` (valid CDR already checked)."""
    sec, nanosec = cdr.stamp_parts(data)
    if not 0 <= nanosec < NS_PER_S or sec < 0:
        raise ConversionError(f"invalid stamp sec={sec} nanosec={nanosec}")
    return sec * NS_PER_S + nanosec


def _encoded(fields: cdr.Fields, msgtype: str) -> bytes:
    try:
        return cdr.encode(msgtype, fields)
    except cdr.CdrError as err:
        raise WireError(f"cannot encode {msgtype}: {err}") from err


# -- encoders -------------------------------------------------------------------------------

def imu_bytes(stamp_ns: int, accel_m_s2: float, frame_id: str = "ground") -> bytes:
    """``/ground/imu`` as :func:`convert.imu_msg`: vertical acceleration [m/s^2], no
    orientation, no angular rate (covariance element 0 = -1)."""
    return _encoded(cdr.ImuFields(
        stamp_ns, frame_id, (0.0, 0.0, 0.0, 1.0), _NO_COVARIANCE, (0.0, 0.0, 0.0),
        _NO_COVARIANCE, (0.0, 0.0, float(accel_m_s2)), _ZERO_COVARIANCE,
    ), contract.GROUND_IMU.type)


def joint_bytes(stamp_ns: int, joint: str, position: float, velocity: float,
                effort: float | None) -> bytes:
    """A one-joint JointState as :func:`convert.joint_msg` (empty frame_id); ``effort=None``
    leaves the effort array empty."""
    return _encoded(cdr.JointStateFields(
        stamp_ns, "", (joint,), (float(position),), (float(velocity),),
        () if effort is None else (float(effort),),
    ), contract.JOINT_STATES.type)


def actuator_bytes(stamp_ns: int, out: PlantOutput) -> bytes:
    """``/joint_states``: stroke [m], stroke velocity [m/s], piston force [N]."""
    return joint_bytes(stamp_ns, contract.ACTUATOR_JOINT, out.stroke_m,
                       out.stroke_velocity_m_s, out.force_n)


def machine_bytes(stamp_ns: int, out: PlantOutput) -> bytes:
    """``/sim/machine``: absolute machine displacement [m] and velocity [m/s] (effort 0)."""
    return joint_bytes(stamp_ns, contract.MACHINE_JOINT, out.x_machine_m, out.v_machine_m_s,
                       0.0)


def ground_bytes(stamp_ns: int, g: GroundSample) -> bytes:
    """``/sim/ground``: true ground displacement [m], velocity [m/s], effort = accel [m/s^2]."""
    return joint_bytes(stamp_ns, contract.GROUND_JOINT, g.x_m, g.v_m_s, g.a_m_s2)


def pressure_bytes(stamp_ns: int, pressure_pa: float, frame_id: str) -> bytes:
    """``/actuator/pressure_a|b``: chamber pressure [Pa, gauge], variance 0 (unknown)."""
    return _encoded(cdr.FluidPressureFields(stamp_ns, frame_id, float(pressure_pa), 0.0),
                    contract.PRESSURE_A.type)


def command_bytes(current_a: float, answers_stamp_ns: int | None = None) -> bytes:
    """``/valve/commands`` as :func:`convert.command_msg`: ``data = [current A]``,
    ``layout.dim = [(label, 1, 1)]`` with ``label = "actuator@<stamp_ns>"`` (or ``"actuator"``
    without a stamp), ``data_offset = 0``."""
    label = contract.ACTUATOR_JOINT
    if answers_stamp_ns is not None:
        label = f"{label}@{int(answers_stamp_ns)}"
    return _encoded(cdr.Float64MultiArrayFields(((label, 1, 1),), 0, (float(current_a),)),
                    contract.VALVE_COMMANDS.type)


def clock_bytes(stamp_ns: int) -> bytes:
    """``/clock`` (``rosgraph_msgs/msg/Clock``) as :func:`convert.clock_msg`."""
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    try:
        return _CLOCK.pack(_CLOCK_HEADER, sec, nanosec)
    except struct.error as err:
        raise WireError(f"stamp {stamp_ns} ns does not fit builtin_interfaces/Time") from err


# -- readers --------------------------------------------------------------------------------

def imu_accel(data: bytes, limits: Limits = LIMITS) -> tuple[int, float]:
    """(stamp [ns], vertical acceleration [m/s^2]) of serialized ``/ground/imu``, checked as
    the contract says (invalid stamp, non-finite or absurd acceleration); raises
    :class:`ConversionError` (:class:`WireError`)."""
    f = _decoded(cdr.decode_imu, contract.GROUND_IMU.type, data)
    return (_checked_stamp(data),
            checked("linear_acceleration.z", f.linear_acceleration[2], limits.accel_m_s2))


def joint_values(data: bytes, joint: str, limits: tuple[float, float, float] | None = None
                 ) -> Joint:
    """The values of ``joint`` in a serialized JointState, checked as
    :func:`convert.joint_from_fields`; raises :class:`ConversionError` (:class:`WireError`).

    Args:
        data: the CDR bytes.
        joint: the joint name to read.
        limits: largest plausible |position|, |velocity|, |effort| (default: the actuator's
            from :data:`~hydro_iso.nodes.convert.LIMITS`).
    """
    f = _decoded(cdr.decode_joint_state, contract.JOINT_STATES.type, data)
    return joint_from_fields(joint, f.name, f.position, f.velocity, f.effort,
                             lambda: _checked_stamp(data), limits)


def ground_sample(data: bytes) -> tuple[int, GroundSample]:
    """(stamp [ns], ground sample) of a serialized ``/sim/ground`` message."""
    j = joint_values(data, contract.GROUND_JOINT,
                     (LIMITS.ground_m, LIMITS.velocity_m_s, LIMITS.accel_m_s2))
    return j.stamp_ns, GroundSample(j.position, j.velocity, j.effort)


def pressure_value(data: bytes) -> tuple[int, float]:
    """(stamp [ns], pressure [Pa]) of a serialized FluidPressure (unchecked, as convert)."""
    f = _decoded(cdr.decode_fluid_pressure, contract.PRESSURE_A.type, data)
    return f.stamp_ns, f.fluid_pressure


def command_value(data: bytes, limits: Limits = LIMITS) -> Command:
    """The current [A] and answered stamp of a serialized ``/valve/commands`` message, checked
    unless ``data`` holds exactly one finite, plausible current; raises
    :class:`ConversionError` (:class:`WireError`)."""
    f = _decoded(cdr.decode_float64_multi_array, contract.VALVE_COMMANDS.type, data)
    if len(f.data) < 1:
        raise ConversionError("valve command with an empty data array")
    if len(f.data) != 1:
        raise ConversionError(f"valve command with {len(f.data)} values (expected 1)")
    current = checked("current", f.data[0], limits.current_a)
    stamp: int | None = None
    if f.dim:
        _, sep, tail = f.dim[0][0].partition("@")
        if sep and tail.isdigit():
            stamp = int(tail)
    return Command(current, stamp)


def header_stamp_ns(data: bytes) -> int:
    """Int nanoseconds of the header stamp of a serialized JointState / Imu / FluidPressure,
    unchecked as :func:`convert.from_time` (only the header is read); raises
    :class:`WireError`."""
    try:
        sec, nanosec = cdr.stamp_parts(data)
    except cdr.CdrError as err:
        raise WireError(f"malformed header: {err}") from err
    return sec * NS_PER_S + nanosec


def clock_ns(data: bytes) -> int:
    """Int nanoseconds of a serialized ``/clock`` message; raises :class:`WireError`."""
    if data[:2] != _CLOCK_HEADER[:2] or not 12 <= len(data) <= 12 + cdr.MAX_TRAILING_BYTES:
        raise WireError(f"malformed rosgraph_msgs/msg/Clock ({len(data)} bytes)")
    _, sec, nanosec = _CLOCK.unpack_from(data)
    return int(sec) * NS_PER_S + int(nanosec)
