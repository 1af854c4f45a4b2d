# mypy: disable-error-code="no-untyped-call"
"""Bad input reaching the nodes' callbacks (in-process, constructed messages, hypothesis):
every message is either used or dropped and counted, nothing raises, and no NaN reaches the
controller's or the plant's state."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from typing import Any

import pytest
from builtin_interfaces.msg import Time
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from hydro_iso import contract
from hydro_iso.nodes import convert, wire

pytestmark = pytest.mark.ros

FUZZ = settings(max_examples=150, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
NOW_NS = time.time_ns()

values = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e-4, 1e-4),
    st.sampled_from([0.0, math.nan, math.inf, -math.inf, 1e300, -1e300, 5e-5, 0.01, 0.5]),
)
stamps = st.one_of(
    st.integers(-3_000_000_000, 3_000_000_000).map(lambda d: NOW_NS + d),
    st.integers(0, 2**31 - 1).map(lambda s: s * 1_000_000_000),
)
raw_times = st.one_of(
    stamps.map(convert.to_time),
    st.builds(Time, sec=st.integers(-2**31, 2**31 - 1), nanosec=st.integers(0, 2**32 - 1)),
)
names = st.lists(st.sampled_from(["actuator", "ground", "machine", "x", ""]), max_size=3)
arrays = st.lists(values, max_size=4)


@st.composite
def joint_states(draw: Any, joint: str) -> JointState:
    msg = JointState()
    msg.header.stamp = draw(raw_times)
    if draw(st.booleans()):  # well-formed shape, fuzzed values
        msg.name = [joint]
        msg.position = [draw(values)]
        msg.velocity = draw(st.sampled_from([[], [0.0]])) or []
        msg.effort = [draw(values)] if draw(st.booleans()) else []
    else:
        msg.name = draw(names)
        msg.position, msg.velocity, msg.effort = draw(arrays), draw(arrays), draw(arrays)
    return msg


@st.composite
def imus(draw: Any) -> Imu:
    msg = convert.imu_msg(0, 0.0)
    msg.header.stamp = draw(raw_times)
    msg.linear_acceleration.z = draw(values)
    return msg


@st.composite
def commands(draw: Any) -> Float64MultiArray:
    msg = Float64MultiArray(data=draw(st.lists(values, max_size=3)))
    label = draw(st.sampled_from(["actuator", "actuator@12", "actuator@x", "", "@-1"]))
    msg.layout.dim = [MultiArrayDimension(label=label, size=1, stride=1)]
    return msg


@pytest.fixture
def controller(ros_context: Any) -> Iterator[Any]:
    from hydro_iso.nodes.controller import Controller

    node = Controller(context=ros_context)
    try:
        yield node
    finally:
        node.destroy_node()


@pytest.fixture
def plant(ros_context: Any) -> Iterator[Any]:
    from hydro_iso.nodes.plant import PlantNode

    node = PlantNode(context=ros_context)
    try:
        yield node
    finally:
        node.close()
        node.destroy_node()


def controller_state_finite(node: Any) -> bool:
    pid = node.step.pid
    values = [node.step.command_v, node.step.output_v, pid.integral, pid._d, pid._ffd,
              node.step.path.gen.x_m, node.step.path.gen.v_m_s]
    return all(math.isfinite(v) for v in values)


def restamped(batch: list[tuple[Any, bool]]) -> Iterator[Any]:
    """The messages, those flagged with a fresh increasing stamp (so that bad values with a
    good stamp get through to the value checks)."""
    t = time.time_ns()
    for msg, fresh in batch:
        t += 1_000_000
        if fresh:
            msg.header.stamp = convert.to_time(t)
        yield msg


@FUZZ
@given(batch=st.lists(st.tuples(st.one_of(joint_states("actuator"), imus()), st.booleans()),
                      min_size=1, max_size=25))
def test_controller_drops_and_counts_every_bad_message(controller: Any,
                                                       batch: list[Any]) -> None:
    node = controller
    published: list[float] = []
    # no DDS in the loop; the node publishes serialized commands (nodes.wire)
    node._cmd_pub.publish = lambda data: published.append(wire.command_value(data).current_a)
    for msg in restamped(batch):
        bad0, samples0, imu0 = node.bad_messages, node.samples, node.core.counts.ground_samples
        # the subscriptions are raw: feed the serialized bytes, as DDS does
        if isinstance(msg, Imu):
            node._on_imu(serialize_message(msg))
            used = node.core.counts.ground_samples != imu0
        else:
            node._on_joint_states(serialize_message(msg))
            used = node.samples == samples0 + 1
        assert (node.bad_messages - bad0) + int(used) == 1, "neither used nor counted"
        assert controller_state_finite(node)
    assert all(math.isfinite(c) and abs(c) <= 0.02 + 1e-12 for c in published)
    assert sum(node.rejected.counts.values()) == node.bad_messages


def test_controller_known_bad_messages_are_rejected_with_reasons(controller: Any) -> None:
    node = controller
    node._cmd_pub.publish = lambda msg: None
    now = time.time_ns()
    good = convert.joint_msg(now, "actuator", 1e-6, 0.0, 0.0)
    node._on_joint_states(serialize_message(good))
    cases = [
        convert.joint_msg(now + 1_000_000, "actuator", math.nan, 0.0, 0.0),
        convert.joint_msg(now + 2_000_000, "actuator", 5.0, 0.0, 0.0),  # 5 m stroke
        convert.joint_msg(now + 3_000_000, "wrong", 1e-6, 0.0, 0.0),
        convert.joint_msg(now - 1_000_000, "actuator", 1e-6, 0.0, 0.0),  # older
        convert.joint_msg(now + 60_000_000_000, "actuator", 1e-6, 0.0, 0.0),  # future
    ]
    short = convert.joint_msg(now + 4_000_000, "actuator", 1e-6, 0.0, 0.0)
    short.position = []
    cases.append(short)
    for msg in cases:
        node._on_joint_states(serialize_message(msg))
    assert node.samples == 1
    assert node.rejected.counts == {contract.JOINT_STATES.name: len(cases)}
    node._on_imu(serialize_message(convert.imu_msg(now, math.inf)))
    node._on_imu(serialize_message(convert.imu_msg(now, 0.1)))
    node._on_imu(serialize_message(convert.imu_msg(now, 0.1)))  # repeated stamp
    assert node.rejected.counts[contract.GROUND_IMU.name] == 2
    node._publish_diagnostics()  # says so, without raising


@FUZZ
@given(batch=st.lists(st.tuples(st.one_of(commands(), joint_states("ground")), st.booleans()),
                      min_size=1, max_size=25))
def test_plant_drops_bad_input_and_its_state_stays_finite(plant: Any, batch: list[Any]) -> None:
    node = plant
    node._publish_output = lambda stamp, out: None  # no DDS in the loop
    batch = [(m, fresh and not isinstance(m, Float64MultiArray)) for m, fresh in batch]
    for msg in restamped(batch):
        bad0, cmds0 = node.bad_messages, node.commands
        # the subscriptions are raw: feed the serialized bytes, as DDS does
        if isinstance(msg, Float64MultiArray):
            node._on_command(serialize_message(msg))
            used = node.commands == cmds0 + 1
        else:
            stamp0 = node.ground_in.newest_stamp_ns
            node._on_ground(serialize_message(msg))
            used = node.ground_in.newest_stamp_ns != stamp0
        assert (node.bad_messages - bad0) + int(used) == 1, "neither used nor counted"
        node._tick(max(node.k + 1, 0), time.perf_counter_ns())
        assert all(math.isfinite(x) for x in node.state), node.state
        assert math.isfinite(node.hold.output_a) and abs(node.hold.output_a) <= 0.02
    assert node.non_finite_states == 0


def test_plant_clamps_overrange_commands_and_counts_them(plant: Any) -> None:
    node = plant
    # 25x full scale: a plausible unit error, clamped; absurd: dropped; wrong length: dropped
    node._on_command(serialize_message(convert.command_msg(0.5)))
    node._on_command(serialize_message(convert.command_msg(50.0)))
    node._on_command(serialize_message(Float64MultiArray(data=[0.001, 0.002])))
    assert node.hold.newest_a == 0.02 and node.hold.clamped == 1
    assert node.rejected.counts == {contract.VALVE_COMMANDS.name: 2}
