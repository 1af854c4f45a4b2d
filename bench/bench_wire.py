# mypy: disable-error-code="no-untyped-call,attr-defined"
"""Micro-benchmark: message objects vs pre-serialized CDR (:mod:`hydro_iso.nodes.wire`).

Two processes on ``ROS_DOMAIN_ID`` (default 190, range 180-199), discovery on localhost.  The
publisher sends, at 1 kHz, each sample four times: JointState and Imu, once as a built message
with ``publish(msg)`` and once as ``wire`` bytes with ``publish(bytes)``, on separate topics,
each stamped with the wall clock just before it is built.  It times, per call (us):

* ``pub_obj``: ``convert.*_msg(...)`` + ``publish(msg)``;  ``pub_raw``: ``wire.*_bytes`` +
  ``publish(bytes)``;
* in-process, without DDS (best of 5): build + ``serialize_message`` vs ``wire`` encode, and
  ``deserialize_message`` + ``convert`` reader vs ``wire`` reader.

The subscriber (a child process, EventsExecutor) takes the object topics as objects and the
raw topics with ``raw=True``, and records the one-way latency (receive wall time - stamp) of
each path.  On every received raw message it also times the two ways to read it: rclpy's
``deserialize_message`` + the ``convert`` reader (what a plain subscription does, minus the
take) vs the ``wire`` reader.  ``--repeat`` runs the whole measurement several times (the
machine is shared) and prints min..max over the runs.

    python bench/bench_wire.py [--seconds 5] [--repeat 3] [--domain 190] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from typing import Any

import numpy as np

TOPICS = ("/bench_wire/js_obj", "/bench_wire/js_raw", "/bench_wire/imu_obj",
          "/bench_wire/imu_raw")



def _imu_object_read(msg: Any) -> tuple[int, float]:
    """The object path the nodes no longer take: the checks of wire.imu_accel on the fields."""
    from hydro_iso.nodes import convert

    return (convert.from_time(msg.header.stamp), convert.checked(
        "linear_acceleration.z", msg.linear_acceleration.z, convert.LIMITS.accel_m_s2))


def _joint_object_read(msg: Any) -> Any:
    """The object path of wire.joint_values: the same checks on the message's fields."""
    from hydro_iso.nodes import convert

    return convert.joint_from_fields("actuator", msg.name, msg.position, msg.velocity,
                                     msg.effort, lambda: convert.from_time(msg.header.stamp))

def _qos() -> Any:
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)


def _percentiles(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "p50": float(np.percentile(a, 50)),
            "p99": float(np.percentile(a, 99)), "mean": float(a.mean())}


def subscriber(seconds: float) -> dict[str, Any]:
    """Child process: receive until ``seconds`` of silence after the first message."""
    import rclpy
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import Imu, JointState

    from hydro_iso.nodes import convert, wire

    rclpy.init()
    node = rclpy.create_node("bench_wire_sub")
    lat: dict[str, list[float]] = {t: [] for t in TOPICS}
    dec: dict[str, list[float]] = {"js_obj": [], "js_raw": [], "imu_obj": [], "imu_raw": []}
    last = [0.0]

    def on(topic: str) -> Any:
        def cb(msg: Any) -> None:
            now = time.time_ns()
            last[0] = time.monotonic()
            if isinstance(msg, bytes):
                if "imu" in topic:
                    t0 = time.perf_counter_ns()
                    _imu_object_read(deserialize_message(msg, Imu))
                    t1 = time.perf_counter_ns()
                    stamp, _ = wire.imu_accel(msg)
                    t2 = time.perf_counter_ns()
                    dec["imu_obj"].append((t1 - t0) / 1e3)
                    dec["imu_raw"].append((t2 - t1) / 1e3)
                else:
                    t0 = time.perf_counter_ns()
                    _joint_object_read(deserialize_message(msg, JointState))
                    t1 = time.perf_counter_ns()
                    stamp = wire.joint_values(msg, "actuator").stamp_ns
                    t2 = time.perf_counter_ns()
                    dec["js_obj"].append((t1 - t0) / 1e3)
                    dec["js_raw"].append((t2 - t1) / 1e3)
            else:
                stamp = convert.from_time(msg.header.stamp)
            lat[topic].append((now - stamp) / 1e3)

        return cb

    for t in TOPICS:
        cls = Imu if "imu" in t else JointState
        node.create_subscription(cls, t, on(t), _qos(), raw=t.endswith("_raw"))
    ex = EventsExecutor()
    ex.add_node(node)
    print("ready", flush=True)
    start = time.monotonic()
    while rclpy.ok():
        ex.spin_once(timeout_sec=0.05)
        idle = time.monotonic() - (last[0] or start)
        if (last[0] and idle > 1.0) or time.monotonic() - start > seconds + 30.0:
            break
    ex.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return {"latency_us": {t.rsplit("/", 1)[1]: _percentiles(v) for t, v in lat.items()},
            "decode_us": {k: _percentiles(v) for k, v in dec.items()}}


def publisher(seconds: float) -> dict[str, Any]:
    import rclpy
    from sensor_msgs.msg import Imu, JointState

    from hydro_iso.core.plant import PlantOutput
    from hydro_iso.nodes import convert, wire

    rclpy.init()
    node = rclpy.create_node("bench_wire_pub")
    pubs = {t: node.create_publisher(Imu if "imu" in t else JointState, t, _qos())
            for t in TOPICS}
    deadline = time.monotonic() + 20.0
    while any(p.get_subscription_count() == 0 for p in pubs.values()):
        if time.monotonic() > deadline:
            raise SystemExit("bench_wire: subscriber not matched")
        time.sleep(0.05)
    time.sleep(0.5)
    cost: dict[str, list[float]] = {t.rsplit("/", 1)[1]: [] for t in TOPICS}
    out = PlantOutput(1e-5, 2e-3, 1e4, 1e6, 2e6, 1e-4, 1e-3, False)
    n = int(seconds * 1000)
    t_start = time.perf_counter_ns()
    for k in range(n):
        wait_s = (t_start + k * 1_000_000 - time.perf_counter_ns()) * 1e-9
        if wait_s > 3e-4:
            time.sleep(wait_s - 2e-4)  # sleep, then spin the last 0.2 ms (2 cores shared)
        while time.perf_counter_ns() < t_start + k * 1_000_000:
            pass
        for topic in TOPICS:
            t0 = time.perf_counter_ns()
            stamp = time.time_ns()
            if topic.endswith("js_obj"):
                pubs[topic].publish(convert.actuator_msg(stamp, out))
            elif topic.endswith("js_raw"):
                pubs[topic].publish(wire.actuator_bytes(stamp, out))
            elif topic.endswith("imu_obj"):
                pubs[topic].publish(convert.imu_msg(stamp, 9.81))
            else:
                pubs[topic].publish(wire.imu_bytes(stamp, 9.81))
            cost[topic.rsplit("/", 1)[1]].append((time.perf_counter_ns() - t0) / 1e3)
    node.destroy_node()
    rclpy.try_shutdown()
    return {"publish_us": {k: _percentiles(v) for k, v in cost.items()}}


def in_process(number: int = 20000) -> dict[str, float]:
    """Per-call cost (us, best of 5) without DDS: build + serialize_message vs wire encode,
    deserialize_message + convert reader vs wire reader."""
    import timeit

    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Imu, JointState

    from hydro_iso.core.plant import PlantOutput
    from hydro_iso.nodes import convert, wire

    out = PlantOutput(1e-5, 2e-3, 1e4, 1e6, 2e6, 1e-4, 1e-3, False)
    js, imu = wire.actuator_bytes(1, out), wire.imu_bytes(1, 9.81)
    cases = {
        "js_build_serialize": lambda: serialize_message(convert.actuator_msg(1, out)),
        "js_encode": lambda: wire.actuator_bytes(1, out),
        "imu_build_serialize": lambda: serialize_message(convert.imu_msg(1, 9.81)),
        "imu_encode": lambda: wire.imu_bytes(1, 9.81),
        "js_deserialize_convert": lambda: _joint_object_read(
            deserialize_message(js, JointState)),
        "js_wire_read": lambda: wire.joint_values(js, "actuator"),
        "imu_deserialize_convert": lambda: _imu_object_read(deserialize_message(imu, Imu)),
        "imu_wire_read": lambda: wire.imu_accel(imu),
    }
    return {k: min(timeit.repeat(f, number=number, repeat=5)) / number * 1e6
            for k, f in cases.items()}


def run_once(seconds: float, domain: int) -> dict[str, Any]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    os.environ.update(env)
    child = subprocess.Popen([sys.executable, __file__, "--role", "sub", "--seconds",
                              str(seconds)], env=env, stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None
    child.stdout.readline()  # "ready"
    result = publisher(seconds)
    result["in_process_us"] = in_process()
    sub_out, _ = child.communicate(timeout=seconds + 60.0)
    result.update(json.loads(sub_out))
    return result


def _summary(runs: list[dict[str, Any]]) -> list[str]:
    lines = []
    for key in runs[0]["in_process_us"]:
        vals = [r["in_process_us"][key] for r in runs]
        lines.append(f"in-process  {key:24s} {min(vals):6.2f} .. {max(vals):6.2f} us")
    for section in ("publish_us", "decode_us", "latency_us"):
        for key in runs[0][section]:
            for stat in ("p50", "p99", "mean"):
                vals = [r[section][key].get(stat) for r in runs]
                vals = [v for v in vals if v is not None]
                if vals:
                    lines.append(f"{section:11s} {key:8s} {stat:4s} "
                                 f"{min(vals):8.1f} .. {max(vals):8.1f} us")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--role", choices=("main", "sub"), default="main")
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--domain", type=int, default=190)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if args.role == "sub":
        print(json.dumps(subscriber(args.seconds)), flush=True)
        return 0
    if not 180 <= args.domain <= 199:
        ap.error("--domain: this benchmark's range is 180-199")
    runs = [run_once(args.seconds, args.domain) for _ in range(args.repeat)]
    if args.json:
        print(json.dumps(runs, indent=1))
    else:
        print(f"{args.repeat} runs of {args.seconds:g} s at 1 kHz; min .. max over the runs")
        print("\n".join(_summary(runs)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
