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
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from hydro_iso import contract
from hydro_iso.config import load_case, load_controller, load_settings
from hydro_iso.core.loop import simulate, summarize
from hydro_iso.nodes import convert, wire
from hydro_iso.runner import processes
from hydro_iso.runner.closed_loop import RunOptions, RunOutcome, run_closed_loop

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


#: acceptance set (``-m acceptance``): failed 3 of 3 in the last fresh-clone run on this VM
#: (the probe got 844 of 1000 /joint_states samples in a second), passed in the three before
@pytest.mark.acceptance
@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="realtime loop as processes on 2 shared cores: a stalled DDS peer or a "
                          "late wakeup spoils the rates and isolation of one run")
def test_realtime_processes_isolate_case2(domain_id: int, tmp_path: Path) -> None:
    with realtime_probe_context(domain_id) as (_, probe, executor):
        run_realtime_case2_with_probe(probe, executor, domain_id, tmp_path)


def run_realtime_case2_with_probe(probe: Any, executor: Any, domain_id: int,
                                  tmp_path: Path) -> None:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message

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
                stamp = wire.command_value(bytes(serialize_message(msg))).answers_stamp_ns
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


@pytest.mark.parametrize("name", ["plant", "controller", "ground_emulator", "recorder",
                                  "player"])
def test_a_mistyped_params_file_is_one_line_and_exit_2(name: str, domain_id: int,
                                                        tmp_path: Path) -> None:
    """``--params-file`` naming no file (a typo on the README's line): rcl's reason on one line
    and exit code 2, as for an invalid parameter; it was rclpy's RCLError traceback (exit 1)."""
    positional = [str(tmp_path / "bag")] if name in ("recorder", "player") else []
    missing = str(tmp_path / "tunedd.yaml")
    argv = [*processes.executable(f"hydro_iso_{name}"), *positional, "--ros-args",
            "--params-file", missing]
    res = subprocess.run(argv, capture_output=True, text=True, timeout=60,
                         env={**os.environ, "ROS_DOMAIN_ID": str(domain_id)})
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr, res.stderr
    said = [line for line in res.stderr.splitlines() if "ROS arguments refused" in line]
    assert len(said) == 1 and missing in said[0] and "Error opening YAML file" in said[0], \
        res.stderr
    assert " at /" not in said[0], said  # rcl's source locations left out


# -- options that do not collide with ROS arguments --------------------------------------------

def test_remap_option_forms_survive_ros_argument_parsing() -> None:
    """rcl takes a word ``A:=B`` outside ``--ros-args`` for a remap rule of its own and removes
    it; the player joins ``--remap A:=B`` into one word first, and accepts ``A=B``."""
    import argparse

    from rclpy.utilities import remove_ros_args

    from hydro_iso.bag.options import add_play_arguments, play_config
    from hydro_iso.nodes.player import protect_option_values

    parser = argparse.ArgumentParser()
    add_play_arguments(parser)

    def remaps(*words: str) -> dict[str, str]:
        argv = protect_option_values(["player", *words])
        return play_config(parser.parse_args(remove_ros_args(argv)[1:])).remaps

    assert remaps("BAG", "--remap", "/a:=/b") == {"/a": "/b"}
    assert remaps("BAG", "--remap=/a:=/b") == {"/a": "/b"}
    assert remaps("BAG", "--remap", "/a=/b", "--remap", "/c:=/d") == {"/a": "/b", "/c": "/d"}
    # ROS's own remap rules stay ROS's
    assert remaps("BAG", "--ros-args", "-r", "/x:=/y", "--", "--remap", "/a=/b") == {"/a": "/b"}
    assert protect_option_values(["p", "--ros-args", "--remap", "/x:=/y"]) == \
        ["p", "--ros-args", "--remap", "/x:=/y"]
    with pytest.raises(SystemExit):
        parser.parse_args(["BAG", "--remap", "/a"])


def test_remap_error_names_the_right_form() -> None:
    res = subprocess.run([*processes.executable("hydro_iso_player"), "BAG", "--remap", "/a"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert "remap must be FROM=TO (or --remap=FROM:=TO), got '/a'" in res.stderr, res.stderr


# -- clean stops ---------------------------------------------------------------------------------

STOP_ROUNDS = 6  # one loop per round (two at once on 2 cores: the SCHED_FIFO loops take both
# cores and the second loop's start-up, the recorder and the player wait): 6 stops of each node
STOP_PROBLEMS = ("Traceback", "FATAL", "Failed to publish log message",
                 "terminate called", "Segmentation fault")


def _string_bag(path: Path, seconds: float, rate_hz: float = 200.0) -> Path:
    """A bag of std_msgs/String on /stop_test/chatter (for the player to play while stopped)."""
    from hydro_iso.bag.writer import BagWriter, TopicSpec

    with BagWriter(path) as w:
        topic = w.add_topic(TopicSpec("/stop_test/chatter", "std_msgs/msg/String"))
        t0 = time.time_ns()
        for k in range(round(seconds * rate_hz)):
            data = b"hello"
            cdr = (b"\x00\x01\x00\x00" + (len(data) + 1).to_bytes(4, "little") + data + b"\x00")
            t = t0 + round(k * 1e9 / rate_hz)
            w.write(topic, cdr, t, t, k)
    return path


def _start_loop(work: Path, domain: int, bag: Path) -> dict[str, processes.NodeProcess]:
    """The README's loop (recorder first, then ground emulator, controller, plant with the
    config/ parameter files only) and a player, on ``domain``."""
    from hydro_iso.config import config_dir

    env = {k: v for k, v in os.environ.items()
           if k not in ("HYDRO_ISO_RT_PRIORITY", "FASTDDS_BUILTIN_TRANSPORTS")}
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               PYTHONUNBUFFERED="1")
    cfg = config_dir()
    params = ["--ros-args", "--params-file", str(cfg / "hydro_iso.yaml")]
    argv = {
        "recorder": [*processes.executable("hydro_iso_recorder"), str(work / "bag")],
        "ground_emulator": [*processes.executable("hydro_iso_ground_emulator"), *params],
        "controller": [*processes.executable("hydro_iso_controller"), *params,
                       "--params-file", str(cfg / "controllers" / "tuned.yaml")],
        "plant": [*processes.executable("hydro_iso_plant"), *params],
        "player": [*processes.executable("hydro_iso_player"), str(bag), "--loop",
                   "--remap", "/stop_test/chatter:=/stop_test/remapped"],
    }
    return {name: processes.start(name, words, work, env) for name, words in argv.items()}


def _wait_for(procs: dict[str, processes.NodeProcess], name: str, text: str,
              timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in procs[name].output(1_000_000):
            return True
        if not all(p.running() for p in procs.values()):
            return False
        time.sleep(0.05)
    return False


def test_sigint_and_sigterm_stop_every_node_cleanly(tmp_path: Path) -> None:
    """The loop (recorder, ground emulator, controller, plant, as ``ros2 run`` starts them) and
    a player, stopped at a random moment once every process is up and the plant's loop runs:
    each process gets SIGINT or SIGTERM, in a random order 0-50 ms apart, while the traffic
    flows.  Every stop: exit 0, the loop nodes' timing summary, no traceback, no FATAL, no
    rosout error."""
    import random

    rng = random.Random(20261215)
    bag = _string_bag(tmp_path / "chatter", 5.0)
    problems: list[str] = []
    stops: dict[str, int] = defaultdict(int)
    signals: dict[str, int] = defaultdict(int)
    t0 = time.monotonic()
    for rnd in range(STOP_ROUNDS):
        work = tmp_path / f"round{rnd}"
        procs = _start_loop(work, next(_DOMAINS), bag)
        try:
            for name, text in (("plant", "loop started"), ("recorder", "recording /"),
                               ("player", "playing "), ("controller", "process: "),
                               ("ground_emulator", "process: ")):
                assert _wait_for(procs, name, text, 40.0), \
                    {n: p.output() for n, p in procs.items()}
            time.sleep(rng.uniform(0.0, 0.5))
            order = list(procs.items())
            rng.shuffle(order)
            for _, proc in order:
                sig = rng.choice((signal.SIGINT, signal.SIGTERM))
                signals[sig.name] += 1
                proc.popen.send_signal(sig)
                time.sleep(rng.uniform(0.0, 0.05))
            for name, proc in order:
                code = proc.wait(15.0)
                text = proc.output(1_000_000)
                found = [p for p in STOP_PROBLEMS if p in text]
                if code != 0:
                    found.append(f"exit {code}")
                if name in ("plant", "controller", "ground_emulator") and "timing: " not in text:
                    found.append("no timing summary")
                if found:
                    problems.append(f"{work.name} {name}: {found}\n{text[-1500:]}")
                stops[name] += 1
        finally:
            for p in procs.values():
                p.stop(int_timeout_s=1.0)
    elapsed = time.monotonic() - t0
    print(f"{dict(stops)} stops ({dict(signals)}) in {elapsed:.0f} s")
    assert not problems, "\n".join(problems[:5])
    assert all(n == STOP_ROUNDS for n in stops.values()), stops


# -- start-up without an orchestrator ------------------------------------------------------------

def test_the_transport_and_priority_are_chosen_before_rclpy_init(tmp_path: Path,
                                                                monkeypatch: Any) -> None:
    """The node process reads ``mode`` from its own command line (``-p`` wins over params
    files, a node's section and ``/**`` count, ``__node`` renames) and picks UDPv4 for
    realtime only; the environment's transport and priority win; a bad priority is refused."""
    import yaml

    from hydro_iso.nodes import spin

    overlay = tmp_path / "p.yaml"
    overlay.write_text(yaml.safe_dump({"plant": {"ros__parameters": {"mode": "lockstep"}}}))
    both = tmp_path / "all.yaml"
    both.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"mode": "lockstep"}}}))
    ask = spin.requested_parameter
    assert ask(["x", "--ros-args", "--params-file", str(overlay)], "plant", "mode") == "lockstep"
    assert ask(["x", "--ros-args", "--params-file", str(overlay)], "controller", "mode") is None
    assert ask(["x", "--ros-args", "--params-file", str(both)], "controller", "mode") == \
        "lockstep"
    assert ask(["x", "--ros-args", "--params-file", str(overlay), "-p", "mode:=realtime"],
               "plant", "mode") == "realtime"
    assert ask(["x", "--ros-args", "-p", "plant:mode:=lockstep"], "plant", "mode") == "lockstep"
    assert ask(["x", "--ros-args", "-r", "__node:=p2", "-p", "p2:mode:=lockstep"], "plant",
               "mode") == "lockstep"
    assert ask(["x", "-p", "mode:=lockstep"], "plant", "mode") is None  # not a ROS argument

    monkeypatch.setenv(spin.RT_PRIORITY_ENV, "0")  # (this test process stays unprivileged)
    for name in (spin.TRANSPORTS_ENV, spin.PROFILES_ENV, spin.STATIC_PEERS_ENV):
        # set, then deleted: monkeypatch restores what was there before even if it was nothing
        # (delenv of an absent name records nothing, so the UDPv4 that prepare_process writes
        # below stayed in this process's environment for every later test, and the recorder
        # and nodes those started left the project's Fast DDS profile out)
        monkeypatch.setenv(name, "")
        monkeypatch.delenv(name)
    monkeypatch.setenv(spin.RANGE_ENV, "SUBNET")
    setup = spin.prepare_process("plant", ["x", "--ros-args", "--params-file", str(overlay)])
    assert setup.transports is None and spin.TRANSPORTS_ENV not in os.environ  # lockstep: SHM
    setup = spin.prepare_process("plant", ["x"])
    assert setup.transports == "UDPv4" and os.environ[spin.TRANSPORTS_ENV] == "UDPv4"
    monkeypatch.setenv(spin.TRANSPORTS_ENV, "SHM")
    assert spin.prepare_process("plant", ["x"]).transports is None
    assert os.environ[spin.TRANSPORTS_ENV] == "SHM"
    # LOCALHOST: rmw_fastrtps would add shared memory and ignore FASTDDS_BUILTIN_TRANSPORTS, so
    # the node brings its own localhost-only UDPv4 profile and lets it apply
    env = {spin.RANGE_ENV: "LOCALHOST"}
    assert spin.choose_transports("realtime", env) == "UDPv4 on 127.0.0.1 (LOCALHOST)"
    assert env[spin.RANGE_ENV] == "SYSTEM_DEFAULT" and spin.TRANSPORTS_ENV not in env
    profile = Path(env[spin.PROFILES_ENV]).read_text()
    assert profile == spin.localhost_udp_profile()
    assert "<type>UDPv4</type>" in profile and "SHM" not in profile
    assert "<useBuiltinTransports>false</useBuiltinTransports>" in profile
    assert f"<maxInitialPeersRange>{spin.LOCALHOST_PEERS_RANGE}<" in profile
    import xml.etree.ElementTree as ET
    ET.fromstring(profile.split("?>", 1)[1])  # well-formed
    for kept in ({spin.RANGE_ENV: "LOCALHOST", spin.PROFILES_ENV: "/a.xml"},  # the user's own
                 {spin.RANGE_ENV: "LOCALHOST", spin.TRANSPORTS_ENV: "SHM"},
                 {spin.RANGE_ENV: "LOCALHOST"}):
        before = dict(kept)
        mode = "lockstep" if len(kept) == 1 else "realtime"
        assert spin.choose_transports(mode, kept) is None and kept == before

    assert spin.default_rt_priority("plant", {}) == spin.ROLE_RT_PRIORITY["plant"]
    assert spin.default_rt_priority("recorder", {}) == spin.ROLE_RT_PRIORITY["recorder"] == 20
    assert spin.default_rt_priority("player", {}) == 0  # not a loop role: normal scheduling
    assert spin.default_rt_priority("plant", {spin.RT_PRIORITY_ENV: "12"}) == 12
    for bad in ("x", "-1", "100"):
        with pytest.raises(ValueError, match="expected an integer in 0-99"):
            spin.default_rt_priority("plant", {spin.RT_PRIORITY_ENV: bad})
    from hydro_iso.nodes.controller import Controller
    from hydro_iso.nodes.ground_emulator import GroundEmulator
    from hydro_iso.nodes.plant import PlantNode

    assert [spin.role_of(c) for c in (PlantNode, Controller, GroundEmulator)] == \
        ["plant", "controller", "ground_emulator"]


def _threads(pid: int) -> list[tuple[int, int, frozenset[int]]]:
    """(policy, priority, CPU affinity) of every thread of process ``pid`` (a thread that ends
    meanwhile is left out)."""
    out = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        with contextlib.suppress(ProcessLookupError):
            t = int(tid)
            out.append((os.sched_getscheduler(t), os.sched_getparam(t).sched_priority,
                        frozenset(os.sched_getaffinity(t))))
    return out


def _thread_policies(pid: int) -> set[tuple[int, int]]:
    """(policy, priority) of every thread of process ``pid``."""
    return {(policy, prio) for policy, prio, _ in _threads(pid)}


def _thread_cpus(pid: int) -> set[frozenset[int]]:
    """The CPU affinity of every thread of process ``pid``."""
    return {cpus for _, _, cpus in _threads(pid)}


def _thread_names(pid: int) -> list[str]:
    """The names (``comm``) of the threads of process ``pid``."""
    out = []
    for tid in os.listdir(f"/proc/{pid}/task"):
        with contextlib.suppress(OSError):
            out.append(Path(f"/proc/{pid}/task/{tid}/comm").read_text().strip())
    return out


def test_a_plain_node_process_schedules_itself_by_role(domain_id: int, tmp_path: Path) -> None:
    """``hydro_iso_plant --ros-args --params-file config/hydro_iso.yaml`` (nothing else, no
    environment of hydro-iso run): every thread SCHED_FIFO at the plant's priority and (on 2 or
    more CPUs) on the last CPU alone, UDPv4 only; ``-p rt_priority:=0`` moves every thread back
    to normal scheduling on every CPU; ``-p cpus:=all`` keeps SCHED_FIFO without pinning."""
    from hydro_iso.config import config_dir
    from hydro_iso.nodes.spin import ROLE_RT_PRIORITY

    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pytest.skip("SCHED_FIFO not permitted here")
    env = {k: v for k, v in os.environ.items()
           if k not in ("HYDRO_ISO_RT_PRIORITY", "FASTDDS_BUILTIN_TRANSPORTS")}
    env.update(ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED="1")
    base = [*processes.executable("hydro_iso_plant"), "--ros-args", "--params-file",
            str(config_dir() / "hydro_iso.yaml")]
    want = ROLE_RT_PRIORITY["plant"]
    allowed = frozenset(os.sched_getaffinity(0))
    last = f"CPUs {max(allowed)}" if len(allowed) > 1 else "any CPU"
    pinned = frozenset({max(allowed)}) if len(allowed) > 1 else allowed
    for extra, policies, cpus, line in (
            ([], {(os.SCHED_FIFO, want)}, {pinned},
             f"SCHED_FIFO {want} (plant), {last}, transports UDPv4"),
            (["-p", "rt_priority:=0"], {(os.SCHED_OTHER, 0)}, {allowed},
             "normal scheduling (plant), any CPU"),
            (["-p", "cpus:=all"], {(os.SCHED_FIFO, want)}, {allowed},
             f"SCHED_FIFO {want} (plant), any CPU")):
        proc = processes.start("plant", [*base, *extra], tmp_path, env)
        try:
            deadline = time.monotonic() + 60.0
            while "process: " not in proc.output() and time.monotonic() < deadline:
                assert proc.running(), proc.output()
                time.sleep(0.05)
            assert line in proc.output(), proc.output()
            assert _thread_policies(proc.popen.pid) == policies
            assert _thread_cpus(proc.popen.pid) == cpus
            # UDPv4 only, also under this suite's LOCALHOST range: no shared-memory threads
            # (each Fast DDS thread names itself once it runs: wait for the receive threads)
            names = _thread_names(proc.popen.pid)
            while not any(n.startswith("dds.udp") for n in names) and time.monotonic() < deadline:
                time.sleep(0.05)
                names = _thread_names(proc.popen.pid)
            assert any(n.startswith("dds.udp") for n in names), names
            assert not any(n.startswith("dds.shm") for n in names), names
        finally:
            assert proc.stop() == 0, proc.output()


def test_the_cpus_of_each_role() -> None:
    """``cpus: auto``: the plant on the last CPU, the recorder on the first, the controller and
    the ground emulator anywhere, at SCHED_FIFO on 2 or more CPUs only; explicit lists are checked
    against what the process may use."""
    from hydro_iso.core.params import ParameterError, ProcessParams
    from hydro_iso.nodes.spin import resolve_cpus, role_cpus

    two, four = frozenset({0, 1}), frozenset({2, 3, 5, 7})
    assert resolve_cpus("auto", "plant", two, True) == {1}
    assert resolve_cpus("auto", "plant", four, True) == {7}
    assert role_cpus("recorder", four, True) == {2}
    assert role_cpus("recorder", two, True) == {0}
    assert role_cpus("recorder", two, False) is None
    assert resolve_cpus("auto", "controller", two, True) is None
    assert resolve_cpus("auto", "ground_emulator", four, True) is None
    assert resolve_cpus("auto", "plant", two, False) is None  # normal scheduling: no pinning
    assert resolve_cpus("auto", "plant", frozenset({0}), True) is None
    assert resolve_cpus("all", "plant", two, True) is None
    assert resolve_cpus(" 2-3,7", "plant", four, False) == {2, 3, 7}
    with pytest.raises(ParameterError, match="may run on CPUs 0,1 only"):
        resolve_cpus("0-2", "plant", two, True)
    for bad in ("", "x", "1-0", "-1", "0,,1", "auto,1"):
        with pytest.raises(ParameterError, match="expected 'auto', 'all' or a list"):
            ProcessParams(cpus=bad)


def _threads_after_import(module: str, env: dict[str, str]) -> int:
    code = (f"import {module}, os; import numpy; numpy.ones((64, 64)) @ numpy.ones((64, 64)); "
            "print(len(os.listdir('/proc/self/task')))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=120, check=True)
    return int(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="one CPU: BLAS starts no pool")
def test_a_node_process_has_no_blas_thread_pool() -> None:
    """A node process's BLAS runs in the calling thread: its pool's workers (normal scheduling)
    could not run beside a FIFO thread pinned to their CPU (the plant's configure took 2.0 s of
    CPU at FIFO 30 that way instead of 0.18 s).  Same thread count as with the pool switched off
    by hand, fewer than with a pool the environment asks for."""
    base = {k: v for k, v in os.environ.items()
            if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    node = "hydro_iso.nodes.plant"
    assert _threads_after_import(node, base) == _threads_after_import(
        node, {**base, "OPENBLAS_NUM_THREADS": "1"})
    # the environment's choice is kept: 2 BLAS threads asked for, a worker more in numpy's
    # OpenBLAS and in scipy's (each wheel brings its own)
    assert _threads_after_import(node, {**base, "OPENBLAS_NUM_THREADS": "2"}) > \
        _threads_after_import(node, base)


def test_the_recorder_gets_a_deep_udp_receive_buffer_under_localhost(tmp_path: Path) -> None:
    """Under LOCALHOST the recorder keeps rmw_fastrtps's transports (shared memory + UDP on
    127.0.0.1) but with a UDP receive buffer of RECORDER_RECEIVE_BUFFER_BYTES (capped at the
    kernel's rmem_max); the user's own choice and other ranges are left alone."""
    from hydro_iso.nodes import spin

    env = {spin.RANGE_ENV: "LOCALHOST"}
    chosen = spin.choose_recorder_transports(env)
    size = spin.max_receive_buffer_bytes()
    if size <= 0:
        assert chosen is None
        pytest.skip("net.core.rmem_max not readable")
    assert chosen is not None and f"{size} B" in chosen
    assert 0 < size <= spin.RECORDER_RECEIVE_BUFFER_BYTES
    assert env[spin.RANGE_ENV] == "SYSTEM_DEFAULT"
    profile = Path(env[spin.PROFILES_ENV]).read_text()
    assert profile == spin.localhost_udp_profile(shared_memory=True, receive_buffer_bytes=size)
    assert f"<receiveBufferSize>{size}</receiveBufferSize>" in profile
    assert "<type>SHM</type>" in profile and "<type>UDPv4</type>" in profile
    import xml.etree.ElementTree as ET
    root = ET.fromstring(profile.split("?>", 1)[1])
    ns = {"p": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    used = [e.text for e in root.findall(".//p:userTransports/p:transport_id", ns)]
    declared = [e.text for e in root.findall(".//p:transport_descriptor/p:transport_id", ns)]
    assert used == declared == ["hydro_iso_shm", "hydro_iso_udp_localhost"]
    for kept in ({spin.RANGE_ENV: "SUBNET"}, {},
                 {spin.RANGE_ENV: "LOCALHOST", spin.TRANSPORTS_ENV: "UDPv4"},
                 {spin.RANGE_ENV: "LOCALHOST", spin.PROFILES_ENV: str(tmp_path / "mine.xml")},
                 {spin.RANGE_ENV: "LOCALHOST", spin.STATIC_PEERS_ENV: "10.0.0.2"}):
        before = dict(kept)
        assert spin.choose_recorder_transports(kept) is None and kept == before


def _log_stamp_s(text: str, needle: str) -> float | None:
    """The ROS log stamp [s] of the first line holding ``needle`` (None: no such line)."""
    for line in text.splitlines():
        if needle in line and "] [" in line:
            return float(line.split("[", 2)[2].split("]", 1)[0])
    return None


#: how soon the recorder must record a node started after it [s]: Fast DDS announces every 3 s by
#: default, and a new participant answers the others' replies to its first announcements only
#: sometimes (2.1-2.9 s in 15 of 21 trials); this project's profile announces every 0.5 s
#: (0.14-0.83 s in 14 of 14)
DISCOVERED_WITHIN_S = 1.5


def test_the_recorder_finds_a_node_started_after_it_within_1_5_s(domain_id: int,
                                                                 tmp_path: Path) -> None:
    """The user's order (recorder first, then a loop node, LOCALHOST): three times, the recorder
    records the ground emulator's topics within DISCOVERED_WITHIN_S of its start (0.14-0.83 s
    in 6 trials); with Fast DDS's 3 s announcements this test failed 3 runs of 3 (2.9-3.1 s)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    from hydro_iso.config import config_dir

    params = str(config_dir() / "hydro_iso.yaml")
    delays = []
    for trial in range(3):
        logs = tmp_path / str(trial)
        rec = processes.start("recorder", [*processes.executable("hydro_iso_recorder"),
                                           str(logs / "bag")], logs, env)
        ground = None
        try:
            deadline = time.monotonic() + 30.0
            while "recording /rosout" not in rec.output() and time.monotonic() < deadline:
                time.sleep(0.05)
            # the ground emulator at once: its log line comes ~1 s later, ~2 s before the
            # recorder's next announcement at Fast DDS's default period
            ground = processes.start("ground_emulator", [
                *processes.executable("hydro_iso_ground_emulator"), "--ros-args",
                "--params-file", params], logs, env)
            started = seen = None
            deadline = time.monotonic() + 15.0
            while seen is None and time.monotonic() < deadline:
                time.sleep(0.05)
                started = _log_stamp_s(ground.output(), "[ground_emulator]")
                seen = _log_stamp_s(rec.output(), "recording /sim/ground")
            assert started is not None and seen is not None, (rec.output(), ground.output())
            delays.append(seen - started)
        finally:
            for proc in (ground, rec):
                if proc is not None:
                    proc.stop()
    print(f"recorder found the ground emulator {[round(d, 2) for d in delays]} s after its start")
    assert max(delays) <= DISCOVERED_WITHIN_S, [round(d, 2) for d in delays]


def test_the_recorder_stops_on_sigint_that_its_shell_ignored(domain_id: int,
                                                             tmp_path: Path) -> None:
    """A non-interactive shell starts a background job (``hydro_iso_recorder BAG &``) with SIGINT
    ignored, and Python then installs no KeyboardInterrupt handler: the recorder installs its
    own, so SIGINT still finishes the bag (exit 0, the summary line), as for the loop nodes."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [*processes.executable("hydro_iso_recorder"), str(tmp_path / "bag")], env=env,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        time.sleep(3.0)  # imported, initialised, recording its own /rosout
        assert proc.poll() is None, proc.communicate()[0]
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=15)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, out
    assert "recorded " in out and "Traceback" not in out, out
    assert (tmp_path / "bag" / "metadata.yaml").is_file()


def test_the_recorders_take_thread_runs_above_its_middleware(domain_id: int,
                                                            tmp_path: Path) -> None:
    """``hydro_iso_recorder BAG``: the threads it starts at the recorder's SCHED_FIFO priority
    but the take thread, one above (below the loop nodes): at one priority a busy receive
    thread never yields to it (nodes/recorder.py ``_run``); all of them on the first CPU, off
    the plant's (on it the recorder lost messages in 8 of 12 runs: spin.role_cpus), as its
    stderr says."""
    from hydro_iso.nodes.spin import ROLE_RT_PRIORITY

    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pytest.skip("SCHED_FIFO not permitted here")
    env = {k: v for k, v in os.environ.items() if k != "HYDRO_ISO_RT_PRIORITY"}
    env.update(ROS_DOMAIN_ID=str(domain_id), PYTHONUNBUFFERED="1")
    proc = processes.start(
        "recorder", [*processes.executable("hydro_iso_recorder"), str(tmp_path / "bag")],
        tmp_path, env)
    want = ROLE_RT_PRIORITY["recorder"]
    try:
        deadline = time.monotonic() + 60.0
        while "recording " not in proc.output() and time.monotonic() < deadline:
            assert proc.running(), proc.output()
            time.sleep(0.05)
        threads = [t for t in _threads(proc.popen.pid) if t[0] == os.SCHED_FIFO]
        fifo = {prio for _, prio, _ in threads}  # (threads from before run(): normal scheduling)
        assert fifo == {want, want + 1}
        assert want + 1 < min(ROLE_RT_PRIORITY[n] for n in ("plant", "controller",
                                                            "ground_emulator"))
        allowed = os.sched_getaffinity(0)
        first = {min(allowed)} if len(allowed) >= 2 else allowed
        placed = {cpus for _, _, cpus in threads}
        assert placed == {frozenset(first)}, placed
        cpus = ",".join(map(str, sorted(first)))
        assert f"hydro-iso record: SCHED_FIFO {want}, CPUs {cpus}" in proc.output()
    finally:
        assert proc.stop() == 0, proc.output()
