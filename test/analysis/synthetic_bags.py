"""Write synthetic rosbag2 bags of the hydro_iso topics with rosbags (no ROS nodes needed)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from hydro_iso.core.arrays import FloatArray

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)

JOINT_STATE = "sensor_msgs/msg/JointState"
FLOAT64_MULTI_ARRAY = "std_msgs/msg/Float64MultiArray"
FLUID_PRESSURE = "sensor_msgs/msg/FluidPressure"
IMU = "sensor_msgs/msg/Imu"


@dataclass
class Run:
    """A synthetic run: ground 20 um at 5 Hz, machine at ``gain`` of it (isolation 1 - gain)."""

    fs_hz: float = 1000.0
    duration_s: float = 2.0
    ground_amp_m: float = 20e-6
    freq_hz: float = 5.0
    gain: float = 0.2
    phase_rad: float = -2.0
    latency_ns: int = 150_000
    t0_ns: int = 1_700_000_000 * 10**9
    t_s: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        self.t_s = np.arange(round(float(self.duration_s * self.fs_hz))) / self.fs_hz

    @property
    def ground_m(self) -> FloatArray:
        return self.ground_amp_m * np.sin(2 * np.pi * self.freq_hz * self.t_s)

    @property
    def machine_m(self) -> FloatArray:
        w = 2 * np.pi * self.freq_hz
        return self.gain * self.ground_amp_m * np.sin(w * self.t_s + self.phase_rad)

    @property
    def stroke_m(self) -> FloatArray:
        return self.machine_m - self.ground_m

    @property
    def current_a(self) -> FloatArray:
        return np.clip(2e3 * self.stroke_m, -0.020, 0.020)  # saturates part of the time

    @property
    def stamps_ns(self) -> npt.NDArray[np.int64]:
        return self.t0_ns + np.round(self.t_s * 1e9).astype(np.int64)


def _header(stamp_ns: int, frame: str = "") -> Any:
    header_t = TYPESTORE.types["std_msgs/msg/Header"]
    time_t = TYPESTORE.types["builtin_interfaces/msg/Time"]
    return header_t(stamp=time_t(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=frame)


def joint_state(stamp_ns: int, name: str, position: float, velocity: float,
                effort: float) -> object:
    return TYPESTORE.types[JOINT_STATE](
        header=_header(stamp_ns), name=[name], position=np.array([position]),
        velocity=np.array([velocity]), effort=np.array([effort]),
    )


def float64_multi_array(value: float) -> object:
    layout = TYPESTORE.types["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    return TYPESTORE.types[FLOAT64_MULTI_ARRAY](layout=layout, data=np.array([value]))


def fluid_pressure(stamp_ns: int, pressure_pa: float) -> object:
    return TYPESTORE.types[FLUID_PRESSURE](
        header=_header(stamp_ns), fluid_pressure=pressure_pa, variance=0.0,
    )


def imu(stamp_ns: int, accel_z: float) -> object:
    t = TYPESTORE.types
    vec = t["geometry_msgs/msg/Vector3"]
    cov = np.zeros(9)
    return t[IMU](
        header=_header(stamp_ns), orientation=t["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.array([-1.0, *[0.0] * 8]),
        angular_velocity=vec(x=0.0, y=0.0, z=0.0), angular_velocity_covariance=cov,
        linear_acceleration=vec(x=0.0, y=0.0, z=accel_z), linear_acceleration_covariance=cov,
    )


ALL = ("/sim/ground", "/sim/machine", "/joint_states", "/valve/commands",
       "/actuator/pressure_a", "/actuator/pressure_b", "/ground/imu")


def write_run(
    path: Path,
    run: Run,
    *,
    topics: tuple[str, ...] = ALL,
    storage: StoragePlugin = StoragePlugin.MCAP,
) -> Path:
    """Write ``run`` as a rosbag2 bag directory at ``path`` (must not exist)."""
    w = 2 * np.pi * run.freq_hz
    ground, machine, stroke, current = run.ground_m, run.machine_m, run.stroke_m, run.current_a
    with Writer(path, version=9, storage_plugin=storage) as writer:
        types = {
            "/sim/ground": JOINT_STATE, "/sim/machine": JOINT_STATE,
            "/joint_states": JOINT_STATE, "/valve/commands": FLOAT64_MULTI_ARRAY,
            "/actuator/pressure_a": FLUID_PRESSURE, "/actuator/pressure_b": FLUID_PRESSURE,
            "/ground/imu": IMU,
        }
        conns = {t: writer.add_connection(t, types[t], typestore=TYPESTORE) for t in topics}
        for k, stamp in enumerate(run.stamps_ns.tolist()):
            log = stamp + run.latency_ns
            msgs: dict[str, tuple[object, str]] = {
                "/sim/ground": (joint_state(stamp, "ground", ground[k], 0.0,
                                            -(w**2) * ground[k]), JOINT_STATE),
                "/sim/machine": (joint_state(stamp, "machine", machine[k], 0.0, 0.0),
                                 JOINT_STATE),
                "/joint_states": (joint_state(stamp, "actuator", stroke[k], 0.0, 1e3),
                                  JOINT_STATE),
                "/valve/commands": (float64_multi_array(current[k]), FLOAT64_MULTI_ARRAY),
                "/actuator/pressure_a": (fluid_pressure(stamp, 100e5 + 1e11 * stroke[k]),
                                         FLUID_PRESSURE),
                "/actuator/pressure_b": (fluid_pressure(stamp, 100e5 - 1e11 * stroke[k]),
                                         FLUID_PRESSURE),
                "/ground/imu": (imu(stamp, -(w**2) * ground[k]), IMU),
            }
            for topic in topics:
                msg, msgtype = msgs[topic]
                writer.write(conns[topic], log, bytes(TYPESTORE.serialize_cdr(msg, msgtype)))
    return path
