"""The topic contract between the nodes, the recorder and the analysis (no ROS imports).

Hardware-facing topics follow ros2_control's broadcasters (``/joint_states``, an IMU broadcaster)
and its forward command controller (``Float64MultiArray``), so a real driver stack can take the
plant's place by remapping alone.  ``/sim/*`` topics exist only in simulation.  All values SI.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Topic:
    name: str
    type: str  # "pkg/msg/Name"
    publisher: str
    content: str


GROUND_IMU = Topic(
    "/ground/imu", "sensor_msgs/msg/Imu", "ground_emulator (later: accelerometer driver)",
    "linear_acceleration.z = vertical acceleration of the bridge support [m/s^2]; "
    "header.stamp = sample time; orientation_covariance[0] = -1 (no orientation)",
)
JOINT_STATES = Topic(
    "/joint_states", "sensor_msgs/msg/JointState", "plant (later: actuator driver)",
    'name ["actuator"]: position = stroke x_machine - x_ground [m] (the transducer), '
    "velocity [m/s], effort = piston force A_p*P_L [N]",
)
VALVE_COMMANDS = Topic(
    "/valve/commands", "std_msgs/msg/Float64MultiArray", "controller",
    "data = [valve current in A]",
)
PRESSURE_A = Topic(
    "/actuator/pressure_a", "sensor_msgs/msg/FluidPressure", "plant",
    "chamber A pressure [Pa, gauge]",
)
PRESSURE_B = Topic(
    "/actuator/pressure_b", "sensor_msgs/msg/FluidPressure", "plant",
    "chamber B pressure [Pa, gauge]",
)
SIM_GROUND = Topic(
    "/sim/ground", "sensor_msgs/msg/JointState", "ground_emulator",
    'name ["ground"]: true ground displacement [m], velocity [m/s], effort = acceleration '
    "[m/s^2] (simulation only: the plant's disturbance input)",
)
SIM_MACHINE = Topic(
    "/sim/machine", "sensor_msgs/msg/JointState", "plant",
    'name ["machine"]: absolute machine displacement [m], velocity [m/s] (simulation only)',
)
MACHINE_IMU = Topic(
    "/machine/imu", "sensor_msgs/msg/Imu", "plant (later: accelerometer driver on the machine)",
    "linear_acceleration.z = vertical acceleration of the machine [m/s^2] (frame_id "
    '"machine"); header.stamp = the /joint_states sample it belongs to; '
    "orientation_covariance[0] = -1 (no orientation); read by the controller with active "
    "damping",
)
DIAGNOSTICS = Topic(
    "/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", "every node",
    "loop rate, period jitter, overruns, saturations, health",
)

RECORDER_PROGRESS = Topic(
    "/recorder/progress", "rosgraph_msgs/msg/Clock", "recorder",
    "lockstep only: the newest /clock value whose messages the recorder has taken and written "
    "(the plant keeps within a window of it, so a lagging recorder loses nothing)",
)
"""Flow control between the recorder and a lockstep plant; not a loop topic, so not in
:data:`ALL_TOPICS` (the recorder does not record it)."""

ALL_TOPICS: tuple[Topic, ...] = (
    GROUND_IMU, JOINT_STATES, VALVE_COMMANDS, PRESSURE_A, PRESSURE_B, SIM_GROUND, SIM_MACHINE,
    DIAGNOSTICS, MACHINE_IMU,
)

ACTUATOR_JOINT = "actuator"
GROUND_JOINT = "ground"
MACHINE_JOINT = "machine"
MACHINE_FRAME = "machine"
