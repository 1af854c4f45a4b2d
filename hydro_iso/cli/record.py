"""``hydro-iso record DIR``: record ROS 2 topics into a rosbag2 MCAP bag until Ctrl-C/SIGTERM."""

from __future__ import annotations

import argparse
import sys

from hydro_iso.bag.options import add_record_arguments, record_config

HELP = "record topics into a rosbag2 MCAP bag (Ctrl-C or SIGTERM finalises it)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_record_arguments(parser)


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

    return run_recorder(config)
