"""A rosbag2-compatible MCAP bag writer (no rclpy): a directory with ``metadata.yaml`` (v9)
and ``<name>_0.mcap``, ``<name>_1.mcap``, ... as ``ros2 bag record -s mcap`` writes it.

Each MCAP file has profile ``ros2``; one ``ros2msg`` schema per type with the complete
definition (:mod:`hydro_iso.bag.msgdefs`); one ``cdr`` channel per topic with the metadata
``offered_qos_profiles`` and ``topic_type_hash``; messages with log_time = receive time,
publish_time = send time and the publisher's sequence number; at the end a ``rosbag2``
metadata record holding the bag metadata, then the MCAP summary and indexes.

Durability: chunks are written (and the stream flushed to the OS) at least every
``flush_interval_ns``, so a SIGKILL loses at most that much data; :mod:`hydro_iso.bag.recovery`
turns the remainder into a finalised bag.  The writer is not thread-safe: call it from one
thread.

Storage errors (disk full ``ENOSPC``, file too large ``EFBIG``, I/O errors): the first
``OSError`` of the file system, whether it comes while a chunk is written, at a flush, at a
split or while the file is finished at :meth:`BagWriter.close`, raises :class:`BagStorageError`
and leaves the writer *failed*: later writes raise it again, :meth:`BagWriter.close` only
releases the file (no summary, no ``metadata.yaml``: both need the space that is missing) and
:attr:`BagWriter.failure` says what reached the disk.  The file then ends inside (or after) the
last complete flush, exactly like after a SIGKILL, and ``hydro-iso bag recover`` restores the
messages up to the last complete flush once there is space for the rewritten file.

Why not rosbags' ``Writer`` (0.11.9): its ``write(connection, timestamp, data)`` stores one
time per message (log_time = publish_time), no sequence number, and it has no split or flush
control (one ~1 MiB zstd chunk size, the index written only on close, so a killed recorder
leaves a file its Reader cannot open).  Pinned by test/bag/test_upstream_reasons.py: when
rosbags' Writer takes a publish time and a sequence, that test says so.  The MCAP files are
mcap-python's (:mod:`hydro_iso.bag.mcapchunks`: its writer with a faster message path).

Example::

    with BagWriter("run1", WriterOptions(compression="zstd")) as bag:
        tid = bag.add_topic(TopicSpec("/joint_states", "sensor_msgs/msg/JointState"))
        bag.write(tid, cdr_bytes, log_time_ns=t_rx, publish_time_ns=t_tx, sequence=7)
"""

from __future__ import annotations

import contextlib
import errno
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Final, Literal

import mcap
from mcap.writer import CompressionType

from hydro_iso import __version__
from hydro_iso.bag.errors import BagSchemaError, BagWriteError
from hydro_iso.bag.mcapchunks import Writer as McapWriter
from hydro_iso.bag.metadata import (
    NO_MESSAGES_START_NS,
    BagMetadata,
    FileInfo,
    TopicInfo,
    write_metadata,
)
from hydro_iso.bag.msgdefs import ENCODING, MessageDefinitionSource
from hydro_iso.bag.qos import Qos, profiles_to_yaml

Compression = Literal["zstd", "lz4", "none"]
LIBRARY: Final = f"hydro_iso {__version__}; mcap-python {mcap.__version__}"
PROFILE: Final = "ros2"
METADATA_RECORD: Final = "rosbag2"
_COMPRESSION: Final = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}
_RECORD_OVERHEAD_BYTES: Final = 40  # opcode, length, channel id, sequence, two times, index


@dataclass(frozen=True)
class WriterOptions:
    """How to write a bag.

    Attributes:
        compression: MCAP chunk compression.
        chunk_size_bytes: uncompressed chunk size that triggers writing a chunk.
        flush_interval_ns: maximum time between writing chunks (the data a SIGKILL can lose);
            0 writes only when a chunk is full.
        max_file_size_bytes: split to a new file once a file reaches this size (0: never).
            A file may exceed it by up to one chunk.
        max_file_duration_ns: split when the messages of a file span this long (0: never).
        custom_data: extra ``custom_data`` entries for metadata.yaml.
    """

    compression: Compression = "zstd"
    chunk_size_bytes: int = 1024 * 1024
    flush_interval_ns: int = 500_000_000
    max_file_size_bytes: int = 0
    max_file_duration_ns: int = 0
    custom_data: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}")
        for name in ("chunk_size_bytes", "flush_interval_ns", "max_file_size_bytes",
                     "max_file_duration_ns"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0")


@dataclass(frozen=True)
class TopicSpec:
    """A topic to record: name, ``pkg/msg/Name`` type, the publishers' offered QoS and the
    RIHS01 type hash (``RIHS01_<64 hex>``, empty if unknown)."""

    name: str
    type: str
    offered_qos_profiles: tuple[Qos, ...] = ()
    type_hash: str = ""
    serialization_format: str = "cdr"


@dataclass
class _Topic:
    spec: TopicSpec
    definition: str
    count: int = 0


@dataclass
class _File:
    path: Path
    stream: IO[bytes]
    mcap: McapWriter
    channel_of_topic: list[int] = field(default_factory=list)
    schema_of_type: dict[str, int] = field(default_factory=dict)
    finished: bool = False
    count: int = 0
    first_ns: int = NO_MESSAGES_START_NS
    last_ns: int = 0
    pending_bytes: int = 0


@dataclass(frozen=True)
class WriteFailure:
    """What a storage error cost: the error, where it happened, and the messages written
    (handed to the writer) versus those that reached the OS with the last complete flush.

    Attributes:
        reason: one line, e.g. ``"flush: [Errno 28] No space left on device (ENOSPC)"``.
        file: the storage file being written.
        errno: the ``OSError`` errno (0 if unknown).
        messages_written: messages handed to :meth:`BagWriter.write` before the failure.
        messages_on_disk: messages written up to the last complete flush (what
            ``hydro-iso bag recover`` can restore).
        on_disk_until_ns: log time of the last of those (0: none).
        first_written_ns: log time of the first message handed to the writer (0: none).
        last_written_ns: log time of the last message handed to the writer (0: none).
    """

    reason: str
    file: Path
    errno: int
    messages_written: int
    messages_on_disk: int
    on_disk_until_ns: int
    first_written_ns: int
    last_written_ns: int

    @property
    def messages_lost(self) -> int:
        return self.messages_written - self.messages_on_disk

    @property
    def seconds_lost(self) -> float:
        """Log-time span of the lost messages (0 if none was lost)."""
        if not self.messages_lost:
            return 0.0
        since = self.on_disk_until_ns if self.messages_on_disk else self.first_written_ns
        return max(self.last_written_ns - since, 0) / 1e9


class BagStorageError(BagWriteError):
    """The file system refused a write (disk full, file too large, I/O error); the writer
    is failed from then on (see :attr:`BagWriter.failure`)."""

    def __init__(self, failure: WriteFailure) -> None:
        super().__init__(failure.file, failure.reason)
        self.failure = failure


@dataclass(frozen=True)
class WriterStats:
    """Counters of a writer: messages and payload bytes written, files, chunks flushed."""

    messages: int
    payload_bytes: int
    files: int
    flushes: int


class BagWriter:
    """Writes one rosbag2 bag directory. Use as a context manager or call :meth:`close`."""

    def __init__(
        self,
        path: str | Path,
        options: WriterOptions | None = None,
        *,
        definitions: MessageDefinitionSource | None = None,
        monotonic_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        """Create the bag directory ``path`` (must not exist, or be empty) and its first file.

        Raises:
            BagWriteError: the directory exists and is not empty, or cannot be created.
        """
        self.path = Path(path)
        self.options = options or WriterOptions()
        self._definitions = definitions or MessageDefinitionSource()
        self._monotonic_ns = monotonic_ns
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagWriteError(self.path, "bag directory already exists and is not empty")
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise BagWriteError(self.path, f"cannot create bag directory ({err})") from err
        self.name = self.path.resolve().name
        self._topics: list[_Topic] = []
        self._topic_ids: dict[str, int] = {}
        self._closed_files: list[FileInfo] = []
        self._messages = 0
        self._payload_bytes = 0
        self._flushes = 0
        self._first_ns = NO_MESSAGES_START_NS
        self._last_ns = 0
        self._custom: dict[str, str] = dict(self.options.custom_data)
        self._closed = False
        self._failure: WriteFailure | None = None
        self._on_disk_messages = 0
        self._on_disk_until_ns = 0
        self._written_from_ns = 0
        self._written_until_ns = 0
        self._file = self._open_file(0)
        self._last_flush_ns = self._monotonic_ns()

    # -- public API ------------------------------------------------------------------------

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def failure(self) -> WriteFailure | None:
        """The storage error that failed the writer, or None."""
        return self._failure

    @property
    def stats(self) -> WriterStats:
        return WriterStats(
            self._messages,
            self._payload_bytes,
            len(self._closed_files) + (0 if self._file.finished else 1),
            self._flushes,
        )

    @property
    def files(self) -> list[Path]:
        """Paths of the storage files written so far (including the open one)."""
        return [self.path / f.path for f in self._closed_files] + [self._file.path]

    def add_topic(self, spec: TopicSpec) -> int:
        """Register a topic in this and every later file; returns its topic id.

        Raises:
            BagWriteError: the topic is already registered with another type.
            BagSchemaError: no message definition can be found for the type.
        """
        if (tid := self._topic_ids.get(spec.name)) is not None:
            if (known := self._topics[tid].spec.type) != spec.type:
                raise BagWriteError(self.path, f"topic {spec.name} already recorded as {known}")
            return tid
        definition = self._definition(spec.type)
        self._check_usable()
        tid = len(self._topics)
        self._topics.append(_Topic(spec, definition))
        self._topic_ids[spec.name] = tid
        try:
            self._file.channel_of_topic.append(self._register(self._file, tid))
        except OSError as err:
            raise self._fail("add topic", err) from err
        return tid

    def write(
        self, topic_id: int, data: bytes, log_time_ns: int, publish_time_ns: int, sequence: int = 0
    ) -> None:
        """Append one serialized message.

        Args:
            topic_id: from :meth:`add_topic`.
            data: serialized (CDR) message.
            log_time_ns: receive time, ns since epoch.
            publish_time_ns: send time, ns since epoch.
            sequence: publisher sequence number (stored modulo 2**32).

        Raises:
            BagStorageError: the file system refused a write (now or earlier).
        """
        self._check_usable()
        f = self._file
        max_dur = self.options.max_file_duration_ns
        if max_dur and f.count and log_time_ns - f.first_ns >= max_dur:
            self.split()
            f = self._file
        try:  # in memory, except when mcap's backstop writes an oversized chunk
            f.mcap.add_message(f.channel_of_topic[topic_id], log_time_ns, data, publish_time_ns,
                               sequence & 0xFFFFFFFF)
        except OSError as err:
            raise self._fail("write chunk", err) from err
        if log_time_ns > self._written_until_ns:
            self._written_until_ns = log_time_ns
        if not self._written_from_ns or log_time_ns < self._written_from_ns:
            self._written_from_ns = log_time_ns
        self._topics[topic_id].count += 1
        f.count += 1
        if log_time_ns < f.first_ns:
            f.first_ns = log_time_ns
        if log_time_ns > f.last_ns:
            f.last_ns = log_time_ns
        size = len(data)
        f.pending_bytes += size + _RECORD_OVERHEAD_BYTES
        self._messages += 1
        self._payload_bytes += size
        if f.pending_bytes >= self.options.chunk_size_bytes:
            self.flush()
        elif self.options.flush_interval_ns:
            self.tick()

    def tick(self) -> None:
        """Flush if ``flush_interval_ns`` has passed since the last flush (call when idle)."""
        if self._monotonic_ns() - self._last_flush_ns >= self.options.flush_interval_ns:
            self.flush()

    def flush(self) -> None:
        """Write the open chunk and flush the file to the OS; split if the file is too big.

        Raises:
            BagStorageError: the file system refused the write (now or earlier).
        """
        self._check_usable()
        f = self._file
        if f.pending_bytes:
            try:
                f.mcap.flush()  # type: ignore[no-untyped-call]
            except OSError as err:
                raise self._fail("flush", err) from err
            f.pending_bytes = 0
            self._flushes += 1
            self._on_disk_messages = self._messages
            self._on_disk_until_ns = self._written_until_ns
        self._last_flush_ns = self._monotonic_ns()
        limit = self.options.max_file_size_bytes
        if limit and f.count and f.stream.tell() >= limit:
            self.split()

    def split(self) -> None:
        """Finish the current file and continue in ``<name>_<n+1>.mcap``."""
        self._check_usable()
        index = len(self._closed_files) + 1
        self._finish_file()
        try:
            self._file = self._open_file(index)
        except BagWriteError as err:
            cause = err.__cause__
            raise self._fail("open next file", cause if isinstance(cause, OSError)
                             else OSError(err.reason)) from err
        try:
            write_metadata(self.path, self.metadata())
        except OSError as err:
            raise self._fail("write metadata.yaml", err) from err

    def set_custom_data(self, key: str, value: str) -> None:
        """Set a ``custom_data`` entry of metadata.yaml (e.g. recorder statistics)."""
        self._custom[key] = value

    def metadata(self) -> BagMetadata:
        """The bag metadata as of now (the open file included)."""
        files = list(self._closed_files)
        first_ns, last_ns = self._first_ns, self._last_ns
        f = self._file
        if not f.finished:
            files.append(self._file_info(f))
            if f.count:
                first_ns, last_ns = min(first_ns, f.first_ns), max(last_ns, f.last_ns)
        return BagMetadata(
            duration_ns=last_ns - first_ns if self._messages else 0,
            starting_time_ns=first_ns,
            message_count=self._messages,
            topics=tuple(
                TopicInfo(
                    name=t.spec.name,
                    type=t.spec.type,
                    serialization_format=t.spec.serialization_format,
                    offered_qos_profiles=t.spec.offered_qos_profiles,
                    type_description_hash=t.spec.type_hash,
                    message_count=t.count,
                )
                for t in self._topics
            ),
            relative_file_paths=tuple(f.path for f in files),
            files=tuple(files),
            custom_data=dict(self._custom),
            ros_distro=os.environ.get("ROS_DISTRO", "jazzy"),
        )

    def close(self) -> BagMetadata:
        """Finish the last file (summary, indexes) and write metadata.yaml; idempotent.

        A failed writer (see :attr:`failure`) only closes its file.

        Raises:
            BagStorageError: the file system refused to finish the file or metadata.yaml
                (raised once; the writer is closed and failed afterwards).
        """
        if self._closed:
            return self.metadata()
        if self._failure is not None:
            self._closed = True
            self._release()
            return self.metadata()
        try:
            self._finish_file()
            write_metadata(self.path, self.metadata())
        except BagStorageError:
            self._closed = True
            self._release()
            raise
        except OSError as err:
            self._closed = True
            failure = self._fail("write metadata.yaml", err)
            self._release()
            raise failure from err
        self._closed = True
        return self.metadata()

    # -- internals -------------------------------------------------------------------------

    def _check_usable(self) -> None:
        if self._failure is not None:
            raise BagStorageError(self._failure)
        if self._closed:
            raise BagWriteError(self.path, "the bag writer is closed")

    def _fail(self, where: str, err: OSError) -> BagStorageError:
        """Record the first storage error; returns the exception to raise."""
        if self._failure is None:
            code = err.errno or 0
            name = errno.errorcode.get(code, "")
            self._failure = WriteFailure(
                reason=f"{where}: {err.strerror or err}" + (f" ({name})" if name else ""),
                file=self._file.path,
                errno=code,
                messages_written=self._messages,
                messages_on_disk=self._on_disk_messages,
                on_disk_until_ns=self._on_disk_until_ns,
                first_written_ns=self._written_from_ns,
                last_written_ns=self._written_until_ns,
            )
        return BagStorageError(self._failure)

    def _release(self) -> None:
        """Close the open file of a failed writer: whatever the OS still takes is kept."""
        f = self._file
        f.finished = True
        with contextlib.suppress(OSError):  # retries the buffered bytes once; closes the fd
            f.stream.close()

    def _definition(self, type_name: str) -> str:
        for t in self._topics:
            if t.spec.type == type_name:
                return t.definition
        try:
            return self._definitions.full_text(type_name)
        except BagSchemaError:
            raise
        except OSError as err:
            raise BagSchemaError(type_name, f"cannot read message definition ({err})") from err

    def _open_file(self, index: int) -> _File:
        path = self.path / f"{self.name}_{index}.mcap"
        try:
            stream = open(path, "xb")  # noqa: SIM115 (closed in _finish_file)
        except OSError as err:
            raise BagWriteError(path, f"cannot create file ({err.strerror or err})") from err
        writer = McapWriter(
            stream,
            # write() ends chunks at chunk_size_bytes (its estimate); this is a backstop only
            chunk_size=2 * self.options.chunk_size_bytes,
            compression=_COMPRESSION[self.options.compression],
        )
        writer.start(profile=PROFILE, library=LIBRARY)
        f = _File(path, stream, writer)
        f.channel_of_topic = [self._register(f, tid) for tid in range(len(self._topics))]
        return f

    def _register(self, f: _File, topic_id: int) -> int:
        topic = self._topics[topic_id]
        writer = f.mcap
        if topic.spec.type not in f.schema_of_type:
            f.schema_of_type[topic.spec.type] = writer.register_schema(
                topic.spec.type, ENCODING, topic.definition.encode()
            )
        return writer.register_channel(
            topic.spec.name,
            topic.spec.serialization_format,
            f.schema_of_type[topic.spec.type],
            {
                "offered_qos_profiles": profiles_to_yaml(topic.spec.offered_qos_profiles),
                "topic_type_hash": topic.spec.type_hash,
            },
        )

    def _file_info(self, f: _File) -> FileInfo:
        return FileInfo(
            path=f.path.name,
            starting_time_ns=f.first_ns,
            duration_ns=f.last_ns - f.first_ns if f.count else 0,
            message_count=f.count,
        )

    def _finish_file(self) -> None:
        f = self._file
        if f.first_ns < self._first_ns:
            self._first_ns = f.first_ns
        if f.count and f.last_ns > self._last_ns:
            self._last_ns = f.last_ns
        meta = self.metadata()
        try:
            f.mcap.add_metadata(METADATA_RECORD, {"serialized_metadata": meta.serialized()})
            f.mcap.finish()  # type: ignore[no-untyped-call]
            f.stream.close()
        except OSError as err:
            raise self._fail("finish file", err) from err
        self._closed_files.append(self._file_info(f))
        f.finished = True
        self._flushes += 1
        self._on_disk_messages = self._messages
        self._on_disk_until_ns = self._written_until_ns
