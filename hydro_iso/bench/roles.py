# mypy: disable-error-code="no-untyped-call"
"""The ROS floor's child processes of ``hydro-iso bench`` (section ``baseline``), one role each.

``python -m hydro_iso.bench.roles ROLE COUNT RATE_HZ`` runs one role and prints one JSON line:
``echo`` (republish /bench/ping on /bench/pong until SIGINT), ``ping`` (COUNT round trips at
RATE_HZ), ``stream_pub`` (COUNT messages at RATE_HZ from a deadline thread), ``stream_sub``
(latency of those).  Raw rclpy with std_msgs/Header on the EventsExecutor at the SCHED_FIFO
priority of the environment, as the loop nodes run.
"""

from __future__ import annotations

import json
import math
import os
import resource
import sys
import time
from typing import Any

ROLES = ("echo", "ping", "stream_pub", "stream_sub")


def _pct(values: list[float], q: float) -> float:
    if not values:
        return math.nan
    s = sorted(values)
    return s[min(len(s) - 1, max(0, math.ceil(q / 100.0 * len(s)) - 1))]


def _stats_us(values_ns: list[int], prefix: str) -> dict[str, float]:
    us = [v / 1e3 for v in values_ns]
    return {f"{prefix}_p50_us": _pct(us, 50), f"{prefix}_p99_us": _pct(us, 99),
            f"{prefix}_max_us": max(us) if us else math.nan, f"{prefix}_n": float(len(us))}


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _child_node(name: str) -> tuple[Any, Any, Any]:
    """(context, node, executor) of a child process: SCHED_FIFO from the environment, as the
    loop nodes, then rclpy on the environment's domain."""
    import rclpy
    from rclpy.context import Context

    from hydro_iso.nodes.spin import RT_PRIORITY_ENV, make_executor, set_realtime_priority
    from hydro_iso.nodes.timing import freeze_heap

    set_realtime_priority(int(os.environ.get(RT_PRIORITY_ENV, "0") or 0))
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node(name, context=ctx)
    ex = make_executor("events", ctx)
    ex.add_node(node)
    freeze_heap()
    return ctx, node, ex


def _wait_matched(ex: Any, pubs: list[Any], subs: list[Any], timeout_s: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if all(p.get_subscription_count() > 0 for p in pubs) and \
                all(s.get_publisher_count() > 0 for s in subs):
            return True
        ex.spin_once(timeout_sec=0.02)
    return False


def run_role(role: str, count: int, rate_hz: float) -> int:
    """Run ``role`` (see the module docstring); prints one JSON line, returns the exit code."""
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import Header

    from hydro_iso.nodes.timing import DeadlineLoop

    ctx, node, ex = _child_node(f"bench_{role}")
    qos = 10
    result: dict[str, Any] = {"role": role}
    publish_ns: list[int] = []
    try:
        if role == "echo":
            pong = node.create_publisher(Header, "/bench/pong", qos)
            node.create_subscription(Header, "/bench/ping", pong.publish, qos)
            cpu0 = _cpu_s()
            t0 = time.monotonic()
            try:
                while ctx.ok():
                    ex.spin_once(timeout_sec=0.1)
            except (KeyboardInterrupt, ExternalShutdownException):
                pass
            result["cpu_pct"] = 100 * (_cpu_s() - cpu0) / max(time.monotonic() - t0, 1e-3)
        elif role == "ping":
            ping = node.create_publisher(Header, "/bench/ping", qos)
            got: list[int] = []
            sub = node.create_subscription(Header, "/bench/pong",
                                           lambda m: got.append(m.stamp.nanosec), qos)
            if not _wait_matched(ex, [ping], [sub]):
                raise RuntimeError("no echo process matched")
            time.sleep(0.3)  # let the echo's reverse endpoints match too
            rtt: list[int] = []
            lost = 0
            msg = Header()
            period = round(1e9 / rate_hz)
            cpu0, t0 = _cpu_s(), time.monotonic()
            next_ns = time.perf_counter_ns()
            for i in range(count):
                msg.stamp.nanosec = i
                sent = time.perf_counter_ns()
                ping.publish(msg)
                publish_ns.append(time.perf_counter_ns() - sent)
                limit = sent + 20_000_000
                while (not got or got[-1] != i) and time.perf_counter_ns() < limit:
                    ex.spin_once(timeout_sec=0.005)
                if got and got[-1] == i:
                    rtt.append(time.perf_counter_ns() - sent)
                else:
                    lost += 1
                next_ns += period
                pause = next_ns - time.perf_counter_ns()
                if pause > 0:
                    time.sleep(pause * 1e-9)
            result["cpu_pct"] = 100 * (_cpu_s() - cpu0) / max(time.monotonic() - t0, 1e-3)
            result.update(_stats_us(rtt, "rtt"), lost=lost)
        elif role == "stream_pub":
            pub = node.create_publisher(Header, "/bench/stream", qos)
            if not _wait_matched(ex, [pub], []):
                raise RuntimeError("no stream subscriber matched")
            time.sleep(0.3)
            msg = Header()

            def tick(k: int, _deadline: int) -> bool:
                wall = time.time_ns()
                msg.stamp.sec, msg.stamp.nanosec = divmod(wall, 1_000_000_000)
                t = time.perf_counter_ns()
                pub.publish(msg)
                publish_ns.append(time.perf_counter_ns() - t)
                return k + 1 < count

            loop = DeadlineLoop(round(1e9 / rate_hz), tick, name="stream")
            cpu0, t0 = _cpu_s(), time.monotonic()
            loop.start()
            while loop.running and ctx.ok():
                ex.spin_once(timeout_sec=0.05)
            loop.stop()
            result["cpu_pct"] = 100 * (_cpu_s() - cpu0) / max(time.monotonic() - t0, 1e-3)
            snap = loop.stats.snapshot()
            result.update(wakeup_p99_us=snap.wakeup_p99_us, on_time_pct=snap.on_time_pct)
            time.sleep(0.5)  # reliable delivery of the last samples
        elif role == "stream_sub":
            latency: list[int] = []

            def on_msg(m: Header) -> None:
                latency.append(time.time_ns() - (m.stamp.sec * 1_000_000_000 + m.stamp.nanosec))

            node.create_subscription(Header, "/bench/stream", on_msg, qos)
            deadline = time.monotonic() + 30.0 + count / rate_hz
            while not latency and time.monotonic() < deadline and ctx.ok():
                ex.spin_once(timeout_sec=0.05)
            cpu0, t0 = _cpu_s(), time.monotonic()
            quiet_until = time.monotonic() + 1.0
            seen = 0
            while len(latency) < count and time.monotonic() < deadline and ctx.ok():
                ex.spin_once(timeout_sec=0.05)
                if len(latency) != seen:
                    seen, quiet_until = len(latency), time.monotonic() + 1.0
                elif time.monotonic() > quiet_until:
                    break
            result["cpu_pct"] = 100 * (_cpu_s() - cpu0) / max(time.monotonic() - t0, 1e-3)
            result.update(_stats_us(latency, "latency"))
        else:
            raise ValueError(f"unknown role {role!r}")
        if publish_ns:
            result.update(_stats_us(publish_ns, "publish"))
    finally:
        node.destroy_node()
        ex.shutdown(timeout_sec=1.0)
        ctx.try_shutdown()
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 4 or sys.argv[1] not in ROLES:
        raise SystemExit("usage: python -m hydro_iso.bench.roles "
                         f"{{{','.join(ROLES)}}} COUNT RATE_HZ")
    raise SystemExit(run_role(sys.argv[1], int(sys.argv[2]), float(sys.argv[3])))
