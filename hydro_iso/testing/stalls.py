"""Platform stalls: moments when the whole machine stopped running, told apart from the loop's.

On the 2-vCPU VM these scenarios run on, both vCPUs stop for 20-30 ms now and then (in the
fault scenarios, bursts of two or three 100 ms apart about every 2 s; measured 2026-12-24 with
``perf sched``: both CPUs idle, or one task "running" for the whole gap, while a SCHED_FIFO
thread's 1 ms ``clock_nanosleep`` expired 20-30 ms late; no steal time accounted).  The loop
then misses 20-30 samples and needs ~0.25 s to settle, which is not what a fault scenario
judges.

:class:`PlatformStalls` runs one *canary* process per CPU: pinned, at SCHED_FIFO
:data:`CANARY_RT_PRIORITY` (above every loop node), waking every millisecond and reporting each
wake-up later than :data:`LATE_NS`.  A stall of the platform is a time in which the canary of
every CPU was late at once; a stall on one CPU only (a thread of ours holding it) is not one,
so the scenarios still see every stall their own processes cause.  A canary costs ~1 % of its
CPU.  Without permission for SCHED_FIFO the canaries would measure the scheduler, not the
platform: then none run and no stall is reported.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Sequence

CANARY_RT_PRIORITY = 40  # above the loop's SCHED_FIFO 20-31 (nodes.spin.ROLE_RT_PRIORITY)
PERIOD_NS = 1_000_000
LATE_NS = 3_000_000  # FIFO 40 on this VM: p99.9 0.4 ms, max 1.7 ms late when nothing stalls

Interval = tuple[int, int]  # [start, end) wall-clock ns


def canary(cpu: int, priority: int, late_ns: int = LATE_NS) -> None:
    """Run forever (until stdin closes): print ``deadline_wall_ns lateness_ns`` per late
    wake-up.  The process runs pinned to ``cpu`` at SCHED_FIFO ``priority``."""
    import select
    import threading

    os.sched_setaffinity(0, {cpu})
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as err:  # first line: why it cannot run (the parent reads it)
        print(f"no SCHED_FIFO ({err}): canaries not run", flush=True)
        return
    stop = threading.Event()

    def watch_stdin() -> None:  # the parent closes stdin (or dies): stop
        while not select.select([sys.stdin], [], [], 0.5)[0]:
            pass
        stop.set()

    threading.Thread(target=watch_stdin, daemon=True).start()
    clock, sleep = time.perf_counter_ns, time.sleep
    t0 = clock()
    offset = time.time_ns() - t0
    k = 0
    print("ready", flush=True)
    while not stop.is_set():
        k += 1
        deadline = t0 + k * PERIOD_NS
        now = clock()
        if deadline > now:
            sleep((deadline - now) * 1e-9)
        late = clock() - deadline
        if late > late_ns:
            print(deadline + offset, late, flush=True)
            k = (clock() - t0) // PERIOD_NS  # the next deadline after the stall


def overlap(per_cpu: Sequence[Sequence[Interval]]) -> list[Interval]:
    """The times every CPU's canary was late at once (intervals of each list may be
    unsorted; the result is sorted and non-empty intervals only)."""
    if not per_cpu:
        return []
    common = sorted(per_cpu[0])
    for other in per_cpu[1:]:
        theirs = sorted(other)
        out: list[Interval] = []
        i = j = 0
        while i < len(common) and j < len(theirs):
            a = max(common[i][0], theirs[j][0])
            b = min(common[i][1], theirs[j][1])
            if a < b:
                out.append((a, b))
            if common[i][1] < theirs[j][1]:
                i += 1
            else:
                j += 1
        common = out
    return common


def clean_window(start_ns: int, length_ns: int, end_ns: int, stalls: Sequence[Interval],
                 settle_ns: int) -> int | None:
    """The start of the first window [s, s + length) with ``start_ns <= s`` and
    ``s + length <= end_ns`` that holds no stall and does not begin within ``settle_ns`` after
    one (the loop's recovery from it); None if there is none."""
    s = start_ns
    for a, b in sorted(stalls):
        if b + settle_ns <= s:
            continue
        if s + length_ns <= a:
            break
        s = max(s, b + settle_ns)
    return s if s + length_ns <= end_ns else None


def last_clean_window(end_ns: int, length_ns: int, start_ns: int, stalls: Sequence[Interval],
                      settle_ns: int) -> int | None:
    """The start of the last such window ending at or before ``end_ns`` and starting at or
    after ``start_ns``; None if there is none."""
    e = end_ns
    for a, b in sorted(stalls, reverse=True):
        if a >= e:
            continue
        if b + settle_ns <= e - length_ns:
            break
        e = min(e, a)
    return e - length_ns if e - length_ns >= start_ns else None


def stalled_ns(a: int, b: int, stalls: Sequence[Interval]) -> int:
    """How much of [a, b) the platform was stalled."""
    return sum(max(0, min(b, y) - max(a, x)) for x, y in stalls)


class PlatformStalls:
    """The canaries, one per CPU this process may use (module docstring)."""

    def __init__(self) -> None:
        self.cpus = sorted(os.sched_getaffinity(0))
        self._procs: list[subprocess.Popen[str]] = []
        self._per_cpu: list[list[Interval]] | None = None
        self.reason = ""
        if len(self.cpus) < 2:
            self.reason = "one CPU: a late canary cannot tell the platform from the loop"
            return
        code = "from hydro_iso.testing.stalls import canary; import sys; " \
               "canary(int(sys.argv[1]), int(sys.argv[2]))"
        for cpu in self.cpus:
            self._procs.append(subprocess.Popen(
                [sys.executable, "-c", code, str(cpu), str(CANARY_RT_PRIORITY)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True))
        for p in self._procs:
            assert p.stdout is not None
            first = p.stdout.readline().strip()
            if first != "ready":
                self.reason = first or f"a canary did not start (exit {p.poll()})"

    @property
    def running(self) -> bool:
        return bool(self._procs) and not self.reason

    def stop(self) -> list[Interval]:
        """Stop the canaries (idempotent); the platform stalls they saw."""
        if self._per_cpu is None:
            self._per_cpu = []
            for p in self._procs:
                out, _ = p.communicate(input="", timeout=5.0)
                late: list[Interval] = []
                for line in out.splitlines():
                    fields = line.split()
                    if len(fields) == 2:
                        deadline, lateness = int(fields[0]), int(fields[1])
                        late.append((deadline, deadline + lateness))
                self._per_cpu.append(late)
        return overlap(self._per_cpu) if self.running else []

