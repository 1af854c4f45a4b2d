# mypy: disable-error-code="no-untyped-call"
"""The running loop of the fault scenarios: ground_emulator, controller and plant as processes
(:mod:`hydro_iso.runner.processes`) on their own ROS domain with localhost-only discovery, an
in-process probe node that records commands, feedback and /diagnostics into an
:class:`~hydro_iso.testing.evidence.Observation` and can publish bad messages, and the recorder
started on demand.  Process choreography only: the verdicts are :mod:`hydro_iso.testing.faults`.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

from hydro_iso import contract
from hydro_iso.bag import cdr
from hydro_iso.config import config_dir
from hydro_iso.runner import processes
from hydro_iso.testing.evidence import LOOP_TOPICS, Observation
from hydro_iso.testing.stalls import PlatformStalls

PROBE_RT_PRIORITY = 20  # below the nodes' SCHED_FIFO 26-30 (nodes.spin.ROLE_RT_PRIORITY)
STOP_TIMEOUT_S = 20.0  # SIGINT -> exit of the loop's nodes before SIGTERM/SIGKILL
RESTART_TIMEOUT_S = 60.0  # a (re)started node's imports alone took 10-20 s at load 15-20


class Loop:
    """The three node processes and a probe (see :func:`running_loop`)."""

    def __init__(self, work: Path, domain_id: int, extra_params: dict[str, dict[str, Any]]
                 ) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.experimental.events_executor import EventsExecutor
        from rclpy.node import Node

        from hydro_iso.nodes.spin import thread_scheduling_kept

        self.work = work
        # scheduling (SCHED_FIFO by role) and transport are the node processes' own choice,
        # as under ros2 run and hydro-iso run
        self.env = {**os.environ, "ROS_DOMAIN_ID": str(domain_id),
                    "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
        self.ctx = Context()
        # the probe's middleware threads (created with its node, inheriting the creating
        # thread's policy) run SCHED_FIFO below the nodes too: at normal scheduling, behind the
        # loop's threads, they delivered the controller's /diagnostics up to seconds late
        with thread_scheduling_kept():
            with suppress(OSError, AttributeError):
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PROBE_RT_PRIORITY))
            rclpy.init(context=self.ctx, domain_id=domain_id)
            self.obs = Observation()
            self.node = Node("fault_probe", context=self.ctx)
            self._make_probe()
            self.executor = EventsExecutor(context=self.ctx)
            self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, name="probe", daemon=True)
        self._thread.start()
        overlay = work / "faults.yaml"
        import yaml

        params: dict[str, dict[str, Any]] = {
            "ground_emulator": {"case": "case2", "duration_s": 600.0},
            "plant": {"min_subscribers": 3, "start_delay_s": 0.3,
                      "log_file": str(work / "plant.npz")},
            "controller": {"log_file": str(work / "controller.npz")},
        }
        for node, values in extra_params.items():
            params.setdefault(node, {}).update(values)
        overlay.write_text(yaml.safe_dump(
            {n: {"ros__parameters": v} for n, v in params.items() if v}))
        self.ros_args = ["--ros-args", "--params-file", str(config_dir() / "hydro_iso.yaml"),
                         "--params-file", str(config_dir() / "controllers" / "tuned.yaml"),
                         "--params-file", str(overlay)]
        self.procs: dict[str, processes.NodeProcess] = {}
        # the whole machine's stalls, told apart from the loop's (testing.stalls)
        self.platform = PlatformStalls()
        self.platform_stalls: list[tuple[int, int]] = []
        try:
            for name in ("ground_emulator", "controller", "plant"):
                self.start(name)
        except BaseException:
            self.close()
            raise

    def start(self, name: str) -> processes.NodeProcess:
        p = processes.start(name, [*processes.executable(f"hydro_iso_{name}"), *self.ros_args],
                            self.work, self.env)
        self.procs[name] = p
        return p

    def _make_probe(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import Imu, JointState
        from std_msgs.msg import Float64MultiArray

        from hydro_iso.nodes import qos

        obs = self.obs

        # raw (serialized) messages at 1 kHz: rclpy's message conversion of both streams took
        # this probe's executor so long on a loaded machine that /diagnostics came seconds late
        def on_cmd(data: bytes) -> None:
            now = time.monotonic_ns()
            f = cdr.decode_float64_multi_array(data)
            if not (f.dim and "@" in f.dim[0][0]):
                return  # not the controller's (e.g. this probe's injected ones)
            with obs.lock:
                obs.commands.append((now, float(f.data[0]) if len(f.data) else math.nan))

        def on_js(data: bytes) -> None:
            with obs.lock:
                obs.feedback.append(time.monotonic_ns())

        def on_diag(msg: DiagnosticArray) -> None:
            now = time.monotonic_ns()
            with obs.lock:
                for s in msg.status:
                    obs.diagnostics.append((now, s.name, ord(s.level),
                                            {kv.key: kv.value for kv in s.values}))

        n = self.node
        n.create_subscription(Float64MultiArray, contract.VALVE_COMMANDS.name, on_cmd,
                              qos.command_qos(), raw=True)
        n.create_subscription(JointState, contract.JOINT_STATES.name, on_js, qos.sample_qos(),
                              raw=True)
        n.create_subscription(DiagnosticArray, contract.DIAGNOSTICS.name, on_diag,
                              qos.diagnostics_qos())
        self.bad_cmd = n.create_publisher(Float64MultiArray, contract.VALVE_COMMANDS.name,
                                          qos.command_qos())
        self.bad_imu = n.create_publisher(Imu, contract.GROUND_IMU.name, qos.sample_qos())
        self.bad_js = n.create_publisher(JointState, contract.JOINT_STATES.name,
                                         qos.sample_qos())

    def _spin(self) -> None:
        # the probe must keep up with the loop's reports on a loaded machine: this thread
        # (only) runs SCHED_FIFO below the loop's nodes, where permitted
        with suppress(OSError, AttributeError):
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(PROBE_RT_PRIORITY))
        while not self._stop.is_set() and self.ctx.ok():
            self.executor.spin_once(timeout_sec=0.05)

    def wait_running(self, timeout_s: float = RESTART_TIMEOUT_S) -> int:
        """Monotonic ns of the first feedback sample; raises RuntimeError on a timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            dead = [p for p in self.procs.values() if not p.running()]
            if dead:
                raise RuntimeError(f"{dead[0].name} exited: {dead[0].output()}")
            with self.obs.lock:
                if len(self.obs.feedback) > 10:
                    return self.obs.feedback[0]
            time.sleep(0.05)
        raise RuntimeError("the loop did not start")

    def close(self) -> dict[str, int]:
        # a clean stop (summary, log written) took 5-10 s at load 15-20: escalate later
        codes = processes.stop_all(list(self.procs.values()), int_timeout_s=STOP_TIMEOUT_S)
        self.platform_stalls = self.platform.stop()
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.ctx.try_shutdown()
        return codes


@contextmanager
def running_loop(work: Path, domain_id: int,
                 extra_params: dict[str, dict[str, Any]] | None = None) -> Iterator[Loop]:
    """The loop running (first sample seen); stopped afterwards."""
    work.mkdir(parents=True, exist_ok=True)
    loop = Loop(work, domain_id, extra_params or {})
    try:
        loop.wait_running()
        yield loop
    finally:
        loop.close()




def start_recorder(loop: Loop, bag: Path, *args: str, timeout_s: float = RESTART_TIMEOUT_S
                   ) -> processes.NodeProcess:
    """Start ``hydro_iso_recorder BAG ARGS`` (all topics) on the loop's domain and wait until
    it records every loop topic; raises RuntimeError otherwise."""
    p = processes.start("recorder", [*processes.executable("hydro_iso_recorder"), str(bag),
                                     *args], loop.work, loop.env)
    loop.procs["recorder"] = p
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        out = p.output(100_000)
        if all(f"recording {t} [" in out for t in LOOP_TOPICS):
            return p
        if not p.running():
            break
        time.sleep(0.05)
    raise RuntimeError(f"the recorder did not subscribe to the loop topics: {p.output()}")
