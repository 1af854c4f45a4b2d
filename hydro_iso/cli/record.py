"""``hydro-iso record DIR``: record ROS 2 topics into a rosbag2 MCAP bag until Ctrl-C/SIGTERM."""

from __future__ import annotations

import argparse
import contextlib
import sys

from hydro_iso.bag.options import add_record_arguments, record_config

HELP = "record topics into a rosbag2 MCAP bag (Ctrl-C or SIGTERM finalises it)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_record_arguments(parser)
    parser.add_argument("--json", action="store_true",
                        help="at the end, print what the bag holds and lost as one JSON object "
                             "(the recorder's own lines go to stderr)")


def run(args: argparse.Namespace) -> int:
    from hydro_iso.cli.common import check_new_dir, one_line
    from hydro_iso.config import ConfigError

    try:
        config = record_config(args)
        check_new_dir(config.bag_dir, "DIR")
    except (ValueError, OSError, ConfigError) as err:  # bad regex, option value, target
        print(f"hydro-iso record: {one_line(err)}", file=sys.stderr)
        return 2
    from hydro_iso.nodes.recorder import run as run_recorder

    if not args.json:
        return run_recorder(config)
    from hydro_iso.cli.common import print_json, recording_report

    with contextlib.redirect_stdout(sys.stderr):
        rc = run_recorder(config)
    print_json({**recording_report(config.bag_dir), "exit_code": rc})
    return rc
