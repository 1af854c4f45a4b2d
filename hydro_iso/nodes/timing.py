# mypy: disable-error-code="no-untyped-call"
"""Fixed-rate timing for the realtime nodes: absolute deadlines on a steady clock.

:class:`DeadlineLoop` runs a tick function in a dedicated thread at ``t0 + k * period`` (int
nanoseconds of ``time.perf_counter_ns``, i.e. CLOCK_MONOTONIC): deadlines are computed from
the sample index, never accumulated, so the rate cannot drift.  Each wait sleeps until
``spin_ns`` before the deadline (``time.sleep`` is ``clock_nanosleep`` on Linux; the thread's
timer slack is set to 1 ns) and busy-waits the rest.  A late sample is run at once (catch-up),
so the sample grid is kept; after ``max_behind`` periods of backlog the loop resynchronises
and counts the skipped samples.

:class:`PeriodStats` keeps, rttest-style, per cycle: the wakeup latency (start - absolute
deadline), the actual period (start_k - start_{k-1}) and the compute time of the tick, each in a
fixed-size :class:`Histogram` (1 us bins, exact min/mean/max: no allocation per cycle), the
overrun count (wakeup later than one period) and the page faults (``getrusage`` minflt/majflt
deltas of the process and of the loop thread) since the first cycle; plus, over a sliding window
of the last ``window`` cycles, lateness and period jitter (|start_k - start_{k-1} - T|) for the
1 Hz diagnostics.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import math
import os
import resource
import sys
import threading
import time
from array import array
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.clock import Clock
from rclpy.clock_type import ClockType

_PR_SET_TIMERSLACK = 29
SWITCH_INTERVAL_S = 1e-4
"""GIL switch interval [s] of a process running a :class:`DeadlineLoop`."""


def set_timer_slack_ns(slack_ns: int = 1) -> bool:
    """Set the calling thread's timer slack (Linux ``prctl``); False if not possible."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return int(libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(slack_ns), 0, 0, 0)) == 0
    except (OSError, AttributeError):
        return False


def wall_offset_ns() -> int:
    """``time.time_ns() - time.perf_counter_ns()``: converts steady deadlines to ROS stamps."""
    a = time.perf_counter_ns()
    w = time.time_ns()
    b = time.perf_counter_ns()
    return w - (a + b) // 2


class Histogram:
    """Counts of int nanosecond values in fixed bins (no allocation after construction).

    Values below 0 go to the first bin, values of ``max_us`` or more to the last (overflow)
    bin; count, sum, min and max are exact.  Percentiles are the upper edge of the bin that
    holds them (resolution ``bin_ns``), or the exact max if that is in the overflow bin.

    Args:
        bin_ns: bin width [ns].
        max_us: upper end of the binned range [us].
    """

    def __init__(self, bin_ns: int = 1000, max_us: int = 20_000) -> None:
        self.bin_ns = int(bin_ns)
        self.n_bins = int(max_us * 1000 // self.bin_ns) + 1
        self.counts = array("q", bytes(8 * self.n_bins))
        self.count = 0
        self.sum_ns = 0
        self.min_ns = 0
        self.max_ns = 0

    def add(self, value_ns: int) -> None:
        """Count one value [ns]."""
        i = value_ns // self.bin_ns
        self.counts[0 if i < 0 else (i if i < self.n_bins else self.n_bins - 1)] += 1
        if self.count == 0:
            self.min_ns = self.max_ns = value_ns
        elif value_ns < self.min_ns:
            self.min_ns = value_ns
        elif value_ns > self.max_ns:
            self.max_ns = value_ns
        self.count += 1
        self.sum_ns += value_ns

    def percentile_us(self, q: float) -> float:
        """The ``q`` percentile (0-100) [us]; NaN if empty."""
        return self.percentiles_us((q,))[0]

    def percentiles_us(self, qs: tuple[float, ...]) -> list[float]:
        """The percentiles ``qs`` (0-100) [us] from one cumulative sum; NaN if empty."""
        if self.count == 0:
            return [math.nan] * len(qs)
        cum = np.cumsum(np.frombuffer(self.counts, dtype=np.int64))
        out = []
        for q in qs:
            i = int(np.searchsorted(cum, math.ceil(q / 100.0 * self.count)))
            out.append(self.max_ns / 1e3 if i >= self.n_bins - 1
                       else min((i + 1) * self.bin_ns, self.max_ns) / 1e3)
        return out

    def summary(self) -> dict[str, float]:
        """min, mean, p50, p99, max [us] (NaN if empty)."""
        if self.count == 0:
            return dict.fromkeys(("min", "mean", "p50", "p99", "max"), math.nan)
        p50, p99 = self.percentiles_us((50.0, 99.0))
        return {"min": self.min_ns / 1e3, "mean": self.sum_ns / self.count / 1e3,
                "p50": p50, "p99": p99, "max": self.max_ns / 1e3}


def quantiles(values: np.ndarray | Sequence[float], qs: tuple[float, ...]) -> list[float]:
    """``np.percentile(values, q)`` for each q (0-100, linear interpolation) from one sort:
    a tenth of the cost of separate calls on a 1000-value window (the diagnostics run
    between two samples of the loop); NaN if empty."""
    v = np.sort(np.asarray(values, dtype=float))
    n = v.size
    if n == 0:
        return [math.nan] * len(qs)
    out = []
    for q in qs:
        pos = q / 100.0 * (n - 1)
        lo = int(pos)
        hi = min(lo + 1, n - 1)
        out.append(float(v[lo] + (v[hi] - v[lo]) * (pos - lo)))
    return out


@dataclass(frozen=True)
class TimingSnapshot:
    """Timing figures of a fixed-rate loop (times in microseconds).

    ``lateness_*``/``jitter_*``: over the sliding window; ``wakeup_*``, ``period_*``,
    ``compute_*``, ``on_time_pct`` (wakeups within one period), the faults: since the first
    cycle.  ``compute_*`` is NaN for a loop that does not record it.
    """

    samples: int
    rate_hz: float
    lateness_p50_us: float
    lateness_p99_us: float
    lateness_max_us: float
    jitter_p50_us: float
    jitter_p99_us: float
    jitter_max_us: float
    overruns: int
    skipped: int
    wakeup_min_us: float = math.nan
    wakeup_mean_us: float = math.nan
    wakeup_p50_us: float = math.nan
    wakeup_p99_us: float = math.nan
    wakeup_max_us: float = math.nan
    period_min_us: float = math.nan
    period_mean_us: float = math.nan
    period_p99_us: float = math.nan
    period_max_us: float = math.nan
    compute_min_us: float = math.nan
    compute_mean_us: float = math.nan
    compute_p99_us: float = math.nan
    compute_max_us: float = math.nan
    on_time_pct: float = math.nan
    minor_faults: int = 0
    major_faults: int = 0
    loop_minor_faults: int = 0
    loop_major_faults: int = 0

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    def summary_line(self) -> str:
        """One line for the exit summary of a node."""
        return (f"{self.samples} cycles at {self.rate_hz:.2f} Hz, on time "
                f"{self.on_time_pct:.3f} %, overruns {self.overruns}, skipped {self.skipped}; "
                f"wakeup min/mean/p99/max "
                f"{self.wakeup_min_us:.0f}/{self.wakeup_mean_us:.1f}/{self.wakeup_p99_us:.0f}/"
                f"{self.wakeup_max_us:.0f} us; period min/mean/p99/max {self.period_min_us:.0f}/"
                f"{self.period_mean_us:.1f}/{self.period_p99_us:.0f}/{self.period_max_us:.0f} us;"
                f" compute mean/p99/max {self.compute_mean_us:.1f}/{self.compute_p99_us:.0f}/"
                f"{self.compute_max_us:.0f} us; page faults minor/major {self.minor_faults}/"
                f"{self.major_faults} (loop thread {self.loop_minor_faults}/"
                f"{self.loop_major_faults})")


def _faults(who: int) -> tuple[int, int]:
    r = resource.getrusage(who)
    return r.ru_minflt, r.ru_majflt


class PeriodStats:
    """Per-cycle timing of a fixed-rate loop (see the module docstring).

    Args:
        period_ns: nominal period [ns].
        window: samples kept for the percentiles of the diagnostics.
        keep_all: also keep every lateness value (for a run log; grows per cycle).
    """

    def __init__(self, period_ns: int, window: int = 1000, keep_all: bool = False) -> None:
        self.period_ns = period_ns
        self._late = array("d", bytes(8 * window))  # array: cheaper per item than numpy
        self._jit = array("d", bytes(8 * window))
        self._n = 0
        self._window = window
        self._last_start: int | None = None
        self._first_start: int | None = None
        self._last: int = 0
        self.overruns = 0
        self.skipped = 0
        self.wakeup = Histogram()
        self.period = Histogram(max_us=max(20_000, 4 * period_ns // 1000))
        self.compute = Histogram()
        self._faults0: tuple[int, int] | None = None
        self.loop_faults = (0, 0)  # page faults of the loop thread since its first cycle
        self.all_lateness_ns: array[int] | None = array("q") if keep_all else None
        self._lock = threading.Lock()

    def add(self, start_ns: int, deadline_ns: int) -> None:
        """Record one sample that started at ``start_ns`` for ``deadline_ns`` (steady clock)."""
        late = start_ns - deadline_ns
        with self._lock:
            i = self._n % self._window
            self._late[i] = late
            if self._last_start is not None:
                step = start_ns - self._last_start
                self._jit[i] = abs(step - self.period_ns)
                self.period.add(step)
            else:
                self._first_start = start_ns
                self._faults0 = _faults(resource.RUSAGE_SELF)
            self._last_start = start_ns
            self._last = start_ns
            self._n += 1
            self.wakeup.add(late)
            if late > self.period_ns:
                self.overruns += 1
        if self.all_lateness_ns is not None:
            self.all_lateness_ns.append(late)

    def add_compute(self, compute_ns: int) -> None:
        """Record the compute time of the latest cycle [ns]."""
        with self._lock:
            self.compute.add(compute_ns)

    def snapshot(self) -> TimingSnapshot:
        with self._lock:
            m = min(self._n, self._window)
            late = np.frombuffer(self._late)[:m] / 1e3
            jit = np.frombuffer(self._jit)[:m] / 1e3
            n, first, last = self._n, self._first_start, self._last
            wake, per, comp = self.wakeup.summary(), self.period.summary(), self.compute.summary()
            faults0, loop_faults = self._faults0, self.loop_faults
            on_time = 100.0 * (n - self.overruns) / n if n else math.nan
        if m == 0:
            return TimingSnapshot(0, 0.0, 0, 0, 0, 0, 0, 0, self.overruns, self.skipped)
        rate = (n - 1) / ((last - first) / 1e9) if first is not None and last > first else 0.0
        minflt, majflt = _faults(resource.RUSAGE_SELF)
        f0 = faults0 or (minflt, majflt)
        late50, late99, late100 = quantiles(late, (50.0, 99.0, 100.0))
        jit50, jit99, jit100 = quantiles(jit, (50.0, 99.0, 100.0))
        return TimingSnapshot(
            n, rate, late50, late99, late100, jit50, jit99, jit100, self.overruns, self.skipped,
            wakeup_min_us=wake["min"], wakeup_mean_us=wake["mean"], wakeup_p50_us=wake["p50"],
            wakeup_p99_us=wake["p99"], wakeup_max_us=wake["max"],
            period_min_us=per["min"], period_mean_us=per["mean"], period_p99_us=per["p99"],
            period_max_us=per["max"], compute_min_us=comp["min"],
            compute_mean_us=comp["mean"], compute_p99_us=comp["p99"],
            compute_max_us=comp["max"], on_time_pct=on_time,
            minor_faults=minflt - f0[0], major_faults=majflt - f0[1],
            loop_minor_faults=loop_faults[0], loop_major_faults=loop_faults[1])


def raise_own_priority(step: int = 1) -> int:
    """Under SCHED_FIFO, put the calling thread ``step`` above the rest of its process (so the
    deadline thread preempts its own executor and middleware threads, which it cannot at the
    same priority: a FIFO thread runs until it blocks).  Returns the new priority (0: not
    FIFO, unchanged)."""
    try:
        if os.sched_getscheduler(0) != os.SCHED_FIFO:
            return 0
        prio = min(os.sched_getparam(0).sched_priority + step, os.sched_get_priority_max(
            os.SCHED_FIFO))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    except OSError:
        return 0
    return prio


class DeadlineLoop:
    """Call ``tick(k, deadline_ns)`` at ``t0 + k * period_ns`` in a dedicated thread.

    ``tick`` returns False to end the loop.  ``deadline_ns`` is on the steady clock
    (``time.perf_counter_ns``); add :func:`wall_offset_ns` for a ROS stamp.

    Args:
        period_ns: sample period [ns].
        tick: the per-sample work; exceptions end the loop and are kept in ``error``.
        spin_ns: busy-wait before each deadline [ns] (covers the sleep's wake-up latency).
        max_behind: periods of backlog after which the loop skips ahead instead of catching up.
        stats: where the timing is recorded (a new :class:`PeriodStats` by default).
        freeze_gc: :func:`freeze_heap` when the loop starts (the start-up objects are then
            never scanned by the cyclic garbage collector).
    """

    def __init__(self, period_ns: int, tick: Callable[[int, int], bool], *,
                 spin_ns: int = 50_000, max_behind: int = 20, name: str = "deadline-loop",
                 stats: PeriodStats | None = None, freeze_gc: bool = True) -> None:
        self.period_ns = int(period_ns)
        self.tick = tick
        self.spin_ns = int(spin_ns)
        self.max_behind = max_behind
        self.stats = stats or PeriodStats(self.period_ns)
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._retime: int | None = None
        self.t0_ns = 0
        self.epoch = 0  # number of re-phasings applied (read by the tick)
        self.freeze_gc = freeze_gc

    def start(self) -> None:
        # The executor thread must get the GIL quickly when a message arrives while this
        # thread runs Python code (the default switch interval is 5 ms).
        sys.setswitchinterval(min(sys.getswitchinterval(), SWITCH_INTERVAL_S))
        if self.freeze_gc:
            freeze_heap()
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """Ask the loop to end and join its thread."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout_s)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def retime(self, t0_ns: int) -> None:
        """Re-phase the loop: the next deadlines are ``t0_ns + k * period`` with k from 0
        (``t0_ns`` on the steady clock, in the future)."""
        self._retime = int(t0_ns)

    def _run(self) -> None:
        set_timer_slack_ns(1)
        raise_own_priority()
        period, spin = self.period_ns, self.spin_ns
        clock, sleep = time.perf_counter_ns, time.sleep
        stats, tick = self.stats, self.tick
        thread_faults = _faults(resource.RUSAGE_THREAD)
        self.t0_ns = t0 = clock() + period
        k = 0
        try:
            while not self._stop.is_set():
                if self._retime is not None:
                    self.t0_ns = t0 = self._retime
                    self._retime = None
                    self.epoch += 1
                    k = 0
                deadline = t0 + k * period
                now = clock()
                if deadline - now > spin:
                    sleep((deadline - now - spin) * 1e-9)
                while clock() < deadline:
                    pass
                start = clock()
                stats.add(start, deadline)
                if not tick(k, deadline):
                    break
                end = clock()
                stats.add_compute(end - start)
                k += 1
                if not k & 127:
                    self._count_faults(thread_faults)
                behind = (end - (t0 + k * period)) // period
                if behind > self.max_behind:
                    stats.skipped += int(behind)
                    k += int(behind)
        except BaseException as err:  # the owner reports it (diagnostics, close)
            self.error = err
        finally:
            self._count_faults(thread_faults)

    def _count_faults(self, since: tuple[int, int]) -> None:
        minflt, majflt = _faults(resource.RUSAGE_THREAD)
        self.stats.loop_faults = (minflt - since[0], majflt - since[1])


def freeze_heap() -> None:
    """Collect once, then move every object alive to the garbage collector's permanent
    generation (``gc.freeze``): later collections scan only what the loop allocates."""
    gc.collect()
    gc.freeze()


def timing_status(name: str, hardware_id: str, snap: TimingSnapshot, nominal_hz: float,
                  extra: dict[str, str] | None = None, problems: list[str] | None = None
                  ) -> DiagnosticStatus:
    """A DiagnosticStatus with the loop's rate, jitter, overruns and any extra values.

    Level: ERROR if ``problems`` is not empty, WARN if the rate is more than 5 % off the
    nominal rate, else OK.
    """
    issues = list(problems or [])
    level = DiagnosticStatus.ERROR if issues else DiagnosticStatus.OK
    if not issues and snap.samples > 1 and abs(snap.rate_hz - nominal_hz) > 0.05 * nominal_hz:
        level = DiagnosticStatus.WARN
        issues.append(f"rate {snap.rate_hz:.1f} Hz, nominal {nominal_hz:g} Hz")
    values = {
        "rate_hz": f"{snap.rate_hz:.2f}", "nominal_rate_hz": f"{nominal_hz:g}",
        "samples": str(snap.samples),
        "lateness_p50_us": f"{snap.lateness_p50_us:.1f}",
        "lateness_p99_us": f"{snap.lateness_p99_us:.1f}",
        "lateness_max_us": f"{snap.lateness_max_us:.1f}",
        "period_jitter_p50_us": f"{snap.jitter_p50_us:.1f}",
        "period_jitter_p99_us": f"{snap.jitter_p99_us:.1f}",
        "period_jitter_max_us": f"{snap.jitter_max_us:.1f}",
        "overruns": str(snap.overruns), "skipped": str(snap.skipped),
        "on_time_pct": f"{snap.on_time_pct:.3f}",
        "wakeup_min_us": f"{snap.wakeup_min_us:.1f}",
        "wakeup_mean_us": f"{snap.wakeup_mean_us:.1f}",
        "wakeup_p99_us": f"{snap.wakeup_p99_us:.1f}",
        "wakeup_max_us": f"{snap.wakeup_max_us:.1f}",
        "period_min_us": f"{snap.period_min_us:.1f}",
        "period_mean_us": f"{snap.period_mean_us:.1f}",
        "period_max_us": f"{snap.period_max_us:.1f}",
        "compute_mean_us": f"{snap.compute_mean_us:.1f}",
        "compute_p99_us": f"{snap.compute_p99_us:.1f}",
        "compute_max_us": f"{snap.compute_max_us:.1f}",
        "minor_faults": str(snap.minor_faults), "major_faults": str(snap.major_faults),
        "loop_minor_faults": str(snap.loop_minor_faults),
        "loop_major_faults": str(snap.loop_major_faults),
        **(extra or {}),
    }
    return DiagnosticStatus(level=level, name=name, hardware_id=hardware_id,
                            message="; ".join(issues) if issues else "OK",
                            values=[KeyValue(key=k, value=v) for k, v in values.items()])


def steady_clock() -> Clock:
    """A steady ROS clock for wall-time timers (diagnostics) that ignore ``use_sim_time``."""
    return Clock(clock_type=ClockType.STEADY_TIME)
