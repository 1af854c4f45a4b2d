"""Does this kernel stop SCHED_FIFO threads to run starved normal tasks?  (Linux >= 6.12.)

Since Linux 6.12 a CPU whose real-time threads leave no time to the normal (CFS) tasks waiting
there gives those tasks up to 50 ms in every second anyway: the deadline "fair server"
(``/sys/kernel/debug/sched/fair_server/cpuN/{runtime,period}``, 50 ms / 1 s by default), which
replaced RT throttling (``sched_rt_runtime_us`` no longer decides it).  For that time every
SCHED_FIFO thread on the CPU waits, whatever its priority.  A realtime loop node therefore keeps
its timing only while each CPU it runs on leaves time to the normal tasks waiting there.

This script pins to one CPU (the last one) a SCHED_FIFO 99 thread that sleeps to absolute 1 ms
deadlines and counts how late it wakes, beside, in three cases of ``--seconds`` each:

* ``saturated``: a SCHED_FIFO 50 busy loop and a busy normal process (the fair server's case);
* ``fifo_90pct``: the FIFO loop busy 90 % of each millisecond, and the busy normal process;
* ``fifo_alone``: the FIFO busy loop without a normal process.

It prints, per case, the worst lateness [ms] and the wakeups more than 4 ms late.  Measured on
this project's 2-core VM (kernel 7.3): ``saturated`` 54.0 ms late once every 1.004 s (10 in
10 s), the other two at most 0.09 ms.  Needs the right to use SCHED_FIFO (root or
CAP_SYS_NICE and ``ulimit -r``); a busy FIFO loop takes the CPU for ``--seconds``, so run it on
an otherwise idle machine.

    python bench/fair_server.py [--seconds 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import sys
import time

LATE_NS = 4_000_000
PERIOD_NS = 1_000_000


def _pin(cpu: int, fifo: int) -> None:
    os.sched_setaffinity(0, {cpu})
    if fifo > 0:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(fifo))


def _busy(cpu: int, fifo: int, seconds: float, duty: float) -> None:
    _pin(cpu, fifo)
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        t = time.monotonic()
        while time.monotonic() - t < duty * 1e-3:
            pass
        if duty < 1.0:
            time.sleep((1.0 - duty) * 1e-3)


def _probe(cpu: int, seconds: float, out: mp.Queue) -> None:  # type: ignore[type-arg]
    _pin(cpu, 99)
    clock = time.CLOCK_MONOTONIC
    t = time.clock_gettime_ns(clock) + PERIOD_NS
    end = t + round(seconds * 1e9)
    worst, late, n = 0, 0, 0
    while t < end:
        time.sleep(max(0, t - time.clock_gettime_ns(clock)) / 1e9)
        now = time.clock_gettime_ns(clock)
        worst = max(worst, now - t)
        late += now - t > LATE_NS
        n += 1
        t += PERIOD_NS
        if now > t:  # after a late wakeup: the next deadline ahead, on the grid
            t = now + PERIOD_NS - (now - t) % PERIOD_NS
    out.put({"wakeups": n, "worst_ms": round(worst / 1e6, 2), "late_over_4ms": late})


def run_case(cpu: int, seconds: float, duty: float, normal: bool) -> dict[str, float]:
    ctx = mp.get_context("spawn")
    out: mp.Queue = ctx.Queue()  # type: ignore[type-arg]
    loads = [ctx.Process(target=_busy, args=(cpu, 50, seconds + 1.0, duty))]
    if normal:
        loads.append(ctx.Process(target=_busy, args=(cpu, 0, seconds + 1.0, 1.0)))
    for p in loads:
        p.start()
    time.sleep(0.5)
    probe = ctx.Process(target=_probe, args=(cpu, seconds, out))
    probe.start()
    result: dict[str, float] = out.get(timeout=seconds + 30.0)
    for p in (probe, *loads):
        p.join(timeout=5.0)
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError as err:
        print(f"fair_server: SCHED_FIFO is not allowed here ({err}); run as root or with "
              "CAP_SYS_NICE", file=sys.stderr)
        return 2
    cpu = max(os.sched_getaffinity(0))
    cases = {"saturated": (1.0, True), "fifo_90pct": (0.9, True), "fifo_alone": (1.0, False)}
    results = {name: run_case(cpu, args.seconds, duty, normal)
               for name, (duty, normal) in cases.items()}
    if args.json:
        print(json.dumps({"cpu": cpu, "seconds": args.seconds, **results}))
    else:
        for name, r in results.items():
            print(f"{name:11s} CPU {cpu}: {r['wakeups']} wakeups of a FIFO 99 1 ms sleeper, "
                  f"worst {r['worst_ms']} ms late, {r['late_over_4ms']} more than 4 ms late")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
