"""``hydro-iso demo``: the main job: run case 2 in realtime with a bag, analyse it, plot it.

Equivalent to ``hydro-iso run case2 --mode realtime --plant nonlinear --record runs/demo/case2``,
then ``hydro-iso analyze runs/demo/case2 --t-start T`` and ``hydro-iso plot runs/demo/case2
--out runs/demo/plots --t-start T``, where T puts the bag analysis on the run's steady-state
window (the bag also holds the ground at rest before the plant's first sample).  Prints three
parts: the run summary (isolation beside the offline figure for the same case, controller and
plant; timing), the analysis table of the bag, and the PNG paths.  A missing or failing
analyze/plot subcommand is reported, not fatal.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

from hydro_iso.core.params import DEFAULT_PLANT_MODEL, PLANT_MODELS

HELP = "run case 2 in realtime with a bag, then analyse and plot it (the README main job)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("runs/demo"), metavar="DIR",
                        help="output folder: DIR/CASE (the bag), DIR/plots, DIR/logs "
                             "(default runs/demo)")
    parser.add_argument("--case", default="case2", help="ground-motion preset (default case2)")
    parser.add_argument("--duration", type=float, metavar="S", help="seconds (default: case)")
    parser.add_argument("--mode", choices=["realtime", "lockstep"], default="realtime")
    parser.add_argument("--controller", default="tuned",
                        help="none | paper | tuned | tuned_2khz | YAML file (default: tuned)")
    parser.add_argument("--plant", choices=list(PLANT_MODELS), default=DEFAULT_PLANT_MODEL)


def _clear_previous(path: Path) -> str | None:
    """Remove a previous demo output folder (a bag or plots); None, or why not."""
    if not path.exists():
        return None
    if path.is_dir() and (not any(path.iterdir()) or (path / "metadata.yaml").exists()
                          or all(p.suffix == ".png" for p in path.iterdir())):
        shutil.rmtree(path)
        return None
    return f"{path} exists and is not a previous demo output; remove it or use --out"


def _subcommand(name: str, argv: list[str]) -> int | None:
    """Run ``hydro-iso <name> ...``; None if the subcommand is not available."""
    from hydro_iso import cli

    if name not in cli.COMMANDS:
        print(f"hydro-iso demo: the '{name}' subcommand is not available yet; skipped")
        return None
    try:
        return cli.main([name, *argv])
    except ImportError as err:
        print(f"hydro-iso demo: '{name}' cannot be loaded ({err}); skipped")
        return None
    except SystemExit as err:  # argparse of a subcommand whose options differ
        print(f"hydro-iso demo: '{name}' exited with {err.code}")
        return int(err.code) if isinstance(err.code, int) else 1


def _motion_start_s(bag: Path) -> float:
    """Seconds from the bag's first /sim/ground sample to the plant's first sample (the
    analysis' t = 0 is the former, the run's the latter); 0 if the bag cannot say."""
    from hydro_iso.bag.signals import SignalsError, load_signals

    try:
        s = load_signals(bag)
    except SignalsError:
        return 0.0
    if len(s.ground.stamp_ns) == 0 or len(s.machine.stamp_ns) == 0:
        return 0.0
    return max(0.0, float(s.machine.stamp_ns.min() - s.ground.stamp_ns.min()) * 1e-9)


#: what each figure of ``hydro-iso plot`` shows, printed beside its path
CAPTIONS = {
    "time_response.png": "ideal command vs feedback, stroke, ground vs machine; time from the "
                         "bag's first ground sample, the motion starts at {start} s "
                         "(straight segments = samples the run lost)",
    "transmissibility.png": "measured |T| ground -> machine; only the dots (coherent, input "
                            "above -40 dB) are measurements: case 2 excites 20 Hz and 1-50 Hz "
                            "weakly, use --case random or sweep for |T|",
    "third_octave.png": "one-third-octave RMS velocity of ground and machine with the VC "
                        "curves",
    "actuator.png": "valve current and load pressure against their limits",
}


def _plot(bag: Path, plots: Path, t_start: str, motion_start_s: float) -> int | None:
    """``hydro-iso plot`` with its output (the PNG paths) captioned."""
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = _subcommand("plot", [str(bag), "--out", str(plots), "--t-start", t_start])
    for line in buf.getvalue().splitlines():
        caption = CAPTIONS.get(Path(line.strip()).name)
        caption = caption.format(start=f"{motion_start_s:.3f}") if caption else None
        print(f"{line}\n    {caption}" if caption else line)
    return code


def _heading(text: str) -> None:
    print(f"\n== {text} ==")


def run(args: argparse.Namespace) -> int:
    from hydro_iso.cli.run import format_outcome
    from hydro_iso.config import ConfigError, load_case
    from hydro_iso.core.params import ParameterError
    from hydro_iso.runner.closed_loop import RunOptions, run_closed_loop

    name = Path(args.case).stem
    bag, plots = args.out / name, args.out / "plots"
    for path in (bag, plots):
        problem = _clear_previous(path)
        if problem:
            print(f"hydro-iso demo: {problem}")
            return 2
    args.out.mkdir(parents=True, exist_ok=True)
    opts = RunOptions(case=args.case, mode=args.mode, duration_s=args.duration, record=bag,
                      controller=args.controller, plant=args.plant, work_dir=args.out / "logs")
    try:
        steady_start_s = load_case(args.case, args.duration).steady_start_s
        _heading(f"closed loop: {name}, {args.mode}, controller {args.controller}, "
                 f"{args.plant} plant (ground emulator, controller, plant and recorder as "
                 "ROS 2 processes)")
        outcome = run_closed_loop(opts)
    except (ConfigError, ParameterError) as err:
        print(f"hydro-iso demo: {err}")
        return 2
    print(format_outcome(outcome, opts))
    print("  (isolation = 1 - RMS(machine) / RMS(machine without control), over "
          f"t >= {steady_start_s:g} s)")
    trips = outcome.timing.get("watchdog_trips", 0.0)
    answered = outcome.timing.get("e2e_answered", 1.0)
    s, ref = outcome.summary, outcome.offline
    off_by = abs(s.isolation_pct - ref.isolation_pct) if s is not None and ref is not None else 0.0
    if args.mode == "realtime" and (answered < 0.95 or off_by > 5.0):
        print(f"  WARNING: the realtime loop missed deadlines ({trips:.0f} watchdog trips, "
              f"{answered:.0%} of samples answered): this machine was too busy and the "
              "isolation above is not representative; rerun on a quiet machine or with "
              "--mode lockstep")
    if not (bag / "metadata.yaml").exists():
        print(f"hydro-iso demo: no bag was written to {bag}; see {args.out / 'logs'}"
              "/recorder.log")
        return 1
    motion_start_s = _motion_start_s(bag)
    t_start = f"{motion_start_s + steady_start_s:.3f}"
    _heading(f"analysis of the bag: hydro-iso analyze {bag} --t-start {t_start}")
    print("(a bag has no uncontrolled run: its isolation is against the ground motion, "
          "RMS(machine) / RMS(ground); t = 0 is its first ground sample)")
    codes = [_subcommand("analyze", [str(bag), "--t-start", t_start])]
    _heading(f"figures: hydro-iso plot {bag} --out {plots}")
    codes.append(_plot(bag, plots, t_start, motion_start_s))
    failed = outcome.error is not None or any(c not in (0, None) for c in codes)
    return 1 if failed else 0
