# mypy: disable-error-code="no-untyped-call"
"""Benchmark: the highest message rate the recorder sustains with zero drops.

Runs the real recorder process (``python -m hydro_iso.nodes.recorder``) and ``--processes``
publisher processes that share ``--topics`` sensor_msgs/JointState topics, and ramps the
per-topic rate until messages go missing.  For every step it prints sent, recorded and dropped
messages (recorded = in the finalised bag; dropped = sent - recorded, and the recorder's own
sequence-gap count), and the recorder's CPU use.  Ends with a table and one JSON line.

    .venv/bin/python -m hydro_iso.bench.recorder [--rates 500 1000 2000 3000] [--seconds 3]

Not a test: figures depend on the machine (measured on 2 cores shared with other work).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

DOMAIN = 58  # this suite's ROS domain range is 40-59


def publisher(topics: list[str], rate_hz: float, seconds: float) -> None:
    """Publisher process: wait for the recorder on every topic, then publish at ``rate_hz``."""
    import rclpy
    from rclpy.context import Context
    from sensor_msgs.msg import JointState

    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node(f"bench_pub_{os.getpid()}", context=ctx)
    pubs = [node.create_publisher(JointState, t, 1000) for t in topics]
    deadline = time.monotonic() + 15
    while any(p.get_subscription_count() == 0 for p in pubs) and time.monotonic() < deadline:
        time.sleep(0.05)
    msg = JointState(name=["actuator"], position=[0.0], velocity=[0.0], effort=[0.0])
    n_total = int(rate_hz * seconds)
    t0 = time.perf_counter()
    k = 0
    while k < n_total:
        due = int((time.perf_counter() - t0) * rate_hz) + 1
        while k < min(due, n_total):
            msg.position[0] = float(k)
            for p in pubs:
                p.publish(msg)
            k += 1
        time.sleep(0.0005)
    elapsed = time.perf_counter() - t0
    time.sleep(0.5)  # let reliable delivery finish
    print(json.dumps({"sent": k * len(pubs), "seconds": elapsed}), flush=True)
    node.destroy_node()
    ctx.try_shutdown()


@dataclass(frozen=True)
class Step:
    """One ramp step: requested per-topic rate and achieved total rate (Hz), message totals,
    recorder CPU time (s, whole process life) and CPU per recorded message (us)."""

    rate_per_topic_hz: float
    achieved_total_rate_hz: float
    sent: int
    recorded: int
    dropped: int
    seq_gap_drops: int
    recorder_cpu_s: float
    cpu_us_per_message: float


def run_step(rate_hz: float, n_topics: int, n_procs: int, seconds: float, root: Path,
             domain: int = DOMAIN) -> Step:
    from hydro_iso.bag.reader import BagReader

    env = {**os.environ, "ROS_DOMAIN_ID": str(domain),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    topics = [f"/bench/t{i}" for i in range(n_topics)]
    bag = root / f"rate_{int(rate_hz)}"
    rec = subprocess.Popen(
        [sys.executable, "-m", "hydro_iso.nodes.recorder", str(bag), "--topics", *topics],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    time.sleep(1.0)
    groups = [topics[i::n_procs] for i in range(n_procs)]
    pubs = [
        subprocess.Popen(
            [sys.executable, "-m", "hydro_iso.bench.recorder", "--publisher", "--rate-hz",
             str(rate_hz), "--seconds", str(seconds), "--publish-topics", *g],
            env=env, stdout=subprocess.PIPE, text=True,
        )
        for g in groups
    ]
    sent, elapsed = 0, 0.0
    for p in pubs:
        out, _ = p.communicate(timeout=seconds + 60)
        result = json.loads(out.strip().splitlines()[-1])
        sent += int(result["sent"])
        elapsed = max(elapsed, float(result["seconds"]))
    time.sleep(0.5)
    rec.send_signal(signal.SIGINT)
    _, _, usage = os.wait4(rec.pid, 0)
    cpu_s = usage.ru_utime + usage.ru_stime
    with BagReader(bag) as r:
        recorded = sum(r.topics[t].message_count for t in topics if t in r.topics)
        gaps = int((r.metadata.custom_data if r.metadata else {}).get(
            "hydro_iso.dropped_messages", "-1"))
    return Step(rate_hz, round(sent / elapsed), sent, recorded, sent - recorded, gaps,
                round(cpu_s, 2), round(1e6 * cpu_s / max(recorded, 1), 1))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rates", type=float, nargs="+", default=[500, 1000, 2000, 3000, 4000],
                        help="per-topic publish rates to ramp through (Hz)")
    parser.add_argument("--topics", type=int, default=10, help="number of topics")
    parser.add_argument("--processes", type=int, default=2, help="publisher processes")
    parser.add_argument("--seconds", type=float, default=3.0, help="publishing time per step")
    parser.add_argument("--keep-going", action="store_true", help="do not stop at first drop")
    parser.add_argument("--publisher", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--rate-hz", type=float, help=argparse.SUPPRESS)
    parser.add_argument("--publish-topics", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publisher:
        publisher(args.publish_topics, args.rate_hz, args.seconds)
        return 0
    steps: list[Step] = []
    with tempfile.TemporaryDirectory(prefix="bench_recorder_") as tmp:
        for rate in args.rates:
            step = run_step(rate, args.topics, args.processes, args.seconds, Path(tmp))
            steps.append(step)
            print(f"  {rate:>6.0f} Hz/topic: sent {step.sent}, recorded {step.recorded}, "
                  f"dropped {step.dropped}, achieved {step.achieved_total_rate_hz} Hz",
                  file=sys.stderr)
            if step.dropped and not args.keep_going:
                break
    ok = [s for s in steps if s.dropped == 0 and s.sent > 0]
    best = max(ok, key=lambda s: s.achieved_total_rate_hz) if ok else None
    print(f"{'Hz/topic':>9} {'achieved Hz':>12} {'sent':>8} {'recorded':>9} {'dropped':>8} "
          f"{'seq gaps':>9} {'rec CPU s':>10} {'us/msg':>7}")
    for s in steps:
        print(f"{s.rate_per_topic_hz:>9.0f} {s.achieved_total_rate_hz:>12.0f} {s.sent:>8} "
              f"{s.recorded:>9} {s.dropped:>8} {s.seq_gap_drops:>9} {s.recorder_cpu_s:>10} "
              f"{s.cpu_us_per_message:>7}")
    print(json.dumps({
        "topics": args.topics, "publisher_processes": args.processes, "seconds": args.seconds,
        "max_sustained_total_rate_hz": best.achieved_total_rate_hz if best else 0,
        "max_sustained_rate_per_topic_hz": best.rate_per_topic_hz if best else 0,
        "steps": [asdict(s) for s in steps],
    }))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
