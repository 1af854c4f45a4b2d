"""Active damping of the machine mode: band-limited machine-acceleration feedback.

The PI loop holds the stroke to the command; it leaves the lightly damped machine mode (M on the
membrane spring K_L, ~142 Hz) alone, and the delay of one sample makes velocity feedback on it
infeasible at 1 kHz (-131 deg at the mode).  A band-pass on the measured machine acceleration

    D(s) = gain * 2 zeta w_c s / (s^2 + 2 zeta w_c s + w_c^2)     (Tustin, prewarped at w_c)

is zero at DC (the isolation at 5-20 Hz, where the acceleration is small anyway, is untouched)
and its centre and width set the phase it adds at the mode; its output is subtracted from the
PID output (``u_v = PID - D a_m``, clamped to the output limit).  ``hydro-iso tune
--active-damping`` designs gain, centre and width together with the PI for the worst case over
the uncertainty set.

The machine accelerometer is emulated by the plant node (``/machine/imu``, the same sensor model
as the ground's: gain error, bandwidth, noise; :class:`MachineAccelParams`), from the exact
acceleration of the plant state (:func:`machine_accel`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hydro_iso.core.control import Biquad, Poly, tustin_biquad
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams, Validated, p
from hydro_iso.core.plant import PlantOutput


def machine_accel(prm: PlantParams, out: PlantOutput) -> float:
    """Absolute machine acceleration [m/s^2] at the sample instant, from Newton on the machine
    (Eq. 10): (A_p P_L - K_L y - (C + B) y') / M with y the stroke.  Exact for both plant
    models away from the end stops (their contact force is not included)."""
    return (out.force_n - prm.load_stiffness_n_per_m * out.stroke_m
            - prm.total_damping_n_s_per_m * out.stroke_velocity_m_s) / prm.mass_kg


@dataclass(frozen=True)
class MachineAccelParams(Validated):
    """The emulated machine accelerometer (plant node): the ground sensor's model options."""

    machine_accel_sensitivity: float = p(1.0, "1", "machine accelerometer gain error (1 = "
                                         "ideal)", 0.0, 10.0, lo_open=True)
    machine_accel_noise_m_s2: float = p(0.0, "m/s^2", "machine accelerometer white noise RMS "
                                        "per sample", 0.0, 100.0)
    machine_accel_bandwidth_hz: float = p(0.0, "Hz", "second-order machine accelerometer "
                                          "bandwidth (0 = ideal)", 0.0, 1e5)
    machine_accel_seed: float = p(2.0, "1", "machine accelerometer noise seed", 0.0, 2**31)

    def sensor(self) -> SensorParams:
        """As :class:`SensorParams` for :class:`~hydro_iso.core.control.Accelerometer`."""
        return SensorParams(accel_sensitivity=self.machine_accel_sensitivity,
                            accel_noise_m_s2=self.machine_accel_noise_m_s2,
                            accel_bandwidth_hz=self.machine_accel_bandwidth_hz,
                            seed=self.machine_accel_seed)


def enabled(ctrl: ControllerParams | None) -> bool:
    """True if ``ctrl`` feeds back the machine acceleration (needs ``/machine/imu``)."""
    return ctrl is not None and ctrl.damping_gain_v_per_m_s2 != 0.0


def _bandpass(ctrl: ControllerParams, dt_s: float) -> Biquad:
    w = 2.0 * math.pi * ctrl.damping_hz
    bw = 2.0 * ctrl.damping_ratio * w
    return tustin_biquad((0.0, bw, 0.0), (1.0, bw, w * w), dt_s, w)


class MachineDamping:
    """``update(a_m)`` -> the volts to subtract from the PID output (see the module docstring).
    """

    def __init__(self, ctrl: ControllerParams, dt_s: float) -> None:
        self.dt_s = dt_s
        self.ctrl = ctrl
        self.filter = _bandpass(ctrl, dt_s)
        self.last_v = 0.0

    def update(self, accel_m_s2: float) -> float:
        self.last_v = self.ctrl.damping_gain_v_per_m_s2 * self.filter.update(accel_m_s2)
        return self.last_v

    def set_params(self, ctrl: ControllerParams) -> None:
        """Live change: a new gain acts at once (the band-pass output is zero-mean, so there is
        no offset to absorb); a new centre or width restarts the filter from rest."""
        if (ctrl.damping_hz, ctrl.damping_ratio) != (self.ctrl.damping_hz,
                                                     self.ctrl.damping_ratio):
            self.filter = _bandpass(ctrl, self.dt_s)
        self.ctrl = ctrl

    def reset(self) -> None:
        self.filter.reset()
        self.last_v = 0.0


def damping_tf(ctrl: ControllerParams, dt_s: float) -> tuple[Poly, Poly]:
    """D(z) of :class:`MachineDamping` as z^-1 polynomials (gain included; zero when off)."""
    b, a = _bandpass(ctrl, dt_s).polys()
    out_b: Poly = ctrl.damping_gain_v_per_m_s2 * b
    return out_b, np.asarray(a, dtype=float)
