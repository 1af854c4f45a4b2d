"""``hydro-iso simulate CASE``: the closed loop offline (no ROS), the reference for every run."""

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

HELP = "run the closed loop offline (no ROS) and report isolation, stroke, current, pressure"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("case", help="case preset (case1, case2, sweep, random, quiet) or YAML")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="simulated time [s] (default: the case's)")
    parser.add_argument("--plot", type=Path, default=None, metavar="PNG",
                        help="also write the Figs. 6-7 style time-response figure")
    parser.add_argument("--fault", action="append", default=[], metavar="KIND@T[:ARG]",
                        help="inject a fault at motion time T [s] (repeatable): "
                        "drop-ground@T:N, late-ground@T:N, dup-ground@T:N, freeze-ground@T:N "
                        "(N ground samples), stall-controller@T:S, stall-ground@T:S, "
                        "restart-controller@T:S, restart-plant@T:S (S seconds), "
                        "start-controller@T, delay-command@T:N (every command from T on "
                        "N samples later: extra loop delay); modelled on what the nodes do "
                        "(hydro_iso.core.injection)")
    add_model_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from hydro_iso.config import load_case
    from hydro_iso.core.injection import FaultSpecError, parse_fault
    from hydro_iso.core.loop import simulate, summarize
    from hydro_iso.core.lti import closed_loop_poles
    from hydro_iso.core.stability import FadedOut, free_decay, tail_s, truncate

    try:
        faults = [parse_fault(f) for f in args.fault]
    except FaultSpecError as err:
        return fail("simulate", err)

    try:
        model = load_model(args)
        case = load_case(args.case, args.duration, model.rate_hz)
        s = model.settings
        # the run, then the ground faded to rest: a stable loop decays, a limit cycle does not
        faded = FadedOut((), source=case.motion, stop_s=case.duration_s)
        full = simulate(faded, case.duration_s + tail_s(), model.rate_hz, s.plant, model.ctrl,
                        s.sensor, args.plant, int(s.loop.substeps), faults=faults)
        run_ = truncate(full, round(case.duration_s * model.rate_hz))
        passive = simulate(case.motion, case.duration_s, model.rate_hz, s.plant, None, s.sensor,
                           args.plant, int(s.loop.substeps))
    except USER_ERRORS as err:
        return fail("simulate", err)
    summary = summarize(run_, passive, s.plant, case.steady_start_s)
    linear_stable = (True if model.ctrl is None else
                     bool(abs(closed_loop_poles(s.plant, model.ctrl, model.rate_hz)).max() < 1.0))
    decay = free_decay(full, case.duration_s, case.steady_start_s)
    stable = summary.stable and linear_stable and not decay.self_sustained
    result = {
        "case": case.name, "plant": args.plant, "controller": args.controller,
        "rate_hz": model.rate_hz, "duration_s": case.duration_s,
        "valve_driver_a_per_v": s.plant.valve_driver_a_per_v,
        "faults": [str(f) for f in faults],
        **summary.to_json(),
        # no isolation figure for an unstable loop (it has no steady state to isolate with)
        "isolation_pct": summary.isolation_pct if stable else None,
        "stable": stable, "bounded_time_response": summary.stable,
        "linear_loop_stable": linear_stable,
        "self_sustained_oscillation": decay.self_sustained,
        "free_decay": decay.to_json(),
    }
    if args.plot is not None:
        from hydro_iso.analysis.plots import plot_time_response

        result["plot"] = str(plot_time_response(
            args.plot, run_.t_s, run_.command_v, run_.feedback_v, run_.stroke_m, run_.ground_m,
            passive.machine_m, run_.machine_m,
            f"{case.name}, {args.controller} controller, {args.plant} plant, "
            f"{model.rate_hz:g} Hz", stroke_limit_m=s.plant.stroke_limit_m,
            steady_start_s=case.steady_start_s))
    if args.json:
        print_json(result)
    else:
        print(table([(k, v) for k, v in result.items()], ("quantity", "value")))
        print("isolation_pct = 100 (1 - RMS(controlled machine) / RMS(uncontrolled machine)), "
              f"t >= {case.steady_start_s:g} s, means removed")
    return 0
