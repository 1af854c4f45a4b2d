# mypy: disable-error-code="no-untyped-call"
"""The plant contract: the plant node and a stand-in hardware driver pass it; a wrong driver
fails it; the controller closes the loop through the stand-in driver unchanged."""

from __future__ import annotations

import math
import os
import time
from typing import Any

import numpy as np
import pytest
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray

from hydro_iso import contract
from hydro_iso.core.params import PlantParams
from hydro_iso.core.watchdog import CommandHold
from hydro_iso.nodes import convert, qos, spin, wire
from hydro_iso.nodes.timing import DeadlineLoop, wall_offset_ns
from hydro_iso.runner import processes
from hydro_iso.testing.plant_contract import ContractConfig, check_plant_contract

pytestmark = pytest.mark.ros

GAIN_M_PER_A = PlantParams().static_stroke_m_per_a


class StandInDriver(Node):
    """A 'hardware driver' honouring only /valve/commands in and /joint_states out.

    Its own model: stroke x' = (sign * K i - x) / tau at ``rate_hz``, integrated exactly per
    sample, with the current held like a DAC (and zeroed by a watchdog when commands stop).
    """

    def __init__(self, sign: float = 1.0, tau_s: float = 0.004, rate_hz: float = 1000.0,
                 safe_stop: bool = True, **kwargs: Any) -> None:
        super().__init__("actuator_driver", **kwargs)
        self.sign, self.tau_s, self.dt_s = sign, tau_s, 1.0 / rate_hz
        period = round(1e9 / rate_hz)
        # the plant's default watchdog timeout (0.1 s); 2 periods trips on scheduler gaps
        self.hold = CommandHold(period, timeout_periods=0.1 * rate_hz if safe_stop else 1e12)
        self.x = 0.0
        self.commands = 0
        self.published: list[tuple[float, float]] = []  # (stamp [s], stroke [m]) sent
        self.first_command_sample = 0  # samples published before the first command came
        self._offset = wall_offset_ns()
        self._pub = self.create_publisher(JointState, contract.JOINT_STATES.name,
                                          qos.sample_qos())
        # the contract's QoS with a deeper reader queue (history depth is each side's own):
        # this driver's executor is shared with the test's probe, and every command counts
        # (each one is applied in order, so the newest still wins)
        commands = qos.command_qos()
        commands.depth = 10
        self.create_subscription(Float64MultiArray, contract.VALVE_COMMANDS.name,
                                 self._on_command, commands, raw=True)
        self.loop = DeadlineLoop(period, self._tick, name="driver")
        self.loop.start()

    def _on_command(self, msg: bytes) -> None:
        self.hold.command(wire.command_value(msg).current_a, time.perf_counter_ns())
        if not self.commands:
            self.first_command_sample = len(self.published)
        self.commands += 1

    def _tick(self, k: int, deadline_ns: int) -> bool:
        i = self.hold.latch(time.perf_counter_ns())
        target = self.sign * GAIN_M_PER_A * i
        x_new = target + (self.x - target) * math.exp(-self.dt_s / self.tau_s)
        v = (x_new - self.x) / self.dt_s
        self.x = x_new
        stamp_ns = deadline_ns + self._offset
        self._pub.publish(convert.joint_msg(stamp_ns, contract.ACTUATOR_JOINT, x_new, v, 0.0))
        self.published.append((stamp_ns * 1e-9, x_new))
        return True

    def close(self) -> None:
        self.loop.stop()


@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="in-process realtime plant: the checker judges its rate and the stop "
                          "within the watchdog timeout on 2 shared cores")
def test_plant_node_passes_the_contract(ros_context: object, executor: Any) -> None:
    from rclpy.parameter import Parameter

    from hydro_iso.nodes.plant import PlantNode

    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter("ground_input", value="none")])
    executor.add_node(plant)
    report = check_plant_contract(executor, ContractConfig(expected_gain_m_per_a=GAIN_M_PER_A,
                                                           gain_tolerance=0.05),
                                  timeout_s=20.0, context=ros_context)
    assert report.ok, report.describe()
    assert plant.hold.trips >= 1  # the watchdog brought the current to zero


@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="in-process realtime driver: the checker judges its rate and the stop "
                          "within the watchdog timeout on 2 shared cores")
def test_stand_in_driver_passes_the_contract(ros_context: object, executor: Any) -> None:
    driver = StandInDriver(context=ros_context)
    executor.add_node(driver)
    report = check_plant_contract(executor, ContractConfig(expected_gain_m_per_a=GAIN_M_PER_A,
                                                           gain_tolerance=0.05),
                                  timeout_s=20.0, context=ros_context)
    assert report.ok, report.describe()


@pytest.mark.parametrize(("sign", "safe_stop", "expected"), [
    (-1.0, True, "expected a positive stroke"),
    (1.0, False, "current not brought to zero"),
])
def test_checker_rejects_a_wrong_driver(ros_context: object, executor: Any, sign: float,
                                        safe_stop: bool, expected: str) -> None:
    driver = StandInDriver(sign=sign, safe_stop=safe_stop, context=ros_context)
    executor.add_node(driver)
    report = check_plant_contract(executor, ContractConfig(), timeout_s=20.0,
                                  context=ros_context)
    assert not report.ok
    assert any(expected in f for f in report.failures), report.describe()


@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="controller and ground emulator processes closing a realtime loop "
                          "through the driver: a stall spoils the compensation figure")
def test_controller_runs_unchanged_against_the_driver(ros_context: Any, executor: Any,
                                                      domain_id: int, tmp_path: Any) -> None:
    """Hardware swap: ground emulator and controller executables (separate processes) with
    the stand-in driver in place of the plant; the stroke compensates the ground motion."""
    # the ground truth from /sim/ground; the stroke from what the driver published (a probe
    # subscription to /joint_states too cost the driver's executor, shared with the probe, 10-30 %
    # of the commands under load)
    probe = Node("probe", context=ros_context)
    ground: list[tuple[float, float]] = []

    def on_ground(msg: bytes) -> None:
        stamp_ns, g = wire.ground_sample(msg)
        ground.append((stamp_ns * 1e-9, g.x_m))

    probe.create_subscription(JointState, contract.SIM_GROUND.name, on_ground, qos.sample_qos(),
                              raw=True)
    executor.add_node(probe)
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id)}
    args = ["--ros-args", "-p", "case:=case1"]
    procs = [processes.start(name, [*processes.executable(f"hydro_iso_{name}"), *args],
                             tmp_path, env) for name in ("ground_emulator", "controller")]
    rt: str | None = "not set"
    try:
        # the "hardware" comes up once the controller is there: the ground motion starts at
        # the driver's first sample and the controller must integrate it from its start
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and not (
                probe.count_publishers(contract.VALVE_COMMANDS.name)
                and probe.count_publishers(contract.GROUND_IMU.name)):
            executor.spin_once(timeout_sec=0.05)
        t_ready = time.monotonic()
        while time.monotonic() < t_ready + 0.5:
            executor.spin_once(timeout_sec=0.05)
        # the "hardware" driver runs at the plant's role priority, above the controller and
        # the ground emulator, as a driver would: its executor (this thread) and its sample
        # thread (created below, inheriting it); at normal scheduling behind the SCHED_FIFO
        # controller it took only ~84 % of the commands (KEEP_LAST 1)
        rt = spin.set_realtime_priority(spin.ROLE_RT_PRIORITY["plant"])
        driver = StandInDriver(context=ros_context)
        executor.add_node(driver)
        t_driver = time.monotonic()
        while time.monotonic() < t_driver + 2.5:
            executor.spin_once(timeout_sec=0.05)
            assert all(p.running() for p in procs), [p.output() for p in procs]
        names = {n for n, _ in probe.get_topic_names_and_types()}
        driver.loop.stop()  # the samples the controller could answer, not those after its stop
    finally:
        if rt is None:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        codes = processes.stop_all(procs)
    stroke = driver.published
    assert len(stroke) >= 2000, [p.output() for p in procs]
    assert codes == {"ground_emulator": 0, "controller": 0}, [p.output() for p in procs]
    assert contract.SIM_MACHINE.name not in names  # nothing but the hardware topics
    g = np.array(ground)
    s = np.array(stroke)
    t0 = g[np.nonzero(g[:, 1])[0][0], 0]  # motion start
    gw = g[(g[:, 0] > t0 + 1.0)]
    sw = np.interp(gw[:, 0], s[:, 0], s[:, 1])
    corr = float(np.corrcoef(gw[:, 1], sw)[0, 1])
    ratio = float(np.std(sw) / np.std(gw[:, 1]))
    # a foreign plant (the controller is tuned for the real one): compensation in anti-phase
    # of about the right size, not the tuned isolation
    warnings = [line for p in procs for line in p.output().splitlines()
                if "[WARN]" in line or "phase-locked" in line]
    assert corr < -0.9, f"stroke does not oppose the ground motion (corr {corr:.3f}): {warnings}"
    assert 0.5 < ratio < 1.5, f"stroke / ground amplitude {ratio:.2f}, expected ~1"
    # every sample after the first command is answered (the reader queue keeps each one)
    answerable = len(stroke) - driver.first_command_sample
    assert driver.commands > 0.95 * answerable, (driver.commands, answerable, warnings)


def test_the_ground_emulator_publishes_the_samples_a_stall_delayed(
        ros_context: Any, executor: Any) -> None:
    """A 30 ms stall of the emulator's sampling thread (as a busy machine gives it) delays
    samples but loses none: they follow late and in order, so the controller's command
    generator is not restarted; only a stall beyond CATCH_UP_PERIODS skips samples."""
    from rclpy.parameter import Parameter

    from hydro_iso.core.command import GROUND_CATCH_UP_PERIODS, GROUND_QUEUE_DEPTH
    from hydro_iso.nodes.ground_emulator import GroundEmulator

    stall_s = 0.030
    assert stall_s * 1000.0 < GROUND_CATCH_UP_PERIODS
    ground = GroundEmulator(context=ros_context, parameter_overrides=[
        Parameter("case", value="case2"), Parameter("motion_start", value="immediate")])
    publish = ground._publish
    calls = [0]

    def stalling_publish(*args: Any) -> None:
        calls[0] += 1
        if calls[0] == 300:
            time.sleep(stall_s)
        publish(*args)

    ground._publish = stalling_publish  # type: ignore[method-assign]
    stamps: list[int] = []
    probe = Node("probe", context=ros_context)
    reader = qos.sample_qos()
    reader.depth = GROUND_QUEUE_DEPTH  # the controller's ground reader keeps this many
    probe.create_subscription(Imu, contract.GROUND_IMU.name,
                              lambda m: stamps.append(wire.imu_accel(m)[0]), reader, raw=True)
    for node in (ground, probe):
        executor.add_node(node)
    try:
        deadline = time.monotonic() + 20.0
        while (calls[0] < 600 or len(stamps) < 500) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        ground.close()
    assert calls[0] >= 600 and ground.stats.skipped == 0, (calls[0], ground.stats.skipped)
    assert ground.stats.overruns > 0  # the stall happened and was caught up
    s = np.array(sorted(set(stamps)))
    np.testing.assert_array_equal(np.diff(s), ground.stats.period_ns)  # none lost
