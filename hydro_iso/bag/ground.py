"""Read the ground motion of a recorded run back from its bag (``/sim/ground``, ``/ground/imu``).

The series are put on the recorded run's motion time.  t = 0 is where the ground emulator
started the motion: the last ``/sim/ground`` sample at rest (x = v = 0 exactly) before the first
moving one, when it lies on the grid of the plant's first sample (the first ``/joint_states``
message, else the first ``/sim/machine`` message): a realtime emulator phase-locks to that grid
and starts the motion a few periods after that sample reached it; in lockstep it is sample 0 of
the grid, stamp 0.  Otherwise (a bag of a real sensor, of ``motion_start = immediate``, of an
emulator before the motion started on the grid) t = 0 is the plant's first stamp itself, and a
bag without plant topics starts at its first ``/sim/ground`` stamp.  Samples repeated with the
same stamp (a repeated ``/clock`` tick in lockstep) are kept once; the samples a realtime
emulator publishes at rest before the motion starts have t < 0 and are kept (they are zero).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hydro_iso import contract
from hydro_iso.bag import cdr
from hydro_iso.bag.errors import BagError, BagReadError
from hydro_iso.bag.reader import BagReader
from hydro_iso.core.ground import GroundSpecError
from hydro_iso.core.recorded import RecordedGround

__all__ = ["RecordedGround", "RecordedGroundError", "load_recorded_ground"]

_ORIGIN_TOPICS = (contract.JOINT_STATES.name, contract.SIM_MACHINE.name)
_TOPICS = (contract.SIM_GROUND.name, contract.GROUND_IMU.name, *_ORIGIN_TOPICS)


class RecordedGroundError(BagReadError):
    """A bag whose ground motion cannot be replayed; the reason names the topic."""


def _unique(stamps: list[int], values: list[tuple[float, ...]]
            ) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(stamps, dtype=np.int64)
    v = np.asarray(values, dtype=float).reshape(len(values), -1)
    t_sorted, first = np.unique(t, return_index=True)  # sorted; the first of equal stamps
    return t_sorted, v[first]


GAP_PERIODS = 1.5  # a spacing above this many sample periods is a gap


def _missing_samples(t_ns: np.ndarray) -> int:
    """Samples missing from the motion part (t >= 10 periods; before that a realtime emulator
    changes from its free-running at-rest grid to the phase-locked one) of a series."""
    motion = t_ns[t_ns >= 0]
    if len(motion) < 3:
        return 0
    period = float(np.median(np.diff(motion)))
    steps = np.diff(motion[motion >= 10 * period])
    gaps = steps[steps > GAP_PERIODS * period]
    return int(np.sum(np.round(gaps / period) - 1))


def _motion_start(plant_ns: int, t_ns: np.ndarray, g: np.ndarray) -> int:
    """t = 0 of the recorded motion (module docstring); ``g`` holds x, v, a per stamp."""
    moving = np.nonzero((g[:, 0] != 0.0) | (g[:, 1] != 0.0))[0]
    if len(moving) == 0 or moving[0] == 0 or len(t_ns) < 3:
        return plant_ns
    period = int(np.median(np.diff(t_ns[moving[0]:])))
    rest = int(t_ns[moving[0] - 1])
    if period > 0 and rest >= plant_ns and (rest - plant_ns) % period == 0:
        return rest
    return plant_ns


def load_recorded_ground(bag_path: str | Path) -> RecordedGround:
    """The recorded ground motion and accelerometer samples of a bag.

    Args:
        bag_path: a rosbag2 bag directory or one ``.mcap`` file holding ``/sim/ground``
            (sensor_msgs/msg/JointState, joint ``ground``) and ``/ground/imu``
            (sensor_msgs/msg/Imu).

    Raises:
        RecordedGroundError: the bag cannot be read, or a topic is missing, of another type
            or has fewer than two samples.
    """
    path = Path(bag_path)
    ground: tuple[list[int], list[tuple[float, ...]]] = ([], [])
    imu: tuple[list[int], list[tuple[float, ...]]] = ([], [])
    first: dict[str, int] = {}
    try:
        with BagReader(path) as reader:
            for name, expected in ((contract.SIM_GROUND.name, contract.SIM_GROUND.type),
                                   (contract.GROUND_IMU.name, contract.GROUND_IMU.type)):
                t = reader.topics.get(name)
                if t is None:
                    raise RecordedGroundError(path, f"no topic {name} ({expected}) to replay")
                if t.type != expected:
                    raise RecordedGroundError(path, f"topic {name} is {t.type}, expected "
                                              f"{expected}")
            for m in reader.messages(_TOPICS, ordered=False):
                f = reader.decode_fields(m)
                if m.topic == contract.SIM_GROUND.name:
                    assert isinstance(f, cdr.JointStateFields)
                    if contract.GROUND_JOINT not in f.name:
                        raise RecordedGroundError(
                            m.file or path, f"topic {m.topic}: no joint named "
                            f"{contract.GROUND_JOINT!r} (names: {list(f.name)})")
                    i = f.name.index(contract.GROUND_JOINT)
                    if min(len(f.position), len(f.velocity), len(f.effort)) <= i:
                        raise RecordedGroundError(
                            m.file or path, f"topic {m.topic}: position, velocity and effort "
                            "(acceleration) are needed")
                    ground[0].append(f.stamp_ns)
                    ground[1].append((f.position[i], f.velocity[i], f.effort[i]))
                elif m.topic == contract.GROUND_IMU.name:
                    assert isinstance(f, cdr.ImuFields)
                    imu[0].append(f.stamp_ns)
                    imu[1].append((f.linear_acceleration[2],))
                else:
                    stamp = f.stamp_ns  # type: ignore[union-attr]
                    first[m.topic] = min(first.get(m.topic, stamp), stamp)
    except RecordedGroundError:
        raise
    except BagError as err:
        raise RecordedGroundError(err.path, err.reason) from err
    for name, rows in ((contract.SIM_GROUND.name, ground), (contract.GROUND_IMU.name, imu)):
        if len(rows[0]) < 2:
            raise RecordedGroundError(path, f"topic {name} has {len(rows[0])} messages; "
                                      "at least 2 are needed to replay it")
    t_g, g = _unique(*ground)
    t_i, a = _unique(*imu)
    plant = next((first[t] for t in _ORIGIN_TOPICS if t in first), None)
    origin = int(t_g[0]) if plant is None else _motion_start(plant, t_g, g)
    for name, times in ((contract.SIM_GROUND.name, t_g), (contract.GROUND_IMU.name, t_i)):
        missing = _missing_samples(times - origin)
        if missing:
            raise RecordedGroundError(
                path, f"topic {name} lacks {missing} samples of the motion (gaps longer than "
                f"{GAP_PERIODS} periods; a recorder that dropped messages or a stalled run): "
                "replaying would interpolate across them")
    try:
        return RecordedGround(
            parts=(), ramp_s=0.0, name=f"recorded:{path.name}",
            description=f"ground motion recorded in {path}", t_ns=t_g - origin,
            x_m=g[:, 0].copy(), v_m_s=g[:, 1].copy(), a_m_s2=g[:, 2].copy(),
            imu_t_ns=t_i - origin, imu_m_s2=a[:, 0].copy(), source=str(path))
    except GroundSpecError as err:
        raise RecordedGroundError(path, str(err)) from err
