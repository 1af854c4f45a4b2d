"""Options of the recorder and the player, shared by their nodes and ``hydro-iso`` (no rclpy).

The console scripts (``hydro_iso_recorder``, ``hydro_iso_player``) and the ``hydro-iso record``
/ ``play`` subcommands parse the same options into the same frozen config objects, which the
nodes take as constructor arguments.  Times on the command line are seconds; in the configs
they are int nanoseconds or float seconds as the field name says.
"""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from hydro_iso.bag.writer import WriterOptions


@dataclass(frozen=True)
class RecorderConfig:
    """What and how to record.

    Attributes:
        bag_dir: bag directory to create (must not exist or be empty).
        topics: exact topic names to record; empty means all (subject to regex/exclude).
        regex: record only topics matching this regular expression (``re.search``).
        exclude: do not record topics matching this regular expression.
        include_hidden: also record hidden topics (a path component starting with ``_``).
        writer: bag writer options (compression, flush interval, splitting).
        depth: KEEP_LAST depth of each subscription, i.e. the burst buffer (messages).
        discovery_period_s: how often the ROS graph is polled for new topics (s).
        poll_period_s: sleep of the take thread when all queues are empty (s).
        diagnostics_period_s: period of the ``/diagnostics`` status (s); 0 disables it.
    """

    bag_dir: Path
    topics: tuple[str, ...] = ()
    regex: str | None = None
    exclude: str | None = None
    include_hidden: bool = False
    writer: WriterOptions = field(default_factory=WriterOptions)
    depth: int = 4000
    discovery_period_s: float = 0.5
    poll_period_s: float = 0.002
    diagnostics_period_s: float = 1.0

    def selects(self, topic: str) -> bool:
        """True if ``topic`` is to be recorded."""
        if not self.include_hidden and any(p.startswith("_") for p in topic.split("/")):
            return False
        if self.exclude and re.search(self.exclude, topic):
            return False
        if self.topics or self.regex:
            return topic in self.topics or bool(self.regex and re.search(self.regex, topic))
        return True



def add_record_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hydro-iso record`` / ``hydro_iso_recorder``."""
    parser.add_argument("bag_dir", metavar="DIR", type=Path, help="bag directory to create")
    parser.add_argument("--topics", nargs="+", default=[], metavar="TOPIC",
                        help="record only these topics (default: all)")
    parser.add_argument("--regex", help="record topics matching this regular expression")
    parser.add_argument("--exclude", help="do not record topics matching this expression")
    parser.add_argument("--include-hidden", action="store_true", help="record hidden topics")
    parser.add_argument("--compression", choices=["zstd", "lz4", "none"], default="zstd",
                        help="MCAP chunk compression (default: zstd)")
    parser.add_argument("--max-bag-size", type=int, default=0, metavar="BYTES",
                        help="split to a new file at this size (0: never)")
    parser.add_argument("--max-bag-duration", type=float, default=0.0, metavar="S",
                        help="split to a new file after this many seconds (0: never)")
    parser.add_argument("--flush-interval", type=float, default=0.5, metavar="S",
                        help="write data to disk at least this often: the most a crash loses "
                             "(default: 0.5 s)")
    parser.add_argument("--depth", type=int, default=4000,
                        help="subscription queue depth, the burst buffer (default: 4000)")


def record_config(args: argparse.Namespace) -> RecorderConfig:
    """Build a :class:`RecorderConfig` from parsed :func:`add_record_arguments` options.

    Raises:
        ValueError: a bad regular expression, topic name or number (one line, named).
    """
    for flag, expr in (("--regex", args.regex), ("--exclude", args.exclude)):
        if expr:
            try:
                re.compile(expr)
            except re.error as err:
                raise ValueError(f"{flag} {expr!r} is not a regular expression: {err}") \
                    from None
    for topic in args.topics:
        check_topic_name(topic, "--topics")
    for flag, value in (("--flush-interval", args.flush_interval),
                        ("--max-bag-duration", args.max_bag_duration)):
        _finite(value, flag)
    if not args.flush_interval > 0:
        raise ValueError(f"--flush-interval = {args.flush_interval:g} s must be > 0")
    if args.max_bag_duration < 0 or args.max_bag_size < 0:
        raise ValueError("--max-bag-size and --max-bag-duration must be >= 0 (0: never split)")
    if args.depth < 1:
        raise ValueError(f"--depth = {args.depth} must be >= 1")
    return RecorderConfig(
        bag_dir=args.bag_dir,
        topics=tuple(args.topics),
        regex=args.regex,
        exclude=args.exclude,
        include_hidden=args.include_hidden,
        depth=args.depth,
        writer=WriterOptions(
            compression=args.compression,
            flush_interval_ns=round(args.flush_interval * 1e9),
            max_file_size_bytes=args.max_bag_size,
            max_file_duration_ns=round(args.max_bag_duration * 1e9),
        ),
    )




@dataclass(frozen=True)
class PlayerConfig:
    """What and how to play.

    Attributes:
        bag: bag directory or ``.mcap`` file.
        rate: playback speed factor (2.0 = twice as fast).
        loop: start again at the end, until stopped.
        topics: play only these (bag) topic names; empty means all.
        remaps: bag topic name -> published topic name.
        clock: publish ``/clock`` (rosgraph_msgs/msg/Clock) with the playback time.
        clock_hz: rate of ``/clock`` messages (wall clock, Hz).
        start_offset_s: skip this much of the bag's beginning (bag time, s).
        duration_s: play only this much bag time (s); 0 means to the end.
        delay_s: wait this long after creating the publishers before playing (s).
    """

    bag: Path
    rate: float = 1.0
    loop: bool = False
    topics: tuple[str, ...] = ()
    remaps: dict[str, str] = field(default_factory=dict)
    clock: bool = False
    clock_hz: float = 100.0
    start_offset_s: float = 0.0
    duration_s: float = 0.0
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        for flag, value in (("--rate", self.rate), ("--clock-hz", self.clock_hz),
                            ("--start-offset", self.start_offset_s),
                            ("--duration", self.duration_s), ("--delay", self.delay_s)):
            _finite(value, flag)
        if not self.rate > 0:
            raise ValueError("--rate must be > 0")
        if not self.clock_hz > 0:
            raise ValueError("--clock-hz must be > 0")
        if self.start_offset_s < 0 or self.duration_s < 0 or self.delay_s < 0:
            raise ValueError("--start-offset, --duration and --delay must be >= 0")


_TOKEN = re.compile(r"^(~|[A-Za-z_][A-Za-z0-9_]*|\{[A-Za-z_][A-Za-z0-9_]*\})$")


def topic_name_problem(name: str) -> str | None:
    """Why ``name`` is not a valid ROS 2 topic name (rcl_validate_topic_name), or None.

    Rules: not empty; only alphanumerics, ``_``, ``/``, ``~``, ``{}``; no ``//`` or ``__``;
    no trailing ``/``; a token does not start with a digit; ``~`` only first.
    """
    if not name:
        return "is empty"
    bad = sorted({c for c in name if not (c.isascii() and (c.isalnum() or c in "_/~{}"))})
    if bad:
        return f"has characters {''.join(bad)!r} (allowed: letters, digits, _ / ~ {{}})"
    if name.endswith("/") and name != "/":
        return "ends with '/'"
    if name == "/":
        return "is only '/'"
    if "//" in name:
        return "has '//'"
    if "__" in name:
        return "has '__'"
    if "~" in name[1:]:
        return "has '~' other than as its first character"
    for token in (t for t in name.split("/") if t):
        if not _TOKEN.match(token):
            return f"has the token {token!r} (a token starts with a letter or '_')"
    return None


def check_topic_name(name: str, what: str) -> str:
    """``name``, or ValueError saying why it is not a topic name."""
    problem = topic_name_problem(name)
    if problem:
        raise ValueError(f"{what} {name!r} is not a valid ROS 2 topic name: it {problem}")
    return name


REMAP_FORMS = "FROM=TO (or --remap=FROM:=TO)"
"""The ``--remap`` forms that survive ROS argument parsing: as a word of its own, FROM:=TO is
taken by rcl for a (deprecated) remap rule of the whole process and removed from argv."""


def _remap(text: str) -> tuple[str, str]:
    src, sep, dst = text.partition(":=")
    if not sep:
        src, sep, dst = text.partition("=")
    if not sep or not src or not dst:
        raise argparse.ArgumentTypeError(f"remap must be {REMAP_FORMS}, got {text!r}")
    try:
        check_topic_name(dst, "--remap target")
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None
    return src, dst


def _finite(value: float, flag: str) -> None:
    if not math.isfinite(value):
        raise ValueError(f"{flag} = {value} is not finite")


def add_play_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hydro-iso play`` / ``hydro_iso_player``."""
    parser.add_argument("bag", metavar="BAG", type=Path, help="bag directory or .mcap file")
    parser.add_argument("--rate", type=float, default=1.0, help="speed factor (default: 1)")
    parser.add_argument("--loop", action="store_true", help="play again and again")
    parser.add_argument("--topics", nargs="+", default=[], metavar="TOPIC",
                        help="play only these topics (default: all)")
    parser.add_argument("--remap", action="append", default=[], type=_remap, metavar="A=B",
                        help="publish bag topic A as B (repeatable; also --remap=A:=B)")
    parser.add_argument("--clock", action="store_true",
                        help="publish /clock with the playback time (for use_sim_time nodes)")
    parser.add_argument("--clock-hz", type=float, default=100.0,
                        help="/clock publishing rate (default: 100 Hz)")
    parser.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                        help="skip the first S seconds of the bag")
    parser.add_argument("--duration", type=float, default=0.0, metavar="S",
                        help="play only S seconds of the bag (default: to the end)")
    parser.add_argument("--delay", type=float, default=0.0, metavar="S",
                        help="wait S seconds for subscribers to connect before playing")


def play_config(args: argparse.Namespace) -> PlayerConfig:
    """Build a :class:`PlayerConfig` from parsed :func:`add_play_arguments` options."""
    return PlayerConfig(
        bag=args.bag,
        rate=args.rate,
        loop=args.loop,
        topics=tuple(args.topics),
        remaps=dict(args.remap),
        clock=args.clock,
        clock_hz=args.clock_hz,
        start_offset_s=args.start_offset,
        duration_s=args.duration,
        delay_s=args.delay,
    )
