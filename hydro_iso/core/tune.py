"""Worst-case controller design over a plant uncertainty set (``hydro-iso tune``).

The structure is the ``tuned`` preset's: PI on the error behind a notch, plus feedforward of the
command with a lead (:class:`~hydro_iso.core.params.ControllerParams`, the filters of
:func:`~hydro_iso.core.control.controller_tf`).  Everything is evaluated on the same sampled
models the simulation runs (:func:`~hydro_iso.core.lti.plant_response`,
:func:`~hydro_iso.core.lti.loop_from_plant`, :func:`~hydro_iso.core.lti.poles_from_matrices`),
so the design and the simulation cannot drift.

The set: multiplicative ranges on K_ce, K_Q, K_L and M (defaults: the issue's x[0.5, 1.5],
+-20 %, +-20 %, +-10 %), and optionally the realtime loop's (:data:`REALTIME`: extra samples of
command delay, the machine accelerometer's bandwidth), every plant point at each of its
levels.  The design points are the 3^4 = 81 grid corners (low, nominal, high of each) plus
seeded interior samples.  The design maximises the worst-case isolation at the user's
frequencies (the worst |T| over the set, normalised by each target's allowed |T|, minimised as a
minimax) subject to every design point being stable (closed-loop poles) with
min |1 + L| >= ``min_return_difference`` (0.5: GM >= 6 dB, PM >= 29 deg).  A fresh set of
interior samples, not used in the design, checks the result.  When the targets are out of reach
the same search is repeated at lower and higher margins: the trade-off table (worst-case
isolation against min |1 + L|) is part of the result, not a silent compromise.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
import scipy.optimize

from hydro_iso.core.arrays import ComplexArray, FloatArray
from hydro_iso.core.control import controller_tf, eval_poly
from hydro_iso.core.damping import damping_tf
from hydro_iso.core.damping import enabled as damping_enabled
from hydro_iso.core.lti import (
    accel_row,
    delayed,
    machine_sensor_tf,
    measured_damping_tf,
    plant_response,
    poles_from_matrices,
    sensor_chain,
)
from hydro_iso.core.params import (
    ControllerParams,
    MachineAccelParams,
    PlantParams,
    SensorParams,
    with_changes,
)
from hydro_iso.core.plant import LinearPlant

#: uncertain parameter -> PlantParams field
UNCERTAIN: dict[str, str] = {
    "K_ce": "flow_pressure_coeff_m3_per_s_per_pa",
    "K_Q": "flow_gain_m3_per_s_per_a",
    "K_L": "load_stiffness_n_per_m",
    "M": "mass_kg",
}
DEFAULT_SET: dict[str, tuple[float, float]] = {
    "K_ce": (0.5, 1.5), "K_Q": (0.8, 1.2), "K_L": (0.8, 1.2), "M": (0.9, 1.1)}
#: the realtime loop's own uncertainty, in the same ``NAME=LO:HI`` grammar but absolute values
#: in the unit the name ends with (not factors): extra whole samples of command delay beyond
#: the one of computation (every integer from LO to HI is a level; a realtime command that
#: misses the next sample instant adds one), and the machine accelerometer's second-order
#: bandwidth (levels LO and HI; ``inf`` = ideal).  Absent: no extra delay, the configured
#: machine accelerometer (``machine_accel_*``, ideal by default).  Every plant point of the set
#: is taken at every level (the worst case is not at one corner of these: delay and sensor lag
#: cost phase, but a design may trade them against the peak of the undelayed loop)
REALTIME: dict[str, str] = {
    "delay_samples": "extra whole samples of command delay",
    "machine_accel_hz": "machine accelerometer bandwidth [Hz] (inf = ideal)",
}
#: at most this many extra samples of delay in the set
MAX_EXTRA_DELAY = 4


class TuneError(ValueError):
    """Bad design input (unknown parameter, empty range, target out of [0, 100) %)."""


def parse_uncertainty(text: str) -> dict[str, tuple[float, float]]:
    """``"K_ce=0.5:1.5,K_Q=0.8:1.2,delay_samples=0:1"`` -> ranges; unnamed plant parameters
    keep the default, unnamed :data:`REALTIME` entries stay out (their default)."""
    out = dict(DEFAULT_SET)
    for item in filter(None, (t.strip() for t in text.split(","))):
        name, sep, rng = item.partition("=")
        lo_s, sep2, hi_s = rng.partition(":")
        if not sep or not sep2:
            raise TuneError(f"uncertainty {item!r}: expected NAME=LO:HI (factors), e.g. "
                            "K_ce=0.5:1.5")
        if name not in UNCERTAIN and name not in REALTIME:
            raise TuneError(f"uncertainty {name!r}: unknown; known: "
                            f"{', '.join([*UNCERTAIN, *REALTIME])}")
        try:
            lo, hi = float(lo_s), float(hi_s)
        except ValueError as err:
            raise TuneError(f"uncertainty {item!r}: factors must be numbers") from err
        if name == "delay_samples":
            if not (lo == int(lo) and hi == int(hi) and 0 <= lo <= hi <= MAX_EXTRA_DELAY):
                raise TuneError(f"uncertainty {item!r}: need whole samples 0 <= LO <= HI <= "
                                f"{MAX_EXTRA_DELAY}")
        elif name == "machine_accel_hz":
            if not 0.0 < lo <= hi:
                raise TuneError(f"uncertainty {item!r}: need 0 < LO <= HI bandwidths [Hz] "
                                "(inf: ideal)")
        elif not (0.0 < lo <= 1.0 <= hi < 100.0):
            raise TuneError(f"uncertainty {item!r}: need 0 < LO <= 1 <= HI < 100 (factors of "
                            "the nominal value)")
        out[name] = (lo, hi)
    return out


def realtime_levels(ranges: Mapping[str, tuple[float, float]]) -> list[dict[str, float]]:
    """The :data:`REALTIME` levels of ``ranges`` (all combinations; the first is the nominal:
    least delay, widest accelerometer); ``[{}]`` when the set has none."""
    names = [n for n in REALTIME if n in ranges]
    levels: list[list[float]] = []
    for n in names:
        lo, hi = ranges[n]
        levels.append([float(d) for d in range(int(lo), int(hi) + 1)] if n == "delay_samples"
                      else sorted({lo, hi}, reverse=True))
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*levels)]


def design_points(nominal: PlantParams, ranges: Mapping[str, tuple[float, float]],
                  n_interior: int, seed: int, corners: bool = True) -> list[dict[str, float]]:
    """Factor dicts: the 3^n grid corners of the plant factors (nominal first; left out when
    ``corners`` is False), then ``n_interior`` uniform samples; each at every
    :func:`realtime_levels` level (the nominal level first)."""
    names = [n for n in ranges if n not in REALTIME]
    levels = [sorted({ranges[n][0], 1.0, ranges[n][1]}) for n in names]
    pts = ([dict(zip(names, combo, strict=True)) for combo in itertools.product(*levels)]
           if corners else [])
    pts.sort(key=lambda d: any(v != 1.0 for v in d.values()))  # nominal first
    rng = np.random.default_rng(seed)
    for _ in range(n_interior):
        pts.append({n: float(rng.uniform(*ranges[n])) for n in names})
    return [{**p, **lv} for lv in realtime_levels(ranges) for p in pts]


def perturbed(nominal: PlantParams, factors: Mapping[str, float]) -> PlantParams:
    """The plant at ``factors`` (their :data:`REALTIME` entries are not the plant's)."""
    return with_changes(nominal, **{UNCERTAIN[k]: getattr(nominal, UNCERTAIN[k]) * v
                                    for k, v in factors.items() if k in UNCERTAIN})


def point_sensor(machine_sensor: SensorParams, factors: Mapping[str, float]) -> SensorParams:
    """The machine accelerometer at a design point (its bandwidth if the point sets one)."""
    bw = factors.get("machine_accel_hz")
    if bw is None:
        return machine_sensor
    return with_changes(machine_sensor, accel_bandwidth_hz=0.0 if math.isinf(bw) else bw)


def point_delay(factors: Mapping[str, float]) -> int:
    """The extra samples of command delay at a design point."""
    return int(factors.get("delay_samples", 0.0))


@dataclass(frozen=True)
class PlantSet:
    """Precomputed sampled responses of every design point (controller-independent)."""

    nominal: PlantParams
    factors: list[dict[str, float]]
    rate_hz: float
    grid_hz: FloatArray
    target_hz: FloatArray
    yi: ComplexArray  # (P, F) stroke per ampere on the grid
    yg_t: ComplexArray  # (P, K) stroke per ground at the targets
    yi_t: ComplexArray  # (P, K)
    uc_t: ComplexArray  # (K,) command per ground at the targets
    phi: FloatArray  # (P, n, n)
    g_hold: FloatArray  # (P, n)
    # the grid for the peak and the amplification (and the machine acceleration for damping)
    yg: ComplexArray  # (P, F) stroke per ground
    ai: ComplexArray  # (P, F) machine acceleration per ampere
    ag: ComplexArray  # (P, F) machine acceleration per ground
    ai_t: ComplexArray  # (P, K)
    ag_t: ComplexArray  # (P, K)
    uc: ComplexArray  # (F,) command per ground
    passive: FloatArray  # (P, F) |T| of the passive mount
    accel_rows: FloatArray  # (P, n) machine acceleration on the plant state
    # the realtime levels: the machine accelerometer's response is in ai, ag, ai_t, ag_t (what
    # the damping measures), the extra delay in these factors on the command path
    delay_grid: ComplexArray  # (P, F) z^-N, N the point's extra samples of delay
    delay_t: ComplexArray  # (P, K)
    groups: list[tuple[int, SensorParams, list[int]]]  # (delay, sensor, point indices)

    @staticmethod
    def build(nominal: PlantParams, sensor: SensorParams, factors: list[dict[str, float]],
              rate_hz: float, target_hz: Sequence[float], n_grid: int = 300,
              machine_sensor: SensorParams | None = None) -> PlantSet:
        """``machine_sensor``: the machine accelerometer (default: the plant node's default,
        ideal); a point's ``machine_accel_hz`` replaces its bandwidth."""
        # (with the amplification band's edges: the ratio to the passive mount is steepest there)
        grid = np.union1d(np.geomspace(0.5, 0.49 * rate_hz, n_grid), AMPLIFICATION_BAND_HZ)
        tf = np.asarray(target_hz, dtype=float)
        dt = 1.0 / rate_hz
        zg, zt = np.exp(-2j * math.pi * grid * dt), np.exp(-2j * math.pi * tf * dt)
        msensor = machine_sensor or MachineAccelParams().sensor()
        yi, ygt, yit, phis, gs, yg, ai, ag, ait, agt, rows, dg, dtt = ([] for _ in range(13))
        groups: dict[tuple[int, SensorParams], list[int]] = {}
        for i, fac in enumerate(factors):
            prm = perturbed(nominal, fac)
            ms, delay = point_sensor(msensor, fac), point_delay(fac)
            groups.setdefault((delay, ms), []).append(i)
            sb, sa = machine_sensor_tf(ms, dt)
            m_grid = eval_poly(sb, zg) / eval_poly(sa, zg)
            m_t = eval_poly(sb, zt) / eval_poly(sa, zt)
            dg.append(zg ** delay)
            dtt.append(zt ** delay)
            pg = plant_response(prm, rate_hz, grid)
            yi.append(pg.stroke_per_current_m_per_a)
            yg.append(pg.stroke_per_ground)
            ai.append(m_grid * pg.accel_per_current_m_s2_per_a)
            ag.append(m_grid * pg.accel_per_ground_per_s2)
            pt = plant_response(prm, rate_hz, tf)
            ygt.append(pt.stroke_per_ground)
            yit.append(pt.stroke_per_current_m_per_a)
            ait.append(m_t * pt.accel_per_current_m_s2_per_a)
            agt.append(m_t * pt.accel_per_ground_per_s2)
            phi, g, _ = LinearPlant(prm, dt).matrices
            phis.append(phi)
            gs.append(g)
            rows.append(accel_row(prm))
        yg_a = np.array(yg)
        return PlantSet(nominal, factors, rate_hz, grid, tf, np.array(yi), np.array(ygt),
                        np.array(yit), sensor_chain(nominal, sensor, rate_hz, tf),
                        np.array(phis), np.array(gs), yg_a, np.array(ai), np.array(ag),
                        np.array(ait), np.array(agt), sensor_chain(nominal, sensor, rate_hz, grid),
                        np.abs(yg_a + 1.0), np.array(rows), np.array(dg), np.array(dtt),
                        [(d, ms, idx) for (d, ms), idx in groups.items()])


@dataclass(frozen=True)
class SetFigures:
    """One controller over a plant set."""

    stable: list[bool]
    min_return_difference: list[float]  # per plant
    abs_t: FloatArray  # (P, K) |T| at the target frequencies
    peak: FloatArray | None = None  # (P,) max |T| over the grid
    amplification: FloatArray | None = None  # (P,) max |T| / |T passive| over the band
    effort: FloatArray | None = None  # (P,) max |valve current / ground motion| [A/m], grid
    #: (P,) max over the target frequencies of |damping's loop gain| / |the PI's|: how far the
    #: damping acts in the isolation band (0 without damping)
    damping_share: FloatArray | None = None

    @property
    def all_stable(self) -> bool:
        return all(self.stable)

    @property
    def worst_rd(self) -> float:
        return float(min(self.min_return_difference))

    @property
    def worst_abs_t(self) -> FloatArray:
        out: FloatArray = self.abs_t.max(axis=0)
        return out


#: band [Hz] over which the amplification (|T| / |T passive|) is bounded
AMPLIFICATION_BAND_HZ = (50.0, 150.0)


def evaluate(ctrl: ControllerParams, ps: PlantSet, poles: bool = True,
             grid_t: bool = False) -> SetFigures:
    """Stability (closed-loop poles; all True when ``poles`` is False), min |1+L| and |T| at the
    targets of ``ctrl`` on every plant of the set; with ``grid_t`` also the peak |T| over the
    grid and the amplification over :data:`AMPLIFICATION_BAND_HZ`.  The loop is
    :func:`~hydro_iso.core.lti.loop_from_plant`'s, damping included."""
    dt = 1.0 / ps.rate_hz
    (eb, ea), (fb, fa) = controller_tf(ctrl, dt)
    db, da = damping_tf(ctrl, dt)
    prm = ps.nominal
    ktp, drv = prm.transducer_v_per_m, prm.valve_driver_a_per_v

    def parts(f: FloatArray, delay: ComplexArray
              ) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
        """(P, F): the error path, the feedforward and the damping, each with the one sample
        of computation delay and the point's extra ones (the damping on the measured
        acceleration: the accelerometer's response is in the plant set's ai, ag)."""
        zinv = np.exp(-2j * math.pi * f * dt)
        ce = eval_poly(eb, zinv) / eval_poly(ea, zinv)
        cff = eval_poly(fb, zinv) / eval_poly(fa, zinv)
        dmp = eval_poly(db, zinv) / eval_poly(da, zinv)
        d = drv * zinv[None, :] * delay
        return d * ce[None, :], d * cff[None, :], d * dmp[None, :]

    def transmissibility(yg: ComplexArray, yi: ComplexArray, ag: ComplexArray,
                         ai: ComplexArray, uc: ComplexArray, f: FloatArray,
                         delay: ComplexArray
                         ) -> tuple[ComplexArray, ComplexArray, ComplexArray]:
        dce, dff, ddm = parts(f, delay)
        loop = dce * ktp * yi + ddm * ai
        current = ((dce + dff) * uc[None, :] - dce * ktp * yg - ddm * ag) / (1.0 + loop)
        return yg + yi * current + 1.0, loop, current

    damped = damping_enabled(ctrl)
    peak = amp = effort = None
    if grid_t:
        t_grid, loop, cur = transmissibility(ps.yg, ps.yi, ps.ag, ps.ai, ps.uc, ps.grid_hz,
                                             ps.delay_grid)
        effort = np.abs(cur).max(axis=1)
        mag = np.abs(t_grid)
        peak = mag.max(axis=1)
        lo, hi = AMPLIFICATION_BAND_HZ
        band = (ps.grid_hz >= lo) & (ps.grid_hz <= hi)
        amp = (mag[:, band] / ps.passive[:, band]).max(axis=1)
    else:
        dce, _, ddm = parts(ps.grid_hz, ps.delay_grid)
        loop = ps.yi * (dce * ktp)
        if damped:
            loop = loop + ps.ai * ddm
    rd = np.abs(1.0 + loop).min(axis=1)
    y, _, _ = transmissibility(ps.yg_t, ps.yi_t, ps.ag_t, ps.ai_t, ps.uc_t, ps.target_hz,
                               ps.delay_t)
    share = np.zeros(len(ps.factors))
    if damped:  # (the delay is common to both paths: it cancels)
        ce_t, _, dm_t = parts(ps.target_hz, np.ones_like(ps.delay_t))
        share = (np.abs(dm_t * ps.ai_t) / np.maximum(np.abs(ce_t * ktp * ps.yi_t), 1e-300)
                 ).max(axis=1)
    if poles:
        stable = [True] * len(ps.factors)
        for delay, ms, idx in ps.groups:  # the extra delay and the sensor in the polynomials
            dmp = None
            if damped:
                mb, ma = measured_damping_tf(ctrl, dt, ms)
                dmp = (ps.accel_rows[idx], delayed(mb, delay), ma)
            z = poles_from_matrices(ps.phi[idx], ps.g_hold[idx], ktp, drv, delayed(eb, delay),
                                    ea, dmp)
            for i, ok in zip(idx, np.abs(z).max(axis=1) < 1.0 - 1e-9, strict=True):
                stable[i] = bool(ok)
    else:
        stable = [True] * len(ps.factors)
    return SetFigures(stable, rd.tolist(), np.abs(y), peak, amp, effort, share)


# design variables: (name, lower, upper, log-scaled)
VARIABLES: tuple[tuple[str, float, float, bool], ...] = (
    ("kp", 0.01, 3.0, True),
    ("ki_per_s", 300.0, 1.0e5, True),
    ("notch_hz", 60.0, 400.0, True),
    ("notch_width_hz", 10.0, 400.0, True),
    ("notch_depth", 0.0, 1.0, False),
    ("feedforward_gain", 0.0, 250.0, False),
    ("feedforward_lead_s", 0.0, 2.5e-3, False),
)
Variables = tuple[tuple[str, float, float, bool], ...]
#: the active damping's (``--active-damping``): gain [V per m/s^2], band-pass centre and width
DAMPING_VARIABLES: Variables = (
    ("damping_gain_v_per_m_s2", -3.0, 3.0, False),
    ("damping_hz", 20.0, 450.0, True),
    ("damping_ratio", 0.05, 90.0, True),
    ("damping_zero_hz", 20.0, 450.0, True),
    ("damping_zero_ratio", 0.05, 3.0, True),
    ("damping_pole_hz", 20.0, 1000.0, True),
    ("damping_pole_ratio", 0.05, 3.0, True),
)


@dataclass(frozen=True)
class DampingTargets:
    """What active damping must reach over the set: peak |T| at most ``peak`` at any frequency,
    |T| / |T passive| at most ``amplification`` over :data:`AMPLIFICATION_BAND_HZ`."""

    peak: float = 6.0
    amplification: float = 1.5
    #: the valve current a ground motion may need at any frequency of the grid and plant of the
    #: set, per metre [A/m]; 0: what the PI designed without damping needs (:func:`tune`).
    #: Without the bound the search buys phase with gain near Nyquist (13.7 mA/um at 480 Hz
    #: at 1 kHz, against 2.2 for the default controller at nominal) and the nonlinear plant
    #: limit-cycles at 497 Hz on a 0.5 um sweep
    max_current_a_per_m: float = 0.0
    #: the nominal plant's isolation may fall at most this far below the start controller's
    #: (percentage points, at every target frequency): the damping must not buy its peak with
    #: the isolation the plant is designed for
    nominal_slack_pct: float = 3.0
    #: filled in by :func:`tune`: the nominal isolation to keep [%] per target frequency
    nominal_pct: tuple[float, ...] = ()
    #: the damping stays out of the isolation band: at every target frequency and design point
    #: its loop gain |D H A_i| is at most this fraction of the PI's |C_e K_tp Y_i|.  Without
    #: it, with extra delay in the set, the search cancelled the PI at 20 Hz with a resonant
    #: section (poles at 21 Hz, zeta 0.05, gain at its bound: share 0.74 at 20 Hz): the linear
    #: figures held, case 2 on the nonlinear plant fell from 60.8 to 37.6 % (the presets
    #: before it: 0.005 at 1 kHz, 0.001 at 2 kHz)
    max_share: float = 0.05


def _variables(damp: DampingTargets | None) -> Variables:
    return VARIABLES + DAMPING_VARIABLES if damp is not None else VARIABLES


def _bounds(rate_hz: float, variables: Variables = VARIABLES) -> list[tuple[float, float]]:
    out = []
    for name, lo, hi, log in variables:
        if name in ("notch_hz", "damping_hz", "damping_zero_hz", "damping_pole_hz"):
            hi = min(hi, (0.48 if name == "damping_pole_hz" else 0.45) * rate_hz)
        out.append((math.log(lo), math.log(hi)) if log else (lo, hi))
    return out


def to_params(x: Sequence[float] | FloatArray, base: ControllerParams,
              variables: Variables = VARIABLES) -> ControllerParams:
    vals = {}
    for (name, _, _, log), v in zip(variables, x, strict=True):
        vals[name] = float(math.exp(v)) if log else float(v)
    return replace(base, **vals)


def from_params(ctrl: ControllerParams, rate_hz: float,
                variables: Variables = VARIABLES) -> FloatArray:
    x = []
    for (name, _, _, log), (lo, hi) in zip(variables, _bounds(rate_hz, variables), strict=True):
        v = getattr(ctrl, name)
        v = math.log(max(v, 1e-12)) if log else v
        x.append(min(max(v, lo), hi))
    return np.array(x)


@dataclass(frozen=True)
class Design:
    ctrl: ControllerParams
    min_return_difference: float  # the constraint used
    feasible: bool  # margin met at every design point (and all stable)
    worst_rd: float
    worst_iso_pct: dict[str, float]  # per target frequency, over the design points
    nominal_iso_pct: dict[str, float]
    score: float  # max_k worst |T_k| / allowed |T_k| (<= 1: every target met)
    worst_peak: float = math.nan  # max |T| over the grid and the set
    nominal_peak: float = math.nan
    worst_amplification: float = math.nan  # max |T| / |T passive| over the band and the set
    damping_met: bool = True  # the damping targets (if any) are met at every design point
    worst_current_a_per_m: float = math.nan  # max |valve current / ground| over grid and set
    worst_damping_share: float = 0.0  # SetFigures.damping_share, max over the set


def _cost(ctrl: ControllerParams, ps: PlantSet, allowed: FloatArray, rd_min: float,
          damp: DampingTargets | None = None) -> float:
    """Lexicographic: a design short of the margin costs 100 + 1000 x the shortfall, an
    unstable one 100 + 10 per unstable plant; a feasible one the sum over the targets of the log
    excess of the worst |T| over the allowed |T| (zero when every target is met, a balanced
    compromise when not) plus a small pull towards more isolation beyond the targets.  With
    damping targets, the log excess of the worst peak and amplification over theirs is added
    (and a small pull towards a lower peak)."""
    figs = evaluate(ctrl, ps, poles=False)
    short = rd_min + RD_SLACK - figs.worst_rd
    if short > 0.0:
        return 100.0 + 1000.0 * short
    figs = evaluate(ctrl, ps, grid_t=damp is not None)
    unstable = sum(1 for s in figs.stable if not s)
    if unstable:
        return 100.0 + 10.0 * unstable
    ratio = figs.worst_abs_t / allowed
    excess = float(np.sum(np.log(np.maximum(ratio, 1.0))))
    cost = excess + 0.01 * float(np.sum(np.log(np.maximum(ratio, 1e-6))))
    if damp is not None:
        cost += (ISOLATION_WEIGHT - 1.0) * excess  # the isolation comes first
        if damp.nominal_pct:
            nom = figs.abs_t[0] / (1.0 - np.asarray(damp.nominal_pct) / 100.0)
            cost += ISOLATION_WEIGHT * float(np.sum(np.log(np.maximum(nom, 1.0))))
        assert figs.peak is not None and figs.amplification is not None
        peak, amp = float(figs.peak.max()), float(figs.amplification.max())
        cost += (math.log(max(peak / damp.peak, 1.0)) + math.log(max(amp / damp.amplification,
                                                                      1.0))
                 + 0.01 * math.log(peak))
        assert figs.effort is not None and figs.damping_share is not None
        cost += ISOLATION_WEIGHT * math.log(max(float(figs.damping_share.max())
                                                / damp.max_share, 1.0))
        # a bound like the isolation's
        cost += ISOLATION_WEIGHT * math.log(max(float(figs.effort.max())
                                                / damp.max_current_a_per_m, 1.0))
    return cost


#: with damping targets: weight of the isolation excess against the peak's and the
#: amplification's (the damping must not buy its peak with the isolation)
ISOLATION_WEIGHT = 10.0

#: designs aim this far inside the margin constraint so the result meets it strictly
RD_SLACK = 0.002


#: differential-evolution population (the starting controller is one member)
POPULATION = 24
#: with damping targets: the population of the damped searches and the number of seeds the
#: main one is run from (the best kept)
DAMPED_POPULATION = 40
DAMPED_RESTARTS = 1
#: with damping targets: the margin steps below the required one the design is continued from
CONTINUATION = (0.2, 0.1)
#: with damping targets: the minimax (:func:`_minimax`) of the required margin's search starts
#: from this many of the best members of the final population, as do the continuation steps
#: below it (the larger margins of the trade-off from one)
MINIMAX_STARTS = 3


def _design(ps: PlantSet, base: ControllerParams, starts: list[FloatArray], allowed: FloatArray,
            rd_min: float, seed: int, maxiter: int, maxfev: int = 800,
            damp: DampingTargets | None = None, variables: Variables | None = None,
            minimax_starts: int = 1) -> Design:
    variables = variables if variables is not None else _variables(damp)
    bounds = _bounds(ps.rate_hz, variables)

    lo_b, hi_b = np.array(bounds).T

    def f(x: FloatArray) -> float:
        try:  # (Nelder-Mead is unbounded: a point outside is the nearest one inside)
            ctrl = to_params(np.clip(x, lo_b, hi_b), base, variables)
        except ValueError:  # a parameter outside its schema range (e.g. notch at Nyquist)
            return 1e6
        return _cost(ctrl, ps, allowed, rd_min, damp)

    pop = np.array(starts)
    if maxiter > 0:
        rng = np.random.default_rng(seed)
        extra = (POPULATION if damp is None else DAMPED_POPULATION) - len(starts)
        if extra > 0:
            lo, hi = np.array(bounds).T
            pop = np.vstack([pop, lo + (hi - lo) * rng.uniform(size=(extra, len(bounds)))])
        res = scipy.optimize.differential_evolution(
            f, bounds, init=pop, maxiter=maxiter, seed=seed, polish=False, tol=1e-6,
            mutation=(0.4, 0.9), recombination=0.8)
        x0 = res.x
        order = np.argsort(res.population_energies)
        seeds = [res.population[i] for i in order[:minimax_starts]]
    else:
        x0 = min(starts, key=f)
        seeds = [x0]
    if damp is None:
        nm = scipy.optimize.minimize(f, x0, method="Nelder-Mead",
                                     options={"maxfev": maxfev, "xatol": 1e-5, "fatol": 1e-7})
        x = nm.x if nm.fun <= f(x0) else x0
    else:  # the minimax (not Nelder-Mead) from the search's best members
        x = min([x0, *(_minimax(xs, ps, base, variables, allowed, rd_min, damp)
                       for xs in seeds)], key=f)
    x = np.clip(x, *np.array(bounds).T)
    ctrl = to_params(x, base, variables)
    return summarize_design(ctrl, ps, allowed, rd_min, damp)


def _minimax(x0: FloatArray, ps: PlantSet, base: ControllerParams, variables: Variables,
             allowed: FloatArray, rd_min: float, damp: DampingTargets,
             maxiter: int = 150) -> FloatArray:
    """The damping targets as what they are, a minimax: from ``x0``, minimise t subject to
    log(peak_p / peak target) <= t and log(amplification_p / its target) <= t at every design
    point p, min |1 + L| >= ``rd_min`` (+ slack) everywhere, the valve current per ground
    motion within ``damp.max_current_a_per_m`` everywhere, the worst-case isolation within
    ``allowed`` and the nominal within ``damp.nominal_pct`` (SLSQP on the epigraph, finite
    differences; the maxima over the grid are smooth enough away from ties).  Stability is not
    a constraint here: the caller keeps the result only if its cost (poles included) is
    lower."""
    bounds = _bounds(ps.rate_hz, variables)
    lo, hi = np.array(bounds).T
    nominal = (np.log(1.0 - np.asarray(damp.nominal_pct) / 100.0) if damp.nominal_pct
               else np.zeros(0))
    memo: dict[bytes, tuple[FloatArray, FloatArray]] = {}

    def figures(x: FloatArray) -> tuple[FloatArray, FloatArray]:
        key = x.tobytes()
        if key not in memo:
            try:
                ctrl = to_params(np.clip(x, lo, hi), base, variables)
            except ValueError:  # outside the schema (the bounds are inside it: rounding)
                n_p = len(ps.factors)
                return (np.full(2 * n_p, 1e3),
                        np.full(3 * n_p + len(allowed) + len(nominal), -1e3))
            fg = evaluate(ctrl, ps, poles=False, grid_t=True)
            assert fg.peak is not None and fg.amplification is not None
            goals = np.concatenate([np.log(fg.peak / damp.peak),
                                    np.log(fg.amplification / damp.amplification)])
            t = fg.abs_t
            assert fg.effort is not None and fg.damping_share is not None
            cons = np.concatenate([np.asarray(fg.min_return_difference) - rd_min
                                   - 1.05 * RD_SLACK,
                                   math.log(damp.max_current_a_per_m) - np.log(fg.effort) - 1e-4,
                                   math.log(damp.max_share)
                                   - np.log(np.maximum(fg.damping_share, 1e-12)) - 1e-4,
                                   np.log(allowed) - np.log(t.max(axis=0)) - 1e-4,
                                   nominal - np.log(t[0])[: len(nominal)] - 1e-4])
            memo[key] = goals, 10.0 * cons
        return memo[key]

    n = len(x0)
    z0 = np.append(x0, float(figures(np.asarray(x0))[0].max()))
    grad = np.zeros(n + 1)
    grad[-1] = 1.0
    res = scipy.optimize.minimize(
        lambda z: float(z[-1]), z0, jac=lambda z: grad, method="SLSQP",
        bounds=[*bounds, (-10.0, 10.0)],
        constraints=[{"type": "ineq", "fun": lambda z: z[-1] - figures(z[:-1])[0]},
                     {"type": "ineq", "fun": lambda z: figures(z[:-1])[1]}],
        options={"maxiter": maxiter, "ftol": 1e-6})
    out: FloatArray = np.clip(res.x[:-1], lo, hi)
    return out


def summarize_design(ctrl: ControllerParams, ps: PlantSet, allowed: FloatArray,
                     rd_min: float, damp: DampingTargets | None = None) -> Design:
    figs = evaluate(ctrl, ps, grid_t=True)
    assert figs.peak is not None and figs.amplification is not None
    keys = [f"{f:g}" for f in ps.target_hz]
    worst = {k: float(100.0 * (1.0 - t)) for k, t in zip(keys, figs.worst_abs_t, strict=True)}
    nom = {k: float(100.0 * (1.0 - t)) for k, t in zip(keys, figs.abs_t[0], strict=True)}
    peak, amp = float(figs.peak.max()), float(figs.amplification.max())
    assert figs.effort is not None and figs.damping_share is not None
    effort, share = float(figs.effort.max()), float(figs.damping_share.max())
    met = damp is None or (peak <= damp.peak + 1e-9 and amp <= damp.amplification + 1e-9
                           and effort <= damp.max_current_a_per_m * (1.0 + 1e-6)
                           and share <= damp.max_share * (1.0 + 1e-6)
                           and all(nom[k] >= p - 1e-9
                                   for k, p in zip(keys, damp.nominal_pct, strict=False)))
    return Design(ctrl, rd_min, figs.all_stable and figs.worst_rd >= rd_min - 1e-9,
                  figs.worst_rd, worst, nom, float(np.max(figs.worst_abs_t / allowed)),
                  peak, float(figs.peak[0]), amp, met, effort, share)


@dataclass
class TuneResult:
    design: Design
    targets_pct: dict[str, float]
    targets_met: bool
    uncertainty: dict[str, tuple[float, float]]
    rate_hz: float
    design_points: int
    check: dict[str, Any]  # the design checked on fresh interior samples
    baseline: dict[str, Any]  # the starting controller over the same set
    tradeoff: list[dict[str, Any]] = field(default_factory=list)
    verdict: str = ""
    undamped: dict[str, Any] = field(default_factory=dict)  # --active-damping: the PI alone
    seconds: float = 0.0  # wall time
    cpu_seconds: float = 0.0
    max_current_a_per_m: float = math.nan  # --active-damping: the current bound used

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["design"]["ctrl"] = asdict(self.design.ctrl)
        return d


def tune(nominal: PlantParams, sensor: SensorParams, base: ControllerParams, *,
         rate_hz: float, target_hz: Sequence[float] = (5.0, 20.0),
         target_pct: Sequence[float] = (90.0, 60.0),
         uncertainty: Mapping[str, tuple[float, float]] | None = None,
         min_return_difference: float = 0.5, n_interior: int = 20, n_check: int = 200,
         seed: int = 1, maxiter: int = 30,
         tradeoff_margins: Sequence[float] = (0.3, 0.4, 0.6),
         damping: DampingTargets | None = None,
         machine_sensor: SensorParams | None = None) -> TuneResult:
    """The worst-case design; ``base`` is the starting point (and supplies the fixed fields:
    derivative gain and filter, output limit).  ``damping``: design the active damping too
    (:mod:`hydro_iso.core.damping`) for these targets.  ``uncertainty`` may hold
    :data:`REALTIME` entries (extra delay, accelerometer bandwidth); ``machine_sensor`` is the
    machine accelerometer (default ideal; a set's ``machine_accel_hz`` replaces its
    bandwidth).  Raises :class:`TuneError` on bad input."""
    t0, c0 = time.monotonic(), time.process_time()
    if len(target_hz) != len(target_pct) or not target_hz:
        raise TuneError("give one isolation target per frequency")
    for f, p in zip(target_hz, target_pct, strict=True):
        if not 0.0 < f < 0.49 * rate_hz:
            raise TuneError(f"target frequency {f:g} Hz must be in (0, {0.49 * rate_hz:g}) Hz")
        if not 0.0 <= p < 100.0:
            raise TuneError(f"isolation target {p:g} % must be in [0, 100)")
    if not 0.0 < min_return_difference < 1.0:
        raise TuneError(f"min |1+L| = {min_return_difference:g} must be in (0, 1)")
    ranges = dict(uncertainty or DEFAULT_SET)
    bw = ranges.get("machine_accel_hz")
    if bw is not None and not all(math.isinf(b) or b < 0.5 * rate_hz for b in bw):
        raise TuneError(f"machine_accel_hz {bw[0]:g}:{bw[1]:g}: a bandwidth must be below "
                        f"Nyquist ({0.5 * rate_hz:g} Hz) or inf (ideal)")
    base = with_changes(base, control_rate_hz=rate_hz)
    pts = design_points(nominal, ranges, n_interior, seed)
    ps = PlantSet.build(nominal, sensor, pts, rate_hz, target_hz,
                        machine_sensor=machine_sensor)
    allowed = 1.0 - np.asarray(target_pct, dtype=float) / 100.0
    if damping is not None and not (damping.peak > 1.0 and damping.amplification > 0.0
                                    and damping.max_current_a_per_m >= 0.0):
        raise TuneError(f"damping targets: peak {damping.peak:g} must exceed 1, the "
                        f"amplification {damping.amplification:g} must be positive and the "
                        f"current bound {damping.max_current_a_per_m:g} A/m not negative")
    var = _variables(damping)
    baseline = summarize_design(base, ps, allowed, min_return_difference)
    if damping is not None:
        damping = replace(damping, nominal_pct=tuple(
            v - damping.nominal_slack_pct for v in baseline.nominal_iso_pct.values()))
    # starts: the given controller and detuned copies of it (less loop gain, more margin);
    # with damping also each of them with a moderate band-pass around the mode
    pis = [base] + [replace(base, kp=base.kp * g, ki_per_s=base.ki_per_s * g)
                    for g in (0.5, 0.25)]
    allowed_d = allowed
    undamped: dict[str, Any] = {}  # with damping: the PI designed without it, for comparison
    if damping is not None:
        # first the PI alone (the search without damping), then the damping with it.  The
        # isolation kept: the targets, or the undamped design's worst case where that falls
        # short of them (the damping must not buy its peak with isolation below either;
        # keeping an undamped design's isolation beyond the targets would leave the peak
        # where it is: 30 -> 28 on K_L +-20 %, M +-10 %, against 24 -> 8 at the targets)
        d0 = _design(ps, base, [from_params(c, rate_hz) for c in pis], allowed,
                     min_return_difference, seed, maxiter, 800)
        allowed_d = np.maximum(allowed, 1.02 * (1.0 - np.array(list(d0.worst_iso_pct.values()))
                                                / 100.0))
        pis = [d0.ctrl] + [replace(d0.ctrl, damping_gain_v_per_m_s2=g, damping_hz=f,
                                   damping_ratio=r)
                           for g, f, r in ((0.2, 300.0, 2.0), (0.1, 300.0, 4.0),
                                           (0.06, 220.0, 2.0), (0.03, 150.0, 1.0))]
        # and a broad band-pass (a high-pass at a few Hz) behind a second-order lead: zeros
        # below the mode, poles near Nyquist
        pis.append(replace(d0.ctrl, damping_gain_v_per_m_s2=0.2, damping_hz=120.0,
                           damping_ratio=10.0, damping_zero_hz=60.0, damping_zero_ratio=0.7,
                           damping_pole_hz=0.45 * rate_hz, damping_pole_ratio=0.5))
        if damping_enabled(base):
            pis.append(base)
        if damping.max_current_a_per_m == 0.0:
            damping = replace(damping, max_current_a_per_m=d0.worst_current_a_per_m)
        undamped = {"worst_rd": d0.worst_rd, "worst_iso_pct": d0.worst_iso_pct,
                    "nominal_iso_pct": d0.nominal_iso_pct, "worst_peak": d0.worst_peak,
                    "nominal_peak": d0.nominal_peak,
                    "worst_amplification": d0.worst_amplification,
                    "worst_current_a_per_m": d0.worst_current_a_per_m}
    starts = [from_params(c, rate_hz, var) for c in pis]
    keys = [f"{f:g}" for f in target_hz]
    # the main design first; each trade-off margin then starts from every design so far, and
    # every margin keeps the best design found for it (a design for a larger margin is a
    # feasible candidate for a smaller one, and may beat a search that got stuck)
    designs: dict[float, Design] = {}
    order = sorted({*tradeoff_margins, min_return_difference},
                   key=lambda r: (r != min_return_difference, abs(r - min_return_difference)))
    if damping is not None:
        # a continuation in the margin: smaller margins first (their designs reach the damping
        # targets more easily), each a start of the next, the larger ones after; the steps
        # are in the trade-off too
        steps = {round(min_return_difference - d, 6) for d in CONTINUATION}
        order = sorted({*order, *(r for r in steps if r > 0.0)},
                       key=lambda r: (r > min_return_difference, r))
    for rd in order:
        main = rd == min_return_difference
        st = starts + [from_params(d.ctrl, rate_hz, var) for d in designs.values()]
        # with damping the landscape has many local minima (the worst case over the set of a
        # peak and a band maximum): the main search is restarted from other seeds, the best kept
        tries = [_design(ps, base, st, allowed_d, rd, seed + k,
                         maxiter if main else maxiter // 3, 800 if main else 300, damping,
                         minimax_starts=MINIMAX_STARTS if rd <= min_return_difference else 1)
                 for k in range(DAMPED_RESTARTS if main and damping is not None else 1)]
        designs[rd] = min(tries, key=lambda d: _cost(d.ctrl, ps, allowed_d, rd, damping))
    for rd in designs:
        costs = [(_cost(d.ctrl, ps, allowed_d, rd, damping), i)
                 for i, d in enumerate(designs.values())]
        best = list(designs.values())[min(costs)[1]]
        if best is not designs[rd]:
            designs[rd] = summarize_design(best.ctrl, ps, allowed, rd, damping)
    design = designs[min_return_difference]
    met = design.feasible and design.score <= 1.0 + 1e-9 and design.damping_met
    # check on fresh interior samples (seed + 1): not used by the search
    chk_pts = design_points(nominal, ranges, n_check, seed + 1, corners=False)
    chk = evaluate(design.ctrl, PlantSet.build(nominal, sensor, chk_pts, rate_hz, target_hz,
                                               machine_sensor=machine_sensor), grid_t=True)
    assert chk.peak is not None and chk.amplification is not None
    check = {"samples": len(chk_pts), "all_stable": chk.all_stable, "worst_rd": chk.worst_rd,
             "worst_iso_pct": {k: float(100 * (1 - t))
                               for k, t in zip(keys, chk.worst_abs_t, strict=True)},
             "worst_peak": float(chk.peak.max()),
             "worst_amplification": float(chk.amplification.max()),
             "worst_current_a_per_m": float(np.max(chk.effort if chk.effort is not None
                                                   else np.nan))}
    tradeoff: list[dict[str, Any]] = [
        {"min_return_difference": rd, "feasible": d.feasible, "worst_rd": d.worst_rd,
         "worst_iso_pct": d.worst_iso_pct, "nominal_iso_pct": d.nominal_iso_pct,
         "worst_peak": d.worst_peak, "worst_amplification": d.worst_amplification,
         "worst_current_a_per_m": d.worst_current_a_per_m}
        for rd, d in sorted(designs.items())]
    if met:
        verdict = (f"every target met at every design point with min|1+L| >= "
                   f"{min_return_difference:g}")
    elif not design.feasible:
        verdict = (f"INFEASIBLE: no controller of this structure keeps min|1+L| >= "
                   f"{min_return_difference:g} at every design point (best "
                   f"{design.worst_rd:.3f}); see the trade-off")
    else:
        short = [f"{k} Hz: worst {design.worst_iso_pct[k]:.1f} % < {p:g} %"
                 for k, p in zip(keys, target_pct, strict=True)
                 if design.worst_iso_pct[k] < p - 1e-9]
        if damping is not None and not design.damping_met:
            # the missed ones only (summarize_design's tolerances)
            if design.worst_peak > damping.peak + 1e-9:
                short.append(f"worst peak |T| {design.worst_peak:.2f} (target <= "
                             f"{damping.peak:g})")
            if design.worst_amplification > damping.amplification + 1e-9:
                short.append(f"worst amplification in {AMPLIFICATION_BAND_HZ[0]:g}-"
                             f"{AMPLIFICATION_BAND_HZ[1]:g} Hz "
                             f"{design.worst_amplification:.2f} (target <= "
                             f"{damping.amplification:g})")
            if design.worst_current_a_per_m > damping.max_current_a_per_m * (1.0 + 1e-6):
                short.append(f"worst current per ground motion "
                             f"{1e-3 * design.worst_current_a_per_m:.2f} mA/um (bound "
                             f"{1e-3 * damping.max_current_a_per_m:g})")
            if design.worst_damping_share > damping.max_share * (1.0 + 1e-6):
                short.append(f"the damping's loop gain at the isolation frequencies "
                             f"{design.worst_damping_share:.3f} of the PI's (bound "
                             f"{damping.max_share:g})")
            short += [f"nominal {k} Hz: {design.nominal_iso_pct[k]:.1f} % < {p:.1f} % (the "
                      f"start controller's - {damping.nominal_slack_pct:g} points)"
                      for k, p in zip(keys, damping.nominal_pct, strict=True)
                      if design.nominal_iso_pct[k] < p - 1e-9]
        smaller = [d for rd, d in sorted(designs.items()) if rd < min_return_difference]
        buys = ""
        if damping is not None and smaller and not design.damping_met:
            lo = smaller[0]
            buys = (f" (min|1+L| >= {lo.min_return_difference:g}: worst peak "
                    f"{lo.worst_peak:.2f}, amplification {lo.worst_amplification:.2f})")
        verdict = (f"margin met, targets NOT all reachable over the set ({'; '.join(short)}); "
                   f"the trade-off shows what a smaller margin would buy{buys}")
    return TuneResult(design, dict(zip(keys, map(float, target_pct), strict=True)), met,
                      ranges, rate_hz, len(pts), check,
                      {"worst_rd": baseline.worst_rd, "worst_iso_pct": baseline.worst_iso_pct,
                       "nominal_iso_pct": baseline.nominal_iso_pct,
                       "worst_peak": baseline.worst_peak,
                       "worst_amplification": baseline.worst_amplification,
                       "worst_current_a_per_m": baseline.worst_current_a_per_m,
                       "stable_everywhere": all(evaluate(base, ps).stable)},
                      tradeoff, verdict, undamped, time.monotonic() - t0,
                      time.process_time() - c0,
                      damping.max_current_a_per_m if damping is not None else math.nan)
