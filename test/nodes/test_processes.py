# mypy: disable-error-code="no-untyped-call"
"""The node executables as separate processes (own ROS domain): topics, types, rates and QoS as
documented, realtime isolation close to offline, lockstep equal to offline through remapped
topics, invalid parameters refused at start-up."""

from __future__ import annotations

import contextlib
import importlib
import itertools
import math
import os
import subprocess
import threading
import time
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from hydro_iso import contract
from hydro_iso.cli.run import RunOptions, RunOutcome, run_closed_loop
from hydro_iso.config import load_case, load_controller, load_settings
from hydro_iso.core.loop import simulate, summarize
from hydro_iso.nodes import convert, processes

pytestmark = [pytest.mark.ros, pytest.mark.slow]

# ROS domains 105-109 (of this suite's 100-119), not the shared 60-99 of conftest: a second
# suite running these multi-process tests at the same time on the same domain mixes two loops
_DOMAINS = itertools.cycle([105 + (os.getpid() + i) % 5 for i in range(5)])


@pytest.fixture
def domain_id() -> int:
    return next(_DOMAINS)


def offline_isolation(case: str, duration_s: float) -> float:
    s = load_settings()
    c = load_case(case, duration_s)
    run = simulate(c.motion, c.duration_s, 1000.0, s.plant, load_controller("tuned", 1000.0),
                   s.sensor)
    passive = simulate(c.motion, c.duration_s, 1000.0, s.plant, None, s.sensor)
    return summarize(run, passive, s.plant, c.steady_start_s).isolation_pct


def msg_class(type_name: str) -> Any:
    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


@contextlib.contextmanager
def realtime_probe_context(domain_id: int) -> Iterator[tuple[Any, Any, Any]]:
    """(context, probe node, executor) whose middleware threads run SCHED_FIFO 10 like the
    nodes' (if permitted): a normal-priority reader on a loaded machine otherwise loses
    samples in DDS (the writers keep only the last 10), which is the probe failing, not the
    nodes.  The callbacks still run in this (normal-priority) thread."""
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.node import Node

    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
        raised = True
    except OSError:
        raised = False
    try:
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain_id)
        probe = Node("probe", context=ctx)  # DDS threads are created (and inherit) here
    finally:
        if raised:
            os.sched_setscheduler(0, policy, param)
    executor = EventsExecutor(context=ctx)
    executor.add_node(probe)
    try:
        yield ctx, probe, executor
    finally:
        executor.remove_node(probe)
        probe.destroy_node()
        executor.shutdown(timeout_sec=1.0)
        ctx.try_shutdown()


@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="realtime loop as processes on 2 shared cores: a stalled DDS peer or a "
                          "late wakeup spoils the rates and isolation of one run")
def test_realtime_processes_isolate_case2(domain_id: int, tmp_path: Path) -> None:
    with realtime_probe_context(domain_id) as (_, probe, executor):
        run_realtime_case2_with_probe(probe, executor, domain_id, tmp_path)


def run_realtime_case2_with_probe(probe: Any, executor: Any, domain_id: int,
                                  tmp_path: Path) -> None:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    arrivals: dict[str, list[float]] = defaultdict(list)
    diag_by_node: dict[str, list[float]] = defaultdict(list)
    # deep enough for the whole run: on a loaded machine this (normal-priority) probe can fall
    # seconds behind the SCHED_FIFO nodes; it drains its queue after the run (rates by stamp)
    qos = QoSProfile(depth=20_000, reliability=ReliabilityPolicy.RELIABLE)
    def counter(name: str) -> Any:
        """Record each message's sample time [s]: header stamp, the command's answered
        stamp, or the arrival time (diagnostics), so a busy probe does not bias the rate."""
        def record(msg: Any) -> None:
            if name == contract.VALVE_COMMANDS.name:
                stamp = convert.command_value(msg).answers_stamp_ns
                arrivals[name].append(stamp * 1e-9 if stamp is not None else math.nan)
            elif name == contract.DIAGNOSTICS.name:
                arrivals[name].append(time.monotonic())
                for hardware_id in {status.hardware_id for status in msg.status}:
                    diag_by_node[hardware_id].append(time.monotonic())
            else:
                arrivals[name].append(convert.from_time(msg.header.stamp) * 1e-9)
        return record

    for t in contract.ALL_TOPICS:
        probe.create_subscription(msg_class(t.type), t.name, counter(t.name), qos)
    outcome: list[RunOutcome] = []
    opts = RunOptions("case2", "realtime", duration_s=3.0, work_dir=tmp_path, plant="linear",
                      env={"ROS_DOMAIN_ID": str(domain_id)})
    worker = threading.Thread(target=lambda: outcome.append(run_closed_loop(opts)))
    worker.start()
    types: dict[str, list[str]] = {}
    offered: dict[str, Any] = {}
    while worker.is_alive():
        executor.spin_once(timeout_sec=0.05)
        # the graph once the loop runs (every node up and matched), until it lists every
        # topic: a loaded machine can take a while to discover all the endpoints
        complete = types and all(t.name in types for t in contract.ALL_TOPICS) and all(
            offered.get(t.name) for t in contract.ALL_TOPICS)
        if not complete and len(arrivals[contract.JOINT_STATES.name]) >= 200:
            types = dict(probe.get_topic_names_and_types())
            offered = {t.name: probe.get_publishers_info_by_topic(t.name)
                       for t in contract.ALL_TOPICS}
    worker.join()
    received = -1
    while received != sum(map(len, arrivals.values())):  # drain what is still queued
        received = sum(map(len, arrivals.values()))
        for _ in range(20):
            executor.spin_once(timeout_sec=0.01)
    out = outcome[0]
    assert out.error is None and out.summary is not None, out.error
    # topics and types as documented
    for t in contract.ALL_TOPICS:
        assert types.get(t.name) == [t.type], f"{t.name}: {types.get(t.name)}"
    for name in (contract.VALVE_COMMANDS.name, contract.JOINT_STATES.name):
        offer = offered[name][0].qos_profile  # (DDS discovery does not carry the depth)
        assert offer.reliability == ReliabilityPolicy.RELIABLE
        assert offer.durability == DurabilityPolicy.VOLATILE
    # rates (by sample stamp) over the middle second of the run: no sample missing
    for name, rate in ((contract.JOINT_STATES.name, 1000.0), (contract.GROUND_IMU.name, 1000.0),
                       (contract.VALVE_COMMANDS.name, 1000.0), (contract.SIM_MACHINE.name, 1000.0),
                       (contract.PRESSURE_A.name, 1000.0)):
        ts = sorted(arrivals[name])
        t_mid = ts[len(ts) // 2]
        mid = [t for t in ts if t_mid - 0.5 <= t < t_mid + 0.5]
        assert abs(len(mid) - rate) < 0.02 * rate, f"{name}: {len(mid)} samples in 1 s"
    # /diagnostics from every node, throttled to ~1 Hz (however long start-up and shut-down
    # took: counted against the run's wall time)
    for node in ("ground_emulator", "controller", "plant"):
        times = diag_by_node[node]
        assert 1 <= len(times) <= 1.5 * out.wall_s + 2, f"/diagnostics of {node}: {times}"
    # physics: within a few points of the offline figure
    offline = offline_isolation("case2", 3.0)
    assert out.summary.stable
    assert abs(out.summary.isolation_pct - offline) < 5.0, (out.summary, out.timing)
    # timing of the plant's loop, tolerant to a loaded machine
    assert abs(out.timing["rate_hz"] - 1000.0) < 5.0
    assert out.timing["overruns"] < 0.05 * 3000
    assert out.timing["e2e_answered"] > 0.9
    assert out.exit_codes == {"plant": 0, "ground_emulator": 0, "controller": 0}


def test_lockstep_processes_with_remapped_topics_equal_offline(domain_id: int,
                                                               tmp_path: Path) -> None:
    remap = ("-r", "/joint_states:=/iso/joint_states", "-r", "/valve/commands:=/iso/cmd",
             "-r", "/sim/ground:=/iso/ground", "-r", "/ground/imu:=/iso/imu")
    opts = RunOptions("case2", "lockstep", duration_s=0.5, work_dir=tmp_path, ros_args=remap,
                      plant="linear", env={"ROS_DOMAIN_ID": str(domain_id)})
    out = run_closed_loop(opts)
    assert out.error is None and out.summary is not None, out.error
    s = load_settings()
    c = load_case("case2", 0.5)
    want = summarize(
        simulate(c.motion, 0.5, 1000.0, s.plant, load_controller("tuned", 1000.0), s.sensor),
        simulate(c.motion, 0.5, 1000.0, s.plant, None, s.sensor), s.plant, c.steady_start_s)
    assert out.summary.isolation_pct == pytest.approx(want.isolation_pct, rel=1e-12)
    assert out.summary.max_current_a == pytest.approx(want.max_current_a, rel=1e-12)
    assert out.timing["lockstep_steps_per_s"] > 100.0


def test_invalid_parameter_exits_with_the_schema_message(domain_id: int) -> None:
    argv = [*processes.executable("hydro_iso_controller"), "--ros-args", "-p", "kp:=-1.0"]
    res = subprocess.run(argv, capture_output=True, text=True, timeout=30,
                         env={**os.environ, "ROS_DOMAIN_ID": str(domain_id)})
    assert res.returncode == 2
    assert "kp = -1 V/V is out of range; allowed [0, 1e+09] V/V" in res.stderr
