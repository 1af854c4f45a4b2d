"""Isolation: how much of the reference motion the controlled machine still shows.

Definition (the paper's "isolates ground motion by up to 80 %", Sections 5.1-5.2)::

    isolation_pct = 100 * (1 - RMS_ac(x_controlled) / RMS_ac(x_reference))

over the steady-state window ``t >= t_start_s``, where ``RMS_ac`` is the RMS after removing
the window mean (a static offset such as the machine's sag on its mounts is not vibration).
The reference is the uncontrolled machine motion when it is available (same ground input,
controller off: the paper's Figs. 6-7 compare against it), else the ground motion.  100 %
means a still machine, 0 % as much motion as the reference, negative values amplification.
Phase does not enter: a machine moving at 20 % of the reference amplitude, in or out of phase,
is 80 % isolated.  The formula itself is :mod:`hydro_iso.core.isolation` (one definition, also
used by the offline summary); this module adds the window, the checks and the reference label.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from hydro_iso.analysis.series import SeriesError
from hydro_iso.core.arrays import FloatArray
from hydro_iso.core.isolation import ac_rms, isolation_pct_from_rms

__all__ = ["Isolation", "ac_rms", "isolation", "isolation_pct"]


@dataclass(frozen=True)
class Isolation:
    """Steady-state isolation of a controlled motion against a reference.

    Attributes:
        isolation_pct: 100 * (1 - rms_controlled_m / rms_reference_m) [%].
        rms_controlled_m: AC RMS of the controlled machine displacement [m].
        rms_reference_m: AC RMS of the reference displacement [m].
        reference: what the reference is: "uncontrolled" or "ground".
        t_start_s: start of the steady-state window [s].
        n_samples: samples in the window.
    """

    isolation_pct: float
    rms_controlled_m: float
    rms_reference_m: float
    reference: str
    t_start_s: float
    n_samples: int

    def to_json(self) -> dict[str, float | int | str]:
        return {
            "isolation_pct": self.isolation_pct,
            "rms_controlled_m": self.rms_controlled_m,
            "rms_reference_m": self.rms_reference_m,
            "reference": self.reference,
            "t_start_s": self.t_start_s,
            "n_samples": self.n_samples,
        }


def isolation(
    controlled_m: npt.ArrayLike,
    reference_m: npt.ArrayLike,
    t_s: npt.ArrayLike,
    t_start_s: float,
    *,
    reference: str = "ground",
) -> Isolation:
    """Steady-state isolation of ``controlled_m`` against ``reference_m``.

    Args:
        controlled_m: controlled (isolated) machine displacement [m], sampled at ``t_s``.
        reference_m: uncontrolled machine or ground displacement [m], sampled at ``t_s``.
        t_s: sample times [s].
        t_start_s: the window starts at the first sample with ``t_s >= t_start_s`` [s].
        reference: label of the reference, "uncontrolled" or "ground".

    Raises:
        SeriesError: on arrays of different lengths, fewer than 2 samples in the window, or a
            reference with zero AC RMS.
    """
    c = np.asarray(controlled_m, dtype=np.float64)
    r = np.asarray(reference_m, dtype=np.float64)
    t: FloatArray = np.asarray(t_s, dtype=np.float64)
    if not c.shape == r.shape == t.shape:
        raise SeriesError(
            f"controlled {c.shape}, reference {r.shape} and t {t.shape} differ in shape"
        )
    window = t >= t_start_s
    n = int(np.count_nonzero(window))
    if n < 2:
        raise SeriesError(f"fewer than 2 samples at t >= {t_start_s} s")
    rms_c, rms_r = ac_rms(c[window]), ac_rms(r[window])
    if rms_r == 0.0:
        raise SeriesError("the reference motion has zero RMS in the window")
    return Isolation(
        isolation_pct=isolation_pct_from_rms(rms_c, rms_r), rms_controlled_m=rms_c,
        rms_reference_m=rms_r, reference=reference, t_start_s=float(t_start_s), n_samples=n,
    )


def isolation_pct(
    controlled_m: npt.ArrayLike, reference_m: npt.ArrayLike, t_s: npt.ArrayLike,
    t_start_s: float,
) -> float:
    """``100 * (1 - RMS_ac(controlled) / RMS_ac(reference))`` over ``t_s >= t_start_s`` [%].

    See the module docstring for the definition; :func:`isolation` returns the RMS values too.
    """
    return isolation(controlled_m, reference_m, t_s, t_start_s).isolation_pct
