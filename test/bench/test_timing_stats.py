"""Loop statistics of :mod:`hydro_iso.nodes.timing` on synthetic cycles (no clock involved)."""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest

from hydro_iso.nodes.timing import Histogram, PeriodStats

MS = 1_000_000


def test_histogram_matches_numpy_within_one_bin() -> None:
    values = np.random.default_rng(3).integers(-5_000, 800_000, 20_000)
    h = Histogram()
    for v in values:
        h.add(int(v))
    s = h.summary()
    assert s["min"] == values.min() / 1e3 and s["max"] == values.max() / 1e3
    assert s["mean"] == pytest.approx(values.mean() / 1e3, rel=1e-12)
    for q in (50, 99):
        assert abs(h.percentile_us(q) - np.percentile(values / 1e3, q)) <= 1.0 + 1e-9, q


def test_histogram_overflow_reports_the_exact_max_and_empty_is_nan() -> None:
    h = Histogram(max_us=100)
    assert math.isnan(h.summary()["p99"])
    for v in (10_000, 20_000, 5_000_000):
        h.add(v)
    assert h.percentile_us(100) == 5000.0
    assert h.summary()["p50"] == 21.0  # upper edge of the bin [20, 21) us


def test_period_stats_on_time_overruns_period_and_compute() -> None:
    stats = PeriodStats(MS, window=100)
    late = [5_000] * 990 + [1_500_000] * 10  # 10 wakeups later than one period
    for k, lat in enumerate(late):
        stats.add(k * MS + lat, k * MS)
        stats.add_compute(40_000)
    snap = stats.snapshot()
    assert snap.samples == 1000 and snap.overruns == 10
    assert snap.on_time_pct == pytest.approx(99.0)
    assert snap.wakeup_min_us == 5.0 and snap.wakeup_max_us == 1500.0
    assert snap.wakeup_p50_us == 6.0  # upper edge of its 1 us bin
    assert snap.period_min_us == 1000.0 and snap.period_max_us == 1000.0 + 1495.0
    assert snap.compute_mean_us == 40.0 and snap.compute_max_us == 40.0
    assert snap.lateness_max_us == 1500.0  # the window (last 100) holds the late ones
    assert "on time 99.000 %" in snap.summary_line()


def test_period_stats_do_not_grow_per_cycle() -> None:
    stats = PeriodStats(MS, window=100)
    for k in range(2000):  # warm up
        stats.add(k * MS + 7_000, k * MS)
        stats.add_compute(30_000)
    tracemalloc.start()
    before = tracemalloc.get_traced_memory()[0]
    for k in range(2000, 52_000):
        stats.add(k * MS + 7_000, k * MS)
        stats.add_compute(30_000)
    grown = tracemalloc.get_traced_memory()[0] - before
    tracemalloc.stop()
    assert grown < 10_000, f"{grown} bytes after 50 000 cycles"


def test_quantiles_equal_numpy_percentile() -> None:
    from hydro_iso.nodes.timing import quantiles

    rng = np.random.default_rng(7)
    for n in (1, 2, 3, 10, 999, 1000):
        v = rng.normal(size=n) * 1e3
        qs = (0.0, 1.0, 50.0, 99.0, 99.9, 100.0)
        assert quantiles(v, qs) == pytest.approx([float(np.percentile(v, q)) for q in qs],
                                                 rel=1e-12, abs=1e-9)
    assert all(math.isnan(x) for x in quantiles([], (50.0, 99.0)))
    h = Histogram()
    for v in (1000, 2000, 3000):
        h.add(v)
    assert h.percentiles_us((50.0, 99.0)) == [h.percentile_us(50.0), h.percentile_us(99.0)]
