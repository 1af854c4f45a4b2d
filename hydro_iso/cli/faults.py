"""``hydro-iso faults``: inject each fault into the running loop and report the reaction.

Every scenario of :mod:`hydro_iso.testing.faults` runs the three node processes on its own ROS
domain (localhost-only discovery), injects its fault (SIGSTOP/SIGKILL of a node, a frozen
sensor, NaN messages) and measures the time to the safe state, the current at detection, the
recovery and the current step at resumption; the table (or ``--json``) says pass/fail against
the stated behaviour.  Exit code 1 if a scenario fails.
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
from pathlib import Path

HELP = "inject faults (node stalls and deaths, frozen sensor, bad messages) and report"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--only", nargs="+", metavar="SCENARIO",
                        help="run only these scenarios (default: all)")
    parser.add_argument("--domain-id", type=int, default=140,
                        help="first ROS domain id (one per scenario; default 140)")
    parser.add_argument("--domain-count", type=int, default=0, metavar="N",
                        help="cycle through N domain ids from --domain-id (the scenarios run "
                        "one after another; default: one per scenario)")
    parser.add_argument("--work-dir", type=Path, help="node logs go here (default: a temp dir)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _fmt(value: float) -> str:
    return "nan" if math.isnan(value) else f"{value:.4g}"


def run(args: argparse.Namespace) -> int:
    from hydro_iso.testing.faults import SCENARIOS, ScenarioResult

    names = args.only or list(SCENARIOS)
    unknown = [n for n in names if n not in SCENARIOS]
    if unknown:
        print(f"hydro-iso faults: unknown scenario(s) {', '.join(unknown)}; known: "
              f"{', '.join(SCENARIOS)}", file=sys.stderr)
        return 2
    if args.domain_count < 0 or not 0 <= args.domain_id <= 232 - max(args.domain_count, 1):
        print(f"hydro-iso faults: --domain-id {args.domain_id} / --domain-count "
              f"{args.domain_count}: ROS domain ids must stay within 0-232", file=sys.stderr)
        return 2
    count = args.domain_count or len(names)
    work = args.work_dir or Path(tempfile.mkdtemp(prefix="hydro-iso-faults-"))
    results = []
    for i, name in enumerate(names):
        try:
            results.append(SCENARIOS[name](work / name, args.domain_id + i % count))
        except RuntimeError as err:  # the loop (or the recorder) did not start: a failure
            text = str(err).strip().splitlines()
            results.append(ScenarioResult(name, "", "", {}, (
                f"did not run: {text[0] if text else 'no reason given'}",)))
    if args.json:
        from hydro_iso.cli.common import print_json  # strict JSON: NaN figures -> null

        print_json({"work_dir": str(work), "scenarios": [r.to_json() for r in results],
                    "ok": all(r.ok for r in results)}, indent=1)
    else:
        for r in results:
            print(f"== {r.name}: {'PASS' if r.ok else 'FAIL'}")
            print(f"   injected: {r.injected}")
            print(f"   expected: {r.expected}")
            for key, value in r.measured.items():
                print(f"   {key:<40} {_fmt(value)}")
            for failure in r.failures:
                print(f"   FAIL: {failure}")
        print(f"node logs: {work}")
    return 0 if all(r.ok for r in results) else 1
