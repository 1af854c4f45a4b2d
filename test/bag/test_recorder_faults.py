# mypy: disable-error-code="no-untyped-call"
"""Storage errors while recording: a full disk (a small tmpfs, needs root) must fail the writer
cleanly at a flush, at a chunk and at close, the recorder process must report and exit 1, and
``bag recover`` must restore exactly the messages of the last complete flush."""

from __future__ import annotations

import errno
import itertools
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from hydro_iso.bag.errors import BagWriteError
from hydro_iso.bag.reader import BagReader
from hydro_iso.bag.recovery import recover
from hydro_iso.bag.writer import BagStorageError, BagWriter, TopicSpec, WriterOptions
from hydro_iso.testing.disk import fill_disk, small_tmpfs

from .conftest import Wait

_DOMAINS = itertools.cycle(range(200, 210))  # this file's ROS domains


@pytest.fixture
def disk(tmp_path: Path) -> Iterator[Path]:
    """A 256 KiB tmpfs (skipped where mounting is not allowed)."""
    try:
        with small_tmpfs(tmp_path / "disk", "256k") as path:
            yield path
    except RuntimeError as err:
        pytest.skip(str(err))


def _sequences(bag: Path) -> list[int]:
    with BagReader(bag) as reader:
        return [m.sequence for m in reader.messages()]


def _recover_copy(bag: Path, dst: Path) -> list[int]:
    shutil.copytree(bag, dst)
    recover(dst)
    return _sequences(dst)


@pytest.mark.parametrize("trigger", ["chunk_full", "flush_interval"])
def test_disk_full_at_a_flush_fails_the_writer_and_recover_keeps_the_last_flush(
        trigger: str, disk: Path, tmp_path: Path) -> None:
    now = [0]
    options = (WriterOptions(compression="none", chunk_size_bytes=16384, flush_interval_ns=0)
               if trigger == "chunk_full" else
               WriterOptions(compression="none", flush_interval_ns=100))
    w = BagWriter(disk / "bag", options, monotonic_ns=lambda: now[0])
    tid = w.add_topic(TopicSpec("/joint_states", "sensor_msgs/msg/JointState"))
    payload = bytes(300)
    with pytest.raises(BagStorageError) as info:
        for k in range(1, 10_000):
            now[0] += 1 if k % 50 else 100  # flush_interval: a flush every 50 messages
            w.write(tid, payload, 10**18 + k * 10**6, 10**18 + k * 10**6, sequence=k)
    f = info.value.failure
    assert f is w.failure and f.errno == errno.ENOSPC and "flush" in f.reason
    assert 0 < f.messages_on_disk < f.messages_written
    assert f.seconds_lost == pytest.approx((f.messages_written - f.messages_on_disk) * 1e-3,
                                           abs=2e-3)
    with pytest.raises(BagStorageError):  # failed for good
        w.write(tid, payload, 2 * 10**18, 2 * 10**18, sequence=1)
    w.close()  # releases the file, raises no second time
    w.close()
    assert not (disk / "bag" / "metadata.yaml").exists()

    with pytest.raises(BagWriteError, match="free space") as err:  # no room to recover
        recover(disk / "bag")
    assert not isinstance(err.value, BagStorageError)
    assert sorted(p.name for p in (disk / "bag").iterdir()) == ["bag_0.mcap"]

    seqs = _recover_copy(disk / "bag", tmp_path / "copy")
    assert seqs == list(range(1, f.messages_on_disk + 1))


def test_disk_full_at_close_raises_once_and_recover_keeps_the_last_flush(
        disk: Path, tmp_path: Path) -> None:
    w = BagWriter(disk / "bag", WriterOptions(compression="none", flush_interval_ns=0))
    tid = w.add_topic(TopicSpec("/joint_states", "sensor_msgs/msg/JointState"))
    for k in range(1, 101):
        w.write(tid, bytes(100), 10**18 + k, 10**18 + k, sequence=k)
    w.flush()
    fill_disk(disk)
    for k in range(101, 201):  # in the open chunk (memory) only
        w.write(tid, bytes(100), 10**18 + k, 10**18 + k, sequence=k)
    with pytest.raises(BagStorageError, match="finish file") as info:
        w.close()
    f = info.value.failure
    assert (f.messages_on_disk, f.messages_written, f.messages_lost) == (100, 200, 100)
    w.close()  # closed and failed: no second error
    assert w.closed
    assert _recover_copy(disk / "bag", tmp_path / "copy") == list(range(1, 101))


def test_recorder_process_on_a_full_disk_reports_and_exits_1(
        ros_context: Any, wait: Wait, disk: Path, tmp_path: Path) -> None:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray

    # ros_context is on the suite's domain; this test needs its own context on one of ours
    from rclpy.context import Context
    from sensor_msgs.msg import JointState

    domain = next(_DOMAINS)
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    bag = disk / "bag"
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "hydro_iso.nodes.recorder", str(bag), "--topics",
         "/joint_states", "--compression", "none"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    node = rclpy.create_node("full_disk_publisher", context=ctx)
    errors: list[float] = []
    try:
        def on_diag(msg: Any) -> None:
            errors.extend(time.monotonic() for s in msg.status
                          if s.name.startswith("recorder:") and ord(s.level) == 2)

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
        pub = node.create_publisher(JointState, "/joint_states", 100)
        assert wait(lambda: pub.get_subscription_count() > 0, 10.0), "recorder never subscribed"
        from rclpy.executors import SingleThreadedExecutor

        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        t0 = time.monotonic()
        t_full = t_exit = 0.0
        k = 0
        while time.monotonic() - t0 < 6.0 and (not t_exit or time.monotonic() < t_exit + 0.3):
            k += 1
            pub.publish(JointState(name=["actuator"], position=[float(k)]))
            ex.spin_once(timeout_sec=0.0)
            time.sleep(0.001)
            if not t_full and time.monotonic() - t0 > 1.0:
                t_full = time.monotonic()
                fill_disk(disk)
            if t_full and not t_exit and proc.poll() is not None:
                t_exit = time.monotonic()
        ex.shutdown()
        out, _ = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
        node.destroy_node()
        ctx.try_shutdown()
    print(f"ERROR status {1e3 * (errors[0] - t_full) if errors else -1:.0f} ms, exit "
          f"{1e3 * (t_exit - t_full):.0f} ms after the disk filled; {out.splitlines()[-1]}")
    assert proc.returncode == 1, out
    assert t_exit and t_exit - t_full < 0.5 + 0.6, "stopped too late (flush interval + 0.6 s)"
    assert "Traceback" not in out
    assert re.search(r"\[ERROR\] .*storage error, recording stopped: .*No space left on device",
                     out), out
    final = out.strip().splitlines()[-1]
    assert final.startswith("hydro-iso record: ERROR: storage error"), final
    assert errors and errors[0] - t_full < 1.0, "no ERROR status on /diagnostics"
    m = re.search(r"(\d+) of (\d+) messages reached the disk", final)
    assert m, final
    on_disk = int(m.group(1))
    assert 0 < on_disk < int(m.group(2))
    (disk / "filler").unlink()  # space again: recover in place
    report = recover(bag)
    assert report.messages == on_disk
    assert _sequences(bag) == list(range(_sequences(bag)[0], _sequences(bag)[0] + on_disk))
