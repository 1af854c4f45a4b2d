"""Fast CDR decoding and encoding of the topic contract's message types (no rclpy, no rosbags).

rosbags' generic ``deserialize_cdr`` costs several microseconds per message and rejects the up
to 8 trailing bytes rmw_fastrtps appends to many messages (the serialized length it reports
includes alignment for a following 8-byte field; the bytes are uninitialised).  The hand-written
decoders here read the four types a run records at 1 kHz with :mod:`struct`:

==============================  =========================================================
``sensor_msgs/msg/JointState``  :class:`JointStateFields`
``sensor_msgs/msg/Imu``         :class:`ImuFields`
``sensor_msgs/msg/FluidPressure``  :class:`FluidPressureFields`
``std_msgs/msg/Float64MultiArray``  :class:`Float64MultiArrayFields`
==============================  =========================================================

The decoders accept little-endian plain CDR (encapsulation ``00 01``) of the Jazzy definitions
only and raise :class:`CdrError` for anything else (big-endian, XCDR2, a size that does not
fit), so the caller can fall back to a generic decoder.  The encoders (:func:`encode`,
:data:`ENCODERS`) are their inverse, ``decode(t, encode(t, f)) == f``; their bytes are those of
rmw_fastrtps' ``serialize_message`` (length included: the trailing bytes are alignment for an
empty float64 sequence) with zeros where it leaves alignment padding uninitialised.
:func:`from_rosbags` turns a rosbags-decoded message into the same field tuples, so both paths
give identical results.

CDR layout reminder: a 4-byte encapsulation header, then fields aligned to their size relative
to the end of that header; a string is a uint32 length (including the NUL) and the bytes; a
sequence is a uint32 count then the elements (aligned; an empty float64 sequence adds no bytes
on the wire but its alignment counts in rmw_fastrtps' serialized size).
Times are int nanoseconds (``stamp_ns = sec * 1e9 + nanosec``).

Why hand-written (rosbags 0.11.9), each reason pinned by test/bag/test_upstream_reasons.py,
which fails when the upstream behaviour changes (then this decoder can go):

* rosbags' ``deserialize_cdr`` rejects what rmw_fastrtps sends: a JointState with empty
  ``velocity``/``effort`` as rclpy serializes it raises "CDR message size mismatch" (pinned).
* it decodes at half the speed: an 84-byte ``/joint_states`` message took 11.9 us in rosbags,
  5.0 us here (2026-12-15, 2-core VM at load average 11.5, 20 000 decodes each; not pinned: a
  test is never timed).
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Callable
from typing import Any, Final, NamedTuple

__all__ = [
    "DECODERS",
    "ENCODERS",
    "CdrError",
    "Float64MultiArrayFields",
    "FluidPressureFields",
    "ImuFields",
    "JointStateFields",
    "decode",
    "encode",
    "from_rosbags",
    "stamp_parts",
]

MAX_TRAILING_BYTES: Final = 8
"""Bytes after the last field accepted as padding when every float64 sequence has elements.

rmw_fastrtps reports a serialized size that reserves 8-byte alignment for each float64
sequence, also an empty one, so a message gains up to 4 more (uninitialised) bytes per empty
float64 sequence after the first (measured: JointState with 1, 2, 3 empty arrays ends in up to
8, 12, 12 such bytes).
"""
MAX_GENERIC_TRAILING_BYTES: Final = 16
"""The same bound for a message decoded without knowing its empty sequences."""

_CDR_LE: Final = b"\x00\x01"
_U32: Final = struct.Struct("<I")
_STAMP_LEN: Final = struct.Struct("<iII")  # sec, nanosec, frame_id length
_U32X2: Final = struct.Struct("<II")
_F64X2: Final = struct.Struct("<2d")
_F64X37: Final = struct.Struct("<37d")  # Imu: quaternion, 9, vector, 9, vector, 9
_F64N: Final = tuple(struct.Struct(f"<{n}d") for n in range(33))


class CdrError(ValueError):
    """The bytes are not a little-endian CDR encoding of the expected type."""


class JointStateFields(NamedTuple):
    """``sensor_msgs/msg/JointState``: stamp [int ns], frame, names, SI arrays."""

    stamp_ns: int
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


class ImuFields(NamedTuple):
    """``sensor_msgs/msg/Imu``: stamp [int ns]; orientation (x, y, z, w); angular velocity
    [rad/s] and linear acceleration [m/s^2] as (x, y, z); row-major 3x3 covariances."""

    stamp_ns: int
    frame_id: str
    orientation: tuple[float, float, float, float]
    orientation_covariance: tuple[float, ...]
    angular_velocity: tuple[float, float, float]
    angular_velocity_covariance: tuple[float, ...]
    linear_acceleration: tuple[float, float, float]
    linear_acceleration_covariance: tuple[float, ...]


class FluidPressureFields(NamedTuple):
    """``sensor_msgs/msg/FluidPressure``: stamp [int ns], pressure [Pa], variance [Pa^2]."""

    stamp_ns: int
    frame_id: str
    fluid_pressure: float
    variance: float


class Float64MultiArrayFields(NamedTuple):
    """``std_msgs/msg/Float64MultiArray``: layout dims as (label, size, stride), data."""

    dim: tuple[tuple[str, int, int], ...]
    data_offset: int
    data: tuple[float, ...]


Fields = JointStateFields | ImuFields | FluidPressureFields | Float64MultiArrayFields


def _string(b: bytes, p: int) -> tuple[str, int]:
    p += (4 - p) & 3
    (n,) = _U32.unpack_from(b, p)
    p += 4
    end = p + n
    if n == 0 or end > len(b) or b[end - 1] != 0:
        raise CdrError("bad string")
    return b[p:end - 1].decode(), end


def _f64_seq(b: bytes, p: int) -> tuple[tuple[float, ...], int]:
    p += (4 - p) & 3
    (n,) = _U32.unpack_from(b, p)
    p += 4
    if n == 0:
        return (), p
    p += (4 - p) & 7
    end = p + 8 * n
    if end > len(b):
        raise CdrError("float64 sequence longer than the message")
    fmt = _F64N[n] if n < len(_F64N) else struct.Struct(f"<{n}d")
    return fmt.unpack_from(b, p), end


def _header(b: bytes) -> tuple[int, str, int]:
    """(stamp_ns, frame_id, offset after the header) of a message starting with a Header."""
    if b[:2] != _CDR_LE:
        raise CdrError("not little-endian plain CDR")
    sec, nanosec, n = _STAMP_LEN.unpack_from(b, 4)
    end = 16 + n
    if n == 0 or end > len(b) or b[end - 1] != 0:
        raise CdrError("bad frame_id")
    return sec * 1_000_000_000 + nanosec, b[16:end - 1].decode(), end


def _done(b: bytes, p: int, empty_f64_sequences: int = 0) -> None:
    limit = MAX_TRAILING_BYTES + 4 * max(0, empty_f64_sequences - 1)
    if not 0 <= len(b) - p <= limit:
        raise CdrError(f"{len(b) - p} bytes after the last field")


def decode_joint_state(b: bytes) -> JointStateFields:
    """Decode a ``sensor_msgs/msg/JointState``; raises :class:`CdrError`."""
    try:
        stamp, frame, p = _header(b)
        p += (4 - p) & 3
        (count,) = _U32.unpack_from(b, p)
        p += 4
        if 4 * count > len(b) - p:
            raise CdrError("name sequence longer than the message")
        names = []
        for _ in range(count):
            s, p = _string(b, p)
            names.append(s)
        position, p = _f64_seq(b, p)
        velocity, p = _f64_seq(b, p)
        effort, p = _f64_seq(b, p)
    except (struct.error, UnicodeDecodeError) as err:
        raise CdrError(str(err)) from err
    _done(b, p, (not position) + (not velocity) + (not effort))
    return JointStateFields(stamp, frame, tuple(names), position, velocity, effort)


def decode_imu(b: bytes) -> ImuFields:
    """Decode a ``sensor_msgs/msg/Imu``; raises :class:`CdrError`."""
    try:
        stamp, frame, p = _header(b)
        p += (4 - p) & 7
        v = _F64X37.unpack_from(b, p)
    except (struct.error, UnicodeDecodeError) as err:
        raise CdrError(str(err)) from err
    _done(b, p + 8 * 37)
    return ImuFields(
        stamp, frame, (v[0], v[1], v[2], v[3]), v[4:13], (v[13], v[14], v[15]), v[16:25],
        (v[25], v[26], v[27]), v[28:37],
    )


def decode_fluid_pressure(b: bytes) -> FluidPressureFields:
    """Decode a ``sensor_msgs/msg/FluidPressure``; raises :class:`CdrError`."""
    try:
        stamp, frame, p = _header(b)
        p += (4 - p) & 7
        pressure, variance = _F64X2.unpack_from(b, p)
    except (struct.error, UnicodeDecodeError) as err:
        raise CdrError(str(err)) from err
    _done(b, p + 16)
    return FluidPressureFields(stamp, frame, pressure, variance)


def decode_float64_multi_array(b: bytes) -> Float64MultiArrayFields:
    """Decode a ``std_msgs/msg/Float64MultiArray``; raises :class:`CdrError`."""
    if b[:2] != _CDR_LE:
        raise CdrError("not little-endian plain CDR")
    try:
        (count,) = _U32.unpack_from(b, 4)
        p = 8
        if 12 * count > len(b) - p:
            raise CdrError("dim sequence longer than the message")
        dims = []
        for _ in range(count):
            label, p = _string(b, p)
            p += (4 - p) & 3
            size, stride = _U32X2.unpack_from(b, p)
            p += 8
            dims.append((label, size, stride))
        p += (4 - p) & 3
        (offset,) = _U32.unpack_from(b, p)
        data, p = _f64_seq(b, p + 4)
    except (struct.error, UnicodeDecodeError) as err:
        raise CdrError(str(err)) from err
    _done(b, p, not data)
    return Float64MultiArrayFields(tuple(dims), offset, data)


DECODERS: Final[dict[str, Callable[[bytes], Fields]]] = {
    "sensor_msgs/msg/JointState": decode_joint_state,
    "sensor_msgs/msg/Imu": decode_imu,
    "sensor_msgs/msg/FluidPressure": decode_fluid_pressure,
    "std_msgs/msg/Float64MultiArray": decode_float64_multi_array,
}
"""Message type -> fast decoder."""


def decode(msgtype: str, data: bytes) -> Fields:
    """Decode ``data`` as ``msgtype`` (a key of :data:`DECODERS`).

    Raises:
        KeyError: no fast decoder for ``msgtype``.
        CdrError: the bytes do not fit (the caller should try a generic decoder).
    """
    return DECODERS[msgtype](data)


def stamp_parts(b: bytes) -> tuple[int, int]:
    """(sec, nanosec) of the ``std_msgs/Header`` a message starts with, as stored (the field
    tuples combine them into ``stamp_ns``, which hides ``nanosec >= 1e9``); raises
    :class:`CdrError`."""
    if b[:2] != _CDR_LE or len(b) < 12:
        raise CdrError("not little-endian plain CDR with a header")
    sec, nanosec, _ = _STAMP_LEN.unpack_from(b, 4)
    return sec, nanosec


# -- encoding -------------------------------------------------------------------------------
#
# rmw_fastrtps' ``serialize_message`` writes the fields as CDR (an empty sequence is its count
# only) but reports the length the type support's ``get_serialized_size`` estimates, which
# also adds the 8-byte alignment of an empty float64 sequence's elements; the message ends in
# that many more (uninitialised) bytes, the trailing bytes the decoders accept
# (MAX_TRAILING_BYTES).  Each layout (the lengths of its strings and sequences) is compiled
# once into a struct.Struct whose pad bytes (``x``), trailing ones included, are zeros.

_ENCAPSULATION: Final = b"\x00\x01\x00\x00"
_INT32_MAX: Final = 2**31 - 1


class _Layout:
    """Builds the struct format of one CDR layout; offsets relative to the end of the
    encapsulation header (the first format item).  ``_pos`` is the offset written,
    ``_size`` the one rmw_fastrtps' size estimate reaches."""

    __slots__ = ("_parts", "_pos", "_size")

    def __init__(self) -> None:
        self._parts = ["<4s"]
        self._pos = 0
        self._size = 0

    def _align(self, n: int) -> None:
        pad = -self._pos % n
        if pad:
            self._parts.append(f"{pad}x")
            self._pos += pad

    def items(self, code: str, size: int, count: int = 1) -> None:
        self._align(size)
        self._parts.append(f"{count}{code}")
        self._pos += size * count
        self._size += -self._size % size + size * count

    def stamp(self) -> None:
        self.items("i", 4)
        self.items("I", 4)

    def string(self, nbytes: int) -> None:
        """uint32 length (with the NUL), the bytes, the NUL (struct pads ``s`` with zeros)."""
        self.items("I", 4)
        self._parts.append(f"{nbytes + 1}s")
        self._pos += nbytes + 1
        self._size += nbytes + 1

    def f64_seq(self, n: int) -> None:
        self.items("I", 4)
        if n:
            self.items("d", 8, n)
        else:  # nothing written, but the size estimate aligns for the elements
            self._size += -self._size % 8

    def compile(self) -> struct.Struct:
        if self._size < self._pos:  # pragma: no cover - the estimate never falls short
            raise AssertionError("CDR size estimate below the written length")
        tail = [f"{self._size - self._pos}x"] if self._size > self._pos else []
        return struct.Struct("".join(self._parts + tail))


@functools.lru_cache(maxsize=256)
def _joint_state_layout(frame: int, names: tuple[int, ...], n_pos: int, n_vel: int,
                        n_eff: int) -> struct.Struct:
    lay = _Layout()
    lay.stamp()
    lay.string(frame)
    lay.items("I", 4)
    for n in names:
        lay.string(n)
    lay.f64_seq(n_pos)
    lay.f64_seq(n_vel)
    lay.f64_seq(n_eff)
    return lay.compile()


@functools.lru_cache(maxsize=64)
def _imu_layout(frame: int) -> struct.Struct:
    lay = _Layout()
    lay.stamp()
    lay.string(frame)
    lay.items("d", 8, 37)
    return lay.compile()


@functools.lru_cache(maxsize=64)
def _fluid_pressure_layout(frame: int) -> struct.Struct:
    lay = _Layout()
    lay.stamp()
    lay.string(frame)
    lay.items("d", 8, 2)
    return lay.compile()


@functools.lru_cache(maxsize=256)
def _float64_multi_array_layout(labels: tuple[int, ...], n_data: int) -> struct.Struct:
    lay = _Layout()
    lay.items("I", 4)
    for n in labels:
        lay.string(n)
        lay.items("I", 4, 2)
    lay.items("I", 4)
    lay.f64_seq(n_data)
    return lay.compile()


def _sec_nanosec(stamp_ns: int) -> tuple[int, int]:
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    if not -(2**31) <= sec <= _INT32_MAX:
        raise CdrError(f"stamp {stamp_ns} ns does not fit builtin_interfaces/Time")
    return sec, nanosec


def encode_joint_state(f: JointStateFields) -> bytes:
    """CDR of a ``sensor_msgs/msg/JointState``; raises :class:`CdrError` for a stamp out of
    the int32 seconds range or a value that does not fit its field."""
    sec, nanosec = _sec_nanosec(f.stamp_ns)
    frame = f.frame_id.encode()
    names = [n.encode() for n in f.name]
    args: list[Any] = [_ENCAPSULATION, sec, nanosec, len(frame) + 1, frame, len(names)]
    for n in names:
        args += (len(n) + 1, n)
    args.append(len(f.position))
    args += f.position
    args.append(len(f.velocity))
    args += f.velocity
    args.append(len(f.effort))
    args += f.effort
    layout = _joint_state_layout(len(frame), tuple(len(n) for n in names), len(f.position),
                                 len(f.velocity), len(f.effort))
    try:
        return layout.pack(*args)
    except struct.error as err:
        raise CdrError(str(err)) from err


def encode_imu(f: ImuFields) -> bytes:
    """CDR of a ``sensor_msgs/msg/Imu`` (covariances of 9 values); raises :class:`CdrError`."""
    sec, nanosec = _sec_nanosec(f.stamp_ns)
    frame = f.frame_id.encode()
    try:
        return _imu_layout(len(frame)).pack(
            _ENCAPSULATION, sec, nanosec, len(frame) + 1, frame, *f.orientation,
            *f.orientation_covariance, *f.angular_velocity, *f.angular_velocity_covariance,
            *f.linear_acceleration, *f.linear_acceleration_covariance)
    except struct.error as err:
        raise CdrError(str(err)) from err


def encode_fluid_pressure(f: FluidPressureFields) -> bytes:
    """CDR of a ``sensor_msgs/msg/FluidPressure``; raises :class:`CdrError`."""
    sec, nanosec = _sec_nanosec(f.stamp_ns)
    frame = f.frame_id.encode()
    try:
        return _fluid_pressure_layout(len(frame)).pack(
            _ENCAPSULATION, sec, nanosec, len(frame) + 1, frame, f.fluid_pressure, f.variance)
    except struct.error as err:
        raise CdrError(str(err)) from err


def encode_float64_multi_array(f: Float64MultiArrayFields) -> bytes:
    """CDR of a ``std_msgs/msg/Float64MultiArray``; raises :class:`CdrError`."""
    labels = [label.encode() for label, _, _ in f.dim]
    args: list[Any] = [_ENCAPSULATION, len(f.dim)]
    for b, (_, size, stride) in zip(labels, f.dim, strict=True):
        args += (len(b) + 1, b, size, stride)
    args += (f.data_offset, len(f.data), *f.data)
    layout = _float64_multi_array_layout(tuple(len(b) for b in labels), len(f.data))
    try:
        return layout.pack(*args)
    except struct.error as err:
        raise CdrError(str(err)) from err


ENCODERS: Final[dict[str, Callable[[Any], bytes]]] = {
    "sensor_msgs/msg/JointState": encode_joint_state,
    "sensor_msgs/msg/Imu": encode_imu,
    "sensor_msgs/msg/FluidPressure": encode_fluid_pressure,
    "std_msgs/msg/Float64MultiArray": encode_float64_multi_array,
}
"""Message type -> encoder of its field tuple (the inverse of :data:`DECODERS`)."""


def encode(msgtype: str, fields: Fields) -> bytes:
    """CDR bytes of ``fields`` as ``msgtype`` (a key of :data:`ENCODERS`).

    Raises:
        KeyError: no encoder for ``msgtype``.
        CdrError: a value does not fit its field (e.g. a stamp beyond 2038).
    """
    return ENCODERS[msgtype](fields)


def _floats(seq: Any) -> tuple[float, ...]:
    return tuple(float(v) for v in seq)


def _stamp(msg: Any) -> tuple[int, str]:
    h = msg.header
    return int(h.stamp.sec) * 1_000_000_000 + int(h.stamp.nanosec), str(h.frame_id)


def _vec(v: Any) -> tuple[float, float, float]:
    return float(v.x), float(v.y), float(v.z)


def from_rosbags(msgtype: str, msg: Any) -> Fields:
    """The field tuple of a message decoded by rosbags (or any object with the ROS fields).

    Raises:
        KeyError: ``msgtype`` is not a key of :data:`DECODERS`.
    """
    if msgtype == "sensor_msgs/msg/JointState":
        return JointStateFields(*_stamp(msg), tuple(str(n) for n in msg.name),
                                _floats(msg.position), _floats(msg.velocity), _floats(msg.effort))
    if msgtype == "sensor_msgs/msg/Imu":
        q = msg.orientation
        return ImuFields(
            *_stamp(msg), (float(q.x), float(q.y), float(q.z), float(q.w)),
            _floats(msg.orientation_covariance), _vec(msg.angular_velocity),
            _floats(msg.angular_velocity_covariance), _vec(msg.linear_acceleration),
            _floats(msg.linear_acceleration_covariance),
        )
    if msgtype == "sensor_msgs/msg/FluidPressure":
        return FluidPressureFields(*_stamp(msg), float(msg.fluid_pressure), float(msg.variance))
    if msgtype == "std_msgs/msg/Float64MultiArray":
        return Float64MultiArrayFields(
            tuple((str(d.label), int(d.size), int(d.stride)) for d in msg.layout.dim),
            int(msg.layout.data_offset), _floats(msg.data),
        )
    raise KeyError(msgtype)
