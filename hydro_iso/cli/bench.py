"""``hydro-iso bench``: loop timing, throughput and the targets they must show, in one run.

The sections, their figures and targets are :mod:`hydro_iso.bench.sections`; this module parses
the arguments and prints the result (a table, or ``--json``).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from typing import Any

from hydro_iso.bench.sections import (
    DEFAULT_DOMAIN,
    DEFAULT_SECONDS,
    DOMAIN_ENV,
    SECTIONS,
    run_bench,
)

HELP = "benchmark the loop (ROS floor, realtime 1/2 kHz, lockstep, offline, recorder) vs targets"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--quick", action="store_true",
                        help="a few seconds per section (smoke run; figures not meaningful)")
    parser.add_argument("--only", nargs="+", metavar="SECTION",
                        choices=list(SECTIONS), help="run only these sections")
    parser.add_argument("--seconds", type=float, metavar="S",
                        help=f"length of each realtime section (default {DEFAULT_SECONDS:g}; "
                             "3 with --quick)")
    parser.add_argument("--domain-id", type=int, metavar="N",
                        help=f"ROS domain of the benchmark processes (default ${DOMAIN_ENV} "
                             f"or {DEFAULT_DOMAIN})")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}" if math.isfinite(v) else "-"
    if isinstance(v, dict):
        return ", ".join(f"{k} {_fmt(x)}" for k, x in v.items())
    return str(v)


def format_results(res: dict[str, Any]) -> str:
    lines = [f"hydro-iso bench{' --quick' if res.get('quick') else ''}: load before "
             f"{res['load_before']['loadavg_1_5_15']}, after {res['load_after']['loadavg_1_5_15']}"
             f" ({res['load_before']['cpus']} CPUs)"]
    for name, sec in res.items():
        if not isinstance(sec, dict) or name in ("load_before", "load_after"):
            continue
        lines.append(f"{name}:")
        for k, v in sec.items():
            if k == "nodes":
                for node, vals in v.items():
                    lines.append(f"  node {node:16s} {_fmt(vals)}")
            elif k == "steps":
                for s in v:
                    lines.append(f"  step {_fmt(s)}")
            else:
                lines.append(f"  {k:26s} {_fmt(v)}")
    lines.append("targets:")
    for t in res["targets"]:
        mark = "met   " if t["met"] else "MISSED"
        extra = "" if t["met"] else f"  ({t['miss']})"
        lines.append(f"  {mark} {t['figure']:36s} {_fmt(t['value']):>10s} {t['target']}{extra}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    domain = args.domain_id if args.domain_id is not None else int(
        os.environ.get(DOMAIN_ENV, str(DEFAULT_DOMAIN)))
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds >= 1.0):
        print(f"hydro-iso bench: --seconds {args.seconds:g}: expected >= 1 s", file=sys.stderr)
        return 2
    res = run_bench(args.quick, domain, args.only,
                    log=lambda m: print(m, file=sys.stderr, flush=True), seconds=args.seconds)
    if args.json:
        from hydro_iso.cli.common import print_json  # strict JSON: NaN figures -> null

        print_json(res, indent=2)
    else:
        print(format_results(res))
    failed = [k for k, v in res.items() if isinstance(v, dict) and v.get("error")]
    return 1 if failed else 0
