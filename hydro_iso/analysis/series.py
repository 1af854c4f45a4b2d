"""Recorded topics as plain arrays, and their alignment onto one uniform time grid.

:class:`Signals` is what :func:`hydro_iso.bag.signals.load_signals` returns, but it is defined
here, in terms of numpy arrays only, so that the analysis serves bags and offline runs alike and
never imports a bag library.  Times are int nanoseconds (``*_ns``); values are SI with the unit
in the field name.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hydro_iso.core.arrays import FloatArray

IntArray = npt.NDArray[np.int64]


class SeriesError(ValueError):
    """Arrays that cannot be analysed (too short, no overlap, non-increasing time)."""


@dataclass(frozen=True)
class JointSeries:
    """One joint of a ``sensor_msgs/JointState`` topic.

    Attributes:
        topic: topic name, e.g. ``/sim/ground``.
        log_time_ns: bag log (receive) time of each message [int ns].
        stamp_ns: ``header.stamp`` of each message [int ns].
        position_m: joint position [m] (stroke for ``actuator``, absolute for ground/machine).
        velocity_m_s: joint velocity [m/s]; NaN where the message carried none.
        effort: joint effort; [N] for ``actuator``, [m/s^2] for ``ground``; NaN if absent.
    """

    topic: str
    log_time_ns: IntArray
    stamp_ns: IntArray
    position_m: FloatArray
    velocity_m_s: FloatArray
    effort: FloatArray

    def __len__(self) -> int:
        return int(self.log_time_ns.size)


@dataclass(frozen=True)
class ScalarSeries:
    """One scalar per message (a valve current, a pressure, an acceleration).

    Attributes:
        topic: topic name.
        unit: unit of ``value`` ("A", "Pa", "m/s^2").
        log_time_ns: bag log (receive) time [int ns].
        stamp_ns: ``header.stamp`` [int ns], or None for messages without a header.
        value: the scalar [``unit``].
    """

    topic: str
    unit: str
    log_time_ns: IntArray
    stamp_ns: IntArray | None
    value: FloatArray

    def __len__(self) -> int:
        return int(self.log_time_ns.size)


@dataclass(frozen=True)
class Signals:
    """Everything the analysis reads from one run.

    ``ground`` (``/sim/ground``) and ``machine`` (``/sim/machine``) are required; every other
    topic is optional and None when the run did not record it.
    """

    source: str
    ground: JointSeries
    machine: JointSeries
    actuator: JointSeries | None = None
    valve_current_a: ScalarSeries | None = None
    pressure_a_pa: ScalarSeries | None = None
    pressure_b_pa: ScalarSeries | None = None
    ground_accel_m_s2: ScalarSeries | None = None


def sample_time_ns(stamp_ns: IntArray | None, log_time_ns: IntArray) -> IntArray:
    """Sample times of a series [int ns]: the header stamps, unless they are missing or all zero.

    A publisher that leaves ``header.stamp`` at zero still gets a usable time axis from the bag
    log times.
    """
    if stamp_ns is None or stamp_ns.size == 0 or not np.any(stamp_ns):
        return log_time_ns
    return stamp_ns


@dataclass(frozen=True)
class Aligned:
    """Ground, machine and stroke resampled onto one uniform grid.

    Attributes:
        t_s: time since the first ground sample [s], uniform at ``fs_hz``.
        fs_hz: sample rate of the grid [Hz] (the median ``/sim/ground`` rate).
        t0_ns: the instant ``t_s == 0`` in the stamp clock [int ns].
        ground_m: ground displacement [m].
        machine_m: absolute machine displacement [m].
        stroke_m: actuator stroke x_machine - x_ground [m]: ``/joint_states`` position when
            recorded, else computed from machine and ground.
        stroke_measured: True when ``stroke_m`` comes from ``/joint_states``.
    """

    t_s: FloatArray
    fs_hz: float
    t0_ns: int
    ground_m: FloatArray
    machine_m: FloatArray
    stroke_m: FloatArray
    stroke_measured: bool


def _sorted_unique(t_ns: IntArray, y: FloatArray, topic: str) -> tuple[IntArray, FloatArray]:
    order = np.argsort(t_ns, kind="stable")
    t_sorted, y_sorted = t_ns[order], y[order]
    keep = np.concatenate(([True], np.diff(t_sorted) > 0))
    if int(np.count_nonzero(keep)) < 2:
        raise SeriesError(f"{topic}: fewer than 2 distinct sample times")
    return t_sorted[keep], y_sorted[keep]


def align(signals: Signals) -> Aligned:
    """Resample ground, machine and stroke onto a uniform grid over their common time span.

    The grid rate is the median sample rate of ``/sim/ground``; values are linearly
    interpolated at the grid instants (exact when all topics share the ground stamps, as the
    lockstep loop does).

    Raises:
        SeriesError: if a series has fewer than 2 samples or the series do not overlap.
    """
    g_t, g_x = _sorted_unique(
        sample_time_ns(signals.ground.stamp_ns, signals.ground.log_time_ns),
        signals.ground.position_m, signals.ground.topic,
    )
    m_t, m_x = _sorted_unique(
        sample_time_ns(signals.machine.stamp_ns, signals.machine.log_time_ns),
        signals.machine.position_m, signals.machine.topic,
    )
    a_t: IntArray | None = None
    a_x: FloatArray | None = None
    if signals.actuator is not None and len(signals.actuator) >= 2:
        a_t, a_x = _sorted_unique(
            sample_time_ns(signals.actuator.stamp_ns, signals.actuator.log_time_ns),
            signals.actuator.position_m, signals.actuator.topic,
        )
    period_ns = float(np.median(np.diff(g_t)))
    start = max(int(g_t[0]), int(m_t[0]), int(a_t[0]) if a_t is not None else int(g_t[0]))
    stop = min(int(g_t[-1]), int(m_t[-1]), int(a_t[-1]) if a_t is not None else int(g_t[-1]))
    if stop - start < period_ns:
        raise SeriesError(
            f"{signals.ground.topic} and {signals.machine.topic} do not overlap in time"
        )
    n = int(np.floor((stop - start) / period_ns + 1e-9)) + 1
    grid_rel_ns = np.arange(n, dtype=np.float64) * period_ns
    t0 = int(g_t[0])
    grid_ns = start - t0 + grid_rel_ns  # relative to the first ground sample

    def on_grid(t_ns: IntArray, y: FloatArray) -> FloatArray:
        return np.interp(grid_ns, (t_ns - t0).astype(np.float64), y)

    ground = on_grid(g_t, g_x)
    machine = on_grid(m_t, m_x)
    if a_t is not None and a_x is not None:
        stroke, measured = on_grid(a_t, a_x), True
    else:
        stroke, measured = machine - ground, False
    return Aligned(
        t_s=grid_ns * 1e-9, fs_hz=1e9 / period_ns, t0_ns=t0, ground_m=ground,
        machine_m=machine, stroke_m=stroke, stroke_measured=measured,
    )


def time_s(signals: Signals, series: JointSeries | ScalarSeries, t0_ns: int) -> FloatArray:
    """Sample times of ``series`` in seconds since ``t0_ns`` (stamp clock).

    Series with header stamps use them.  A series without (``/valve/commands``) is placed at
    its log time minus the median ``/sim/ground`` latency (log time - stamp), which also
    bridges a recorder whose clock differs from the publishers' (wall vs sim time).
    """
    if series.stamp_ns is not None and np.any(series.stamp_ns):
        return (series.stamp_ns - t0_ns).astype(np.float64) * 1e-9
    g = signals.ground
    offset = int(np.median(g.log_time_ns - sample_time_ns(g.stamp_ns, g.log_time_ns)))
    return (series.log_time_ns - offset - t0_ns).astype(np.float64) * 1e-9
