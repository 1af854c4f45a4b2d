"""Why the bag layer is hand-written, pinned: each test asserts an upstream limitation that the
docstring of the module it justifies states (hydro_iso.bag.cdr, .reader, .writer).  When one of
these fails, the library caught up: the message says which hand code can go.  No timing here
(the speed figures are in the docstrings, with the measurement)."""

from __future__ import annotations

import inspect
from pathlib import Path

import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Writer
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_typestore

from hydro_iso.bag import cdr
from hydro_iso.bag.reader import BagReader

DATA = Path(__file__).resolve().parents[1] / "data" / "interop"


def test_rosbags_rejects_the_bytes_rmw_fastrtps_serializes() -> None:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    msg = JointState(name=["actuator"], position=[1e-5])  # velocity and effort empty
    msg.header.stamp.sec = 1
    data = bytes(serialize_message(msg))
    assert cdr.decode_joint_state(data).position == (1e-5,)  # the hand decoder reads it
    store = get_typestore(Stores.ROS2_JAZZY)
    try:
        store.deserialize_cdr(data, "sensor_msgs/msg/JointState")
    except SerdeError as err:
        assert "size mismatch" in str(err), err
    else:
        pytest.fail("rosbags now decodes rmw_fastrtps' trailing padding: the reason for "
                    "hydro_iso.bag.cdr's hand decoders is gone except speed; re-measure")


def test_rosbags_anyreader_reads_nothing_of_the_jazzy_talker_bag() -> None:
    bag = DATA / "talker"
    with BagReader(bag) as ours:
        assert sum(1 for _ in ours.messages()) == 20
    with AnyReader([bag]) as theirs:
        n = sum(1 for _ in theirs.messages())
    assert n == 0, (f"rosbags' AnyReader now yields {n} of the talker's 20 messages: the "
                    "reason for hydro_iso.bag.reader's own MCAP pairing is gone")


def test_rosbags_writer_stores_no_publish_time_sequence_split_or_flush() -> None:
    params = set(inspect.signature(Writer.write).parameters)
    assert params == {"self", "connection", "timestamp", "data"}, (
        f"rosbags' Writer.write now takes {sorted(params)}: check whether it can replace "
        "hydro_iso.bag.writer (publish time, sequence)")
    assert not [m for m in ("flush", "split") if hasattr(Writer, m)], (
        "rosbags' Writer now has flush/split control: check hydro_iso.bag.writer")
