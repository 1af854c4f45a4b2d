"""``hydro-iso plot BAG``: PNG figures of a recorded run.

Writes into ``--out`` (default ``<bag>_plots`` beside the bag):

- ``time_response.png`` in the layout of the paper's Figs. 6-7.  The bag holds neither the
  command voltage nor an uncontrolled run, so the top panel shows the transducer feedback
  ``u_f = K_tp * stroke`` against the ideal displacement-compensation command
  ``u_c* = -K_tp * x_ground`` computed from the true ground motion (``/sim/ground``), with
  ``K_tp = 8000 V/m`` (8 mV/um, Tab. 1); they coincide when the stroke cancels the ground
  motion.  The bottom panel has no uncontrolled curve.
- ``transmissibility.png``: measured H1 ground -> machine with coherence (no model curve: a
  bag carries no model; :func:`hydro_iso.analysis.plots.plot_transmissibility_measured_vs_model`
  takes one).
- ``third_octave.png``: ground and machine band RMS velocity with the VC curves.
- ``actuator.png``: valve current and load pressure with their limits (when recorded).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HELP = "write PNG figures of a recorded bag (time response, transmissibility, spectra)"

#: transducer sensitivity K_tp [V/m] (Tab. 1: 8 mV/um)
K_TP_V_M = 8000.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", help="bag directory or .mcap file")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="output directory (default: <bag>_plots beside the bag)")
    parser.add_argument("--t-start", type=float, default=None, metavar="S",
                        help="steady state starts S seconds after the first ground sample "
                             "(default: half the record)")
    parser.add_argument("--json", action="store_true",
                        help='print {"files": [...]} instead of one file name per line')


def run(args: argparse.Namespace) -> int:
    from hydro_iso.analysis import plots
    from hydro_iso.analysis.report import analyze_signals, load_pressure_pa
    from hydro_iso.analysis.series import SeriesError, align, time_s
    from hydro_iso.analysis.spectra import vc_curve_table
    from hydro_iso.bag.signals import SignalsError, load_signals
    from hydro_iso.cli.common import check_output_dir, one_line
    from hydro_iso.config import ConfigError, number

    bag = Path(args.bag)
    out = Path(args.out) if args.out else bag.parent / f"{bag.stem}_plots"
    try:
        check_output_dir(out, "--out")
        if args.t_start is not None:
            number(args.t_start, "--t-start", "", lo=0.0, unit="s")
        signals = load_signals(bag)
        al = align(signals)
        analysis = analyze_signals(signals, t_start_s=args.t_start)
    except (SignalsError, SeriesError, ConfigError) as err:
        if args.json:
            print(json.dumps({"error": one_line(err)}))
        print(f"hydro-iso plot: {one_line(err)}", file=sys.stderr)
        return 2
    name = bag.stem
    files = [
        plots.plot_time_response(
            out / "time_response.png", al.t_s, -K_TP_V_M * al.ground_m, K_TP_V_M * al.stroke_m,
            al.stroke_m, al.ground_m, None, al.machine_m,
            f"{name}: isolation {analysis.isolation.isolation_pct:.1f} % vs ground",
            steady_start_s=analysis.t_start_s,
            command_label=r"ideal command $u_c^* = -K_{tp} x_{ground}$",
            feedback_label=r"feedback $u_f = K_{tp}\,$stroke",
        ),
        plots.plot_transmissibility_measured_vs_model(
            out / "transmissibility.png", analysis.transmissibility.freq_hz,
            analysis.transmissibility.h1, analysis.transmissibility.coherence,
            input_psd=analysis.transmissibility.input_psd,
            title=f"{name}: measured transmissibility ground -> machine (steady state)",
        ),
        plots.plot_third_octave(
            out / "third_octave.png", analysis.ground_spectrum.centre_hz,
            analysis.ground_spectrum.rms_m_s, analysis.machine_spectrum.rms_m_s,
            vc_curve_table(analysis.ground_spectrum.centre_hz),
            title=f"{name}: one-third-octave RMS velocity (ground "
                  f"{analysis.ground_vc.vc_class or 'none'}, machine "
                  f"{analysis.machine_vc.vc_class or 'none'})",
        ),
    ]
    valve, pa, pb = signals.valve_current_a, signals.pressure_a_pa, signals.pressure_b_pa
    has_pressure = pa is not None and pb is not None
    if valve is not None or has_pressure:
        files.append(plots.plot_actuator_usage(
            out / "actuator.png",
            None if valve is None else time_s(signals, valve, al.t0_ns),
            None if valve is None else valve.value,
            time_s(signals, pa, al.t0_ns) if pa is not None and pb is not None else None,
            load_pressure_pa(pa, pb) if pa is not None and pb is not None else None,
            title=f"{name}: valve current and load pressure",
        ))
    if args.json:
        print(json.dumps({"files": [str(f) for f in files]}))
    else:
        for f in files:
            print(f)
    return 0
