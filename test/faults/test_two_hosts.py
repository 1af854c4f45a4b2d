"""Two hosts: the controller in one network namespace, plant and ground emulator in another,
joined by a veth pair (10.231.0.1/30 - 10.231.0.2/30, made and removed here); the loop closes
over DDS (Fast DDS multicast across the veth, ROS_STATIC_PEERS as well).  The nodes schedule
themselves by role, as under ``ros2 run``: at normal scheduling (``HYDRO_ISO_RT_PRIORITY=0``,
as this test had) 48-59 % of the samples were answered whenever anything else ran (a
realtime bench beside it, or the suite's own load in CI); at the role priorities the test
held its > 90 % bound in 4 of 4 runs, one of them beside a realtime bench."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml

from hydro_iso.config import config_dir
from hydro_iso.nodes.runlog import load_log
from hydro_iso.runner import processes

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ADDR = {"a": "10.231.0.1", "b": "10.231.0.2"}


def ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=False)


@pytest.fixture
def namespaces() -> Iterator[dict[str, str]]:
    if shutil.which("ip") is None or os.geteuid() != 0:
        pytest.skip("needs root and iproute2 (ip netns / veth)")
    tag = uuid.uuid4().hex[:6]
    ns = {"a": f"hi_a_{tag}", "b": f"hi_b_{tag}"}
    try:
        for name in ns.values():
            if ip("netns", "add", name).returncode != 0:
                pytest.skip("network namespaces are not allowed here")
        veth = (f"hia{tag}", f"hib{tag}")
        steps = [("link", "add", veth[0], "type", "veth", "peer", "name", veth[1]),
                 ("link", "set", veth[0], "netns", ns["a"]),
                 ("link", "set", veth[1], "netns", ns["b"])]
        for side, dev in (("a", veth[0]), ("b", veth[1])):
            steps += [("-n", ns[side], "addr", "add", f"{ADDR[side]}/30", "dev", dev),
                      ("-n", ns[side], "link", "set", dev, "up", "multicast", "on"),
                      ("-n", ns[side], "link", "set", "lo", "up")]
        for step in steps:
            r = ip(*step)
            if r.returncode != 0:
                pytest.skip(f"cannot set up the veth pair: ip {' '.join(step)}: {r.stderr}")
        yield ns
    finally:
        for name in ns.values():
            ip("netns", "del", name)


def test_loop_closes_across_two_network_namespaces(namespaces: dict[str, str],
                                                    tmp_path: Path, domain_id: int) -> None:
    overlay = tmp_path / "two_hosts.yaml"
    overlay.write_text(yaml.safe_dump({
        "ground_emulator": {"ros__parameters": {"case": "case2", "duration_s": 30.0}},
        # the two "hosts" share this machine's CPUs, so the per-host placement (the plant on
        # the last CPU) does not apply: pinned, 2 of 4 runs after the fault scenarios answered
        # only 89 % and 6 % of the samples; unpinned, 4 of 4 held the bound
        "plant": {"ros__parameters": {"cpus": "all", "stop_at_duration": True, "duration_s": 3.0,
                                      "min_subscribers": 2, "start_delay_s": 1.0,
                                      "start_timeout_s": 20.0,
                                      "log_file": str(tmp_path / "plant.npz")}}}))
    ros_args = ["--ros-args", "--params-file", str(config_dir() / "hydro_iso.yaml"),
                "--params-file", str(config_dir() / "controllers" / "tuned.yaml"),
                "--params-file", str(overlay)]

    def env(side: str) -> dict[str, str]:
        other = ADDR["b" if side == "a" else "a"]
        return {**os.environ, "ROS_DOMAIN_ID": str(domain_id),
                "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_STATIC_PEERS": other}

    def start(name: str, side: str) -> processes.NodeProcess:
        argv = ["ip", "netns", "exec", namespaces[side],
                *processes.executable(f"hydro_iso_{name}"), *ros_args]
        return processes.start(name, argv, tmp_path, env(side))

    procs = [start("controller", "a"), start("ground_emulator", "b"), start("plant", "b")]
    try:
        plant = procs[-1]
        deadline = time.monotonic() + 40.0
        while plant.running() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not plant.running(), f"plant did not finish: {plant.output()}"
    finally:
        codes = processes.stop_all(procs)
    assert codes["plant"] == 0, procs[-1].output()
    _, meta = load_log(tmp_path / "plant.npz")
    answered = meta["timing"].get("e2e_answered", 0.0)
    assert answered > 0.9, f"only {answered:.0%} of the samples answered across the veth"
    assert meta["timing"]["watchdog_trips"] < 50
