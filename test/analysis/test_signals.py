"""load_signals on synthetic rosbags-written bags and on real rosbag2 bags."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin

from hydro_iso.analysis.series import align
from hydro_iso.bag.signals import SignalsError, load_signals

from .synthetic_bags import TYPESTORE, Run, write_run

DATA = Path(__file__).resolve().parents[1] / "data" / "interop"  # real rosbag2 bags
RUN = Run(duration_s=0.5)

# A QoS list in metadata.yaml as real rosbag2 writes it; the rosbags writer leaves the MCAP
# channel's QoS empty, so rosbags' directory reader pairs no topic with its channel.
_QOS_YAML = """
      - history: keep_last
        depth: 10
        reliability: reliable
        durability: volatile
        deadline:
          sec: 9223372036
          nsec: 854775807
        lifespan:
          sec: 9223372036
          nsec: 854775807
        liveliness: automatic
        liveliness_lease_duration:
          sec: 9223372036
          nsec: 854775807
        avoid_ros_namespace_conventions: false"""


@pytest.fixture(scope="module")
def full_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_run(tmp_path_factory.mktemp("bags") / "full", RUN)


def test_round_trip_all_topics(full_bag: Path) -> None:
    s = load_signals(full_bag)
    n = RUN.t_s.size
    assert s.source == str(full_bag)
    assert len(s.ground) == len(s.machine) == n
    np.testing.assert_array_equal(s.ground.stamp_ns, RUN.stamps_ns)
    np.testing.assert_array_equal(s.ground.log_time_ns, RUN.stamps_ns + RUN.latency_ns)
    np.testing.assert_allclose(s.ground.position_m, RUN.ground_m, rtol=0, atol=0)
    np.testing.assert_allclose(s.machine.position_m, RUN.machine_m, rtol=0, atol=0)
    assert s.actuator is not None
    np.testing.assert_allclose(s.actuator.position_m, RUN.stroke_m, rtol=0, atol=0)
    np.testing.assert_allclose(s.actuator.effort, 1e3)
    assert s.valve_current_a is not None and s.valve_current_a.stamp_ns is None
    np.testing.assert_allclose(s.valve_current_a.value, RUN.current_a, rtol=0, atol=0)
    assert s.pressure_a_pa is not None and s.pressure_b_pa is not None
    np.testing.assert_allclose(s.pressure_a_pa.value - s.pressure_b_pa.value,
                               2e11 * RUN.stroke_m, rtol=1e-9)
    assert s.ground_accel_m_s2 is not None and s.ground_accel_m_s2.unit == "m/s^2"
    np.testing.assert_allclose(s.ground_accel_m_s2.value, s.ground.effort)
    al = align(s)
    assert al.fs_hz == pytest.approx(RUN.fs_hz)
    assert al.stroke_measured
    np.testing.assert_allclose(al.ground_m, RUN.ground_m, atol=1e-18)


def test_single_mcap_file(full_bag: Path) -> None:
    (mcap_file,) = full_bag.glob("*.mcap")
    assert len(load_signals(mcap_file).machine) == RUN.t_s.size


def test_optional_topics_missing_are_none(tmp_path: Path) -> None:
    bag = write_run(tmp_path / "min", RUN, topics=("/sim/ground", "/sim/machine"))
    s = load_signals(bag)
    assert s.actuator is None and s.valve_current_a is None and s.ground_accel_m_s2 is None
    assert s.pressure_a_pa is None and s.pressure_b_pa is None
    al = align(s)
    assert not al.stroke_measured
    np.testing.assert_allclose(al.stroke_m, RUN.stroke_m, atol=1e-18)


def test_required_topic_missing_names_it(tmp_path: Path) -> None:
    bag = write_run(tmp_path / "nomachine", RUN, topics=("/sim/ground", "/joint_states"))
    with pytest.raises(SignalsError, match=r"nomachine: required topic /sim/machine .*"
                                           r"the bag has: /joint_states, /sim/ground"):
        load_signals(bag)


def test_metadata_qos_mismatch_still_reads(tmp_path: Path) -> None:
    bag = write_run(tmp_path / "qos", RUN)
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace(" offered_qos_profiles: []",
                                             " offered_qos_profiles:" + _QOS_YAML))
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:  # the premise
        assert sum(1 for _ in reader.messages()) == 0
    assert len(load_signals(bag).ground) == RUN.t_s.size


def test_sqlite3_bag(tmp_path: Path) -> None:
    bag = write_run(tmp_path / "db3", RUN, storage=StoragePlugin.SQLITE3)
    s = load_signals(bag)
    np.testing.assert_allclose(s.machine.position_m, RUN.machine_m, rtol=0, atol=0)
    assert s.valve_current_a is not None


@pytest.mark.parametrize("fraction", [0.3, 0.95])
def test_truncated_bag_is_a_clear_error(full_bag: Path, tmp_path: Path, fraction: float) -> None:
    (mcap_file,) = full_bag.glob("*.mcap")
    data = mcap_file.read_bytes()
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "cut.mcap").write_bytes(data[: int(len(data) * fraction)])
    with pytest.raises(SignalsError, match=r"cut\.mcap: cannot read the MCAP file.*truncated"):
        load_signals(cut)


def test_garbage_file(tmp_path: Path) -> None:
    bogus = tmp_path / "bogus.mcap"
    bogus.write_bytes(b"not an mcap file at all" * 10)
    with pytest.raises(SignalsError, match=r"bogus\.mcap: cannot read"):
        load_signals(bogus)


@pytest.mark.parametrize("name", ["talker", "bag_with_topics_and_service_events"])
def test_real_rosbag2_bags_without_our_topics(name: str) -> None:
    with pytest.raises(SignalsError, match=r"required topic /sim/ground .*the bag has: /"):
        load_signals(DATA / name)


def test_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(SignalsError, match="no such file"):
        load_signals(tmp_path / "absent")
    with pytest.raises(SignalsError, match=r"no \.mcap or \.db3"):
        load_signals(tmp_path)
    (tmp_path / "x.txt").write_text("x")
    with pytest.raises(SignalsError, match="not a bag"):
        load_signals(tmp_path / "x.txt")


def test_wrong_type_and_joint_name(tmp_path: Path) -> None:
    from rosbags.rosbag2 import Writer

    from .synthetic_bags import FLOAT64_MULTI_ARRAY, float64_multi_array, joint_state

    bag = tmp_path / "wrong"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/sim/ground", FLOAT64_MULTI_ARRAY, typestore=TYPESTORE)
        w.write(c, 1, bytes(TYPESTORE.serialize_cdr(float64_multi_array(1.0),
                                                    FLOAT64_MULTI_ARRAY)))
    with pytest.raises(SignalsError, match="/sim/ground is std_msgs/msg/Float64MultiArray"):
        load_signals(bag)
    bag2 = tmp_path / "wrongname"
    js = "sensor_msgs/msg/JointState"
    with Writer(bag2, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/sim/ground", js, typestore=TYPESTORE)
        w.write(c, 1, bytes(TYPESTORE.serialize_cdr(joint_state(1, "base", 0, 0, 0), js)))
    with pytest.raises(SignalsError,
                       match=r"wrongname.*mcap: topic /sim/ground: no joint named 'ground'"):
        load_signals(bag2)


def test_signals_error_is_a_bag_error(tmp_path: Path) -> None:
    from hydro_iso.bag.errors import BagError

    with pytest.raises(BagError) as info:
        load_signals(tmp_path / "absent")
    assert isinstance(info.value, SignalsError)
    assert info.value.path == tmp_path / "absent"
    assert info.value.reason == "no such file or directory"


def test_project_bag_writer_split_files(tmp_path: Path) -> None:
    """A bag from this project's recorder writer, split into several files, reads whole."""
    from hydro_iso.bag.writer import BagWriter, TopicSpec, WriterOptions

    from .synthetic_bags import JOINT_STATE, joint_state

    run = Run(duration_s=0.5)
    options = WriterOptions(chunk_size_bytes=2048, max_file_size_bytes=8_000)
    with BagWriter(tmp_path / "rec", options) as writer:
        ids = {t: writer.add_topic(TopicSpec(t, JOINT_STATE)) for t in ("/sim/ground",
                                                                         "/sim/machine")}
        for k, stamp in enumerate(run.stamps_ns.tolist()):
            for topic, joint, x in (("/sim/ground", "ground", run.ground_m[k]),
                                    ("/sim/machine", "machine", run.machine_m[k])):
                raw = bytes(TYPESTORE.serialize_cdr(joint_state(stamp, joint, x, 0, 0),
                                                    JOINT_STATE))
                writer.write(ids[topic], raw, stamp + 100_000, stamp + 50_000)
    files = sorted((tmp_path / "rec").glob("*.mcap"))
    assert len(files) >= 3
    s = load_signals(tmp_path / "rec")
    np.testing.assert_array_equal(s.ground.stamp_ns, run.stamps_ns)
    np.testing.assert_allclose(s.machine.position_m, run.machine_m, rtol=0, atol=0)
