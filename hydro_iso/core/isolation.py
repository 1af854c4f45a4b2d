"""Isolation, the one definition (the paper's "isolates ground motion by up to 80 %", Sections
5.1-5.2)::

    isolation_pct = 100 * (1 - RMS_ac(x_controlled) / RMS_ac(x_reference))

``RMS_ac`` is the RMS after removing the mean (a static offset such as the machine's sag on its
mounts is not vibration).  100 % means a still machine, 0 % as much motion as the reference,
negative values amplification.  Used by the offline summary
(:func:`hydro_iso.core.loop.summarize`), the bag analysis (:mod:`hydro_iso.analysis.isolation`)
and the fault scenarios' windows (:mod:`hydro_iso.testing.evidence`).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt


def ac_rms(x: npt.ArrayLike) -> float:
    """RMS of ``x`` after removing its mean (same unit as ``x``); NaN for no samples."""
    a = np.asarray(x, dtype=np.float64)
    return float(np.sqrt(np.mean((a - a.mean()) ** 2))) if a.size else math.nan


def isolation_pct_from_rms(rms_controlled: float, rms_reference: float) -> float:
    """``100 * (1 - rms_controlled / rms_reference)`` [%]; NaN unless ``rms_reference > 0``."""
    return 100.0 * (1.0 - rms_controlled / rms_reference) if rms_reference > 0 else math.nan
