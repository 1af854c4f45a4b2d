"""Plant models: valve, chambers, piston and moving mass on the membrane spring, ground input.

Coordinates (REP 103: SI, z up): ``x_machine_m`` is the absolute vertical displacement of the
machine from its static equilibrium, ``x_ground_m`` that of the bridge support; the stroke
measured by the transducer is ``x_machine - x_ground``.  The membrane spring K_L, the mount
damping C (Eq. 15) and the piston friction B (Fig. 3) all act on the stroke, so

    M x_m'' = A_p P_L - K_L (x_m - x_g) - (C + B)(x_m' - x_g')          (Eqs. 7, 8, 10, 15)

Linear plant (Eqs. 1, 9, 10):  Q'' = w_n^2 (K_Q i - Q) - 2 zeta w_n Q'  and
(V_t / 4 beta) P_L' = Q - A_p (x_m' - x_g') - K_ce P_L.

Nonlinear plant (Eqs. 2-8): second-order spool (position in equivalent amperes), four metering
edges with the orifice equation (regularised square root), one pressure state per chamber with a
volume that changes with stroke, pressures kept within [cavitation, supply], and end stops.

Both plants hold the current constant over a sample (the DAC's zero-order hold) and take the
ground between samples as the cubic Hermite interpolant of its sampled displacement and
velocity (:func:`discretize_hermite`; exact for cubic motion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple, Protocol

import numpy as np
import scipy.linalg

from hydro_iso.core.arrays import FloatArray
from hydro_iso.core.params import PlantParams


class GroundSample(NamedTuple):
    """Ground (bridge support) motion at one instant."""

    x_m: float
    v_m_s: float
    a_m_s2: float


GROUND_AT_REST = GroundSample(0.0, 0.0, 0.0)


class PlantOutput(NamedTuple):
    """What the plant (or a hardware driver) reports at a sample instant."""

    stroke_m: float
    stroke_velocity_m_s: float
    force_n: float
    pressure_a_pa: float
    pressure_b_pa: float
    x_machine_m: float
    v_machine_m_s: float
    at_end_stop: bool


class LinearState(NamedTuple):
    """State of :class:`LinearPlant`; ``x_ground_m``, ``v_ground_m_s``: the ground sample the
    state was advanced to."""

    flow_m3_s: float  # Q, the valve flow
    flow_rate_m3_s2: float  # Q'
    load_pressure_pa: float  # P_L = P_a - P_b
    x_machine_m: float
    v_machine_m_s: float
    x_ground_m: float
    v_ground_m_s: float


class NonlinearState(NamedTuple):
    """State of :class:`NonlinearPlant` (the spool position in equivalent amperes)."""

    spool_a: float
    spool_rate_a_s: float
    pressure_a_pa: float
    pressure_b_pa: float
    x_machine_m: float
    v_machine_m_s: float
    x_ground_m: float
    v_ground_m_s: float


PlantState = LinearState | NonlinearState
# the steps build their state with tuple.__new__: the NamedTuple's own __new__ would add ~0.3 us
# per step (a fifth of the linear step)
_new_state = tuple.__new__


class Plant(Protocol):
    """One sample of the actuator: the contract the nodes and the offline loop rely on.

    The state is the model's own :data:`PlantState` (pass back what the same plant returned)."""

    @property
    def params(self) -> PlantParams: ...

    @property
    def dt_s(self) -> float: ...

    def initial_state(self, ground: GroundSample = GROUND_AT_REST) -> PlantState: ...

    def step(self, state: Any, current_a: float, ground0: GroundSample,
             ground1: GroundSample) -> PlantState:
        """Advance one sample ``dt_s`` with the current held and the ground the cubic Hermite
        interpolant of ``ground0`` and ``ground1``."""
        ...

    def output(self, state: Any) -> PlantOutput: ...


def continuous_matrices(prm: PlantParams) -> tuple[FloatArray, FloatArray]:
    """Linear plant ``x' = A x + B u``, x = [Q, Q', P_L, x_m, v_m], u = [i, x_g, v_g]."""
    wn, z = prm.valve_natural_freq_rad_s, prm.valve_damping_ratio
    kh = 4.0 * prm.bulk_modulus_pa / prm.total_volume_m3
    ap, m, kl, c = prm.piston_area_m2, prm.mass_kg, prm.load_stiffness_n_per_m, \
        prm.total_damping_n_s_per_m
    A = np.array([
        [0.0, 1.0, 0.0, 0.0, 0.0],
        [-wn * wn, -2.0 * z * wn, 0.0, 0.0, 0.0],
        [kh, 0.0, -kh * prm.flow_pressure_coeff_m3_per_s_per_pa, 0.0, -kh * ap],
        [0.0, 0.0, 0.0, 0.0, 1.0],
        [0.0, 0.0, ap / m, -kl / m, -c / m],
    ])
    B = np.array([
        [0.0, 0.0, 0.0],
        [wn * wn * prm.flow_gain_m3_per_s_per_a, 0.0, 0.0],
        [0.0, 0.0, kh * ap],
        [0.0, 0.0, 0.0],
        [0.0, kl / m, c / m],
    ])
    return A, B


# Typical magnitudes of the linear states, for a well-conditioned matrix exponential.
_LINEAR_SCALE = np.array([1e-4, 1e-1, 1e6, 1e-5, 1e-2])


def phi_functions(Z: FloatArray, order: int) -> list[FloatArray]:
    """[e^Z, phi_1(Z), ..., phi_order(Z)], phi_k(Z) = sum_i Z^i / (i + k)!, from one expm."""
    n = Z.shape[0]
    big = np.zeros((n * (order + 1), n * (order + 1)))
    big[:n, :n] = Z
    for k in range(order):
        big[k * n:(k + 1) * n, (k + 1) * n:(k + 2) * n] = np.eye(n)
    e = scipy.linalg.expm(big)
    return [e[:n, k * n:(k + 1) * n] for k in range(order + 1)]


def hermite_rows(h: float) -> FloatArray:
    """Rows mapping (x0, v0, x1, v1) to the coefficients c0..c3 of the cubic Hermite
    interpolant x(tau) = sum c_j tau^j on [0, h] (v = x' at both ends)."""
    return np.array([
        [1.0, 0.0, 0.0, 0.0],
        [0.0, 1.0, 0.0, 0.0],
        [-3.0 / h**2, -2.0 / h, 3.0 / h**2, -1.0 / h],
        [2.0 / h**3, 1.0 / h**2, -2.0 / h**3, 1.0 / h**2],
    ])


def discretize_hermite(A: FloatArray, b_hold: FloatArray, b_x: FloatArray, b_v: FloatArray,
                       dt_s: float, scale: FloatArray) -> tuple[FloatArray, FloatArray,
                                                              FloatArray]:
    """Exact discretisation of x' = A x + b_hold u + b_x x_g + b_v v_g over one step ``dt_s``
    with u held (ZOH) and the ground the cubic Hermite interpolant of its end values:

    ``x1 = Phi x0 + g_hold u + H @ (x_g0, v_g0, x_g1, v_g1)``, exact for ground motion that is
    a cubic over the step (so O(dt^4) for smooth motion; the FOH error would be O(dt^2)).
    ``scale`` is a diagonal state scaling used only to condition the matrix exponential.
    """
    d = scale
    Az = A * (1.0 / d)[:, None] * d[None, :]
    e, *phis = phi_functions(Az * dt_s, 4)
    # Gamma_j = int_0^h e^{A(h - tau)} tau^j dtau = j! h^{j+1} phi_{j+1}(A h)
    gammas = [math.factorial(j) * dt_s ** (j + 1) * (phis[j] * d[:, None] / d[None, :])
              for j in range(4)]
    phi = e * d[:, None] / d[None, :]
    g_hold = gammas[0] @ b_hold
    rows = np.vstack([hermite_rows(dt_s), np.zeros((1, 4))])
    H = np.zeros((A.shape[0], 4))
    for j in range(4):
        forcing = np.outer(b_x, rows[j]) + (j + 1) * np.outer(b_v, rows[j + 1])
        H += gammas[j] @ forcing
    return phi, g_hold, H


@dataclass(frozen=True)
class LinearPlant:
    """The linearised plant of Eqs. 1, 9, 10 with ground input, discretised exactly.

    State: :class:`LinearState` (Q [m^3/s], Q' [m^3/s^2], P_L [Pa], x_m [m], v_m [m/s],
    x_g [m], v_g [m/s]); the last two are the ground sample the state was advanced to.
    """

    params: PlantParams
    dt_s: float

    def __post_init__(self) -> None:
        A, B = continuous_matrices(self.params)
        mats = discretize_hermite(A, B[:, 0], B[:, 1], B[:, 2], self.dt_s, _LINEAR_SCALE)
        object.__setattr__(self, "_mats", mats)
        # one row per state: 5 Phi entries, the held-current gain, 4 ground entries (scalar
        # Python is ~5x faster than numpy for a 5-state step)
        phi, g_hold, H = mats
        rows = np.hstack([phi, g_hold[:, None], H])
        object.__setattr__(self, "_rows", tuple(tuple(r) for r in rows.tolist()))

    @property
    def matrices(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(Phi, g_hold, H) of :func:`discretize_hermite`: current held, ground Hermite."""
        return self._mats  # type: ignore[attr-defined, no-any-return]

    def initial_state(self, ground: GroundSample = GROUND_AT_REST) -> LinearState:
        """At rest at static equilibrium on a ground that is at ``ground``."""
        return LinearState(0.0, 0.0, 0.0, ground.x_m, 0.0, ground.x_m, ground.v_m_s)

    def step(self, state: LinearState, current_a: float, ground0: GroundSample,
             ground1: GroundSample) -> LinearState:
        x0, x1, x2, x3, x4 = state[:5]
        g0, g1, g2, g3 = ground0.x_m, ground0.v_m_s, ground1.x_m, ground1.v_m_s
        out = [r[0] * x0 + r[1] * x1 + r[2] * x2 + r[3] * x3 + r[4] * x4 + r[5] * current_a
               + r[6] * g0 + r[7] * g1 + r[8] * g2 + r[9] * g3
               for r in self._rows]  # type: ignore[attr-defined]
        return _new_state(LinearState, (*out, g2, g3))

    def output(self, state: LinearState) -> PlantOutput:
        _, _, pl, xm, vm, xg, vg = state
        prm = self.params
        ps2 = 0.5 * prm.supply_pressure_pa
        return PlantOutput(xm - xg, vm - vg, prm.piston_area_m2 * pl, ps2 + 0.5 * pl,
                           ps2 - 0.5 * pl, xm, vm, False)


def orifice(dp_pa: float, laminar_pa: float) -> tuple[float, float]:
    """Regularised signed square root of the orifice equation (Eq. 2) and its derivative.

    g(dp) = dp / (dp^2 + p_lam^2)^(1/4): -> sign(dp) sqrt(|dp|) for |dp| >> p_lam and linear
    (laminar) with slope 1/sqrt(p_lam) near zero, smooth everywhere.  Flow = k * area * g.
    """
    r = dp_pa * dp_pa + laminar_pa * laminar_pa
    q = math.sqrt(math.sqrt(r))
    return dp_pa / q, (0.5 * dp_pa * dp_pa + laminar_pa * laminar_pa) / (r * q)


@dataclass(frozen=True)
class ValveCalibration:
    """Orifice-valve constants chosen so that its linearisation at null (spool centred, both
    chambers at P_S/2, piston centred) gives exactly K_Q and K_ce of Eqs. 11-14."""

    edge_coeff: float  # k: flow = k * opening[A] * g(dp) [m^3/s]
    underlap_a: float  # u: each edge is open by (u +- spool) in equivalent amperes

    @staticmethod
    def from_params(prm: PlantParams) -> ValveCalibration:
        g, dg = orifice(0.5 * prm.supply_pressure_pa, prm.laminar_pressure_pa)
        k = prm.flow_gain_m3_per_s_per_a / (2.0 * g)
        u = prm.flow_pressure_coeff_m3_per_s_per_pa / (k * dg)
        return ValveCalibration(k, u)

    def chamber_flows(self, spool_a: float, pa: float, pb: float, prm: PlantParams
                      ) -> tuple[float, float, float, float]:
        """Net flows into chambers A and B [m^3/s] and dQ_a/dP_a, dQ_b/dP_b [m^3/(s*Pa)]."""
        k, u, ps, lam = self.edge_coeff, self.underlap_a, prm.supply_pressure_pa, \
            prm.laminar_pressure_pa
        open_p = u + spool_a
        open_m = u - spool_a
        open_p = open_p if open_p > 0.0 else 0.0
        open_m = open_m if open_m > 0.0 else 0.0
        g1, d1 = orifice(ps - pa, lam)  # P -> A
        g2, d2 = orifice(pa, lam)  # A -> T
        g3, d3 = orifice(ps - pb, lam)  # P -> B
        g4, d4 = orifice(pb, lam)  # B -> T
        qa = k * (open_p * g1 - open_m * g2)
        qb = k * (open_m * g3 - open_p * g4)
        return qa, qb, -k * (open_p * d1 + open_m * d2), -k * (open_m * d3 + open_p * d4)


_SPOOL_SCALE = np.array([1e-2, 1e1])
_MECH_SCALE = np.array([1e-5, 1e-2])


@dataclass(frozen=True)
class NonlinearPlant:
    """Spool dynamics, orifice valve, two compressible chambers, piston, mass, end stops.

    State: :class:`NonlinearState` (spool [A], spool' [A/s], P_a [Pa], P_b [Pa], x_m [m],
    v_m [m/s], x_g [m], v_g [m/s]).
    Each sample is split into ``substeps``; per sub-step the spool and the mechanics are advanced
    by their exact discretisations, and each chamber pressure by an exponential-Euler step
    (exact for the pressure equation linearised at the start of the sub-step), so the stiff
    hydraulic pole (~1.3e5 rad/s) is integrated stably at any step.
    """

    params: PlantParams
    dt_s: float
    substeps: int = 2

    def __post_init__(self) -> None:
        prm = self.params
        h = self.dt_s / self.substeps
        wn, z = prm.valve_natural_freq_rad_s, prm.valve_damping_ratio
        av = np.array([[0.0, 1.0], [-wn * wn, -2.0 * z * wn]])
        bv = np.array([[0.0], [wn * wn]])
        e0, e1 = phi_functions(av * h, 1)
        pv, gv = e0, h * (e1 @ bv[:, 0])
        m, kl, c = prm.mass_kg, prm.load_stiffness_n_per_m, prm.total_damping_n_s_per_m
        am = np.array([[0.0, 1.0], [-kl / m, -c / m]])
        bm = np.array([[0.0, 0.0, 0.0], [1.0 / m, kl / m, c / m]])
        pm, gf, hm = discretize_hermite(am, bm[:, 0], bm[:, 1], bm[:, 2], h, _MECH_SCALE)
        object.__setattr__(self, "_h", h)
        object.__setattr__(self, "_spool", (*pv.ravel().tolist(), *gv.ravel().tolist()))
        object.__setattr__(self, "_mech", (*pm.ravel().tolist(), *gf.tolist(),
                                           *hm.ravel().tolist()))
        taus = np.arange(self.substeps + 1) * h
        # ground at the sub-step boundaries from the sample's Hermite cubic: rows map
        # (x0, v0, x1, v1) -> x(tau_j) and v(tau_j)
        hr = hermite_rows(self.dt_s)
        px = np.vstack([taus ** j for j in range(4)]).T @ hr
        pv_ = np.vstack([j * taus ** max(j - 1, 0) for j in range(4)]).T @ hr
        object.__setattr__(self, "_ground_rows", (px.tolist(), pv_.tolist()))
        object.__setattr__(self, "calibration", ValveCalibration.from_params(prm))

    calibration: ValveCalibration = None  # type: ignore[assignment]  # set in __post_init__

    def initial_state(self, ground: GroundSample = GROUND_AT_REST) -> NonlinearState:
        ps2 = 0.5 * self.params.supply_pressure_pa
        return NonlinearState(0.0, 0.0, ps2, ps2, ground.x_m, 0.0, ground.x_m, ground.v_m_s)

    def step(self, state: NonlinearState, current_a: float, ground0: GroundSample,
             ground1: GroundSample) -> NonlinearState:
        prm = self.params
        k, u = self.calibration.edge_coeff, self.calibration.underlap_a
        ps, lam2 = prm.supply_pressure_pa, prm.laminar_pressure_pa ** 2
        sqrt, expm1 = math.sqrt, math.expm1
        s, sd, pa, pb, xm, vm, _, _ = state
        v11, v12, v21, v22, gv1, gv2 = self._spool  # type: ignore[attr-defined]
        (m11, m12, m21, m22, f1, f2, h11, h12, h13, h14,
         h21, h22, h23, h24) = self._mech  # type: ignore[attr-defined]
        rows_x, rows_v = self._ground_rows  # type: ignore[attr-defined]
        q0, q1, q2, q3 = ground0.x_m, ground0.v_m_s, ground1.x_m, ground1.v_m_s
        gxs = [a * q0 + b * q1 + c * q2 + d * q3 for a, b, c, d in rows_x]
        gvs = [a * q0 + b * q1 + c * q2 + d * q3 for a, b, c, d in rows_v]
        h: float = self._h  # type: ignore[attr-defined]
        n = self.substeps
        ap = prm.piston_area_m2
        beta = prm.bulk_modulus_pa
        v0 = 0.5 * prm.total_volume_m3
        pmin, pmax = prm.cavitation_pressure_pa, prm.supply_pressure_pa
        lim = prm.stroke_limit_m
        for j in range(n):
            xg, vg, xg1, vg1 = gxs[j], gvs[j], gxs[j + 1], gvs[j + 1]
            y = xm - xg
            yd = vm - vg
            s_new = v11 * s + v12 * sd + gv1 * current_a
            sd = v21 * s + v22 * sd + gv2 * current_a
            # ValveCalibration.chamber_flows and orifice(), inlined (this is the hot loop)
            sm = 0.5 * (s + s_new)
            s = s_new
            op = u + sm
            om = u - sm
            op = op if op > 0.0 else 0.0
            om = om if om > 0.0 else 0.0
            d1, d2, d3, d4 = ps - pa, pa, ps - pb, pb
            r1, r2, r3, r4 = d1 * d1 + lam2, d2 * d2 + lam2, d3 * d3 + lam2, d4 * d4 + lam2
            q1, q2, q3, q4 = sqrt(sqrt(r1)), sqrt(sqrt(r2)), sqrt(sqrt(r3)), sqrt(sqrt(r4))
            qa = k * (op * d1 / q1 - om * d2 / q2)
            qb = k * (om * d3 / q3 - op * d4 / q4)
            ja = -k * (op * (0.5 * d1 * d1 + lam2) / (r1 * q1)
                       + om * (0.5 * d2 * d2 + lam2) / (r2 * q2))
            jb = -k * (om * (0.5 * d3 * d3 + lam2) / (r3 * q3)
                       + op * (0.5 * d4 * d4 + lam2) / (r4 * q4))
            ka = beta / (v0 + ap * y)
            kb = beta / (v0 - ap * y)
            # exponential Euler: P(t) = P + f (e^{J t} - 1) / J, with its exact sub-step mean
            fa = ka * (qa - ap * yd)
            fb = kb * (qb + ap * yd)
            za = ka * ja * h
            zb = kb * jb * h
            if za < -1e-9:
                e1 = expm1(za) / za
                pa_new, pa_avg = pa + fa * h * e1, pa + fa * h * (e1 - 1.0) / za
            else:
                pa_new, pa_avg = pa + fa * h, pa + 0.5 * fa * h
            if zb < -1e-9:
                e1 = expm1(zb) / zb
                pb_new, pb_avg = pb + fb * h * e1, pb + fb * h * (e1 - 1.0) / zb
            else:
                pb_new, pb_avg = pb + fb * h, pb + 0.5 * fb * h
            pa = pmin if pa_new < pmin else (pmax if pa_new > pmax else pa_new)
            pb = pmin if pb_new < pmin else (pmax if pb_new > pmax else pb_new)
            force = ap * (pa_avg - pb_avg)
            xm, vm = (m11 * xm + m12 * vm + f1 * force
                      + h11 * xg + h12 * vg + h13 * xg1 + h14 * vg1,
                      m21 * xm + m22 * vm + f2 * force
                      + h21 * xg + h22 * vg + h23 * xg1 + h24 * vg1)
            y = xm - xg1
            if y > lim or y < -lim:
                stop = lim if y > 0.0 else -lim
                xm = xg1 + stop
                if (vm - vg1) * stop > 0.0:
                    vm = vg1
        return _new_state(NonlinearState, (s, sd, pa, pb, xm, vm, ground1.x_m, ground1.v_m_s))

    def output(self, state: NonlinearState) -> PlantOutput:
        _, _, pa, pb, xm, vm, xg, vg = state
        y = xm - xg
        return PlantOutput(y, vm - vg, self.params.piston_area_m2 * (pa - pb), pa, pb, xm, vm,
                           abs(y) >= self.params.stroke_limit_m * (1.0 - 1e-9))

    def derivatives(self, state: NonlinearState | FloatArray, current_a: float,
                    ground: GroundSample) -> FloatArray:
        """Right-hand side of the same equations (no clamps), for a reference integrator."""
        prm = self.params
        s, sd, pa, pb, xm, vm = (float(v) for v in state[:6])
        wn, z = prm.valve_natural_freq_rad_s, prm.valve_damping_ratio
        qa, qb, _, _ = self.calibration.chamber_flows(s, pa, pb, prm)
        y, yd = xm - ground.x_m, vm - ground.v_m_s
        ap, v0 = prm.piston_area_m2, 0.5 * prm.total_volume_m3
        acc = (ap * (pa - pb) - prm.load_stiffness_n_per_m * y
               - prm.total_damping_n_s_per_m * yd) / prm.mass_kg
        return np.array([
            sd,
            wn * wn * (current_a - s) - 2.0 * z * wn * sd,
            prm.bulk_modulus_pa / (v0 + ap * y) * (qa - ap * yd),
            prm.bulk_modulus_pa / (v0 - ap * y) * (qb + ap * yd),
            vm,
            acc,
        ])


PlantKind = Literal["linear", "nonlinear"]


def make_plant(kind: PlantKind, params: PlantParams, dt_s: float, substeps: int = 2) -> Plant:
    """The plant model ``kind`` sampled at ``dt_s`` (``substeps``: the nonlinear model's)."""
    if kind == "linear":
        return LinearPlant(params, dt_s)
    if kind == "nonlinear":
        return NonlinearPlant(params, dt_s, substeps)
    raise ValueError(f"plant kind {kind!r}: expected 'linear' or 'nonlinear'")
