"""The fault scenarios' readings of a run's files (:mod:`hydro_iso.testing.evidence`), offline:
per-topic counts and sequence gaps of a bag, the saturated share of commands, the probe's
record; no processes, no ROS graph."""

from __future__ import annotations

from pathlib import Path

from hydro_iso import contract
from hydro_iso.bag.writer import BagWriter, TopicSpec
from hydro_iso.testing import evidence

IMU = "sensor_msgs/msg/Imu"


def test_bag_per_topic_counts_messages_times_and_sequence_gaps(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    with BagWriter(bag) as w:
        imu = w.add_topic(TopicSpec(contract.GROUND_IMU.name, IMU))
        other = w.add_topic(TopicSpec("/not_a_loop_topic", IMU))
        for t_ns, seq in ((10, 0), (20, 1), (30, 3), (40, 4)):  # one gap: 2 never arrived
            w.write(imu, b"\x00\x01\x00\x00", t_ns, t_ns, seq)
        w.write(other, b"\x00\x01\x00\x00", 5, 5, 0)
    assert evidence.bag_per_topic(bag) == {contract.GROUND_IMU.name: (4, 10, 40, 1)}


def test_saturated_fraction_counts_full_scale_commands_of_either_sign() -> None:
    full = evidence.FULL_SCALE_A
    assert evidence.saturated_fraction([full, -full, 0.0, 0.5 * full]) == 0.5
    assert evidence.saturated_fraction([]) != evidence.saturated_fraction([])  # NaN: none


def test_observation_and_trip_after_read_the_plants_diagnostics() -> None:
    obs = evidence.Observation()
    obs.diagnostics += [
        (100, "plant: loop", 0, {"watchdog_tripped_at_ns": "0"}),
        (200, "plant: loop", 1, {"watchdog_tripped_at_ns": "150", "watchdog_safe_at_ns": "0",
                                 "watchdog_current_at_trip_a": "0.004"}),
        (300, "plant: loop", 1, {"watchdog_tripped_at_ns": "150", "watchdog_safe_at_ns": "290",
                                 "watchdog_current_at_trip_a": "0.004"}),
        (310, "controller: loop", 2, {}),
    ]
    assert obs.first_level("plant", 1, 0) == 200
    assert obs.first_level("controller", 2, 0) == 310
    trip = evidence.trip_after(obs, since_ns=120)
    assert trip["tripped_at_ns"] == 150 and trip["safe_at_ns"] == 290
    assert trip["current_a"] == 0.004
    assert evidence.trip_after(obs, since_ns=150) == {}  # only trips after since_ns
