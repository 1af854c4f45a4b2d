"""``hydro-iso transmissibility``: linearised sampled closed loop x_machine / x_ground."""

from __future__ import annotations

import argparse
from pathlib import Path

from hydro_iso.cli.common import (
    USER_ERRORS,
    add_model_arguments,
    fail,
    load_model,
    print_json,
    table,
)

HELP = "linearised closed-loop transmissibility 0.1-500 Hz, margins and closed-loop poles"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_model_arguments(parser, plant=False)
    parser.add_argument("--plot", type=Path, default=None, metavar="PNG",
                        help="write a Bode plot (Fig. 5 layout) of controlled vs passive")
    parser.add_argument("--extra-delay", type=int, default=0, metavar="SAMPLES",
                        help="whole samples of command delay beyond the one of computation "
                             "(a realtime command that misses the next sample instant: 1; "
                             "default 0). The machine accelerometer is the config's "
                             "machine_accel_* (ideal by default)")


def run(args: argparse.Namespace) -> int:
    from hydro_iso.core.lti import frequency_grid, loop_response, report

    try:
        model = load_model(args)
    except USER_ERRORS as err:
        return fail("transmissibility", err)
    s = model.settings
    if not 0 <= args.extra_delay <= 100:
        return fail("transmissibility",
                    f"--extra-delay {args.extra_delay}: must be 0..100 samples")
    rep = report(s.plant, model.ctrl, s.sensor, model.rate_hz,
                 extra_delay_samples=args.extra_delay, machine_sensor=s.machine.sensor())
    result = {"controller": args.controller, "valve_driver_a_per_v": s.plant.valve_driver_a_per_v,
              "extra_delay_samples": args.extra_delay, **rep.to_json()}
    if args.plot is not None:
        from hydro_iso.analysis.plots import plot_bode

        f = frequency_grid(model.rate_hz, 0.1, 500.0, 2000)
        resp = loop_response(s.plant, model.ctrl, s.sensor, model.rate_hz, f,
                             extra_delay_samples=args.extra_delay,
                             machine_sensor=s.machine.sensor())
        curves = {"passive mount": (f, resp.passive)}
        if model.ctrl is not None:
            curves[f"{args.controller} ({'stable' if rep.stable else 'UNSTABLE'})"] = (
                f, resp.transmissibility)
        result["plot"] = str(plot_bode(args.plot, curves,
                                       f"x_machine / x_ground, {model.rate_hz:g} Hz"))
    if args.json:
        print_json(result)
        return 0
    poles = result.pop("closed_loop_poles")
    print(table([(k, v) for k, v in result.items()], ("quantity", "value")))
    print("\nclosed-loop poles (s = ln z / T, upper half plane, slowest first):")
    print(table([(f"{p['re_rad_s']:.4g} + {p['im_rad_s']:.4g}j rad/s", f"|z| = {p['abs_z']:.6f}")
                 for p in poles[:8]]))
    return 0
