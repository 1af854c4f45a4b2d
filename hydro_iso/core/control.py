"""Sensors and control at the sample rate: accelerometer, command generator, discrete PID.

Signal chain (units as in docs/physics.md):
  ground acceleration [m/s^2] -> accelerometer -> command generator (double integration with a
  drift-suppressing high-pass) -> estimated ground displacement [m] -> command
  u_c = -K_tp * x_g_hat [V] (the stroke that cancels the ground motion, in transducer volts);
  stroke [m] -> transducer -> feedback u_f = K_tp * stroke [V]; error u_e = u_c - u_f [V];
  PID (Eq. 16) + feedforward -> u_v [V] (the valve driver's +-10 V input) -> current [A].

Every block is a discrete LTI filter while unsaturated; :func:`controller_tf` gives the same
filters as polynomials for the frequency-domain analysis, so analysis and simulation cannot drift.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hydro_iso.core.params import ControllerParams, SensorParams

Poly = np.ndarray  # coefficients in powers of z^-1: b[0] + b[1] z^-1 + ...


@dataclass
class Biquad:
    """Direct-form-II-transposed second-order section y = (b0 + b1 z^-1 + b2 z^-2)/(1 + a1 .. )."""

    b: tuple[float, float, float]
    a: tuple[float, float]  # a1, a2
    s1: float = 0.0
    s2: float = 0.0

    def update(self, x: float) -> float:
        b0, b1, b2 = self.b
        a1, a2 = self.a
        y = b0 * x + self.s1
        self.s1 = b1 * x - a1 * y + self.s2
        self.s2 = b2 * x - a2 * y
        return y

    def settle(self, x: float) -> None:
        """Set the state to the steady state for a constant input ``x``."""
        b0, b1, b2 = self.b
        a1, a2 = self.a
        den = 1.0 + a1 + a2
        y = x * (b0 + b1 + b2) / den if abs(den) > 1e-300 else 0.0
        self.s2 = b2 * x - a2 * y
        self.s1 = b1 * x - a1 * y + self.s2

    def reset(self) -> None:
        self.s1 = self.s2 = 0.0

    def polys(self) -> tuple[Poly, Poly]:
        return np.array(self.b), np.array([1.0, *self.a])


def tustin_biquad(num: tuple[float, float, float], den: tuple[float, float, float],
                  dt_s: float, prewarp_rad_s: float = 0.0) -> Biquad:
    """Bilinear transform of (n0 s^2 + n1 s + n2) / (d0 s^2 + d1 s + d2), optionally prewarped."""
    k = 2.0 / dt_s
    if prewarp_rad_s > 0.0:
        k = prewarp_rad_s / math.tan(prewarp_rad_s * dt_s / 2.0)
    n0, n1, n2 = num
    d0, d1, d2 = den
    bz = (n0 * k * k + n1 * k + n2, 2.0 * (n2 - n0 * k * k), n0 * k * k - n1 * k + n2)
    az = (d0 * k * k + d1 * k + d2, 2.0 * (d2 - d0 * k * k), d0 * k * k - d1 * k + d2)
    a0 = az[0]
    return Biquad((bz[0] / a0, bz[1] / a0, bz[2] / a0), (az[1] / a0, az[2] / a0))


def identity() -> Biquad:
    return Biquad((1.0, 0.0, 0.0), (0.0, 0.0))


class Accelerometer:
    """Gain error, optional second-order bandwidth (Butterworth) and white noise; ideal default."""

    def __init__(self, params: SensorParams, dt_s: float) -> None:
        self.params = params
        self.dt_s = dt_s
        bw = params.accel_bandwidth_hz
        if bw > 0.0:
            w = 2.0 * math.pi * bw
            self.filter = tustin_biquad((0.0, 0.0, w * w), (1.0, math.sqrt(2.0) * w, w * w), dt_s,
                                        w)
        else:
            self.filter = identity()
        self._rng = np.random.default_rng(int(params.seed))

    def update(self, accel_m_s2: float) -> float:
        y = self.params.accel_sensitivity * self.filter.update(accel_m_s2)
        if self.params.accel_noise_m_s2 > 0.0:
            y += self.params.accel_noise_m_s2 * float(self._rng.standard_normal())
        return y


class CommandGenerator:
    """Measured ground acceleration [m/s^2] -> compensating command u_c [V].

    x_g_hat(s) = a(s) / (s^2 + 2 zeta w_h s + w_h^2): a double integrator above the high-pass
    corner w_h, bounded (no drift) below it; Tustin-discretised so it adds no delay.
    """

    def __init__(self, params: SensorParams, transducer_v_per_m: float, dt_s: float) -> None:
        w = 2.0 * math.pi * params.highpass_hz
        z = params.highpass_damping
        self.filter = tustin_biquad((0.0, 0.0, 1.0), (1.0, 2.0 * z * w, w * w), dt_s)
        self.gain = -transducer_v_per_m
        self.last_v = 0.0

    def update(self, accel_m_s2: float) -> float:
        self.last_v = self.gain * self.filter.update(accel_m_s2)
        return self.last_v

    def hold(self) -> float:
        """No new sample: keep the last command (used when the ground sensor is silent)."""
        return self.last_v


class PID:
    """Discrete PID of Eq. 16 plus notch, feedforward, saturation and anti-windup.

    u_v = sat( N(z) [K_p e + K_i T/(1 - z^-1) e + K_d D_f(z) e] + K_ff (u_c + T_lead D_f(z) u_c) )
    with e = u_c - u_f, N the notch, D_f the derivative (1 - z^-1)/(tau + T - tau z^-1) filtered
    at ``derivative_filter_hz``.  The integrator is clamped (not advanced) while the output is
    saturated in the direction of the error.  Changing gains keeps the output continuous.
    """

    def __init__(self, params: ControllerParams, dt_s: float) -> None:
        self.dt_s = dt_s
        self.integral = 0.0
        self.saturated = False
        self._e_prev = 0.0
        self._d = 0.0
        self._uc_prev = 0.0
        self._ffd = 0.0
        self._last_e = 0.0
        self._last_uc = 0.0
        self.params = params
        self.notch = self._make_notch(params)

    def _make_notch(self, prm: ControllerParams) -> Biquad:
        if prm.notch_hz <= 0.0:
            return identity()
        w = 2.0 * math.pi * prm.notch_hz
        bw = 2.0 * math.pi * prm.notch_width_hz
        return tustin_biquad((1.0, prm.notch_depth * bw, w * w), (1.0, bw, w * w), self.dt_s, w)

    @property
    def tau_s(self) -> float:
        return 1.0 / (2.0 * math.pi * self.params.derivative_filter_hz)

    def _terms(self, en: float, uc: float, d: float, ffd: float,
               prm: ControllerParams) -> float:
        ff = prm.feedforward_gain * (uc + prm.feedforward_lead_s * ffd)
        return prm.kp * en + prm.kd_s * d + ff

    def update(self, command_v: float, feedback_v: float) -> float:
        """One sample: returns the controller output u_v [V] (saturated)."""
        prm = self.params
        T, tau = self.dt_s, self.tau_s
        en = self.notch.update(command_v - feedback_v)
        self._d = (tau * self._d + (en - self._e_prev)) / (tau + T)
        self._ffd = (tau * self._ffd + (command_v - self._uc_prev)) / (tau + T)
        self._e_prev, self._uc_prev = en, command_v
        new_i = self.integral + prm.ki_per_s * T * en
        raw = self._terms(en, command_v, self._d, self._ffd, prm) + new_i
        lim = prm.output_limit_v
        self.saturated = abs(raw) > lim
        if not (self.saturated and raw * en > 0.0):
            self.integral = new_i
        raw = self._terms(en, command_v, self._d, self._ffd, prm) + self.integral
        self._last_e, self._last_uc = en, command_v
        return lim if raw > lim else (-lim if raw < -lim else raw)

    def set_params(self, new: ControllerParams) -> None:
        """Bumpless change: the integrator absorbs the jump of the proportional, derivative and
        feedforward terms, so the next output continues from the last one."""
        old_terms = self._terms(self._last_e, self._last_uc, self._d, self._ffd, self.params)
        if (new.notch_hz, new.notch_width_hz, new.notch_depth) != (
                self.params.notch_hz, self.params.notch_width_hz, self.params.notch_depth):
            self.notch = self._make_notch(new)
            self.notch.settle(self._last_e)
        self.params = new
        self.integral += old_terms - self._terms(self._last_e, self._last_uc, self._d, self._ffd,
                                                 new)

    def reset(self) -> None:
        """Zero all states (e.g. after a fault); the next output starts from zero integral."""
        self.integral = self._d = self._ffd = self._e_prev = self._uc_prev = 0.0
        self._last_e = self._last_uc = 0.0
        self.notch.reset()


def controller_tf(params: ControllerParams, dt_s: float) -> tuple[tuple[Poly, Poly],
                                                                    tuple[Poly, Poly]]:
    """(error path C_e, command feedforward C_ff) of :class:`PID` as z^-1 polynomials."""
    pid = PID(params, dt_s)
    T, tau = dt_s, pid.tau_s
    nb, na = pid.notch.polys()
    # K_p + K_i T/(1 - z^-1) + K_d (1 - z^-1)/(tau + T - tau z^-1) over a common denominator
    den_i = np.array([1.0, -1.0])
    den_d = np.array([tau + T, -tau])
    num = _add(params.kp * np.convolve(den_i, den_d), params.ki_per_s * T * den_d,
               params.kd_s * np.convolve(np.array([1.0, -1.0]), den_i))
    den = np.convolve(den_i, den_d)
    ce = (np.convolve(nb, num), np.convolve(na, den))
    lead = params.feedforward_lead_s * np.array([1.0, -1.0])
    ff_num = params.feedforward_gain * _add(den_d, lead)
    cff = (ff_num, den_d)
    return ce, cff


def _add(*polys: Poly) -> Poly:
    """Sum of z^-1 polynomials (aligned at z^0)."""
    out = np.zeros(max(len(p) for p in polys))
    for p in polys:
        out[: len(p)] += p
    return out


def eval_poly(p: Poly, zinv: np.ndarray) -> np.ndarray:
    """Evaluate sum p[k] z^-k at the given values of z^-1."""
    out = np.zeros_like(zinv, dtype=complex)
    for c in p[::-1]:
        out = out * zinv + c
    return out
