"""``hydro-iso tune``: worst-case controller design over a plant uncertainty set."""

from __future__ import annotations

import argparse
from dataclasses import asdict
from pathlib import Path
from typing import Any

from hydro_iso.cli.common import USER_ERRORS, fail, print_json, table

HELP = ("design PI + notch + feedforward (and optionally active damping) for the worst case "
        "over an uncertainty set (min|1+L| at every corner), write a controller file")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--plant-params", type=Path, default=None, metavar="FILE",
                        help="plant parameter YAML (e.g. from `hydro-iso identify --out`; "
                             "default: config/hydro_iso.yaml)")
    parser.add_argument("--uncertainty", default="", metavar="SPEC",
                        help="factor ranges NAME=LO:HI,... over K_ce, K_Q, K_L, M (default "
                             "K_ce=0.5:1.5,K_Q=0.8:1.2,K_L=0.8:1.2,M=0.9:1.1; unnamed keep it) "
                             "and the realtime loop's, absolute in the unit of the name: "
                             "delay_samples=LO:HI extra whole samples of command delay (every "
                             "integer a level; default 0:0), machine_accel_hz=LO:HI the machine "
                             "accelerometer's bandwidth (levels LO and HI, inf = ideal; "
                             "default: the plant file's machine_accel_bandwidth_hz)")
    parser.add_argument("--rate", type=float, default=None, metavar="HZ",
                        help="control rate [Hz] (default: the start controller's)")
    parser.add_argument("--controller", default="tuned",
                        help="start point and fixed fields (preset or YAML; default tuned)")
    parser.add_argument("--freqs", type=float, nargs="+", default=[5.0, 20.0], metavar="HZ",
                        help="frequencies to isolate (default 5 20)")
    parser.add_argument("--targets", type=float, nargs="+", default=None, metavar="PCT",
                        help="worst-case isolation targets [%%] per frequency (default 90 60)")
    parser.add_argument("--min-return-difference", type=float, default=0.5, metavar="R",
                        help="min |1+L| required at every design point (default 0.5)")
    parser.add_argument("--interior", type=int, default=20, metavar="N",
                        help="seeded interior design points besides the 3^4 corners (default 20)")
    parser.add_argument("--active-damping", action="store_true",
                        help="also design band-limited machine-acceleration feedback "
                             "(/machine/imu) for the peak and amplification targets")
    parser.add_argument("--peak", type=float, default=None, metavar="T",
                        help="with --active-damping: worst-case peak |T| target (default 6)")
    parser.add_argument("--max-amplification", type=float, default=None, metavar="X",
                        help="with --active-damping: worst-case |T| / |T passive| target over "
                             "50-150 Hz (default 1.5)")
    parser.add_argument("--max-current", type=float, default=None, metavar="MA_PER_UM",
                        help="with --active-damping: bound on the valve current a ground "
                             "motion needs at any frequency [mA per um] (default: what the PI "
                             "designed without damping needs)")
    parser.add_argument("--seed", type=int, default=1, help="sampling and search seed")
    parser.add_argument("--out", type=Path, default=None, metavar="YAML",
                        help="write the controller file (ros__parameters layout)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def controller_yaml(ctrl: Any, header: list[str]) -> str:
    import yaml

    body = {"controller": {"ros__parameters": {k: float(v) for k, v in asdict(ctrl).items()}}}
    text: str = yaml.safe_dump(body, sort_keys=False)
    return "".join(f"# {line}\n" for line in header) + text


def set_text(name: str, lo: float, hi: float) -> str:
    """One entry of the uncertainty set as the header states it."""
    if name == "delay_samples":
        return f"extra delay {lo:g}-{hi:g} samples"
    if name == "machine_accel_hz":
        return f"machine accelerometer {lo:g} and {hi:g} Hz"
    return f"{name} x[{lo:g}, {hi:g}]"


def run(args: argparse.Namespace) -> int:
    from hydro_iso.config import load_controller, load_settings
    from hydro_iso.core.tune import DampingTargets, TuneError, parse_uncertainty, tune

    try:
        s = load_settings(args.plant_params)
        start = load_controller(args.controller, args.rate)
        if start is None:
            raise TuneError("--controller none has nothing to tune; give a preset or a file")
        rate = float(args.rate or start.control_rate_hz)
        targets = args.targets if args.targets is not None else (
            [90.0, 60.0][: len(args.freqs)] + [0.0] * max(0, len(args.freqs) - 2))
        if args.interior < 0:
            raise TuneError("--interior must be >= 0")
        if not args.active_damping and (args.peak, args.max_amplification,
                                        args.max_current) != (None, None, None):
            raise TuneError("--peak, --max-amplification and --max-current are targets of "
                            "--active-damping")
        damping = DampingTargets(6.0 if args.peak is None else args.peak,
                                 1.5 if args.max_amplification is None
                                 else args.max_amplification,
                                 0.0 if args.max_current is None else 1e3 * args.max_current)
        res = tune(s.plant, s.sensor, start, rate_hz=rate, target_hz=args.freqs,
                   target_pct=targets, uncertainty=parse_uncertainty(args.uncertainty),
                   min_return_difference=args.min_return_difference,
                   n_interior=args.interior, seed=args.seed,
                   damping=damping if args.active_damping else None,
                   machine_sensor=s.machine.sensor())
    except (TuneError, *USER_ERRORS) as err:
        return fail("tune", err)
    d = res.design
    out: dict[str, Any] = res.to_json()
    if args.out is not None:
        unc = ", ".join(set_text(k, lo, hi) for k, (lo, hi) in res.uncertainty.items())
        header = [
            "Designed by `hydro-iso tune` (worst case over an uncertainty set, linear plant).",
            f"Set: {unc}; {res.design_points} design points at {rate:g} Hz; "
            f"plant: {args.plant_params or 'config/hydro_iso.yaml'}.",
            f"Worst case: min|1+L| {d.worst_rd:.3f} (required {d.min_return_difference:g}), "
            "isolation " + ", ".join(f"{k} Hz {v:.1f} %" for k, v in d.worst_iso_pct.items())
            + "; nominal " + ", ".join(f"{k} Hz {v:.1f} %" for k, v in d.nominal_iso_pct.items())
            + ".",
            f"Peak |T|: worst {d.worst_peak:.2f}, nominal {d.nominal_peak:.2f}; worst "
            f"|T|/|T passive| in 50-150 Hz {d.worst_amplification:.2f}; worst valve current "
            f"per ground motion {1e-3 * d.worst_current_a_per_m:.2f} mA/um"
            + ("; active damping needs /machine/imu." if d.ctrl.damping_gain_v_per_m_s2 else "."),
            f"Verdict: {res.verdict}.",
        ]
        if res.tradeoff:
            header.append("Trade-off, required min|1+L| -> worst peak |T|, amplification, "
                          "isolation " + "/".join(f"{k}" for k in res.targets_pct) + " Hz: "
                          + "; ".join(
                              f"{t['min_return_difference']:g} -> {t['worst_peak']:.2f}, "
                              f"{t['worst_amplification']:.2f}, "
                              + "/".join(f"{v:.1f}" for v in t["worst_iso_pct"].values())
                              + " %" for t in res.tradeoff) + ".")
        try:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(controller_yaml(d.ctrl, header))
        except OSError as err:
            return fail("tune", err)
        out["out"] = str(args.out)
    if args.json:
        print_json(out)
        return 0
    keys = list(res.targets_pct)
    print(f"verdict: {res.verdict}")
    print(f"({res.design_points} design points, checked on {res.check['samples']} fresh "
          f"samples: all stable {res.check['all_stable']}, min|1+L| "
          f"{res.check['worst_rd']:.3f}; {res.seconds:.1f} s, CPU {res.cpu_seconds:.1f} s)\n")
    peak_t = f"<= {damping.peak:g}" if args.active_damping else ""
    amp_t = f"<= {damping.amplification:g}" if args.active_damping else ""
    cur_t = (f"<= {1e-3 * res.max_current_a_per_m:.3g}" if args.active_damping else "")
    rows: list[tuple[object, ...]] = [
        ("target", *[f"{res.targets_pct[k]:g} %" for k in keys], "", "", peak_t, amp_t, cur_t)]
    rows.append(("start controller (worst)", *[res.baseline["worst_iso_pct"][k] for k in keys],
                 res.baseline["worst_rd"], res.baseline["stable_everywhere"],
                 res.baseline["worst_peak"], res.baseline["worst_amplification"],
                 1e-3 * res.baseline["worst_current_a_per_m"]))
    rows.append(("start controller (nominal)",
                 *[res.baseline["nominal_iso_pct"][k] for k in keys], "", "", "", "", ""))
    if res.undamped:
        u = res.undamped
        rows.append(("PI without damping (worst)", *[u["worst_iso_pct"][k] for k in keys],
                     u["worst_rd"], "", u["worst_peak"], u["worst_amplification"],
                     1e-3 * u["worst_current_a_per_m"]))
    rows.append(("design (worst)", *[d.worst_iso_pct[k] for k in keys], d.worst_rd,
                 d.feasible, d.worst_peak, d.worst_amplification,
                 1e-3 * d.worst_current_a_per_m))
    rows.append(("design (nominal)", *[d.nominal_iso_pct[k] for k in keys], "", "",
                 d.nominal_peak, "", ""))
    print(table(rows, ("isolation %", *[f"{k} Hz" for k in keys], "min|1+L|", "stable+margin",
                       "peak |T|", "ampl. 50-150 Hz", "mA per um")))
    print("\ntrade-off (worst-case isolation against the required margin):")
    print(table([(t["min_return_difference"], t["feasible"], t["worst_rd"],
                  *[t["worst_iso_pct"][k] for k in keys], *[t["nominal_iso_pct"][k] for k in keys],
                  t["worst_peak"], t["worst_amplification"], 1e-3 * t["worst_current_a_per_m"])
                 for t in res.tradeoff],
                ("min|1+L| >=", "met", "got", *[f"worst {k} Hz" for k in keys],
                 *[f"nominal {k} Hz" for k in keys], "worst peak", "worst ampl.",
                 "mA per um")))
    print("\ncontroller:")
    print(table([(k, v) for k, v in asdict(d.ctrl).items()], ("parameter", "value")))
    if args.out is not None:
        print(f"\nwritten: {args.out}")
    return 0
