"""``hydro-iso paper``: every claim of HSM2014 beside this project's value, reproduced or not.

Each claim is evaluated for the paper's Tab. 2 gains and for this project's ``tuned`` design,
on the linear plant (the paper's model, Eqs. 9-10) and the nonlinear one (Eqs. 2-8, which
respects the 210 bar supply).  The verdict column says whether the paper's figure is met and,
where it is not, why.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hydro_iso.cli.common import USER_ERRORS, check_output_dir, fail, print_json, table

HELP = "reproduce the paper's claims (table) and its Figs. 5-7 (PNGs)"



@dataclass
class Row:
    claim: str
    paper: str
    ours: str
    verdict: str
    note: str = ""

    def as_list(self) -> list[str]:
        return [self.claim, self.paper, self.ours, self.verdict, self.note]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("runs/paper"),
                        help="folder for the figures (default: runs/paper)")
    parser.add_argument("--no-plots", action="store_true", help="skip the figures")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _verdict(ok: bool) -> str:
    return "reproduced" if ok else "NOT reproduced"


def implied_driver_gain(plant: Any, ctrl: Any, rise_s: float) -> float:
    """Driver gain [A/V] for which the paper's K_i gives Tab. 2's rise time.

    Far below the 142 Hz mode the loop is K_i / s times the static gain K_tp S_0 D
    (S_0 = K_Q A_p / (K_ce K_L) m/A), i.e. a first-order lag with tau = 1 / (K_i K_tp S_0 D)
    and a 10-90 % rise time of tau ln 9.
    """
    gain: float = math.log(9.0) / (rise_s * ctrl.ki_per_s * plant.transducer_v_per_m
                                   * plant.static_stroke_m_per_a)
    return gain


def run(args: argparse.Namespace) -> int:
    from hydro_iso.analysis.transmissibility import step_info
    from hydro_iso.config import load_case, load_controller, load_settings
    from hydro_iso.core.envelope import blocked_load_pressure_pa, max_static_stroke_m
    from hydro_iso.core.loop import command_step, simulate, summarize
    from hydro_iso.core.lti import passive_closed_form, report
    from hydro_iso.core.params import with_changes

    try:
        if not args.no_plots:
            check_output_dir(args.out, "--out")
        s = load_settings()
        paper = load_controller("paper")
        tuned = load_controller("tuned")
        tuned2 = load_controller("tuned_2khz")
        cases = {name: load_case(name) for name in ("case1", "case2")}
    except USER_ERRORS as err:
        return fail("paper", err)
    assert paper is not None and tuned is not None and tuned2 is not None
    plant = s.plant
    rate = tuned.control_rate_hz
    rows: list[Row] = []
    data: dict[str, Any] = {"rate_hz": rate, "valve_driver_a_per_v": plant.valve_driver_a_per_v}

    rep_t = report(plant, tuned, s.sensor, rate)
    rep_p = report(plant, paper, s.sensor, rate)
    rep_passive = report(plant, None, s.sensor, rate)
    data["transmissibility"] = {"tuned": rep_t.to_json(), "paper": rep_p.to_json(),
                                "passive": rep_passive.to_json()}
    rows.append(Row("machine mode", "~142 Hz", f"{rep_t.mode_hz:.1f} Hz",
                    _verdict(abs(rep_t.mode_hz - 142.0) < 3.0),
                    "sqrt(K_L/M)/2pi = 141.9 Hz; the oil adds A_p^2/K_ce = 1414 N s/m damping"))
    rows.append(Row("closed loop stable (Tab. 2)", "stable",
                    f"paper gains: {'stable' if rep_p.stable else 'UNSTABLE'} "
                    f"(GM {rep_p.gain_margin_db:.1f} dB, min|1+L| "
                    f"{rep_p.min_return_difference:.2f}); tuned: "
                    f"{'stable' if rep_t.stable else 'UNSTABLE'} "
                    f"(GM {rep_t.gain_margin_db:.1f} dB, PM {rep_t.phase_margin_deg:.0f} deg, "
                    f"min|1+L| {rep_t.min_return_difference:.2f})",
                    _verdict(rep_p.stable),
                    "stability from the closed-loop poles; with error in V (8 mV/um) and output "
                    "in V to a 2 mA/V driver, K_i=64776 gives a ~180 Hz crossover on top of the "
                    "lightly damped 142 Hz mode"))
    rows.append(Row("isolation band (|T|<1)", "up to ~30 Hz",
                    f"paper gains: {'unstable' if not rep_p.stable else f'{rep_p.band_hz:.1f} Hz'}"
                    f"; tuned: {rep_t.band_low_hz:.2g}-{rep_t.band_hz:.1f} Hz",
                    _verdict(rep_p.stable and rep_p.band_hz >= 25.0)
                    + (" (tuned: yes)" if rep_t.band_hz >= 25.0 else ""),
                    f"tuned |T|: 5 Hz {1 - rep_t.iso_pct_at['5'] / 100:.3f}, 20 Hz "
                    f"{1 - rep_t.iso_pct_at['20'] / 100:.3f}, 30 Hz "
                    f"{1 - rep_t.iso_pct_at['30'] / 100:.3f}; peak {rep_t.peak:.1f} at "
                    f"{rep_t.peak_hz:.0f} Hz vs passive {rep_passive.peak:.1f}"))

    # the mount damping reading: C (Sec. 3.5, zeta_m) and B (Tab. 1) as two terms or as one
    one_term = with_changes(plant, friction_n_s_per_m=0.0)
    rep_one = report(one_term, None, s.sensor, rate)
    rep_one_t = report(one_term, tuned, s.sensor, rate)
    eq15 = passive_closed_form(with_changes(one_term, piston_area_m2=1e-12),
                               np.geomspace(100.0, 200.0, 4001))
    data["mount_damping"] = {
        "default_reading": "C + B (two terms)",
        "c_n_s_per_m": plant.mount_damping_n_s_per_m, "b_n_s_per_m": plant.friction_n_s_per_m,
        "oil_n_s_per_m": plant.piston_area_m2 ** 2 / plant.flow_pressure_coeff_m3_per_s_per_pa,
        "passive_peak_two_terms": rep_passive.peak, "passive_peak_one_term": rep_one.peak,
        "passive_peak_eq15_alone": float(np.max(np.abs(eq15))),
        "tuned_on_one_term": rep_one_t.to_json()}
    rows.append(Row("passive peak (Fig. 5)", "~25 (Eq. 15, zeta_m 0.02)",
                    f"C + B (default): {rep_passive.peak:.1f}; C alone (B = 0): "
                    f"{rep_one.peak:.1f}; Eq. 15 alone: {np.max(np.abs(eq15)):.1f}",
                    "reading-dependent",
                    f"C = 2 zeta_m w_m M = {plant.mount_damping_n_s_per_m:.0f} N s/m (Sec. 3.5) "
                    f"and B = {plant.friction_n_s_per_m:.0f} N s/m (Tab. 1) are most likely the "
                    "same friction term (Eq. 8's F_f, Eq. 10's C s x, Fig. 3's B); the defaults "
                    "add them "
                    "(the conservative reading for isolation at the mode is the other one: with "
                    f"B = 0 the tuned loop has peak {rep_one_t.peak:.1f}, min|1+L| "
                    f"{rep_one_t.min_return_difference:.2f}); set friction_n_s_per_m: 0 for the "
                    "one-term reading"))

    # Tab. 2 step response, for the driver gain the table implies
    drv = implied_driver_gain(plant, paper, 0.337)
    plant_tab2 = with_changes(plant, valve_driver_a_per_v=drv)
    # a linear step response like MATLAB's step(): small step, output limit out of the way
    step_v = 1e-3
    t, fb = command_step(plant_tab2, with_changes(paper, output_limit_v=1e3), rate, 3.0, step_v)
    info = step_info(t, fb, y_final=step_v, y_initial=0.0)
    rep_tab2 = report(plant_tab2, paper, s.sensor, rate)
    data["tab2"] = {"implied_driver_a_per_v": drv, "step": info.to_json(),
                    "transmissibility": rep_tab2.to_json()}
    rows.append(Row("Tab. 2 rise / settling / overshoot / peak", "0.337 s / 0.602 s / ~0 % / "
                    "0.998",
                    f"{info.rise_time_s:.3f} s / {info.settling_time_s:.3f} s / "
                    f"{info.overshoot_pct:.1f} % / {info.peak / step_v:.3f}",
                    _verdict(abs(info.settling_time_s - 0.602) < 0.06 and info.overshoot_pct < 1),
                    f"only with a driver gain of {drv * 1e3:.4f} mA/V (1/{0.002 / drv:.0f} of "
                    "+-10 V -> +-20 mA), implied by the rise time; that loop is a first-order lag "
                    f"(tau {info.rise_time_s / math.log(9):.3f} s) and isolates "
                    f"{rep_tab2.iso_pct_at['5']:.1f} % at 5 Hz: Tab. 2 and the isolation claims "
                    "cannot both hold"))

    # the time-domain cases
    sims: dict[str, Any] = {}
    for cname, case in cases.items():
        for ctrl_name, ctrl in (("paper", paper), ("tuned", tuned)):
            for kind in ("linear", "nonlinear"):
                r = simulate(case.motion, case.duration_s, rate, plant, ctrl, s.sensor, kind)
                p = simulate(case.motion, case.duration_s, rate, plant, None, s.sensor, kind)
                summ = summarize(r, p, plant, case.steady_start_s)
                sims[f"{cname}/{ctrl_name}/{kind}"] = (r, p, summ)
    data["cases"] = {k: v[2].to_json() for k, v in sims.items()}
    claims = {"case1": 80.0, "case2": 65.0}
    p_blocked = blocked_load_pressure_pa(plant, plant.valve_max_current_a)
    for cname, target in claims.items():
        parts = []
        for key in (f"{cname}/paper/linear", f"{cname}/tuned/linear", f"{cname}/tuned/nonlinear"):
            summ = sims[key][2]
            parts.append(f"{key.split('/', 1)[1]} "
                         + (f"{summ.isolation_pct:.1f} %" if summ.stable else "unstable"))
        best_lin = sims[f"{cname}/tuned/linear"][2]
        best_nl = sims[f"{cname}/tuned/nonlinear"][2]
        amp = 20e-6 if cname == "case1" else 10e-6
        need_i = amp / plant.static_stroke_m_per_a
        need_p = amp * plant.load_stiffness_n_per_m / plant.piston_area_m2
        rows.append(Row(f"{cname} isolation", f"~{target:.0f} %", "; ".join(parts),
                        _verdict(best_nl.isolation_pct >= target - 2.0)
                        + (" (linear plant: yes)" if best_lin.isolation_pct >= target - 2.0
                           else ""),
                        f"cancelling {amp * 1e6:.0f} um needs {need_i * 1e3:.1f} mA "
                        f"(limit {plant.valve_max_current_a * 1e3:.0f}) and "
                        f"{need_p / 1e5:.0f} bar (supply {plant.supply_pressure_pa / 1e5:.0f}); "
                        f"nonlinear stroke is capped near A_p P_L,blocked(20 mA)/K_L = "
                        f"{max_static_stroke_m(plant) * 1e6:.2f} um (the underlapped valve's "
                        f"blocked-port pressure, {p_blocked / 1e5:.0f} bar = "
                        f"{p_blocked / plant.supply_pressure_pa:.2f} P_S, not the supply); "
                        "tuned saturation "
                        f"{best_nl.saturated}"))
    max_stroke = max(v[2].max_stroke_m for k, v in sims.items() if "/tuned/" in k)
    max_stroke_p = max(v[2].max_stroke_m for k, v in sims.items() if "/paper/" in k)
    rows.append(Row("stroke within +-100 um", "yes",
                    f"tuned {max_stroke * 1e6:.1f} um; paper gains {max_stroke_p * 1e6:.1f} um",
                    _verdict(max_stroke_p <= plant.stroke_limit_m),
                    "the paper gains limit-cycle against the current limit"))

    # dependence on the valve driver gain (the paper does not state its units)
    drv_rows = []
    for gain in (0.002, 2e-4, drv, 2e-6):
        pl = with_changes(plant, valve_driver_a_per_v=gain)
        rp = report(pl, paper, s.sensor, rate)
        c2 = cases["case2"]
        r = simulate(c2.motion, c2.duration_s, rate, pl, paper, s.sensor, "linear")
        p = simulate(c2.motion, c2.duration_s, rate, pl, None, s.sensor, "linear")
        summ = summarize(r, p, pl, c2.steady_start_s)
        drv_rows.append({"driver_a_per_v": gain, "stable": rp.stable,
                         "gain_margin_db": rp.gain_margin_db,
                         "min_return_difference": rp.min_return_difference,
                         "iso_5hz_pct": rp.iso_pct_at["5"], "iso_20hz_pct": rp.iso_pct_at["20"],
                         "case2_linear_isolation_pct": summ.isolation_pct})
    data["paper_gains_vs_driver_gain"] = drv_rows

    # achievable isolation against the control rate
    rate_rows = []
    for name, ctrl in (("tuned", tuned), ("tuned_2khz", tuned2)):
        for r_hz in (1000.0, 2000.0, 5000.0):
            c = with_changes(ctrl, control_rate_hz=r_hz)
            rp = report(plant, c, s.sensor, r_hz)
            rate_rows.append({"controller": name, "rate_hz": r_hz, "stable": rp.stable,
                              "gain_margin_db": rp.gain_margin_db,
                              "phase_margin_deg": rp.phase_margin_deg,
                              "min_return_difference": rp.min_return_difference,
                              "iso_5hz_pct": rp.iso_pct_at["5"],
                              "iso_20hz_pct": rp.iso_pct_at["20"],
                              "iso_30hz_pct": rp.iso_pct_at["30"], "peak": rp.peak})
    data["isolation_vs_rate"] = rate_rows

    if not args.no_plots:
        data["figures"] = _figures(args.out, s, paper, tuned, plant_tab2, rate, sims, cases)
    data["claims"] = [r.__dict__ for r in rows]
    if args.json:
        print_json(data)
        return 0
    print(table([r.as_list()[:4] for r in rows], ("claim", "paper", "this project", "verdict")))
    print("\nnotes:")
    for row in rows:
        print(f"- {row.claim}: {row.note}")
    print("\npaper gains (Kp 0.981, Ki 64776) against the valve driver gain (linear plant):")
    print(table([(f"{d['driver_a_per_v'] * 1e3:.4g} mA/V", d["stable"], d["gain_margin_db"],
                  d["min_return_difference"], d["iso_5hz_pct"], d["iso_20hz_pct"],
                  d["case2_linear_isolation_pct"]) for d in drv_rows],
                ("driver", "stable", "GM dB", "min|1+L|", "iso 5 Hz %", "iso 20 Hz %",
                 "case2 sim %")))
    print("\nachievable isolation against the control rate (linear plant, one sample delay):")
    print(table([(d["controller"], d["rate_hz"], d["stable"], d["gain_margin_db"],
                  d["phase_margin_deg"], d["min_return_difference"], d["iso_5hz_pct"],
                  d["iso_20hz_pct"], d["iso_30hz_pct"], d["peak"]) for d in rate_rows],
                ("design", "rate Hz", "stable", "GM dB", "PM deg", "min|1+L|", "iso 5",
                 "iso 20", "iso 30", "peak |T|")))
    if "figures" in data:
        print("\nfigures:", ", ".join(data["figures"]))
    return 0


def _figures(out: Path, s: Any, paper: Any, tuned: Any, plant_tab2: Any, rate: float,
             sims: dict[str, Any], cases: dict[str, Any]) -> list[str]:
    from hydro_iso.analysis.plots import plot_bode, plot_time_response
    from hydro_iso.core.lti import frequency_grid, loop_response

    out.mkdir(parents=True, exist_ok=True)
    f = frequency_grid(rate, 0.1, 500.0, 2000)
    resp_t = loop_response(s.plant, tuned, s.sensor, rate, f)
    resp_2 = loop_response(plant_tab2, paper, s.sensor, rate, f)
    paths = [plot_bode(out / "fig5_transmissibility.png", {
        "passive mount": (f, resp_t.passive),
        "tuned (this project)": (f, resp_t.transmissibility),
        f"paper gains, driver {plant_tab2.valve_driver_a_per_v * 1e3:.3g} mA/V (Tab. 2 reading)":
            (f, resp_2.transmissibility),
    }, f"Fig. 5: closed-loop transmissibility x_machine/x_ground ({rate:g} Hz control)")]
    for fig, cname in (("fig6", "case1"), ("fig7", "case2")):
        for kind in ("nonlinear", "linear"):
            r, p, _ = sims[f"{cname}/tuned/{kind}"]
            paths.append(plot_time_response(
                out / f"{fig}_{cname}_tuned_{kind}.png", r.t_s, r.command_v, r.feedback_v,
                r.stroke_m, r.ground_m, p.machine_m, r.machine_m,
                f"Fig. {fig[-1]}: {cases[cname].motion.description}; tuned, {kind} plant",
                stroke_limit_m=s.plant.stroke_limit_m,
                steady_start_s=cases[cname].steady_start_s))
    return [str(p) for p in paths]
