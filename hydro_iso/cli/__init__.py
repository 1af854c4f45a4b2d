"""The ``hydro-iso`` command: one module per subcommand under :mod:`hydro_iso.cli`.

Each subcommand module defines ``HELP: str``, ``add_arguments(parser)`` and ``run(args) -> int``.
Modules are imported only when their subcommand runs: ``hydro-iso simulate`` never loads rclpy.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from typing import NoReturn

# subcommand name -> module under hydro_iso.cli (one line each; keep sorted by workflow).
COMMANDS: dict[str, str] = {
    "simulate": "simulate",
    "transmissibility": "transmissibility",
    "paper": "paper",
    "run": "run",
    "bench": "bench",
    "demo": "demo",
    "record": "record",
    "play": "play",
    "bag": "bag",
    "analyze": "analyze",
    "plot": "plot",
    "faults": "faults",
    "identify": "identify",
    "tune": "tune",
    "envelope": "envelope",
}


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line on stderr and exit code 2 (the usage text is
    for ``--help``, not for every mistake)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {' '.join(message.split())} (see {self.prog} --help)\n")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The argument parser; with ``only``, just that subcommand's module is imported (so a
    broken or heavy module never slows down or breaks the others)."""
    parser = OneLineParser(
        prog="hydro-iso",
        description="Electro-hydraulic active vibration isolator: simulation, ROS 2 loop, bags.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        if only is not None and name != only:
            continue
        module = importlib.import_module(f"hydro_iso.cli.{module_name}")
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    only = argv[0] if argv and argv[0] in COMMANDS else None
    args = build_parser(only).parse_args(argv)
    rc: int = args._module.run(args)
    return rc


if __name__ == "__main__":
    sys.exit(main())
