"""Frequency-domain analysis of the sampled closed loop (linear plant, unsaturated controller).

Everything is evaluated on the same discrete models the simulation runs: the exactly discretised
linear plant (current zero-order held, ground Hermite-interpolated), the Tustin command generator,
the PID polynomials of :func:`hydro_iso.core.control.controller_tf` and one sample of delay.
For a ground motion x_g = e^{j w t}, the machine motion at the sample instants is T(w) x_g.

Two realtime effects can be added (keyword arguments of :func:`loop_response`,
:func:`closed_loop_poles` and :func:`report`): ``extra_delay_samples`` whole samples of command
delay beyond the one of computation (z^-N on the whole command path: the plant applies the
command answering sample k - 1 - N over [t_k, t_k+1], as when a realtime command misses the next
sample instant; ``simulate --fault delay-command@T:N`` is the same in the time domain), and
``machine_sensor``, the machine accelerometer's model (gain error and second-order bandwidth,
:class:`~hydro_iso.core.control.Accelerometer`; default ideal) in the active damping's path.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import scipy.signal

from hydro_iso.core.arrays import ComplexArray, FloatArray
from hydro_iso.core.control import (
    Accelerometer,
    CommandGenerator,
    Poly,
    controller_tf,
    eval_poly,
)
from hydro_iso.core.damping import damping_tf
from hydro_iso.core.damping import enabled as damping_enabled
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams
from hydro_iso.core.plant import LinearPlant, continuous_matrices


@dataclass(frozen=True)
class LoopResponse:
    freq_hz: FloatArray
    transmissibility: ComplexArray  # x_machine / x_ground
    passive: ComplexArray  # valve current zero
    loop_gain: ComplexArray  # L(e^{jwT}) (negative feedback)


def passive_closed_form(prm: PlantParams, freq_hz: FloatArray) -> ComplexArray:
    """Passive transmissibility of the linear plant with zero valve current, in closed form:

    T = (c s + K_L) / (M s^2 + c s + K_L), c = C + B + A_p^2 / (K_ce + V_t s / (4 beta)).
    With A_p -> 0 this is Eq. 15 (with B added to the mount damping C).
    """
    s = 2j * math.pi * np.asarray(freq_hz, dtype=float)
    c = (prm.total_damping_n_s_per_m + prm.piston_area_m2 ** 2
         / (prm.flow_pressure_coeff_m3_per_s_per_pa + prm.total_volume_m3 * s
            / (4.0 * prm.bulk_modulus_pa)))
    k = prm.load_stiffness_n_per_m
    result: ComplexArray = (c * s + k) / (prm.mass_kg * s * s + c * s + k)
    return result


def passive_mode_hz(prm: PlantParams) -> float:
    """Frequency of the lightly damped machine mode (eigenvalues of the linear plant)."""
    A, _ = continuous_matrices(prm)
    lam = np.linalg.eigvals(A)
    osc = lam[np.abs(lam.imag) > 1.0]
    # the machine mode is the oscillatory pair with the lowest damping ratio
    zeta = -osc.real / np.abs(osc)
    return float(np.abs(osc[np.argmin(zeta)]) / (2.0 * math.pi))


@dataclass(frozen=True)
class PlantResponse:
    """The sampled plant at ``freq_hz``: stroke per unit ground motion and per ampere held.

    Independent of the controller, so a design search evaluates it once per plant."""

    freq_hz: FloatArray
    rate_hz: float
    stroke_per_ground: ComplexArray  # valve current zero
    stroke_per_current_m_per_a: ComplexArray  # current zero-order held
    # absolute machine acceleration at the sample instants (the machine accelerometer's input)
    accel_per_ground_per_s2: ComplexArray  # [m/s^2 per m], valve current zero
    accel_per_current_m_s2_per_a: ComplexArray  # current zero-order held


def accel_row(prm: PlantParams) -> FloatArray:
    """Machine acceleration (ground at rest) as a row on the linear plant's state
    (Q, Q', P_L, x_m, v_m): Newton on the machine, as
    :func:`~hydro_iso.core.damping.machine_accel`."""
    m, c, kl = prm.mass_kg, prm.total_damping_n_s_per_m, prm.load_stiffness_n_per_m
    return np.array([0.0, 0.0, prm.piston_area_m2 / m, -kl / m, -c / m])


def plant_response(prm: PlantParams, rate_hz: float, freq_hz: FloatArray) -> PlantResponse:
    dt = 1.0 / rate_hz
    f = np.asarray(freq_hz, dtype=float)
    w = 2.0 * math.pi * f
    z = np.exp(1j * w * dt)
    phi, g_hold, H = LinearPlant(prm, dt).matrices
    n = phi.shape[0]
    # (z I - Phi)^-1 for every frequency at once
    res = np.linalg.inv(z[:, None, None] * np.eye(n)[None] - phi[None])
    # sampled x_g = 1, v_g = j w at t_k and z times that at t_k+1
    ground_in = np.stack([np.ones_like(z), 1j * w, z, 1j * w * z], axis=1) @ H.T
    yg = np.einsum("kj,kj->k", res[:, 3, :], ground_in) - 1.0  # stroke = x_m - x_g per x_g
    yi = np.asarray(res[:, 3, :] @ g_hold, dtype=np.complex128)  # stroke per ampere held
    ca = accel_row(prm)
    ag = (np.einsum("j,kjl,kl->k", ca, res, ground_in)
          + (prm.load_stiffness_n_per_m + prm.total_damping_n_s_per_m * 1j * w) / prm.mass_kg)
    ai = np.einsum("j,kjl,l->k", ca, res, g_hold)
    return PlantResponse(f, rate_hz, yg, yi, ag, ai)


def sensor_chain(prm: PlantParams, sensor: SensorParams, rate_hz: float,
                 freq_hz: FloatArray) -> ComplexArray:
    """Command u_c [V] per unit ground displacement: accelerometer and command generator."""
    dt = 1.0 / rate_hz
    w = 2.0 * math.pi * np.asarray(freq_hz, dtype=float)
    zinv = np.exp(-1j * w * dt)
    accel = Accelerometer(sensor, dt)
    cmd = CommandGenerator(sensor, prm.transducer_v_per_m, dt)
    ab, aa = accel.filter.polys()
    cb, ca = cmd.filter.polys()
    out: ComplexArray = (sensor.accel_sensitivity * eval_poly(ab, zinv) / eval_poly(aa, zinv)
                       * cmd.gain * eval_poly(cb, zinv) / eval_poly(ca, zinv) * (-(w ** 2)))
    return out


def delayed(b: Poly, samples: int) -> Poly:
    """z^-``samples`` times the z^-1 polynomial ``b``."""
    if samples < 0:
        raise ValueError(f"delay {samples} samples: must be >= 0")
    out: Poly = np.concatenate([np.zeros(samples), np.asarray(b, dtype=float)])
    return out


def machine_sensor_tf(sensor: SensorParams | None, dt_s: float) -> tuple[Poly, Poly]:
    """The machine accelerometer's response (sensitivity times its bandwidth filter) as z^-1
    polynomials, as :class:`~hydro_iso.core.control.Accelerometer` applies it (noise aside);
    ``None``: ideal (1)."""
    if sensor is None:
        return np.array([1.0]), np.array([1.0])
    b, a = Accelerometer(sensor, dt_s).filter.polys()
    return sensor.accel_sensitivity * b, a


def measured_damping_tf(ctrl: ControllerParams, dt_s: float,
                        machine_sensor: SensorParams | None = None) -> tuple[Poly, Poly]:
    """The damping from the machine's true acceleration to the volts subtracted: the
    accelerometer's response, then D(z) H(z) (:func:`~hydro_iso.core.damping.damping_tf`)."""
    db, da = damping_tf(ctrl, dt_s)
    sb, sa = machine_sensor_tf(machine_sensor, dt_s)
    return np.convolve(db, sb), np.convolve(da, sa)


def loop_from_plant(prm: PlantParams, pr: PlantResponse, ctrl: ControllerParams,
                    uc: ComplexArray, extra_delay_samples: int = 0,
                    machine_sensor: SensorParams | None = None
                    ) -> tuple[ComplexArray, ComplexArray]:
    """(transmissibility, loop gain L) of ``ctrl`` on a precomputed plant response; ``uc`` is
    :func:`sensor_chain` on the same grid; ``extra_delay_samples`` and ``machine_sensor`` as in
    the module docstring."""
    dt = 1.0 / pr.rate_hz
    zinv = np.exp(-2j * math.pi * pr.freq_hz * dt)
    (eb, ea), (fb, fa) = controller_tf(ctrl, dt)
    ce = eval_poly(eb, zinv) / eval_poly(ea, zinv)
    cff = eval_poly(fb, zinv) / eval_poly(fa, zinv)
    db, da = measured_damping_tf(ctrl, dt, machine_sensor)
    dmp = eval_poly(db, zinv) / eval_poly(da, zinv)  # u_v -= D a_machine (0 when off)
    # one sample of computation delay, and the extra ones
    drv = prm.valve_driver_a_per_v * zinv ** (1 + extra_delay_samples)
    yi, yg = pr.stroke_per_current_m_per_a, pr.stroke_per_ground
    ai, ag = pr.accel_per_current_m_s2_per_a, pr.accel_per_ground_per_s2
    # loop broken at the valve current (the one input; with damping two measurements)
    loop = drv * (ce * prm.transducer_v_per_m * yi + dmp * ai)
    current = drv * ((ce + cff) * uc - ce * prm.transducer_v_per_m * yg - dmp * ag) / (1.0 + loop)
    return yg + yi * current + 1.0, loop


def loop_response(prm: PlantParams, ctrl: ControllerParams | None, sensor: SensorParams,
                  rate_hz: float, freq_hz: FloatArray, *, extra_delay_samples: int = 0,
                  machine_sensor: SensorParams | None = None) -> LoopResponse:
    f = np.asarray(freq_hz, dtype=float)
    pr = plant_response(prm, rate_hz, f)
    passive = pr.stroke_per_ground + 1.0
    if ctrl is None:
        return LoopResponse(f, passive, passive, np.zeros_like(passive))
    t, loop = loop_from_plant(prm, pr, ctrl, sensor_chain(prm, sensor, rate_hz, f),
                              extra_delay_samples, machine_sensor)
    return LoopResponse(f, t, passive, loop)


def closed_loop_poles(prm: PlantParams, ctrl: ControllerParams, rate_hz: float, *,
                      extra_delay_samples: int = 0,
                      machine_sensor: SensorParams | None = None) -> np.ndarray:
    """Discrete closed-loop poles z of plant + delay + feedback controller (ground = 0); the
    extra delay is z^-N on both feedback paths (N more poles at z = 0 per path), the machine
    sensor's filter is in the damping's."""
    dt = 1.0 / rate_hz
    phi, g_hold, _ = LinearPlant(prm, dt).matrices
    (eb, ea), _ = controller_tf(ctrl, dt)
    damping = None
    if damping_enabled(ctrl):
        db, da = measured_damping_tf(ctrl, dt, machine_sensor)
        damping = (accel_row(prm), delayed(db, extra_delay_samples), da)
    return poles_from_matrices(phi, g_hold, prm.transducer_v_per_m, prm.valve_driver_a_per_v,
                               delayed(eb, extra_delay_samples), ea, damping)


def _ss(b: FloatArray, a: FloatArray) -> tuple[FloatArray, ...]:
    m = max(len(b), len(a))
    with warnings.catch_warnings():
        # a delayed numerator (:func:`delayed`) leads with exact zeros, which scipy strips
        # with a BadCoefficients warning: exact here, nothing is lost
        warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
        out: tuple[FloatArray, ...] = scipy.signal.tf2ss(np.pad(b, (0, m - len(b))),
                                                         np.pad(a, (0, m - len(a))))
    return out


def poles_from_matrices(phi: FloatArray, g_hold: FloatArray, ktp: float, drv: float,
                        eb: FloatArray, ea: FloatArray,
                        damping: tuple[FloatArray, FloatArray, FloatArray] | None = None
                        ) -> np.ndarray:
    """Closed-loop poles from the sampled plant (Phi, g_hold) and the error-path controller
    polynomials (z^-1); ``phi`` and ``g_hold`` may be stacked (P, n, n) and (P, n).
    ``damping``: (acceleration row on the plant state, (n,) or (P, n); D's z^-1 numerator and
    denominator), the machine-acceleration feedback u_v -= D a."""
    ac, bc, cc, dc = _ss(eb, ea)
    stacked = phi.ndim == 3
    phis = phi if stacked else phi[None]
    gs = g_hold if stacked else g_hold[None]
    p_count, n = phis.shape[0], phis.shape[1]
    nc = ac.shape[0]
    nd = 0
    if damping is not None:
        ad, bd, cd, dd = _ss(damping[1], damping[2])
        nd = ad.shape[0]
        rows = np.broadcast_to(damping[0], (p_count, n))
    big = np.zeros((p_count, n + 1 + nc + nd, n + 1 + nc + nd))
    big[:, :n, :n] = phis
    big[:, :n, n] = gs * drv
    # stroke (ground = 0) is state 3
    big[:, n, 3] = -float(dc.ravel()[0]) * ktp
    big[:, n, n + 1:n + 1 + nc] = cc.ravel()
    big[:, n + 1:n + 1 + nc, 3] = -ktp * bc.ravel()
    big[:, n + 1:n + 1 + nc, n + 1:n + 1 + nc] = ac
    if damping is not None:
        j = n + 1 + nc
        big[:, n, :n] -= float(dd.ravel()[0]) * rows
        big[:, n, j:] = -cd.ravel()
        big[:, j:, :n] = bd.ravel()[None, :, None] * rows[:, None, :]
        big[:, j:, j:] = ad
    poles = np.linalg.eigvals(big)
    return poles if stacked else poles[0]


@dataclass(frozen=True)
class Margins:
    gain_margin_db: float
    phase_margin_deg: float
    crossover_hz: float
    phase_crossover_hz: float
    min_return_difference: float = math.inf  # min |1 + L| over the grid (1/peak |S|)
    min_return_difference_hz: float = math.nan


def margins(loop: ComplexArray, freq_hz: FloatArray) -> Margins:
    """Gain margin at the first -180 deg crossing above the gain crossover's region, phase margin
    at the last |L| = 1 crossing (the worst of all crossings is taken for both), and the smallest
    return difference min |1 + L| (the distance of the Nyquist curve from -1: the robust figure,
    since GM and PM jump when |L| is close to 1 at a lightly damped mode; min |1 + L| >= 0.5
    guarantees GM >= 6 dB and PM >= 29 deg)."""
    mag = np.abs(loop)
    ph = np.unwrap(np.angle(loop))
    gm, pcf = math.inf, math.nan
    # phase crossings of -180 deg (mod 360)
    wrapped = (ph + math.pi) / (2.0 * math.pi)
    for k in range(len(ph) - 1):
        if math.floor(wrapped[k]) != math.floor(wrapped[k + 1]):
            g = -20.0 * math.log10(max(0.5 * (mag[k] + mag[k + 1]), 1e-300))
            if g < gm:
                gm, pcf = g, 0.5 * (freq_hz[k] + freq_hz[k + 1])
    pm, gcf = math.inf, math.nan
    for k in range(len(mag) - 1):
        if (mag[k] - 1.0) * (mag[k + 1] - 1.0) <= 0.0 and mag[k] != mag[k + 1]:
            a = (1.0 - mag[k]) / (mag[k + 1] - mag[k])
            phase = ph[k] + a * (ph[k + 1] - ph[k])
            p_m = math.degrees((phase + math.pi) % (2.0 * math.pi))
            p_m = p_m - 360.0 if p_m > 180.0 else p_m
            if p_m < pm:
                pm, gcf = p_m, freq_hz[k] + a * (freq_hz[k + 1] - freq_hz[k])
    rd = np.abs(1.0 + np.asarray(loop))
    k_min = int(np.argmin(rd))
    return Margins(gm, pm, gcf, pcf, float(rd[k_min]), float(freq_hz[k_min]))


@dataclass(frozen=True)
class TransmissibilityReport:
    mode_hz: float
    peak: float
    peak_hz: float
    passive_peak: float
    band_hz: float
    band_low_hz: float
    iso_pct_at: dict[str, float]
    closed_loop_poles: list[dict[str, float]]
    stable: bool
    gain_margin_db: float
    phase_margin_deg: float
    crossover_hz: float
    rate_hz: float
    min_return_difference: float = math.inf
    min_return_difference_hz: float = math.nan

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


def frequency_grid(rate_hz: float, f_lo: float = 0.1, f_hi: float = 500.0,
                   n: int = 1500) -> FloatArray:
    return np.geomspace(f_lo, min(f_hi, 0.49 * rate_hz), n)


def report(prm: PlantParams, ctrl: ControllerParams | None, sensor: SensorParams,
           rate_hz: float, freq_hz: FloatArray | None = None, *, extra_delay_samples: int = 0,
           machine_sensor: SensorParams | None = None) -> TransmissibilityReport:
    f = frequency_grid(rate_hz) if freq_hz is None else freq_hz
    realtime: dict[str, Any] = {"extra_delay_samples": extra_delay_samples,
                                "machine_sensor": machine_sensor}
    resp = loop_response(prm, ctrl, sensor, rate_hz, f, **realtime)
    mag = np.abs(resp.transmissibility)
    k = int(np.argmax(mag))
    below = mag < 1.0
    i5 = int(np.argmin(np.abs(f - 5.0)))
    lo = hi = i5
    if below[i5]:
        while lo > 0 and below[lo - 1]:
            lo -= 1
        while hi < len(f) - 1 and below[hi + 1]:
            hi += 1
        band, band_lo = float(f[hi]), float(f[lo])
    else:
        band, band_lo = 0.0, 0.0
    at = loop_response(prm, ctrl, sensor, rate_hz, np.array([5.0, 20.0, 30.0]), **realtime)
    iso = {f"{fx:g}": float(100.0 * (1.0 - abs(t))) for fx, t in
           zip((5.0, 20.0, 30.0), at.transmissibility, strict=True)}
    if ctrl is None:
        poles_z = np.linalg.eigvals(LinearPlant(prm, 1.0 / rate_hz).matrices[0])
        mg = Margins(math.inf, math.inf, math.nan, math.nan)
    else:
        poles_z = closed_loop_poles(prm, ctrl, rate_hz, **realtime)
        mg = margins(resp.loop_gain, f)
    stable = bool(np.all(np.abs(poles_z) < 1.0 - 1e-12))
    if not stable:
        # an unstable loop has no steady state: no isolation figure and no isolation band
        iso = {k: math.nan for k in iso}
        band, band_lo = math.nan, math.nan
        peak, peak_hz = math.nan, math.nan
    else:
        peak, peak_hz = float(mag[k]), float(f[k])
    poles_s = (np.log(np.maximum(np.abs(poles_z), 1e-300)) + 1j * np.angle(poles_z)) * rate_hz
    order = np.argsort(np.abs(poles_s))
    pole_list = [{"re_rad_s": float(poles_s[i].real), "im_rad_s": float(poles_s[i].imag),
                  "abs_z": float(abs(poles_z[i]))} for i in order if poles_s[i].imag >= 0]
    return TransmissibilityReport(
        mode_hz=passive_mode_hz(prm), peak=peak, peak_hz=peak_hz,
        passive_peak=float(np.max(np.abs(resp.passive))), band_hz=band, band_low_hz=band_lo,
        iso_pct_at=iso, closed_loop_poles=pole_list, stable=stable,
        gain_margin_db=mg.gain_margin_db, phase_margin_deg=mg.phase_margin_deg,
        crossover_hz=mg.crossover_hz, rate_hz=rate_hz,
        min_return_difference=mg.min_return_difference,
        min_return_difference_hz=mg.min_return_difference_hz,
    )
