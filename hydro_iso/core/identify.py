"""Plant identification from an excitation run (``hydro-iso identify``).

Data: the applied valve current, the stroke, the load pressure P_a - P_b and (if it moves) the
ground displacement, on the plant's sample grid, during a periodic excitation
(:class:`~hydro_iso.core.excitation.Multisine`).  After the first period (the start transient),
each whole period is transformed; at the excited lines the spectra are exact (no leakage), and
their period-to-period scatter is the noise.

Model: the exactly sampled linear plant of :class:`~hydro_iso.core.plant.LinearPlant` (the model
every other command uses), with the stroke and the load pressure per held current and per
ground motion.  The fit (scipy least squares, log parameters) matches both outputs at every
excited line with relative residuals.  Why both: with A_p known (geometry), the pressure and the
stroke together fix the mechanics absolutely (A_p P_L = M x_m'' + c y' + K_L y), and the
pressure per current fixes K_Q / K_ce; K_Q and K_ce separately come only from the piston's
loading of the pressure (A_p y' against K_ce P_L, a few per cent near the mode), so their
confidence intervals are wider than their ratio's - the report says so.

Parameters and the band each needs (refused, with the reason, when the data has no coherent
energy there; refused too when the fit's 95 % interval is wider than +-50 %):
K_Q, K_ce (static band and the mode), K_L, M, damping C + B (the mode), valve w_n and zeta
(around w_n / 2 pi, below Nyquist), bulk modulus beta (high band; weakly visible).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import scipy.optimize
import scipy.signal

from hydro_iso.core.arrays import ComplexArray, FloatArray
from hydro_iso.core.params import ParameterError, PlantParams, with_changes
from hydro_iso.core.plant import LinearPlant


class IdentifyError(ValueError):
    """Data that cannot support an identification at all (one line: why)."""


def plant_frf(prm: PlantParams, rate_hz: float, freq_hz: FloatArray
              ) -> tuple[ComplexArray, ComplexArray]:
    """Sampled stroke and load pressure per ampere held, at ``freq_hz``."""
    h = _frf(prm, rate_hz, np.asarray(freq_hz, dtype=float))
    return h[0], h[1]


def _frf(prm: PlantParams, rate_hz: float, f: FloatArray) -> ComplexArray:
    """(4, F): stroke/current, P_L/current, stroke/ground, P_L/ground of the sampled plant."""
    dt = 1.0 / rate_hz
    w = 2.0 * math.pi * f
    z = np.exp(1j * w * dt)
    phi, g_hold, H = LinearPlant(prm, dt).matrices
    n = phi.shape[0]
    res = np.linalg.inv(z[:, None, None] * np.eye(n)[None] - phi[None])
    ground_in = np.stack([np.ones_like(z), 1j * w, z, 1j * w * z], axis=1) @ H.T
    xi = res @ g_hold
    xg = np.einsum("kij,kj->ki", res, ground_in)
    return np.array([xi[:, 3], xi[:, 2], xg[:, 3] - 1.0, xg[:, 2]])


#: fitted name -> (PlantParams field or the total damping, description)
PARAMETERS: dict[str, str] = {
    "K_Q": "flow_gain_m3_per_s_per_a",
    "K_ce": "flow_pressure_coeff_m3_per_s_per_pa",
    "K_L": "load_stiffness_n_per_m",
    "M": "mass_kg",
    "c_total": "total_damping_n_s_per_m",
    "w_n": "valve_natural_freq_rad_s",
    "zeta_v": "valve_damping_ratio",
    "beta": "bulk_modulus_pa",
}


def _value(prm: PlantParams, name: str) -> float:
    return float(getattr(prm, PARAMETERS[name]))


def _with(prm: PlantParams, vals: dict[str, float]) -> PlantParams:
    """The model plant: the total damping is carried as friction with zeta_m = 0 (the two act
    on the stroke velocity only as their sum)."""
    ch: dict[str, float] = {PARAMETERS[k]: v for k, v in vals.items() if k != "c_total"}
    c_tot = vals.get("c_total", prm.total_damping_n_s_per_m)
    ch["mount_damping_ratio"] = 0.0
    ch["friction_n_s_per_m"] = c_tot
    return with_changes(prm, **ch)


@dataclass(frozen=True)
class Spectra:
    """Period-averaged spectra at the excited lines."""

    freq_hz: FloatArray
    current: ComplexArray
    stroke: ComplexArray
    pressure: ComplexArray
    ground: ComplexArray
    stroke_sd: FloatArray  # standard deviation of the period mean (per line)
    pressure_sd: FloatArray
    coherence_stroke: FloatArray
    coherence_pressure: FloatArray
    periods: int
    period_s: float


def detect_period(current: FloatArray, rate_hz: float, lo_s: float = 0.05,
                  hi_s: float = 10.0) -> int:
    """Samples per period of a periodic excitation (the lag of best self-match), or 0."""
    x = np.asarray(current, dtype=float) - float(np.mean(current))
    n = x.size
    lo, hi = max(2, round(lo_s * rate_hz)), min(n // 2, round(hi_s * rate_hz))
    if hi <= lo:
        return 0
    spec = np.fft.rfft(x, 2 * n)
    ac = np.fft.irfft(spec * np.conj(spec))[:n]
    overlap = n - np.arange(n)
    ac = ac / np.maximum(overlap, 1)
    # every multiple of the period matches as well as the period itself: take the shortest lag
    # that matches (to rounding) as well as the best one
    window = ac[lo:hi + 1]
    best = float(np.max(window))
    k = lo + int(np.argmax(window >= best - 1e-6 * abs(best)))
    seg = x[k:]
    err = float(np.sqrt(np.mean((seg - x[: seg.size]) ** 2)))
    return k if err <= 1e-3 * float(np.sqrt(np.mean(x * x))) + 1e-15 else 0


def spectra(current: FloatArray, stroke: FloatArray, pressure: FloatArray, ground: FloatArray,
            rate_hz: float, period: int) -> Spectra:
    n_per = current.size // period - 1  # the first period is the start transient
    if n_per < 2:
        raise IdentifyError(f"{current.size / rate_hz:.2f} s of data is under three periods of "
                            f"the excitation ({period / rate_hz:g} s): one to settle, two to "
                            "average")
    sl = slice(period, period * (n_per + 1))

    def per(x: FloatArray) -> ComplexArray:
        out: ComplexArray = np.fft.rfft(np.asarray(x[sl], dtype=float).reshape(n_per, period),
                                      axis=1) / period
        return out

    ci, cy, cp, cg = per(current), per(stroke), per(pressure), per(ground)
    mag = np.abs(ci.mean(0))
    lines = np.nonzero(mag > 1e-3 * mag.max())[0]
    lines = lines[lines > 0]
    f = lines * rate_hz / period
    fs, segs = rate_hz, period

    def coh(y: FloatArray) -> FloatArray:
        fc, c = scipy.signal.coherence(current[sl], y[sl], fs=fs, window="boxcar",
                                       nperseg=segs, noverlap=0, detrend=False)
        return np.asarray(np.interp(f, fc, c))

    def sd(c: ComplexArray) -> FloatArray:
        out: FloatArray = c[:, lines].std(0, ddof=1) / math.sqrt(n_per)
        return out

    return Spectra(f, ci.mean(0)[lines], cy.mean(0)[lines], cp.mean(0)[lines],
                   cg.mean(0)[lines], sd(cy), sd(cp), coh(stroke), coh(pressure), n_per,
                   period / rate_hz)


@dataclass
class ParameterFit:
    name: str
    field: str
    configured: float
    value: float  # fitted (or the configured value when refused)
    ci95_low: float = math.nan
    ci95_high: float = math.nan
    fitted: bool = False
    refused: str = ""  # the reason, when not fitted


@dataclass
class Identification:
    parameters: dict[str, ParameterFit]
    plant: PlantParams  # configured plant with the fitted values (mount damping distributed)
    delay_samples: int
    mode_hz: float
    mode_damping: float
    residual_rms_rel: dict[str, float]  # RMS relative misfit of stroke and pressure
    pressure_gain_pa_per_a: float  # fitted K_Q / K_ce
    pressure_gain_ci95_rel: float
    coherence_min: dict[str, float]
    lines: int
    band_hz: tuple[float, float]
    periods: int
    period_s: float
    notes: list[str] = field(default_factory=list)
    seconds: float = 0.0  # CPU time of the fit

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["plant"] = asdict(self.plant)
        return d


def _bands(prm: PlantParams, mode_hz: float, rate_hz: float) -> dict[str, tuple[float, float]]:
    valve_hz = prm.valve_natural_freq_rad_s / (2.0 * math.pi)
    return {"static": (0.0, 0.3 * mode_hz), "mode": (0.7 * mode_hz, 1.4 * mode_hz),
            "valve": (0.5 * valve_hz, min(2.0 * valve_hz, 0.5 * rate_hz)),
            "high": (1.5 * mode_hz, 0.5 * rate_hz)}


NEEDS: dict[str, tuple[str, ...]] = {
    "K_Q": ("static", "mode"), "K_ce": ("static", "mode"), "K_L": ("mode",), "M": ("mode",),
    "c_total": ("mode",), "w_n": ("valve",), "zeta_v": ("valve",), "beta": ("high",),
}


def identify(current_a: FloatArray, stroke_m: FloatArray, load_pressure_pa: FloatArray,
             rate_hz: float, configured: PlantParams, ground_m: FloatArray | None = None,
             *, max_delay: int = 3, min_coherence: float = 0.9, max_ci_rel: float = 0.5,
             saturation: dict[str, float] | None = None) -> Identification:
    """Fit the plant to an excitation run; ``current_a[k]`` is the command sent at sample k
    (applied from a later sample: the delay in samples is estimated, 0..``max_delay``).
    ``saturation``: fraction of samples at each limit (refused above 0.1 %)."""
    import time

    t0 = time.process_time()
    cur = np.asarray(current_a, dtype=float)
    y = np.asarray(stroke_m, dtype=float)
    p = np.asarray(load_pressure_pa, dtype=float)
    n = min(cur.size, y.size, p.size)
    g = np.zeros(n) if ground_m is None else np.asarray(ground_m, dtype=float)[:n]
    cur, y, p = cur[:n], y[:n], p[:n]
    if not (np.all(np.isfinite(cur)) and np.all(np.isfinite(y)) and np.all(np.isfinite(p))):
        raise IdentifyError("the data has non-finite samples")
    for limit, frac in (saturation or {}).items():
        if frac > 1e-3:
            raise IdentifyError(f"{100 * frac:.1f} % of the samples are at the {limit} limit: "
                                "a saturated plant is not the linear model; lower the "
                                "excitation amplitude")
    period = detect_period(cur, rate_hz)
    if period == 0:
        raise IdentifyError("the valve current is not a periodic excitation (no period between "
                            "0.05 and 10 s repeats to 1e-3): record a `hydro-iso excite` run")
    sp_raw = spectra(cur, y, p, g, rate_hz, period)
    # the measured mode: the stroke-per-current peak
    h_y = sp_raw.stroke / sp_raw.current
    mode_hz = float(sp_raw.freq_hz[int(np.argmax(np.abs(h_y)))])
    bands = _bands(configured, mode_hz, rate_hz)
    good = (sp_raw.coherence_stroke >= min_coherence) & \
        (sp_raw.coherence_pressure >= min_coherence)
    if good.sum() < 8:
        raise IdentifyError(f"only {int(good.sum())} excited lines have coherence >= "
                            f"{min_coherence:g}: no usable energy (noise or the wrong topics)")
    notes: list[str] = []
    refused: dict[str, str] = {}
    for name, needs in NEEDS.items():
        for b in needs:
            lo, hi = bands[b]
            inside = good & (sp_raw.freq_hz >= lo) & (sp_raw.freq_hz <= hi)
            if inside.sum() < 3:
                refused[name] = (f"no coherent energy in its band ({b}: {lo:.0f}-{hi:.0f} Hz, "
                                 f"{int(inside.sum())} lines with coherence >= "
                                 f"{min_coherence:g})")
                break
    free = [k for k in PARAMETERS if k not in refused]
    if not free:
        raise IdentifyError("no parameter has coherent energy in its band")
    base = {k: _value(configured, k) for k in PARAMETERS}
    f_good = sp_raw.freq_hz[good]
    theta0 = np.log([base[k] for k in free])

    def residuals(theta: FloatArray, d: int) -> FloatArray:
        if np.any(np.abs(theta - theta0) > math.log(100.0)):  # 100x off the configured plant
            return np.full(4 * f_good.size, 1e3)
        vals = dict(base)
        vals.update({k: float(math.exp(v)) for k, v in zip(free, theta, strict=True)})
        try:
            prm = _with(configured, vals)
        except ParameterError:
            return np.full(4 * f_good.size, 1e3)
        h = _frf(prm, rate_hz, f_good)
        lag = np.exp(-2j * math.pi * f_good * d / rate_hz)
        i_k, g_k = sp_raw.current[good] * lag, sp_raw.ground[good]
        ey = (sp_raw.stroke[good] - h[0] * i_k - h[2] * g_k) / np.abs(sp_raw.stroke[good])
        ep = (sp_raw.pressure[good] - h[1] * i_k - h[3] * g_k) / np.abs(sp_raw.pressure[good])
        return np.concatenate([ey.real, ey.imag, ep.real, ep.imag])

    def fit(d: int, start: FloatArray, nfev: int) -> tuple[float, int, Any]:
        r = scipy.optimize.least_squares(residuals, start, args=(d,), method="lm",
                                         x_scale=1.0, max_nfev=nfev)
        return float(np.sum(r.fun ** 2)), d, r

    # the delay: a full fit at one sample (a controller answering each sample), short fits
    # from that solution at the others; a full refit if another delay fits better
    best = fit(min(1, max_delay), theta0, 200 * len(free))
    for d in range(max_delay + 1):
        if d != best[1]:
            trial = fit(d, best[2].x, 10 * len(free))
            if trial[0] < 0.5 * best[0]:
                best = fit(d, trial[2].x, 200 * len(free))
    cost, delay, sol = best
    m = sol.fun.size
    dof = max(1, m - len(free))
    s2 = cost / dof
    jtj = sol.jac.T @ sol.jac
    try:
        cov = s2 * np.linalg.inv(jtj)
        sd_log = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        cov = np.full((len(free), len(free)), math.inf)
        sd_log = np.full(len(free), math.inf)
    fitted = {k: float(math.exp(v)) for k, v in zip(free, sol.x, strict=True)}
    params: dict[str, ParameterFit] = {}
    for k in PARAMETERS:
        pf = ParameterFit(k, PARAMETERS[k], base[k], base[k])
        if k in refused:
            pf.refused = refused[k]
        else:
            i = free.index(k)
            lo = float(math.exp(sol.x[i] - 1.96 * sd_log[i]))
            hi = float(math.exp(sol.x[i] + 1.96 * sd_log[i]))
            pf.ci95_low, pf.ci95_high = lo, hi
            if not math.isfinite(sd_log[i]) or 1.96 * sd_log[i] > math.log1p(max_ci_rel):
                pf.refused = (f"not supported by the data: 95 % interval {lo:.4g}..{hi:.4g} is "
                              f"wider than +-{100 * max_ci_rel:.0f} %")
            else:
                pf.value, pf.fitted = fitted[k], True
        params[k] = pf
    # K_Q and K_ce apart rest on the piston's few-per-cent loading of the pressure; their
    # ratio (the pressure gain, hence the static stroke per current) is far better determined.
    # If only the pair is unsupported, keep the configured K_Q and take K_ce from the ratio.
    ratio = ratio_ci = math.nan
    if "K_Q" in free and "K_ce" in free:
        iq, ic = free.index("K_Q"), free.index("K_ce")
        lr = sol.x[iq] - sol.x[ic]
        var = float(cov[iq, iq] + cov[ic, ic] - 2.0 * cov[iq, ic])
        if not math.isfinite(var):
            var = math.inf
        ratio = float(math.exp(lr))
        ratio_ci = float(math.expm1(1.96 * math.sqrt(max(var, 0.0))))
        q, c = params["K_Q"], params["K_ce"]
        if not (q.fitted and c.fitted) and ratio_ci <= max_ci_rel:
            c.value = q.value / ratio
            c.fitted = True
            c.refused = ""
            notes.append(f"K_Q and K_ce apart are not supported by the data; their ratio "
                         f"K_Q/K_ce = {ratio:.4g} Pa/A is (+-{100 * ratio_ci:.1f} %, 95 %): "
                         f"K_Q kept at {q.value:.4g} ({'fitted' if q.fitted else 'configured'})"
                         f", K_ce = K_Q / ratio = {c.value:.4g}")
    accepted = {k: v.value for k, v in params.items()}
    model = _with(configured, accepted)
    # the mount damping reading: keep B, put the rest in zeta_m (they act only as a sum)
    c_tot = accepted["c_total"]
    ch = {PARAMETERS[k]: v for k, v in accepted.items() if k != "c_total"}
    out_plant = with_changes(configured, **ch)
    c_mount = c_tot - configured.friction_n_s_per_m
    if params["c_total"].fitted:
        if c_mount >= 0.0:
            zeta = c_mount / (2.0 * out_plant.natural_freq_rad_s * out_plant.mass_kg)
            out_plant = with_changes(out_plant, mount_damping_ratio=zeta)
            notes.append(f"damping C + B = {c_tot:.0f} N s/m: B kept at "
                         f"{configured.friction_n_s_per_m:.0f}, zeta_m = {zeta:.4f}")
        else:
            out_plant = with_changes(out_plant, mount_damping_ratio=0.0,
                                     friction_n_s_per_m=c_tot)
            notes.append(f"damping C + B = {c_tot:.0f} N s/m is below the configured B: "
                         "written as B with zeta_m = 0")
    fit_model = _with(configured, {**base, **fitted})  # the residual of the fit itself
    h = _frf(fit_model, rate_hz, f_good)
    lag = np.exp(-2j * math.pi * f_good * delay / rate_hz)
    i_k = sp_raw.current[good] * lag
    res_y = np.abs(sp_raw.stroke[good] - h[0] * i_k - h[2] * sp_raw.ground[good])
    res_p = np.abs(sp_raw.pressure[good] - h[1] * i_k - h[3] * sp_raw.ground[good])
    rel = {"stroke": float(np.sqrt(np.mean((res_y / np.abs(sp_raw.stroke[good])) ** 2))),
           "pressure": float(np.sqrt(np.mean((res_p / np.abs(sp_raw.pressure[good])) ** 2)))}
    from hydro_iso.core.lti import passive_mode_hz
    from hydro_iso.core.plant import continuous_matrices

    lam = np.linalg.eigvals(continuous_matrices(model)[0])
    osc = lam[np.abs(lam.imag) > 1.0]
    zeta_all = -osc.real / np.abs(osc)
    return Identification(
        params, out_plant, delay, passive_mode_hz(model), float(np.min(zeta_all)), rel,
        ratio, ratio_ci,
        {"stroke": float(sp_raw.coherence_stroke[good].min()),
         "pressure": float(sp_raw.coherence_pressure[good].min())},
        int(good.sum()), (float(f_good.min()), float(f_good.max())), sp_raw.periods,
        sp_raw.period_s, notes, time.process_time() - t0)
