# mypy: disable-error-code="no-untyped-call"
"""nodes.wire / bag.cdr encoders: the bytes of rclpy's serialize_message, readers equal to
convert's, malformed input rejected, and raw publishing invisible to subscribers and the recorder.

rmw_fastrtps leaves alignment padding uninitialised (it holds whatever the buffer held before),
so "identical" is checked as: same length, equal at every byte the encoder sets non-zero, and
rclpy decodes both byte strings to the same message (a zeroed data byte would change it).
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import time
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hydro_iso.bag import cdr
from hydro_iso.core.plant import GroundSample, PlantOutput
from hydro_iso.nodes import convert, wire

JS = "sensor_msgs/msg/JointState"
IMU = "sensor_msgs/msg/Imu"
FP = "sensor_msgs/msg/FluidPressure"
F64 = "std_msgs/msg/Float64MultiArray"

# this module's own ROS domains (180-199), distinct per pytest process
_DOMAINS = itertools.cycle(range(180 + (os.getpid() % 4) * 5, 200))

_any_f64 = st.floats(width=64)  # NaN and +-inf included
# ROS strings: UTF-8 (no surrogates), no NUL
_text = st.text(st.characters(exclude_categories=["Cs"], exclude_characters="\x00"),
                max_size=11)
_stamp = st.integers(-(2**31) * 10**9, (2**31) * 10**9 - 1)
_SLOW = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _msg_class(msgtype: str) -> Any:
    from hydro_iso.nodes.recorder import import_message_type

    return import_message_type(msgtype)


def _fields_of(msgtype: str, data: bytes) -> str:
    """rclpy's reading of ``data`` as a NaN-aware, -0.0-aware comparable string."""
    from rclpy.serialization import deserialize_message

    return repr(cdr.from_rosbags(msgtype, deserialize_message(data, _msg_class(msgtype))))


def assert_same_as_rclpy(msgtype: str, ours: bytes, msg: Any) -> None:
    """``ours`` is rclpy's ``serialize_message(msg)`` up to its uninitialised padding."""
    from rclpy.serialization import serialize_message

    ref = bytes(serialize_message(msg))
    assert len(ours) == len(ref), f"{msgtype}: {len(ours)} bytes, rclpy {len(ref)}"
    diff = [i for i, (a, b) in enumerate(zip(ours, ref, strict=True)) if a != b]
    assert all(ours[i] == 0 for i in diff), f"{msgtype}: data bytes differ at {diff}"
    assert _fields_of(msgtype, ours) == _fields_of(msgtype, ref), f"{msgtype}: bytes {diff}"


def _time(msg: Any, stamp_ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)


# -- encoders == rclpy, decoders == rclpy ---------------------------------------------------

@_SLOW
@given(stamp=_stamp, frame=_text, names=st.lists(_text, max_size=3),
       pos=st.lists(_any_f64, max_size=3), vel=st.lists(_any_f64, max_size=3),
       eff=st.lists(_any_f64, max_size=3))
def test_joint_state_bytes_equal_rclpy(stamp: int, frame: str, names: list[str],
                                       pos: list[float], vel: list[float],
                                       eff: list[float]) -> None:
    from sensor_msgs.msg import JointState

    msg = JointState(name=names, position=pos, velocity=vel, effort=eff)
    _time(msg, stamp)
    msg.header.frame_id = frame
    fields = cdr.JointStateFields(stamp, frame, tuple(names), tuple(pos), tuple(vel),
                                  tuple(eff))
    ours = cdr.encode(JS, fields)
    assert_same_as_rclpy(JS, ours, msg)
    assert repr(cdr.decode(JS, ours)) == repr(fields) == _fields_of(JS, ours)


@_SLOW
@given(stamp=_stamp, frame=_text, values=st.lists(_any_f64, min_size=37, max_size=37))
def test_imu_bytes_equal_rclpy(stamp: int, frame: str, values: list[float]) -> None:
    from sensor_msgs.msg import Imu

    v = tuple(values)
    fields = cdr.ImuFields(stamp, frame, (v[0], v[1], v[2], v[3]), v[4:13],
                           (v[13], v[14], v[15]), v[16:25], (v[25], v[26], v[27]), v[28:37])
    msg = Imu()
    _time(msg, stamp)
    msg.header.frame_id = frame
    for obj, names, vals in ((msg.orientation, "xyzw", v[0:4]),
                             (msg.angular_velocity, "xyz", v[13:16]),
                             (msg.linear_acceleration, "xyz", v[25:28])):
        for name, value in zip(names, vals, strict=True):
            setattr(obj, name, value)
    msg.orientation_covariance = list(v[4:13])
    msg.angular_velocity_covariance = list(v[16:25])
    msg.linear_acceleration_covariance = list(v[28:37])
    ours = cdr.encode(IMU, fields)
    assert_same_as_rclpy(IMU, ours, msg)
    assert repr(cdr.decode(IMU, ours)) == repr(fields) == _fields_of(IMU, ours)


@_SLOW
@given(stamp=_stamp, frame=_text, pressure=_any_f64, variance=_any_f64)
def test_fluid_pressure_bytes_equal_rclpy(stamp: int, frame: str, pressure: float,
                                          variance: float) -> None:
    from sensor_msgs.msg import FluidPressure

    msg = FluidPressure(fluid_pressure=pressure, variance=variance)
    _time(msg, stamp)
    msg.header.frame_id = frame
    fields = cdr.FluidPressureFields(stamp, frame, pressure, variance)
    ours = cdr.encode(FP, fields)
    assert_same_as_rclpy(FP, ours, msg)
    assert repr(cdr.decode(FP, ours)) == repr(fields)


_u32 = st.integers(0, 2**32 - 1)


@_SLOW
@given(dims=st.lists(st.tuples(_text, _u32, _u32), max_size=3), offset=_u32,
       data=st.lists(_any_f64, max_size=4))
def test_float64_multi_array_bytes_equal_rclpy(dims: list[tuple[str, int, int]], offset: int,
                                               data: list[float]) -> None:
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    msg = Float64MultiArray(data=data)
    msg.layout.dim = [MultiArrayDimension(label=a, size=b, stride=c) for a, b, c in dims]
    msg.layout.data_offset = offset
    fields = cdr.Float64MultiArrayFields(tuple(dims), offset, tuple(data))
    ours = cdr.encode(F64, fields)
    assert_same_as_rclpy(F64, ours, msg)
    assert repr(cdr.decode(F64, ours)) == repr(fields)


def test_encoder_rejects_a_stamp_beyond_int32_seconds() -> None:
    with pytest.raises(cdr.CdrError, match="does not fit"):
        cdr.encode(FP, cdr.FluidPressureFields(2**31 * 10**9, "", 0.0, 0.0))
    with pytest.raises(wire.WireError, match="does not fit"):
        wire.imu_bytes(2**31 * 10**9, 0.0)


# -- the contract's content: wire.* == convert.* ---------------------------------------------

_finite = st.floats(-1e6, 1e6, allow_nan=False)
_ns = st.integers(0, 2**31 * 10**9 - 1)


@settings(max_examples=80, deadline=None)
@given(stamp=_ns, accel=_any_f64, values=st.lists(_any_f64, min_size=8, max_size=8),
       answers=st.none() | _ns)
def test_contract_messages_equal_convert(stamp: int, accel: float, values: list[float],
                                         answers: int | None) -> None:
    v = values
    out = PlantOutput(v[0], v[1], v[2], v[3], v[4], v[5], v[6], at_end_stop=False)
    g = GroundSample(values[0], values[1], values[2])
    cases = [
        (IMU, wire.imu_bytes(stamp, accel), convert.imu_msg(stamp, accel)),
        (IMU, wire.imu_bytes(stamp, accel, "base"), convert.imu_msg(stamp, accel, "base")),
        (JS, wire.actuator_bytes(stamp, out), convert.actuator_msg(stamp, out)),
        (JS, wire.machine_bytes(stamp, out), convert.machine_msg(stamp, out)),
        (JS, wire.ground_bytes(stamp, g), convert.ground_msg(stamp, g)),
        (FP, wire.pressure_bytes(stamp, values[3], "chamber_a"),
         convert.pressure_msg(stamp, values[3], "chamber_a")),
        (FP, wire.pressure_bytes(stamp, values[4], "chamber_b"),
         convert.pressure_msg(stamp, values[4], "chamber_b")),
        (F64, wire.command_bytes(values[7], answers), convert.command_msg(values[7], answers)),
    ]
    for msgtype, ours, msg in cases:
        assert_same_as_rclpy(msgtype, ours, msg)


def test_contract_content_details() -> None:
    imu = cdr.decode_imu(wire.imu_bytes(1, 9.81))
    assert imu.frame_id == "ground"
    assert imu.orientation == (0.0, 0.0, 0.0, 1.0)
    assert imu.orientation_covariance[0] == imu.angular_velocity_covariance[0] == -1.0
    assert imu.linear_acceleration == (0.0, 0.0, 9.81)
    cmd = cdr.decode_float64_multi_array(wire.command_bytes(0.5, 123))
    assert cmd == cdr.Float64MultiArrayFields((("actuator@123", 1, 1),), 0, (0.5,))
    js = cdr.decode_joint_state(wire.joint_bytes(5, "actuator", 1.0, 2.0, None))
    assert js == cdr.JointStateFields(5, "", ("actuator",), (1.0,), (2.0,), ())


@settings(max_examples=50, deadline=None)
@given(stamp=st.integers(-(2**31) * 10**9, 2**31 * 10**9 - 1))
def test_clock_equals_convert(stamp: int) -> None:
    from rclpy.serialization import serialize_message

    ours = wire.clock_bytes(stamp)
    assert ours == bytes(serialize_message(convert.clock_msg(stamp)))  # Clock has no padding
    assert wire.clock_ns(ours) == stamp


# -- reference readers on rclpy message objects (the contract read field by field), against
# which the CDR readers of nodes.wire are compared --------------------------------------------

def _ref_stamp(stamp: Any) -> int:
    if not 0 <= int(stamp.nanosec) < convert.NS_PER_S or int(stamp.sec) < 0:
        raise convert.ConversionError(f"invalid stamp sec={stamp.sec} nanosec={stamp.nanosec}")
    return convert.from_time(stamp)


def _ref_joint_values(msg: Any, joint: str,
                      limits: tuple[float, float, float] | None = None) -> convert.Joint:
    return convert.joint_from_fields(joint, msg.name, msg.position, msg.velocity, msg.effort,
                                     lambda: _ref_stamp(msg.header.stamp), limits)


def _ref_ground_sample(msg: Any) -> tuple[int, GroundSample]:
    lim = convert.LIMITS
    j = _ref_joint_values(msg, "ground", (lim.ground_m, lim.velocity_m_s, lim.accel_m_s2))
    return j.stamp_ns, GroundSample(j.position, j.velocity, j.effort)


def _ref_imu_accel(msg: Any) -> tuple[int, float]:
    return (_ref_stamp(msg.header.stamp), convert.checked(
        "linear_acceleration.z", msg.linear_acceleration.z, convert.LIMITS.accel_m_s2))


def _ref_command_value(msg: Any) -> convert.Command:
    if len(msg.data) < 1:
        raise convert.ConversionError("valve command with an empty data array")
    if len(msg.data) != 1:
        raise convert.ConversionError(f"valve command with {len(msg.data)} values (expected 1)")
    current = convert.checked("current", msg.data[0], convert.LIMITS.current_a)
    stamp: int | None = None
    if msg.layout.dim:
        _, sep, tail = msg.layout.dim[0].label.partition("@")
        if sep and tail.isdigit():
            stamp = int(tail)
    return convert.Command(current, stamp)


def _outcome(fn: Any, *args: Any) -> str:
    try:
        return repr(fn(*args))
    except convert.ConversionError as err:
        return f"ConversionError: {err}"


_maybe_bad = st.one_of(_any_f64, st.sampled_from([0.0, 1e-3, -5e-3, 0.02, 200.0, 2e8]))


@_SLOW
@given(sec=st.integers(-5, 5), nanosec=st.integers(0, 2**32 - 1),
       names=st.lists(st.sampled_from(["actuator", "ground", "machine", "x"]), max_size=3),
       pos=st.lists(_maybe_bad, max_size=3), vel=st.lists(_maybe_bad, max_size=3),
       eff=st.lists(_maybe_bad, max_size=3),
       joint=st.sampled_from(["actuator", "ground", "machine"]))
def test_joint_readers_equal_convert(sec: int, nanosec: int, names: list[str], pos: list[float],
                                     vel: list[float], eff: list[float], joint: str) -> None:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    msg = JointState(name=names, position=pos, velocity=vel, effort=eff)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    data = bytes(serialize_message(msg))
    assert _outcome(wire.joint_values, data, joint) == _outcome(_ref_joint_values, msg, joint)
    assert _outcome(wire.ground_sample, data) == _outcome(_ref_ground_sample, msg)


@_SLOW
@given(sec=st.integers(-5, 5), nanosec=st.integers(0, 2**32 - 1), accel=_maybe_bad)
def test_imu_reader_equals_convert(sec: int, nanosec: int, accel: float) -> None:
    from rclpy.serialization import serialize_message

    msg = convert.imu_msg(0, accel)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    data = bytes(serialize_message(msg))
    assert _outcome(wire.imu_accel, data) == _outcome(_ref_imu_accel, msg)


@_SLOW
@given(data=st.lists(_maybe_bad, max_size=3),
       labels=st.lists(st.sampled_from(["actuator", "actuator@12", "a@", "@-3", "x@7@8", ""]),
                       max_size=2))
def test_command_reader_equals_convert(data: list[float], labels: list[str]) -> None:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    msg = Float64MultiArray(data=data)
    msg.layout.dim = [MultiArrayDimension(label=s, size=1, stride=1) for s in labels]
    raw = bytes(serialize_message(msg))
    assert _outcome(wire.command_value, raw) == _outcome(_ref_command_value, msg)


def test_header_stamp_equals_convert_from_time() -> None:
    from rclpy.serialization import serialize_message

    msg = convert.joint_msg(0, "actuator", 0.0, 0.0, 0.0)
    msg.header.stamp.sec, msg.header.stamp.nanosec = -3, 2**32 - 1  # unchecked, as convert
    assert wire.header_stamp_ns(bytes(serialize_message(msg))) == convert.from_time(
        msg.header.stamp)
    with pytest.raises(wire.WireError, match="header"):
        wire.header_stamp_ns(b"\x00\x01\x00\x00\x01")


def test_pressure_reader_reads_what_rclpy_wrote() -> None:
    from rclpy.serialization import serialize_message

    raw = bytes(serialize_message(convert.pressure_msg(7, 1.5e6, "chamber_b")))
    assert wire.pressure_value(raw) == (7, 1.5e6)


# -- malformed input --------------------------------------------------------------------------

_OUT = PlantOutput(1e-5, 2e-3, 1e4, 1e6, 2e6, 1e-4, 1e-3, False)
_READERS: list[tuple[str, Any, bytes]] = [
    ("imu", wire.imu_accel, wire.imu_bytes(1_700_000_000_000_000_000, 9.81)),
    ("joint", lambda b: wire.joint_values(b, "actuator"),
     wire.actuator_bytes(1_700_000_000_000_000_000, _OUT)),
    ("joint_no_effort", lambda b: wire.joint_values(b, "actuator"),
     wire.joint_bytes(3, "actuator", 1e-4, 0.0, None)),
    ("ground", wire.ground_sample, wire.ground_bytes(5, GroundSample(1e-3, 0.0, 1.0))),
    ("pressure", wire.pressure_value, wire.pressure_bytes(5, 1e6, "chamber_a")),
    ("command", wire.command_value, wire.command_bytes(0.01, 1_700_000_000_000_000_000)),
    ("clock", wire.clock_ns, wire.clock_bytes(5)),
]
_IDS = [r[0] for r in _READERS]


@pytest.mark.parametrize(("name", "reader", "good"), _READERS, ids=_IDS)
def test_every_truncation_is_a_wire_error(name: str, reader: Any, good: bytes) -> None:
    reader(good)  # the intact message reads
    for n in range(len(good)):
        if name == "joint_no_effort" and n >= len(good) - 4:
            continue  # only alignment bytes of the empty effort array are cut
        with pytest.raises(wire.WireError):
            reader(good[:n])


@pytest.mark.parametrize(("name", "reader", "good"), _READERS, ids=_IDS)
def test_other_encapsulations_are_wire_errors(name: str, reader: Any, good: bytes) -> None:
    for head in (b"\x00\x00", b"\x01\x00", b"\x00\x07", b"\x00\x03", b"\x00\x11"):  # BE, XCDR2
        with pytest.raises(wire.WireError, match=r"CDR|Clock"):
            reader(head + good[2:])


@pytest.mark.parametrize(("name", "reader", "good"), _READERS, ids=_IDS)
def test_absurd_lengths_and_extra_bytes_are_wire_errors(name: str, reader: Any,
                                                        good: bytes) -> None:
    """Every 4-aligned uint32 set to huge counts fails fast (no allocation, no hang), and
    more trailing bytes than rmw_fastrtps' padding fail."""
    with pytest.raises(wire.WireError):
        reader(good + bytes(16 + 1))
    for pos in range(4, len(good) - 3, 4):
        for value in (0xFFFFFFFF, 0x7FFFFFFF, 0x10000):
            bad = good[:pos] + value.to_bytes(4, "little") + good[pos + 4:]
            t0 = time.perf_counter()
            with contextlib.suppress(convert.ConversionError):  # or a contract error
                reader(bad)
            assert time.perf_counter() - t0 < 0.05, f"{name}: slow at byte {pos}"


@settings(max_examples=400, deadline=None)
@given(index=st.integers(0, len(_READERS) - 1), data=st.binary(max_size=400),
       keep=st.integers(0, 400), header=st.booleans())
def test_fuzzed_bytes_raise_only_conversion_errors(index: int, data: bytes, keep: int,
                                                   header: bool) -> None:
    """Random bytes, alone or after a valid prefix: a value or a ConversionError, nothing
    else (IndexError, struct.error, UnicodeDecodeError, MemoryError...)."""
    _, reader, good = _READERS[index]
    raw = (good[:keep] + data) if header else data
    with contextlib.suppress(convert.ConversionError):
        reader(raw)


@settings(max_examples=200, deadline=None)
@given(index=st.integers(0, len(_READERS) - 1), flips=st.lists(
    st.tuples(st.integers(0, 400), st.integers(1, 255)), min_size=1, max_size=4))
def test_corrupted_messages_raise_only_conversion_errors(index: int,
                                                         flips: list[tuple[int, int]]) -> None:
    _, reader, good = _READERS[index]
    raw = bytearray(good)
    for pos, xor in flips:
        raw[pos % len(raw)] ^= xor
    try:
        value = reader(bytes(raw))
    except convert.ConversionError:
        return
    if isinstance(value, tuple):  # values that passed the contract checks are finite
        assert all(math.isfinite(v) for v in value[1:] if isinstance(v, float))


# -- on the wire ------------------------------------------------------------------------------

@pytest.fixture
def ros_context() -> Any:
    import rclpy
    from rclpy.context import Context

    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    ctx = Context()
    rclpy.init(context=ctx, domain_id=next(_DOMAINS))
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


def _wait(predicate: Any, timeout_s: float, executor: Any = None) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        if executor is not None:
            executor.spin_once(timeout_sec=0.02)
        else:
            time.sleep(0.02)
    return bool(predicate())


def _contract_samples(k: int) -> list[tuple[str, str, bytes, Any]]:
    """(topic, type, our bytes, the convert message) of sample k on every 1 kHz topic."""
    stamp = 1_700_000_000_000_000_000 + k * 1_000_000
    out = PlantOutput(1e-6 * k, -2e-3, 1e3 * k, 1e6, 2e6, 1e-4, float("nan") if k == 3 else 0.0,
                      False)
    g = GroundSample(1e-4 * k, 1e-3, -0.5)
    return [
        ("/ground/imu", IMU, wire.imu_bytes(stamp, 0.1 * k), convert.imu_msg(stamp, 0.1 * k)),
        ("/sim/ground", JS, wire.ground_bytes(stamp, g), convert.ground_msg(stamp, g)),
        ("/joint_states", JS, wire.actuator_bytes(stamp, out), convert.actuator_msg(stamp, out)),
        ("/sim/machine", JS, wire.machine_bytes(stamp, out), convert.machine_msg(stamp, out)),
        ("/actuator/pressure_a", FP, wire.pressure_bytes(stamp, 1e6 + k, "chamber_a"),
         convert.pressure_msg(stamp, 1e6 + k, "chamber_a")),
        ("/valve/commands", F64, wire.command_bytes(1e-3 * k, stamp),
         convert.command_msg(1e-3 * k, stamp)),
    ]


N_WIRE = 20


@pytest.mark.ros
def test_raw_publishing_is_invisible_to_plain_and_raw_subscribers(ros_context: Any) -> None:
    """Raw-published bytes reach a plain subscriber as the convert message and a raw one as
    exactly the published bytes; an object publisher's bytes have the same length."""
    import rclpy
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    topics = {t: typ for t, typ, _, _ in _contract_samples(0)}
    pub_node = rclpy.create_node("wire_pub", context=ros_context)
    sub_node = rclpy.create_node("wire_sub", context=ros_context)
    ex = EventsExecutor(context=ros_context)
    ex.add_node(sub_node)
    got: dict[str, list[Any]] = {t: [] for t in topics}
    got_raw: dict[str, list[bytes]] = {t: [] for t in topics}
    got_obj_raw: dict[str, list[bytes]] = {t: [] for t in topics}
    try:
        pubs, obj_pubs = {}, {}
        for t, typ in topics.items():
            cls = _msg_class(typ)
            pubs[t] = pub_node.create_publisher(cls, t, qos)
            obj_pubs[t] = pub_node.create_publisher(cls, "/obj" + t, qos)
            sub_node.create_subscription(cls, t, got[t].append, qos)
            sub_node.create_subscription(cls, t, got_raw[t].append, qos, raw=True)
            sub_node.create_subscription(cls, "/obj" + t, got_obj_raw[t].append, qos, raw=True)
        assert _wait(lambda: all(p.get_subscription_count() == 2 for p in pubs.values())
                     and all(p.get_subscription_count() == 1 for p in obj_pubs.values()),
                     10.0, ex), "subscriptions not matched"
        sent: dict[str, list[tuple[bytes, Any]]] = {t: [] for t in topics}
        for k in range(N_WIRE):
            for t, _, data, msg in _contract_samples(k):
                pubs[t].publish(data)
                obj_pubs[t].publish(msg)
                sent[t].append((data, msg))
        assert _wait(lambda: all(len(got[t]) == len(got_raw[t]) == len(got_obj_raw[t]) == N_WIRE
                                 for t in topics), 10.0, ex), {t: len(v) for t, v in got.items()}
        for t, typ in topics.items():
            cls = _msg_class(typ)
            assert [bytes(b) for b in got_raw[t]] == [d for d, _ in sent[t]], t
            for received, (_, msg) in zip(got[t], sent[t], strict=True):
                assert type(received) is cls
                assert repr(cdr.from_rosbags(typ, received)) == repr(cdr.from_rosbags(typ, msg))
            for obj_bytes, (data, msg) in zip(got_obj_raw[t], sent[t], strict=True):
                assert len(obj_bytes) == len(data), t  # publish(msg) sends the same length
                assert_same_as_rclpy(typ, data, msg)
    finally:
        ex.shutdown(timeout_sec=1.0)
        pub_node.destroy_node()
        sub_node.destroy_node()


@pytest.mark.ros
def test_recorder_records_raw_published_messages_like_object_published(
        ros_context: Any, tmp_path: Path) -> None:
    """One bag, each contract topic published raw and, on ``/obj<topic>``, as objects: the
    same type and type hash, our bytes recorded verbatim, and the same decoded content."""
    import rclpy

    from hydro_iso.bag.options import RecorderConfig
    from hydro_iso.bag.reader import BagReader
    from hydro_iso.nodes.qos import sample_qos
    from hydro_iso.nodes.recorder import RecorderNode

    topics = {t: typ for t, typ, _, _ in _contract_samples(0)}
    cfg = RecorderConfig(tmp_path / "bag", topics=(*topics, *("/obj" + t for t in topics)),
                         discovery_period_s=0.1)
    rec = RecorderNode(cfg, context=ros_context).start()
    node = rclpy.create_node("wire_rec_pub", context=ros_context)
    try:
        pubs = {t: node.create_publisher(_msg_class(typ), t, sample_qos()) for t, typ in
                topics.items()}
        obj_pubs = {t: node.create_publisher(_msg_class(typ), "/obj" + t, sample_qos())
                    for t, typ in topics.items()}
        assert _wait(lambda: all(p.get_subscription_count() > 0
                                 for p in (*pubs.values(), *obj_pubs.values())), 10.0)
        sent: dict[str, list[bytes]] = {t: [] for t in topics}
        for k in range(N_WIRE):
            for t, _, data, msg in _contract_samples(k):
                pubs[t].publish(data)
                obj_pubs[t].publish(msg)
                sent[t].append(data)
            time.sleep(0.002)
        assert _wait(lambda: rec.stats.messages >= 2 * N_WIRE * len(topics), 10.0), rec.stats
    finally:
        meta = rec.stop()
        rec.destroy_node()
        node.destroy_node()
    assert meta.message_count == 2 * N_WIRE * len(topics)
    with BagReader(tmp_path / "bag") as reader:
        by_name = reader.topics
        recorded: dict[str, list[Any]] = {name: [] for name in by_name}
        for m in reader.messages():
            recorded[m.topic].append(m)
        for t, typ in topics.items():
            raw_t, obj_t = by_name[t], by_name["/obj" + t]
            assert raw_t.type == obj_t.type == typ
            assert raw_t.type_hash == obj_t.type_hash, t
            assert [bytes(m.data) for m in recorded[t]] == sent[t], t
            assert ([repr(reader.decode_fields(m)) for m in recorded[t]]
                    == [repr(reader.decode_fields(m)) for m in recorded["/obj" + t]]), t
            assert ([len(m.data) for m in recorded[t]]
                    == [len(m.data) for m in recorded["/obj" + t]]), t
