"""``hydro-iso analyze BAG``: isolation, measured transmissibility, limit usage, loop timing and
one-third-octave spectra of a recorded run.

The isolation reference is the ground motion (``/sim/ground``): a live bag has no uncontrolled
run.  Times are seconds since the first ``/sim/ground`` sample.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from hydro_iso.analysis.report import Analysis

HELP = "analyse a recorded bag: isolation, transmissibility, limits, timing, VC spectra"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", help="bag directory or .mcap file")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--t-start", type=float, default=None, metavar="S",
                        help="steady state starts S seconds after the first ground sample "
                             "(default: half the record)")
    parser.add_argument("--freqs", type=float, nargs="+", default=[5.0, 20.0, 30.0],
                        metavar="HZ", help="read the transmissibility at these frequencies")
    parser.add_argument("--nperseg", type=int, default=None,
                        help="Welch segment length for the transmissibility (samples)")
    parser.add_argument("--stroke-limit", type=float, default=100e-6, metavar="M",
                        help="stroke limit [m] (default 100e-6)")
    parser.add_argument("--current-limit", type=float, default=0.020, metavar="A",
                        help="valve current limit [A] (default 0.020)")
    parser.add_argument("--supply-pressure", type=float, default=210e5, metavar="PA",
                        help="supply pressure, bound of the load pressure [Pa] (default 210e5)")


def _table(a: Analysis) -> str:
    from hydro_iso.analysis.spectra import nominal_label
    from hydro_iso.analysis.transmissibility import MIN_INPUT_LEVEL_DB

    iso = a.isolation
    lines = [
        f"bag        {a.source}",
        f"record     {a.duration_s:.3f} s at {a.fs_hz:.1f} Hz; steady state t >= "
        f"{a.t_start_s:.3f} s ({iso.n_samples} samples)",
        "",
        f"isolation  {iso.isolation_pct:6.1f} %   (machine RMS {iso.rms_controlled_m * 1e6:.3f}"
        f" um vs {iso.reference} RMS {iso.rms_reference_m * 1e6:.3f} um)",
        "",
        f"transmissibility ground -> machine (H1, {a.transmissibility.n_averages} averages, "
        f"{a.transmissibility.resolution_hz:.2f} Hz bins)",
        f"  {'f [Hz]':>8} {'|T|':>9} {'|T| [dB]':>9} {'phase':>8} {'coherence':>10} "
        f"{'input [dB]':>11}",
    ]
    for p in a.transmissibility_points:
        note = ("  (no input energy here: leakage)"
                if p.input_level_db < MIN_INPUT_LEVEL_DB else "")
        lines.append(f"  {p.freq_hz:8.2f} {p.magnitude:9.4f} {p.magnitude_db:9.2f} "
                     f"{p.phase_deg:8.1f} {p.coherence:10.3f} {p.input_level_db:11.1f}{note}")
    lines += ["", "limits", f"  {'quantity':<14} {'max |x|':>12} {'limit':>12} {'used':>8} "
              f"{'at limit':>9}"]
    scale = {"m": (1e6, "um"), "A": (1e3, "mA"), "Pa": (1e-5, "bar")}
    for u in a.usage.items():
        k, unit = scale.get(u.unit, (1.0, u.unit))
        lines.append(f"  {u.quantity:<14} {u.max_abs * k:9.3f} {unit:<3}{u.limit * k:9.3f} "
                     f"{unit:<3}{u.usage_pct:6.1f} % {100 * u.fraction_at_limit:7.2f} %")
    missing = [n for n, u in (("stroke", a.usage.stroke), ("current", a.usage.current),
                              ("load_pressure", a.usage.load_pressure)) if u is None]
    if missing:
        lines.append(f"  (not recorded: {', '.join(missing)})")
    lines += ["", "timing (header stamps; latency = log time - stamp)",
              f"  {'topic':<22} {'rate':>8} {'jitter p99':>11} {'max period':>11} {'gaps':>5} "
              f"{'lat p50':>9} {'lat p99':>9} {'lat max':>9}"]
    for topic, t in a.timing.items():
        lat = t.latency
        lat_cols = (
            f"{'-':>9} {'-':>9} {'-':>9}" if lat is None
            else f"{lat.p50_us:7.0f}us {lat.p99_us:7.0f}us {lat.max_us:7.0f}us"
            + ("" if lat.clocks_comparable else "  (clocks differ)")
        )
        lines.append(f"  {topic:<22} {t.rate_hz:6.1f}Hz {t.jitter_p99_us:9.1f}us "
                     f"{t.period_max_us:9.1f}us {t.n_gaps:5d} {lat_cols}")
    lines += ["", "one-third-octave RMS velocity [um/s] (steady state)",
              f"  {'band [Hz]':>9} {'ground':>10} {'machine':>10}"]
    g, m = a.ground_spectrum, a.machine_spectrum
    for k, c in enumerate(g.centre_hz):
        flag = "" if g.resolved[k] else "  (not resolved)"
        lines.append(f"  {nominal_label(c):>9} {g.rms_m_s[k] * 1e6:10.3f} "
                     f"{m.rms_m_s[k] * 1e6:10.3f}{flag}")
    lines += [
        f"  {'total':>9} {g.total_rms_m_s * 1e6:10.3f} {m.total_rms_m_s * 1e6:10.3f}",
        f"  criterion met: ground {a.ground_vc.vc_class or 'none'}, "
        f"machine {a.machine_vc.vc_class or 'none'}",
    ]
    unresolved = g.centre_hz[~g.resolved & (g.centre_hz <= 81.0)]
    if unresolved.size:
        lines.append(
            f"  ({unresolved.size} bands up to {nominal_label(unresolved.max())} Hz are not "
            f"resolved by {a.duration_s - a.t_start_s:.2f} s of steady state: their energy is "
            "smeared over neighbouring bands and the class may be optimistic)"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from hydro_iso.analysis.report import analyze_signals
    from hydro_iso.analysis.series import SeriesError
    from hydro_iso.analysis.usage import Limits
    from hydro_iso.bag.signals import SignalsError, load_signals
    from hydro_iso.cli.common import one_line
    from hydro_iso.config import ConfigError, number

    try:
        for flag, value, unit in (("--stroke-limit", args.stroke_limit, "m"),
                                  ("--current-limit", args.current_limit, "A"),
                                  ("--supply-pressure", args.supply_pressure, "Pa")):
            number(value, flag, "", lo=0.0, lo_open=True, unit=unit)
        if args.t_start is not None:
            number(args.t_start, "--t-start", "", lo=0.0, unit="s")
        for f in args.freqs:
            number(f, "--freqs", "", lo=0.0, lo_open=True, unit="Hz")
        if args.nperseg is not None and args.nperseg < 8:
            raise ConfigError(f"--nperseg {args.nperseg}: a Welch segment needs at least 8 "
                              "samples")
        signals = load_signals(args.bag)
        analysis = analyze_signals(
            signals,
            Limits(stroke_m=args.stroke_limit, current_a=args.current_limit,
                   supply_pressure_pa=args.supply_pressure),
            t_start_s=args.t_start, freqs_hz=args.freqs, nperseg=args.nperseg,
        )
    except (SignalsError, SeriesError, ConfigError) as err:
        if args.json:
            print(json.dumps({"error": one_line(err)}))
        print(f"hydro-iso analyze: {one_line(err)}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(json_safe(analysis.to_json()), allow_nan=False))
    else:
        print(_table(analysis))
    return 0


def json_safe(obj: object) -> object:
    """``obj`` with every NaN or infinite float replaced by None (JSON has no NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    return obj
