"""Recorded ground motion: sampled series played back as a :class:`GroundMotion`.

A run recorded to a bag holds the true ground motion (``/sim/ground``: displacement, velocity,
acceleration) and the accelerometer's output (``/ground/imu``) per sample.  :class:`RecordedGround`
holds both series on their own time axes (motion time: seconds since sample 0 of the recorded
run) and evaluates them at any instant, so a new run (offline, lockstep or realtime) can be driven
by the same ground samples:

* displacement: cubic Hermite interpolant of the sampled displacement and velocity; velocity:
  cubic Hermite of the sampled velocity and acceleration; acceleration and the accelerometer
  output: linear.  At the recorded instants every value is the recorded sample itself (times are
  compared in integer nanoseconds, so ``k / rate_hz`` hits the sample ``k`` exactly).
* outside the recorded span the ground rests at the edge displacement (velocity and acceleration
  zero, accelerometer output zero).

Only numpy: building one from a bag is :func:`hydro_iso.bag.ground.load_recorded_ground`'s job.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hydro_iso.core.arrays import FloatArray
from hydro_iso.core.ground import GroundMotion, GroundSpecError


def _empty() -> FloatArray:
    return np.zeros(0)


def _empty_ns() -> np.ndarray:
    return np.zeros(0, dtype=np.int64)


def _locate(t_ns: np.ndarray, at_ns: np.ndarray) -> tuple[np.ndarray, FloatArray, FloatArray,
                                                           np.ndarray]:
    """(left index, fraction s in [0, 1), interval length [s], inside mask) of ``at_ns``."""
    i = np.clip(np.searchsorted(t_ns, at_ns, side="right") - 1, 0, max(len(t_ns) - 2, 0))
    h_ns = (t_ns[i + 1] - t_ns[i]) if len(t_ns) > 1 else np.ones_like(at_ns)
    s = (at_ns - t_ns[i]) / h_ns
    inside = (at_ns >= t_ns[0]) & (at_ns <= t_ns[-1])
    return i, s, h_ns * 1e-9, inside


def _hermite(y: FloatArray, dy: FloatArray, i: np.ndarray, s: FloatArray,
             h_s: FloatArray) -> FloatArray:
    """Cubic Hermite interpolant of samples ``y`` with derivatives ``dy`` (exact at s = 0, 1)."""
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    out: FloatArray = (h00 * y[i] + h10 * h_s * dy[i] + h01 * y[i + 1] + h11 * h_s * dy[i + 1])
    return out


@dataclass(frozen=True, eq=False)
class RecordedGround(GroundMotion):
    """Sampled ground motion (see the module docstring); a :class:`GroundMotion` with no parts.

    Attributes:
        t_ns: motion time of each ground sample [int ns], strictly increasing.
        x_m, v_m_s, a_m_s2: the sampled displacement [m], velocity [m/s], acceleration [m/s^2].
        imu_t_ns: motion time of each accelerometer sample [int ns], strictly increasing.
        imu_m_s2: the accelerometer's output [m/s^2].
        source: where the samples came from (a bag path), for messages.
    """

    t_ns: np.ndarray = field(default_factory=_empty_ns)
    x_m: FloatArray = field(default_factory=_empty)
    v_m_s: FloatArray = field(default_factory=_empty)
    a_m_s2: FloatArray = field(default_factory=_empty)
    imu_t_ns: np.ndarray = field(default_factory=_empty_ns)
    imu_m_s2: FloatArray = field(default_factory=_empty)
    source: str = ""

    def __post_init__(self) -> None:
        n = len(self.t_ns)
        if n < 2 or not (len(self.x_m) == len(self.v_m_s) == len(self.a_m_s2) == n):
            raise GroundSpecError(f"{self.source}: a recorded ground needs >= 2 samples of "
                                  "equal-length displacement, velocity and acceleration")
        if len(self.imu_t_ns) < 2 or len(self.imu_t_ns) != len(self.imu_m_s2):
            raise GroundSpecError(f"{self.source}: a recorded ground needs >= 2 accelerometer "
                                  "samples")
        for name, t in (("ground", self.t_ns), ("accelerometer", self.imu_t_ns)):
            if np.any(np.diff(t) <= 0):
                raise GroundSpecError(f"{self.source}: {name} sample times must increase")
        for arr in (self.x_m, self.v_m_s, self.a_m_s2, self.imu_m_s2):
            if not np.all(np.isfinite(arr)):
                raise GroundSpecError(f"{self.source}: recorded ground has non-finite values")

    @property
    def end_s(self) -> float:
        """Motion time of the last ground sample [s]: the longest run it can drive."""
        return float(min(self.t_ns[-1], self.imu_t_ns[-1])) * 1e-9

    @staticmethod
    def _ns(t_s: FloatArray | float) -> np.ndarray:
        return np.round(np.atleast_1d(np.asarray(t_s, dtype=float)) * 1e9).astype(np.int64)

    def evaluate(self, t_s: FloatArray | float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Displacement [m], velocity [m/s], acceleration [m/s^2] at the times ``t_s`` [s]."""
        at = self._ns(t_s)
        i, s, h, inside = _locate(self.t_ns, at)
        x = _hermite(self.x_m, self.v_m_s, i, s, h)
        v = _hermite(self.v_m_s, self.a_m_s2, i, s, h)
        a = (1.0 - s) * self.a_m_s2[i] + s * self.a_m_s2[i + 1]  # exact at s = 0 and 1
        x = np.where(inside, x, np.where(at < self.t_ns[0], self.x_m[0], self.x_m[-1]))
        return x, np.where(inside, v, 0.0), np.where(inside, a, 0.0)

    def accelerometer(self, t_s: FloatArray | float) -> FloatArray:
        """The recorded accelerometer output [m/s^2] at ``t_s`` [s] (linear in between)."""
        at = self._ns(t_s)
        i, s, _, inside = _locate(self.imu_t_ns, at)
        y = self.imu_m_s2
        out: FloatArray = np.where(inside, (1.0 - s) * y[i] + s * y[i + 1], 0.0)
        return out

    def zero(self) -> bool:
        return not bool(np.any(self.x_m) or np.any(self.a_m_s2))
