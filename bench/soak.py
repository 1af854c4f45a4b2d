# mypy: disable-error-code="no-untyped-call"
"""Soak: the realtime loop with the recorder for a long time (default 10 min at 1 kHz).

Starts ground_emulator, controller, plant and recorder as processes (localhost-only discovery,
own ROS domain), samples each process's resident memory every ``--sample-s`` seconds and the
nodes' /diagnostics, and prints per node the resident-memory growth (first sample after the
warm-up to the last; target <= 10 MB), the plant's loop rate and period p99 over the run, its
overruns and watchdog trips, and the recorder's recorded / dropped counts.  Not part of the test
suite.  Usage: ``.venv/bin/python bench/soak.py --duration 600 [--json]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from hydro_iso.config import config_dir
from hydro_iso.runner import processes

NODES = ("ground_emulator", "controller", "plant")


def rss_mb(pid: int) -> float:
    """Resident set size [MB] of ``pid`` (Linux /proc), NaN if gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return math.nan


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=600.0, help="run time [s]")
    ap.add_argument("--warmup", type=float, default=20.0, help="RSS baseline after this [s]")
    ap.add_argument("--sample-s", type=float, default=5.0, help="RSS sampling period [s]")
    ap.add_argument("--domain-id", type=int, default=158)
    ap.add_argument("--rt-priority", type=int, default=10)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    import rclpy
    import yaml
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.node import Node

    from hydro_iso.nodes import qos

    work = Path(tempfile.mkdtemp(prefix="hydro-iso-soak-"))
    env = {**os.environ, "ROS_DOMAIN_ID": str(args.domain_id),
           "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "HYDRO_ISO_RT_PRIORITY": str(args.rt_priority)}
    overlay = work / "soak.yaml"
    overlay.write_text(yaml.safe_dump({
        "ground_emulator": {"ros__parameters": {"case": "random",
                                                "duration_s": args.duration + 60}},
        "plant": {"ros__parameters": {"min_subscribers": 4, "start_delay_s": 1.5}}}))
    ros_args = ["--ros-args", "--params-file", str(config_dir() / "hydro_iso.yaml"),
                "--params-file", str(config_dir() / "controllers" / "tuned.yaml"),
                "--params-file", str(overlay)]
    ctx = Context()
    rclpy.init(context=ctx, domain_id=args.domain_id)
    node = Node("soak_probe", context=ctx)
    diags: dict[str, dict[str, str]] = {}
    lock = threading.Lock()

    def on_diag(msg: DiagnosticArray) -> None:
        with lock:
            for s in msg.status:
                diags[s.name.split(":")[0]] = {kv.key: kv.value for kv in s.values}

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, qos.diagnostics_qos())
    ex = EventsExecutor(context=ctx)
    ex.add_node(node)
    stop = threading.Event()
    def spin_probe() -> None:
        while not stop.is_set():
            ex.spin_once(timeout_sec=0.1)

    spin = threading.Thread(target=spin_probe, daemon=True)
    spin.start()
    procs = [processes.start("recorder", [*processes.executable("hydro_iso_recorder"),
                                          str(work / "bag")], work, env)]
    procs += [processes.start(n, [*processes.executable(f"hydro_iso_{n}"), *ros_args],
                              work, env) for n in NODES]
    t0 = time.monotonic()
    rss: dict[str, list[tuple[float, float]]] = {p.name: [] for p in procs}
    try:
        while time.monotonic() - t0 < args.duration:
            dead = [p for p in procs if not p.running()]
            if dead:
                print(f"{dead[0].name} exited: {dead[0].output()}", file=sys.stderr)
                return 1
            t = time.monotonic() - t0
            for p in procs:
                rss[p.name].append((t, rss_mb(p.popen.pid)))
            time.sleep(args.sample_s)
        with lock:
            final = {k: dict(v) for k, v in diags.items()}
    finally:
        codes = processes.stop_all(procs)
        stop.set()
        spin.join(timeout=2.0)
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        ctx.try_shutdown()
    growth = {}
    for name, series in rss.items():
        base = [m for t, m in series if t >= args.warmup]
        growth[name] = {"rss_start_mb": base[0] if base else math.nan,
                        "rss_end_mb": base[-1] if base else math.nan,
                        "growth_mb": (base[-1] - base[0]) if base else math.nan}
    plant = final.get("plant", {})
    out: dict[str, Any] = {
        "duration_s": args.duration, "work_dir": str(work), "exit_codes": codes,
        "rss": growth, "plant": {k: plant.get(k) for k in (
            "rate_hz", "period_p99_us", "lateness_p99_us", "overruns", "watchdog_trips",
            "samples", "e2e_latency_p99_us", "bad_messages") if k in plant},
        "plant_diagnostics_keys": sorted(plant)[:40],
        "recorder": final.get("recorder", {}),
        "memory_ok": all(g["growth_mb"] <= 10.0 for g in growth.values()),
    }
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        for name, g in growth.items():
            print(f"{name:<16} RSS {g['rss_start_mb']:.1f} -> {g['rss_end_mb']:.1f} MB "
                  f"(growth {g['growth_mb']:+.2f} MB)")
        print("plant:", out["plant"])
        print("recorder:", out["recorder"])
        print("exit codes:", codes, "bag and logs:", work)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
