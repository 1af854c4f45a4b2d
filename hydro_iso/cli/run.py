"""``hydro-iso run CASE``: the closed loop as three ROS 2 node processes, then its summary.

Starts ``hydro_iso_ground_emulator``, ``hydro_iso_controller`` and ``hydro_iso_plant`` (and
``hydro_iso_recorder DIR`` with ``--record``) with ``config/hydro_iso.yaml`` plus a generated
parameter file, waits for the plant to finish ``--duration``, stops the others (SIGINT, then
SIGTERM, then SIGKILL) and prints the same summary as an offline simulation, computed from the
per-sample logs the plant and the controller write at exit.  The uncontrolled reference is the
offline passive run for the same ground motion.

``--ground-bag BAG`` replays the ground motion and accelerometer samples recorded in BAG
instead of emulating the case (the case still gives the duration and the steady-state window);
the offline references then run on the same recorded samples.  Without ``--work-dir`` the
logs go to a temporary folder that is removed after a successful run (kept, and named, when
the run failed).  The run itself is :func:`hydro_iso.runner.closed_loop.run_closed_loop`; this
module parses the arguments and prints the outcome.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from hydro_iso.config import ConfigError
from hydro_iso.core.params import DEFAULT_PLANT_MODEL, PLANT_MODELS, ParameterError
from hydro_iso.runner.closed_loop import RunOptions, RunOutcome, run_closed_loop

HELP = "run the closed loop as three ROS 2 node processes (realtime or lockstep) and summarise"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("case", help="ground-motion preset (config/cases) or YAML file")
    parser.add_argument("--mode", choices=["realtime", "lockstep"], default="realtime",
                        help="realtime: fixed rate on the steady clock; lockstep: sim time, "
                             "as fast as possible, equal to the offline simulation")
    parser.add_argument("--duration", type=float, metavar="S", help="seconds (default: case)")
    parser.add_argument("--rate", type=float, metavar="HZ", help="sample rate (default 1000)")
    parser.add_argument("--controller", default="tuned",
                        help="none | paper | tuned | tuned_2khz | YAML file (default: tuned)")
    parser.add_argument("--plant", choices=list(PLANT_MODELS), default=DEFAULT_PLANT_MODEL,
                        help=f"plant model (default {DEFAULT_PLANT_MODEL}: the 210 bar supply "
                             "limits the pressures; the linear plant has no such limit)")
    parser.add_argument("--record", type=Path, metavar="DIR",
                        help="also record every topic into this rosbag2 MCAP bag")
    parser.add_argument("--ground-bag", type=Path, metavar="BAG",
                        help="replay the ground motion (/sim/ground) and accelerometer samples "
                             "(/ground/imu) recorded in BAG instead of emulating CASE")
    parser.add_argument("--work-dir", type=Path, metavar="DIR",
                        help="keep node logs and parameters here (default: a temporary folder, "
                             "removed after a successful run)")
    parser.add_argument("--rt-priority", type=int, default=None, metavar="N",
                        help="run every node SCHED_FIFO N if permitted (0: normal scheduling; "
                             "default: each node's own, by role: plant 30, controller 28, "
                             "ground emulator 26, recorder 20)")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def format_outcome(out: RunOutcome, opts: RunOptions) -> str:
    ground = f" --ground-bag {opts.ground_bag}" if opts.ground_bag is not None else ""
    lines = [f"hydro-iso run {opts.case} --mode {opts.mode} --controller {opts.controller} "
             f"--plant {opts.plant}{ground}"]
    s = out.summary
    if s is not None:
        ref = (f"   (offline, same ground: {out.offline.isolation_pct:.2f} %)"
               if out.offline is not None else "")
        lines += [
            f"  isolation_pct         {s.isolation_pct:8.2f} %{ref}",
            f"  rms_controlled_m      {s.rms_controlled_m:.4g} m",
            f"  rms_uncontrolled_m    {s.rms_uncontrolled_m:.4g} m (offline passive)",
            f"  max_stroke_m          {s.max_stroke_m:.4g} m",
            f"  max_current_a         {s.max_current_a:.4g} A",
            f"  max_load_pressure_pa  {s.max_load_pressure_pa:.4g} Pa",
            "  saturated             " + ", ".join(f"{k} {v:.1%}" for k, v in s.saturated.items()),
            f"  stable                {s.stable}",
        ]
    t = out.timing
    if t:
        def us(key: str) -> str:
            v = t.get(key, math.nan)
            return f"{v:.0f}" if math.isfinite(v) else "-"
        if opts.mode == "realtime":
            lines += [
                f"  timing  rate {t.get('rate_hz', math.nan):.2f} Hz, lateness p50/p99/max "
                f"{us('lateness_p50_us')}/{us('lateness_p99_us')}/{us('lateness_max_us')} us, "
                f"period jitter p50/p99/max {us('jitter_p50_us')}/{us('jitter_p99_us')}/"
                f"{us('jitter_max_us')} us, overruns {t.get('overruns', 0):.0f}",
                f"  e2e latency (sample -> command at the plant) p50/p99/max {us('e2e_p50_us')}/"
                f"{us('e2e_p99_us')}/{us('e2e_max_us')} us, answered "
                f"{t.get('e2e_answered', math.nan):.1%}, watchdog trips "
                f"{t.get('watchdog_trips', 0):.0f}",
            ]
        elif "lockstep_steps_per_s" in t:
            lines.append(f"  lockstep {t['lockstep_steps_per_s']:.0f} steps/s")
    if out.cpu_pct:
        lines.append("  cpu     " + ", ".join(f"{k} {v:.0f}%" for k, v in out.cpu_pct.items()))
    logs = (f"logs in {out.work_dir}" if out.work_dir is not None
            else "logs removed (--work-dir DIR keeps them)")
    lines.append(f"  wall {out.wall_s:.1f} s, {logs}")
    if out.error:
        lines.append(f"error: {out.error}")
    return "\n".join(lines)


def options_from_args(args: argparse.Namespace) -> RunOptions:
    return RunOptions(case=args.case, mode=args.mode, duration_s=args.duration,
                      rate_hz=args.rate, controller=args.controller, plant=args.plant,
                      record=args.record, work_dir=args.work_dir, rt_priority=args.rt_priority,
                      ground_bag=args.ground_bag)


def run(args: argparse.Namespace) -> int:
    from hydro_iso.cli.common import (
        check_run_arguments,
        format_recording,
        print_json,
        recording_report,
    )

    opts = options_from_args(args)
    try:
        check_run_arguments(args)  # every argument, before any process starts
        out = run_closed_loop(opts)
    except (ConfigError, ParameterError) as err:
        print(f"hydro-iso run: {' '.join(str(err).split())}", file=sys.stderr)
        return 2
    rec = recording_report(opts.record) if opts.record is not None else None
    if args.json:
        print_json({**out.to_json(), "recording": rec}, indent=2)
    else:
        print(format_outcome(out, opts))
        if rec is not None:
            print(format_recording(rec))
    return 0 if out.error is None and out.summary is not None else 1
