"""``hydro-iso play BAG``: republish a bag's messages with their original timing and QoS."""

from __future__ import annotations

import argparse
import sys

from hydro_iso.bag.options import add_play_arguments, play_config

HELP = "play a bag (this project's or ros2 bag's): republish its messages with original timing"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_play_arguments(parser)
    parser.add_argument("--json", action="store_true",
                        help="print what was published as one JSON object")


def run(args: argparse.Namespace) -> int:
    try:
        config = play_config(args)
    except ValueError as err:
        print(f"hydro-iso play: {err}", file=sys.stderr)
        return 2
    from hydro_iso.nodes.player import run as run_player

    return run_player(config, as_json=args.json)
