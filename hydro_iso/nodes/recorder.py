# mypy: disable-error-code="no-untyped-call"
"""Recorder node: records ROS 2 topics into a rosbag2 MCAP bag (``hydro_iso_recorder``).

Design (measured on a 2-core box, see ``bench/bench_recorder.py``): one *take thread* owns the
subscriptions and the :class:`~hydro_iso.bag.writer.BagWriter`.  It polls every subscription
with ``take_message(raw=True)`` until empty, writes each message (log_time = DDS reception
time, publish_time = DDS source time, sequence = publication sequence number), then sleeps
``poll_period_s``.  The DDS reader queue (KEEP_LAST, ``depth``) is the buffer, so bursts of
``depth / rate`` seconds are absorbed.  No executor callback runs per message: rclpy's
``EventsExecutor`` lost ~16 % of 20 kHz traffic here and gives no message info, and the
``SingleThreadedExecutor`` costs ~3x the CPU.

The subscriptions are in a callback group that executors honouring callback groups do not
execute; an executor that ignores them (EventsExecutor) still hands its messages to the take
thread through a queue, so nothing is lost if the node is composed with other nodes.

Lockstep flow control: after each round of takes the recorder publishes on
``/recorder/progress`` (``rosgraph_msgs/msg/Clock``, RELIABLE, KEEP_LAST 1) the newest ``/clock``
value it has taken and written.  A lockstep plant that sees this publisher keeps its steps within
a window of it, so a recorder that falls behind (starved of CPU by SCHED_FIFO loop nodes, say)
slows the loop instead of losing messages: without it the plant's writers overran their
KEEP_LAST 1000 history and the recorder lost 13 000 of 24 000 messages in a 3 s run.

Dropped messages are counted from gaps in the publication sequence numbers of topics with a
single publisher (DDS does not report KEEP_LAST overwrites).

A storage error (disk full, file too large, I/O error) ends the recording: the take thread
logs it (ERROR), publishes an ERROR status on ``/diagnostics``, ends its subscriptions (see
``_unsubscribe``), waits up to 0.2 s for the status to be acknowledged, releases the bag file
without finalising it (that needs the missing space) and the process exits with code 1 and a
final line saying how many messages reached the disk (everything up to the last complete
flush), how many were lost and how to recover.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import os
import sys
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.callback_groups import CallbackGroup
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rosgraph_msgs.msg import Clock

from hydro_iso import contract
from hydro_iso.bag.errors import BagError
from hydro_iso.bag.metadata import BagMetadata
from hydro_iso.bag.options import RecorderConfig, add_record_arguments, record_config
from hydro_iso.bag.qos import Qos, adapt_request
from hydro_iso.bag.writer import BagStorageError, BagWriter, TopicSpec, WriteFailure
from hydro_iso.nodes import qos
from hydro_iso.nodes.spin import RCLError
from hydro_iso.nodes.timing import raise_own_priority

CLOCK_TOPIC = "/clock"
ERROR_ACK_WAIT_S = 0.2  # after a storage error: how long the ERROR status waits for readers


@dataclass(frozen=True)
class RecorderStats:
    """Recorder counters: messages recorded and dropped, topics, bag files, payload bytes."""

    messages: int
    dropped: int
    topics: int
    files: int
    payload_bytes: int


class _NotByExecutors(CallbackGroup):
    """Callback group no (callback-group-honouring) executor may execute: the take thread
    takes these subscriptions' messages itself."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        return None


@dataclass
class _Recorded:
    topic_id: int
    name: str
    msg_type: Any
    sub: Subscription
    publishers: int = 1
    last_seq: int = -1
    dropped: int = 0


def import_message_type(type_name: str) -> Any:
    """The Python class of ``pkg/msg/Name`` (or ``pkg/Name``); raises ImportError."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3:
        raise ImportError(f"not a message type name: {type_name}")
    module = importlib.import_module(f"{parts[0]}.{parts[1]}")
    try:
        return getattr(module, parts[2])
    except AttributeError as err:
        raise ImportError(f"{type_name} not found in {module.__name__}") from err


class RecorderNode(Node):
    """Records the selected topics into ``config.bag_dir`` until :meth:`stop`."""

    def __init__(
        self, config: RecorderConfig, *, node_name: str = "recorder", **node_kwargs: Any
    ) -> None:
        """Create the node and the bag; recording starts with :meth:`start`.

        Args:
            config: what and how to record.
            node_name: ROS node name.
            node_kwargs: passed to :class:`rclpy.node.Node` (``context``, ``namespace``, ...).

        Raises:
            BagWriteError: the bag directory cannot be created.
        """
        super().__init__(node_name, **node_kwargs)
        self.config = config
        self._writer = BagWriter(config.bag_dir, config.writer)
        self._group = _NotByExecutors()
        self._recorded: dict[str, _Recorded] = {}
        self._unsubscribed = False  # after the last drain or a storage error (_unsubscribe)
        self._skipped: set[str] = {contract.RECORDER_PROGRESS.name}  # our own flow control
        # lockstep flow control: the newest /clock written, told to the plant (see the module doc)
        self._progress_pub = self.create_publisher(
            Clock, contract.RECORDER_PROGRESS.name, qos.progress_qos())
        self._clock_written: bytes | None = None
        self._from_executor: deque[tuple[int, bytes, int]] = deque()
        self._stop = threading.Event()
        self._stop_ns: int | None = None  # wall time of the stop request: the last drain's end
        self._thread = threading.Thread(target=self._run, name="recorder-take", daemon=True)
        self._lock = threading.Lock()  # guards _metadata / error for other threads
        self._metadata: BagMetadata | None = None
        self.error: str | None = None
        self._diag_pub = (
            self.create_publisher(DiagnosticArray, "/diagnostics", 10)
            if config.diagnostics_period_s > 0
            else None
        )

    # -- lifecycle -------------------------------------------------------------------------

    def start(self) -> RecorderNode:
        """Start the take thread (discovers topics at once, then every discovery period)."""
        self._thread.start()
        return self

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def stop(self) -> BagMetadata:
        """Stop recording, finalise the bag (indexes, metadata.yaml) and return its metadata.

        What reached the reader queues before the request is written; messages arriving after
        it are not (the publishers may run on: a drain that chased them ended only when the
        recorder, starved beside the plant, happened to catch up: 15-19 s in 2 of 25 stops)."""
        if self._stop_ns is None:
            self._stop_ns = time.time_ns()
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join()
        with self._lock:
            if self._metadata is None:
                self._metadata = self._writer.close()
            return self._metadata

    def destroy_node(self) -> None:
        self.stop()
        super().destroy_node()

    @property
    def failure(self) -> WriteFailure | None:
        """The storage error that ended the recording, or None."""
        return self._writer.failure

    @property
    def stats(self) -> RecorderStats:
        w = self._writer.stats
        return RecorderStats(
            w.messages, sum(r.dropped for r in list(self._recorded.values())),
            len(self._recorded), w.files, w.payload_bytes,
        )

    # -- take thread -----------------------------------------------------------------------

    def _run(self) -> None:
        # one SCHED_FIFO step above the recorder's own middleware threads (still below the
        # loop's): at their priority a receive thread with data never yields to it (a FIFO
        # thread runs until it blocks), the reader queues grow, and Fast DDS's linear scans of
        # them on every received message (History::get_change_nts, remove_fragmented_changes_
        # until: 39 % of the recorder's CPU in a profile) make the receive threads busier still
        raise_own_priority()
        cfg = self.config
        next_discovery = next_diag = 0.0
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                if now >= next_discovery:
                    self._discover()
                    next_discovery = now + cfg.discovery_period_s
                if not self._drain():
                    self._writer.tick()
                    if self._diag_pub is not None and now >= next_diag:
                        self._publish_diagnostics()
                        next_diag = now + cfg.diagnostics_period_s
                    time.sleep(cfg.poll_period_s)
            self._drain(self._stop_ns)
            self._unsubscribe()  # nothing queues up behind the bag's finishing writes
        except (RCLError, InvalidHandle) as err:
            if self.context.ok():
                self.error = f"ROS error while recording: {err}"
                self.get_logger().error(self.error)
            else:
                self._drain_executor_queue()  # context shut down (SIGINT): finish the bag
        except BagStorageError as err:
            self._storage_failed(err)
        except (BagError, OSError) as err:
            self.error = f"bag write failed: {err}"
            self.get_logger().error(self.error)
        finally:
            with self._lock:
                try:
                    self._metadata = self._writer.close()
                except BagStorageError as err:  # disk full while finishing the file
                    self._storage_failed(err)
                except (BagError, OSError) as err:
                    self.error = f"could not finalise the bag: {err}"
                    self.get_logger().error(self.error)
            self._update_drop_data()

    def _storage_failed(self, err: BagStorageError) -> None:
        """Report a storage error: ERROR log line and an ERROR status on /diagnostics."""
        f = err.failure
        self.error = (
            f"storage error, recording stopped: {f.file}: {f.reason}; {f.messages_on_disk} of "
            f"{f.messages_written} messages reached the disk (up to the last complete flush), "
            f"{f.messages_lost} lost ({f.seconds_lost:.3f} s); the bag is not finalised: "
            f"free space, then run `hydro-iso bag recover {self.config.bag_dir}`"
        )
        self.get_logger().error(self.error)
        if self._diag_pub is not None:
            self._publish_diagnostics()
        # before the wait below (its full 0.2 s in 7 of 7 runs): no reader grows meanwhile
        self._unsubscribe()
        if self._diag_pub is not None:
            self._diag_pub.wait_for_all_acked(Duration(seconds=ERROR_ACK_WAIT_S))

    def _unsubscribe(self) -> None:
        """End the recording's subscriptions (after the last drain, or a storage error), taking
        and discarding what they still hold.

        A reader nobody takes from grows, and Fast DDS scans a reader's history linearly for
        every message it receives (docs/realtime.md), so the recorder's receive thread, below
        the loop on a busy CPU, fell ever further behind its socket.  With the subscriptions
        left to the node's destruction, 5 of 18 full-disk scenario runs (2026-12-24) had a
        recorder still alive 10 s after the disk filled: its main thread blocked destroying the
        node while the receive thread, at ~22 % of a CPU, worked through the backlog."""
        if self._unsubscribed:
            return
        self._unsubscribed = True
        for rec in list(self._recorded.values()):
            handle, msg_type = rec.sub.handle, rec.msg_type
            with handle:
                while handle.take_message(msg_type, True) is not None:
                    pass
            self.destroy_subscription(rec.sub)

    def _drain(self, until_ns: int | None = None) -> int:
        """Take and write every queued message of every subscription; returns the count.  With
        ``until_ns``, a topic's queue is left at its first message received after that time."""
        writer = self._writer
        taken = self._drain_executor_queue()
        clock: bytes | None = None
        for rec in list(self._recorded.values()):
            handle, msg_type, tid = rec.sub.handle, rec.msg_type, rec.topic_id
            is_clock = rec.name == CLOCK_TOPIC
            with handle:
                while (got := handle.take_message(msg_type, True)) is not None:
                    data, info = got
                    if is_clock:
                        clock = data
                    rx = info["received_timestamp"] or time.time_ns()
                    seq = info["publication_sequence_number"] or 0
                    writer.write(tid, data, rx, info["source_timestamp"] or rx, seq)
                    if seq:
                        if rec.publishers == 1 and rec.last_seq >= 0:
                            if seq > rec.last_seq + 1:
                                rec.dropped += seq - rec.last_seq - 1
                            elif seq <= rec.last_seq:  # a second writer the graph had not
                                rec.publishers = 2  # shown yet (/rosout at start-up): its
                                rec.dropped = 0  # interleaved numbers were no gaps
                        rec.last_seq = seq
                    taken += 1
                    if until_ns is not None and rx > until_ns:
                        break
        if clock is not None and clock != self._clock_written:
            self._report_progress(clock)
        return taken

    def _report_progress(self, clock: bytes) -> None:
        """Tell a lockstep plant which /clock value is on its way to disk: every message
        taken so far is written (the writer buffers and flushes; a crash loses at most the
        flush interval, as for any recording).  The newest /clock message itself is the
        report (same type; the plant checks it), so the recorder decodes nothing and imports
        no loop code."""
        self._clock_written = clock
        self._progress_pub.publish(clock)

    def _drain_executor_queue(self) -> int:
        n = 0
        while self._from_executor:
            tid, data, rx = self._from_executor.popleft()
            self._writer.write(tid, data, rx, rx)
            n += 1
        return n

    def _discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if name in self._skipped:
                continue
            rec = self._recorded.get(name)
            if rec is not None:
                rec.publishers = self.count_publishers(name)
                continue
            if not self.config.selects(name):
                self._skipped.add(name)
                continue
            offers = [
                i for i in self.get_publishers_info_by_topic(name) if i.topic_type in types
            ]
            if offers:
                self._subscribe(name, types[0], offers)
        self._update_drop_data()

    def _subscribe(self, name: str, type_name: str, offers: list[TopicEndpointInfo]) -> None:
        try:
            msg_type = import_message_type(type_name)
        except ImportError as err:
            if name in self.config.topics:  # asked for by name: an error, not a skip (H6)
                self.error = (f"requested topic {name} cannot be recorded: type {type_name} "
                              f"is not installed ({err}); recording stopped")
                self.get_logger().error(self.error)
                self._stop.set()
                return
            self.get_logger().warning(f"not recording {name}: type {type_name} ({err})")
            self._skipped.add(name)
            return
        profiles = tuple(qos.from_rclpy(o.qos_profile) for o in offers)
        type_hash = next((str(o.topic_type_hash) for o in offers
                          if o.topic_type_hash.version > 0), "")
        try:
            tid = self._writer.add_topic(TopicSpec(name, type_name, profiles, type_hash))
        except BagStorageError:
            raise  # the disk, not the topic: ends the recording
        except BagError as err:
            self.get_logger().warning(f"not recording {name}: {err.reason}")
            self._skipped.add(name)
            return
        reliability, durability = adapt_request(profiles)
        request = qos.to_rclpy(Qos(reliability=reliability, durability=durability,
                                   liveliness="system_default"), self.config.depth)
        queue = self._from_executor

        def from_executor(msg: bytes) -> None:  # only runs under executors ignoring our group
            queue.append((tid, msg, time.time_ns()))

        sub = self.create_subscription(
            msg_type, name, from_executor, request, raw=True, callback_group=self._group
        )
        self._recorded[name] = _Recorded(tid, name, msg_type, sub, publishers=len(offers))
        self.get_logger().info(f"recording {name} [{type_name}] {reliability}/{durability}")

    def _update_drop_data(self) -> None:
        if self._writer.failure is not None:
            return
        self._writer.set_custom_data("hydro_iso.dropped_messages", str(self.stats.dropped))

    def _publish_diagnostics(self) -> None:
        assert self._diag_pub is not None
        s = self.stats
        level, message = (DiagnosticStatus.OK, "recording") if s.dropped == 0 else (
            DiagnosticStatus.WARN, f"{s.dropped} messages dropped")
        failure = self._writer.failure
        extra: list[KeyValue] = []
        if failure is not None:
            level, message = DiagnosticStatus.ERROR, f"stopped: {failure.reason}"
            extra = [KeyValue(key="messages_on_disk", value=str(failure.messages_on_disk)),
                     KeyValue(key="messages_lost", value=str(failure.messages_lost)),
                     KeyValue(key="seconds_lost", value=f"{failure.seconds_lost:.3f}")]
        status = DiagnosticStatus(
            level=level,
            name=f"{self.get_name()}: bag recorder",
            message=message,
            hardware_id=str(self.config.bag_dir),
            values=[*extra,
                KeyValue(key="messages", value=str(s.messages)),
                KeyValue(key="dropped", value=str(s.dropped)),
                KeyValue(key="topics", value=str(s.topics)),
                KeyValue(key="files", value=str(s.files)),
                KeyValue(key="payload_bytes", value=str(s.payload_bytes)),
            ],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)


def run(config: RecorderConfig, ros_args: Sequence[str] | None = None) -> int:
    """Record until SIGINT/SIGTERM, then finalise the bag; returns a process exit code.

    The entry point of a recorder process (``hydro_iso_recorder``, ``hydro-iso record``): the
    calling thread (and so the middleware's threads created after it) runs SCHED_FIFO at the
    recorder's role priority, below the loop nodes (:data:`~hydro_iso.nodes.spin.
    ROLE_RT_PRIORITY`), where permitted, and then on the first CPU, off the plant's
    (:func:`~hydro_iso.nodes.spin.role_cpus`), which it reports on stderr.  The process keeps
    both until it exits.  (When they were restored before Python's and Fast DDS's teardown,
    ~0.2 s on an idle machine, that teardown waited behind the loop's SCHED_FIFO threads: the
    full-disk scenario's recorder took 0.62-1.45 s from its ERROR status to its exit, against
    0.56-1.15 s with them kept; 4 alternating pairs on this 2-core VM, 2026-12-24.)"""
    from hydro_iso.nodes.spin import (
        choose_recorder_transports,
        default_rt_priority,
        role_cpus,
        set_realtime_priority,
    )

    transports = choose_recorder_transports(os.environ)
    if transports is not None:
        print(f"hydro-iso record: transports {transports}", file=sys.stderr)
    priority = default_rt_priority("recorder")
    allowed = frozenset(os.sched_getaffinity(0))
    problem = set_realtime_priority(priority) if priority > 0 else None
    if problem is not None:
        print(f"hydro-iso record: warning: {problem}; normal scheduling", file=sys.stderr)
    # off the plant's CPU, below the loop (spin.role_cpus); a narrower affinity is kept
    fifo = priority > 0 and problem is None
    cpus = role_cpus("recorder", allowed, fifo)
    if cpus is not None:  # this thread, and the threads it starts from now on
        os.sched_setaffinity(0, cpus)
    placed = cpus if cpus is not None else allowed
    print(f"hydro-iso record: {f'SCHED_FIFO {priority}' if fifo else 'normal scheduling'}, "
          f"CPUs {','.join(map(str, sorted(placed)))}", file=sys.stderr)
    try:
        return _record(config, ros_args)
    finally:
        # the process exits next: its heap out of reach of Python's final collection (from
        # the last line to the exit 115 ms against 169-196 ms on an idle machine, of which
        # 100 ms is a sleep in Fast DDS's DomainParticipantFactory destructor)
        gc.freeze()


def _record(config: RecorderConfig, ros_args: Sequence[str] | None) -> int:
    from hydro_iso.nodes.spin import StopRequest

    context = Context()
    rclpy.init(args=list(ros_args) if ros_args else None, context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = RecorderNode(config, context=context)
    except BagError as err:
        print(f"hydro-iso record: {err}")
        context.try_shutdown()
        return 1
    executor = SingleThreadedExecutor(context=context)  # honours the recorder's callback group
    executor.add_node(node)
    # SIGINT and SIGTERM only set a flag, also when SIGINT was ignored at start (a background
    # job of a non-interactive shell): no KeyboardInterrupt inside rclpy or the bag writer, and a
    # second signal while the bag is finished changes nothing; the caller's handlers come back
    stop = StopRequest().install()
    node.start()
    try:
        while context.ok() and node.running and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    finally:
        meta = node.stop()
        stats = node.stats
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
        stop.uninstall()
    if node.failure is not None:
        print(f"hydro-iso record: ERROR: {node.error}", flush=True)
        return 1
    print(
        f"recorded {meta.message_count} messages on {len(meta.topics)} topics in "
        f"{len(meta.files)} file(s), {meta.duration_ns / 1e9:.3f} s, "
        f"{stats.dropped} dropped -> {config.bag_dir}"
    )
    if node.error:
        print(f"hydro-iso record: {node.error}")
        return 1
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``hydro_iso_recorder``: same options as ``hydro-iso record``."""
    all_args = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(prog="hydro_iso_recorder", description=__doc__.split("\n")[0])
    add_record_arguments(parser)
    from hydro_iso.nodes.spin import RosArgumentsError, strip_ros_args

    try:
        args = parser.parse_args(strip_ros_args(all_args)[1:])
    except RosArgumentsError as err:  # a --params-file that is not there: one line, 2
        parser.error(str(err))
    try:
        config = record_config(args)
    except ValueError as err:  # bad regex, topic name or number: one line, exit code 2
        parser.error(str(err))
    return run(config, all_args)


if __name__ == "__main__":
    raise SystemExit(main())
