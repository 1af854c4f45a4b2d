"""Active damping of the machine mode: band-limited machine-acceleration feedback.

The PI loop holds the stroke to the command; it leaves the lightly damped machine mode (M on the
membrane spring K_L, ~142 Hz) alone, and the delay of one sample makes velocity feedback on it
infeasible at 1 kHz (-131 deg at the mode).  A band-pass on the measured machine acceleration

    D(s) = gain * 2 zeta w_c s / (s^2 + 2 zeta w_c s + w_c^2)     (Tustin, prewarped at w_c)

is zero at DC (the isolation at 5-20 Hz, where the acceleration is small anyway, is untouched)
and its centre and width set the phase it adds at the mode.  Behind it a second-order shaping
section (unity gain at DC; identity while its zeros equal its poles, the default)

    H(s) = (s^2 / w_z^2 + 2 zeta_z s / w_z + 1) / (s^2 / w_p^2 + 2 zeta_p s / w_p + 1)

(Tustin prewarped at w_p) shapes the phase and gain between the mode and the sample delay's
limit: one band-pass alone cannot add the phase the mode needs (the valve at 200 Hz and 1.5
samples of delay lag ~130 deg at 142 Hz) without raising the loop gain above the mode, where
min |1 + L| binds.  The output is subtracted from the PID output (``u_v = PID - D H a_m``,
clamped to the output limit).  ``hydro-iso tune --active-damping`` designs gain, centre, width
and the section together with the PI for the worst case over the uncertainty set.

The machine accelerometer is emulated by the plant node (``/machine/imu``, the same sensor model
as the ground's: gain error, bandwidth, noise; :class:`MachineAccelParams`), from the exact
acceleration of the plant state (:func:`machine_accel`).
"""

from __future__ import annotations

import math

import numpy as np

from hydro_iso.core.control import Biquad, Poly, tustin_biquad
from hydro_iso.core.params import ControllerParams, PlantParams
from hydro_iso.core.params import MachineAccelParams as MachineAccelParams  # the schema's
from hydro_iso.core.plant import PlantOutput


def machine_accel(prm: PlantParams, out: PlantOutput) -> float:
    """Absolute machine acceleration [m/s^2] at the sample instant, from Newton on the machine
    (Eq. 10): (A_p P_L - K_L y - (C + B) y') / M with y the stroke.  Exact for both plant
    models away from the end stops (their contact force is not included)."""
    return (out.force_n - prm.load_stiffness_n_per_m * out.stroke_m
            - prm.total_damping_n_s_per_m * out.stroke_velocity_m_s) / prm.mass_kg


def enabled(ctrl: ControllerParams | None) -> bool:
    """True if ``ctrl`` feeds back the machine acceleration (needs ``/machine/imu``)."""
    return ctrl is not None and ctrl.damping_gain_v_per_m_s2 != 0.0


def _bandpass(ctrl: ControllerParams, dt_s: float) -> Biquad:
    w = 2.0 * math.pi * ctrl.damping_hz
    bw = 2.0 * ctrl.damping_ratio * w
    return tustin_biquad((0.0, bw, 0.0), (1.0, bw, w * w), dt_s, w)


def _shaping(ctrl: ControllerParams, dt_s: float) -> Biquad | None:
    """The shaping section, None while it is the identity (zeros = poles)."""
    if (ctrl.damping_zero_hz, ctrl.damping_zero_ratio) == (ctrl.damping_pole_hz,
                                                           ctrl.damping_pole_ratio):
        return None
    wz, wp = 2.0 * math.pi * ctrl.damping_zero_hz, 2.0 * math.pi * ctrl.damping_pole_hz
    r = (wp / wz) ** 2
    return tustin_biquad((r, 2.0 * ctrl.damping_zero_ratio * wp * wp / wz, wp * wp),
                         (1.0, 2.0 * ctrl.damping_pole_ratio * wp, wp * wp), dt_s, wp)


def _sections(ctrl: ControllerParams, dt_s: float) -> list[Biquad]:
    shaping = _shaping(ctrl, dt_s)
    return [_bandpass(ctrl, dt_s)] + ([] if shaping is None else [shaping])


_FILTER_FIELDS = ("damping_hz", "damping_ratio", "damping_zero_hz", "damping_zero_ratio",
                  "damping_pole_hz", "damping_pole_ratio")


class MachineDamping:
    """``update(a_m)`` -> the volts to subtract from the PID output (see the module docstring):
    the band-pass and the shaping section in cascade, times the gain."""

    def __init__(self, ctrl: ControllerParams, dt_s: float) -> None:
        self.dt_s = dt_s
        self.ctrl = ctrl
        self.sections = _sections(ctrl, dt_s)
        self.last_v = 0.0

    def update(self, accel_m_s2: float) -> float:
        y = accel_m_s2
        for section in self.sections:
            y = section.update(y)
        self.last_v = self.ctrl.damping_gain_v_per_m_s2 * y
        return self.last_v

    def set_params(self, ctrl: ControllerParams) -> None:
        """Live change: a new gain acts at once (the band-pass output is zero-mean, so there is
        no offset to absorb); a new centre, width or shaping section restarts the filter from
        rest."""
        if any(getattr(ctrl, k) != getattr(self.ctrl, k) for k in _FILTER_FIELDS):
            self.sections = _sections(ctrl, self.dt_s)
        self.ctrl = ctrl

    def reset(self) -> None:
        for section in self.sections:
            section.reset()
        self.last_v = 0.0


def damping_tf(ctrl: ControllerParams, dt_s: float) -> tuple[Poly, Poly]:
    """D(z) H(z) of :class:`MachineDamping` as z^-1 polynomials (gain included; zero when
    off): the product of its sections."""
    b: Poly = np.array([ctrl.damping_gain_v_per_m_s2])
    a: Poly = np.array([1.0])
    for section in _sections(ctrl, dt_s):
        sb, sa = section.polys()
        b, a = np.convolve(b, sb), np.convolve(a, sa)
    return b, a
