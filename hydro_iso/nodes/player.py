# mypy: disable-error-code="no-untyped-call"
"""Player node: republishes the serialized messages of a bag (``hydro_iso_player``).

Messages go out in log-time order with their original spacing divided by ``rate``, on
publishers offering the QoS the original publishers offered (rosbag2's
``adapt_offer_to_recorded_offers``: reliability, durability, liveliness and deadline/lifespan of
the recording, history keep_last).  With ``clock`` it also publishes ``/clock``
(rosgraph_msgs/msg/Clock) at ``clock_hz`` with the current playback time, so ``use_sim_time``
nodes follow the bag.  Reading is :class:`~hydro_iso.bag.reader.BagReader`'s, so it plays this
project's and real rosbag2 bags alike; a topic whose type is not installed is refused with a
:class:`~hydro_iso.bag.errors.BagSchemaError` naming it (select others with ``topics``).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import FrameType
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.publisher import Publisher
from rosgraph_msgs.msg import Clock

from hydro_iso.bag.errors import BagError, BagSchemaError
from hydro_iso.bag.options import PlayerConfig, add_play_arguments, play_config
from hydro_iso.bag.qos import adapt_offer
from hydro_iso.bag.reader import BagReader
from hydro_iso.nodes.qos import to_rclpy
from hydro_iso.nodes.recorder import import_message_type

PUBLISHER_DEPTH = 1000  # keeps 1-2 kHz bursts for slow reliable subscribers


@dataclass(frozen=True)
class PlaybackProgress:
    """Where playback is: bag time played and total (ns), messages published, loop count."""

    played_ns: int
    total_ns: int
    messages: int
    loops: int


class PlayerNode(Node):
    """Plays one bag; :meth:`play` blocks until the end (or :meth:`stop`)."""

    def __init__(
        self, config: PlayerConfig, *, node_name: str = "player", **node_kwargs: Any
    ) -> None:
        """Open the bag and create one publisher per played topic.

        Raises:
            BagReadError: the bag is missing, truncated or corrupt.
            BagSchemaError: a selected topic's type is not installed or not CDR.
        """
        self._bag = BagReader(config.bag)
        try:
            topics = config.topics or tuple(self._bag.topics)
            unknown = [t for t in topics if t not in self._bag.topics]
            if unknown:
                raise BagSchemaError(config.bag, f"topics not in the bag: {', '.join(unknown)}")
            problems, types = [], {}
            for name in topics:
                t = self._bag.topics[name]
                if t.serialization_format != "cdr":
                    problems.append(f"{name} ({t.serialization_format} is not CDR)")
                    continue
                try:
                    types[name] = import_message_type(t.type)
                except ImportError:
                    problems.append(f"{name} (type {t.type} is not installed)")
            if problems:
                raise BagSchemaError(config.bag, "cannot publish " + "; ".join(problems))
        except BaseException:
            self._bag.close()
            raise
        super().__init__(node_name, **node_kwargs)
        self.config = config
        self._bag_pubs: dict[str, Publisher] = {}
        for name, msg_type in types.items():
            qos = to_rclpy(adapt_offer(self._bag.topics[name].offered_qos_profiles),
                           PUBLISHER_DEPTH)
            self._bag_pubs[name] = self.create_publisher(
                msg_type, config.remaps.get(name, name), qos
            )
        self._clock_pub = self.create_publisher(Clock, "/clock", 10) if config.clock else None
        self._stop = threading.Event()
        self.published = 0

    @property
    def topics(self) -> dict[str, str]:
        """Played bag topic -> published topic name."""
        return {name: pub.topic_name for name, pub in self._bag_pubs.items()}

    def subscriptions_matched(self) -> bool:
        """True when every played topic has at least one subscriber."""
        return all(p.get_subscription_count() > 0 for p in self._bag_pubs.values())

    def stop(self) -> None:
        """Make :meth:`play` return soon (from another thread or a signal handler)."""
        self._stop.set()

    def destroy_node(self) -> None:
        self.stop()
        self._bag.close()
        super().destroy_node()

    def play(self, progress: Callable[[PlaybackProgress], None] | None = None) -> int:
        """Publish the bag (``loop``: again and again) and return the messages published.

        Args:
            progress: called about every 0.2 s with the playback position.
        """
        cfg, bag = self.config, self._bag
        if cfg.delay_s:
            self._stop.wait(cfg.delay_s)
        start = bag.start_ns + round(cfg.start_offset_s * 1e9)
        end = start + round(cfg.duration_s * 1e9) if cfg.duration_s else bag.end_ns + 1
        total = max(0, min(end, bag.end_ns + 1) - start)
        loops = 0
        while not self._stop.is_set():
            self._play_once(start, end, total, loops, progress)
            loops += 1
            if not cfg.loop or total == 0:
                break
        return self.published

    def _play_once(
        self, start: int, end: int, total: int, loops: int,
        progress: Callable[[PlaybackProgress], None] | None,
    ) -> None:
        rate, pubs = self.config.rate, self._bag_pubs
        clock_period = 1.0 / self.config.clock_hz
        t0 = time.monotonic()
        next_clock = t0
        next_progress = t0

        def bag_now(now: float) -> int:
            return start + round((now - t0) * rate * 1e9)

        for msg in self._bag.messages(pubs.keys(), start_ns=start, end_ns=end):
            due = t0 + (msg.log_time_ns - start) / 1e9 / rate
            while True:
                now = time.monotonic()
                if self._stop.is_set():
                    return
                if self._clock_pub is not None and now >= next_clock:
                    self._publish_clock(min(bag_now(now), msg.log_time_ns))
                    next_clock += clock_period
                if progress is not None and now >= next_progress:
                    progress(PlaybackProgress(min(bag_now(now) - start, total), total,
                                              self.published, loops))
                    next_progress = now + 0.2
                if now >= due:
                    break
                wake = min(due, next_clock) if self._clock_pub is not None else due
                time.sleep(min(max(wake - now, 0.0), 0.05))
            pubs[msg.topic].publish(msg.data)
            self.published += 1
        if progress is not None:
            progress(PlaybackProgress(total, total, self.published, loops))

    def _publish_clock(self, bag_time_ns: int) -> None:
        assert self._clock_pub is not None
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(bag_time_ns, 1_000_000_000)
        self._clock_pub.publish(msg)


def _print_progress(p: PlaybackProgress) -> None:
    loop = f" loop {p.loops + 1}" if p.loops else ""
    sys.stderr.write(
        f"\r[playing{loop}] {p.played_ns / 1e9:8.3f} / {p.total_ns / 1e9:.3f} s  "
        f"{p.messages} messages "
    )
    sys.stderr.flush()


def run(config: PlayerConfig, ros_args: Sequence[str] | None = None,
        as_json: bool = False) -> int:
    """Play until the end or SIGINT/SIGTERM; returns a process exit code (0, also when stopped
    by a signal, or 2 for a bag that cannot be played: a user error, as for argparse and the
    other subcommands).

    A bag that cannot be opened is reported (one line on stderr) before ROS is initialised.
    SIGINT and SIGTERM only set a flag (no exception in the middle of a publish); playback
    ends within 50 ms and the node is destroyed before its context is shut down.
    """
    try:
        BagReader(config.bag).close()
    except BagError as err:
        print(f"hydro-iso play: {err}", file=sys.stderr)
        return 2
    stop = threading.Event()
    node: PlayerNode | None = None

    def request_stop(signum: int, frame: FrameType | None) -> None:
        stop.set()
        if node is not None:
            node.stop()

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    context = Context()
    tty = sys.stderr.isatty()
    published = 0
    topics: dict[str, str] = {}
    try:
        rclpy.init(args=list(ros_args) if ros_args else None, context=context)
        try:
            node = PlayerNode(config, context=context)
        except BagError as err:
            print(f"hydro-iso play: {err}", file=sys.stderr)
            return 2
        if not stop.is_set():
            node.get_logger().info(f"playing {config.bag} ({len(node.topics)} topics)")
            node.play(progress=_print_progress if tty else None)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BagError as err:
        print(f"\nhydro-iso play: {err}" if tty else f"hydro-iso play: {err}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            published = node.published
            topics = node.topics
            node.destroy_node()
        context.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if tty:
        sys.stderr.write("\n")
    if as_json:
        print(json.dumps({"bag": str(config.bag), "published": published,
                          "topics": topics}, allow_nan=False))
    else:
        print(f"published {published} messages from {config.bag}")
    return 0


def protect_option_values(argv: Sequence[str], options: Sequence[str] = ("--remap",)
                          ) -> list[str]:
    """``OPTION A:=B`` (two words, outside ``--ros-args``) as the one word ``OPTION=A:=B``.

    rcl takes any word of the form ``A:=B`` outside ``--ros-args`` for a (deprecated) remap
    rule of its own, applies it to the whole process and removes it from the arguments the
    program sees, so ``--remap /a:=/b`` would reach argparse as ``--remap`` without a value;
    ``--remap=/a:=/b`` is not a remap rule for rcl.
    """
    out: list[str] = []
    words = list(argv)
    inside = False
    i = 0
    while i < len(words):
        word = words[i]
        if word == "--ros-args":
            inside = True
        elif word == "--" and inside:
            inside = False
        elif (not inside and word in options and i + 1 < len(words)
              and ":=" in words[i + 1] and not words[i + 1].startswith("-")):
            out.append(f"{word}={words[i + 1]}")
            i += 2
            continue
        out.append(word)
        i += 1
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``hydro_iso_player``: same options as ``hydro-iso play``."""
    all_args = protect_option_values(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(prog="hydro_iso_player", description=__doc__.split("\n")[1])
    add_play_arguments(parser)
    from hydro_iso.nodes.spin import RosArgumentsError, strip_ros_args

    try:
        args = parser.parse_args(strip_ros_args(all_args)[1:])
    except RosArgumentsError as err:  # a --params-file that is not there: one line, 2
        parser.error(str(err))
    try:
        config = play_config(args)
    except ValueError as err:
        parser.error(str(err))
    return run(config, all_args)


if __name__ == "__main__":
    raise SystemExit(main())
