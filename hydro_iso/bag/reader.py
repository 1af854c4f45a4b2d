"""Read rosbag2 bags: this project's and those ``ros2 bag record`` wrote (metadata v4..v9).

:class:`BagReader` opens a bag directory (with or without ``metadata.yaml``) or a single
``.mcap`` file and yields the serialized messages of all its storage files in log-time order.
MCAP files are read with the ``mcap`` library directly, from their own summary (schemas,
channels with QoS and type hash, statistics): rosbags' directory reader pairs metadata.yaml
topics with MCAP channels by exact QoS equality, so real rosbag2 bags whose two copies differ
(e.g. the Jazzy talker sample) come out empty there.  SQLite3 (``.db3``) files are read with
the standard library (:mod:`hydro_iso.bag.sqlite`), not rosbags, whose QoS Enums, "empty
connection list = all" and metadata-window quirks broke them.  Counts and times come from the
storage files; where ``metadata.yaml`` disagrees, :attr:`BagReader.warnings` says so.
:meth:`BagReader.decode` turns a message into an object using the schema stored in the bag
(rosbags' type system), so no ROS package is needed to decode.

Problems raise :class:`~hydro_iso.bag.errors.BagReadError` (missing, truncated or corrupt file)
or :class:`~hydro_iso.bag.errors.BagSchemaError` (a schema that cannot be parsed, a non-CDR
encoding), each naming the file and the reason.  All times are int nanoseconds since epoch.

Why not rosbags' or mcap's reader (rosbags 0.11.9, mcap 1.6.0), pinned by
test/bag/test_upstream_reasons.py where it is behaviour:

* rosbags' ``AnyReader`` yields 0 of the 20 messages of rosbag2's own Jazzy talker bag
  (test/data/interop/talker; this reader: 20) (pinned: when it yields them, that reason goes).
* the ``mcap`` library's ``iter_messages(log_time_order=True)`` read the 8039 messages of the
  demo bag (test/data/recorded/case2_lockstep) in 180 ms, this reader's chunk loop in 84 ms
  (2.1x; 2-3.6x in earlier measurements) (2026-12-15, 2-core VM at load average 12.7, best
  of 5; timing, so not pinned).  The mcap library still reads the header and summary.
"""

from __future__ import annotations

import bisect
import heapq
import io
import logging
import re
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass, replace
from operator import itemgetter
from pathlib import Path
from typing import IO, Any, Final, NamedTuple

from mcap.exceptions import McapError
from mcap.reader import McapReader, make_reader
from mcap.records import Channel, ChunkIndex, Schema

from hydro_iso.bag import cdr
from hydro_iso.bag.errors import MAYBE_DAMAGE, BagReadError, BagSchemaError, is_damage
from hydro_iso.bag.metadata import METADATA_FILE, BagMetadata, read_metadata
from hydro_iso.bag.qos import Qos, profiles_from_yaml
from hydro_iso.bag.sqlite import Db3File

_RECOVER_HINT: Final = "run `hydro-iso bag recover <bag dir>` if the recorder was killed"
_MAX_CHUNK_BYTES: Final = 1 << 30
_CHUNK_HEAD: Final = struct.Struct("<BQQQQIi")  # opcode, length, start, end, size, crc, len
_RECORD_HEAD: Final = struct.Struct("<BQ")
_MESSAGE_HEAD: Final = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_MESSAGE_OP: Final = 0x05
_CHUNK_OP: Final = 0x06
_LOG_TIME = itemgetter(1)
_log = logging.getLogger("hydro_iso.bag")
_WARNED: set[tuple[str, str]] = set()


@dataclass(frozen=True)
class BagTopic:
    """A topic of a bag: its type, the publishers' QoS, type hash, count and schema text."""

    name: str
    type: str
    serialization_format: str
    offered_qos_profiles: tuple[Qos, ...]
    type_hash: str
    message_count: int
    schema_encoding: str
    schema_text: str


class BagMessage(NamedTuple):
    """One serialized message: topic, receive (log) and send (publish) times [int ns],
    sequence, CDR bytes, and the storage file it came from."""

    topic: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes
    file: Path | None = None


def _natural_key(p: Path) -> list[object]:
    return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", p.name)]


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == "":
        return data
    if compression == "zstd":
        import zstandard

        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        out: bytes = lz4.frame.decompress(data)
        return out
    raise McapError(f"unsupported chunk compression {compression!r}")


class _McapFile:
    """One open ``.mcap`` file: its summary, and its messages read chunk by chunk."""

    validate_crcs = True

    def __init__(self, path: Path, stack: ExitStack) -> None:
        self.path = path
        try:
            self.stream: IO[bytes] = stack.enter_context(open(path, "rb"))  # noqa: SIM115
            self.size = self.stream.seek(0, io.SEEK_END)
            self.stream.seek(0)
            self.reader: McapReader = make_reader(self.stream, validate_crcs=True)
            header = self.reader.get_header()
            summary = self.reader.get_summary()
        except FileNotFoundError as err:
            raise BagReadError(path, "storage file is missing") from err
        except IsADirectoryError as err:
            raise BagReadError(path, "is a directory, not an MCAP file") from err
        except MAYBE_DAMAGE as err:
            if not is_damage(err):
                raise
            raise BagReadError(
                path, f"cannot read the MCAP file: truncated or corrupt ({type(err).__name__}: "
                f"{err}); {_RECOVER_HINT}"
            ) from err
        if summary is None or summary.statistics is None:
            raise BagReadError(
                path, f"cannot read the MCAP file: no summary, truncated or unfinished; "
                f"{_RECOVER_HINT}"
            )
        self.profile = header.profile
        self.summary = summary
        self.statistics = summary.statistics
        self.message_count: int = summary.statistics.message_count
        self.start_ns: int = summary.statistics.message_start_time
        self.end_ns: int = summary.statistics.message_end_time

    def topics(self) -> Iterator[BagTopic]:
        for cid, ch in self.summary.channels.items():
            schema: Schema | None = self.summary.schemas.get(ch.schema_id)
            yield BagTopic(
                name=ch.topic,
                type=schema.name if schema else "",
                serialization_format=ch.message_encoding,
                offered_qos_profiles=_qos(ch, self.path),
                type_hash=ch.metadata.get("topic_type_hash", ""),
                message_count=self.statistics.channel_message_counts.get(cid, 0),
                schema_encoding=schema.encoding if schema else "",
                schema_text=schema.data.decode("utf-8", "replace") if schema else "",
            )

    def messages(
        self, topics: set[str] | None, start_ns: int | None, end_ns: int | None,
        ordered: bool,
    ) -> Iterator[BagMessage]:
        """Messages of this file: in log-time order, or with ``ordered=False`` in file order."""
        summary = self.summary
        if not summary.chunk_indexes:
            if self.statistics.message_count:
                yield from self._unchunked(topics, start_ns, end_ns, ordered)
            return
        channels = {
            cid: ch.topic for cid, ch in summary.channels.items()
            if topics is None or ch.topic in topics
        }
        chunks = [
            ci for ci in summary.chunk_indexes
            if (start_ns is None or ci.message_end_time >= start_ns)
            and (end_ns is None or ci.message_start_time < end_ns)
            and (not ci.message_index_offsets
                 or any(c in channels for c in ci.message_index_offsets))
        ]
        if not ordered:
            for ci in sorted(chunks, key=lambda c: c.chunk_start_offset):
                yield from self._chunk(ci, channels, start_ns, end_ns)
            return
        # Chunks by start time; a message is final once the next chunk starts after it (chunks
        # of a recorder rarely overlap, so this is a concatenation, not mcap's heap merge).
        chunks.sort(key=lambda c: (c.message_start_time, c.chunk_start_offset))
        pending: list[BagMessage] = []
        for i, ci in enumerate(chunks):
            msgs = self._chunk(ci, channels, start_ns, end_ns)
            msgs.sort(key=_LOG_TIME)
            pending = list(heapq.merge(pending, msgs, key=_LOG_TIME)) if pending else msgs
            if i + 1 == len(chunks):
                yield from pending
                return
            k = bisect.bisect_left(pending, chunks[i + 1].message_start_time, key=_LOG_TIME)
            yield from pending[:k]
            del pending[:k]

    def _chunk(
        self, ci: ChunkIndex, channels: dict[int, str], start_ns: int | None, end_ns: int | None
    ) -> list[BagMessage]:
        """The wanted messages of one chunk, in file order (raises BagReadError)."""
        path = self.path
        if not 0 < ci.chunk_length <= min(_MAX_CHUNK_BYTES, self.size - ci.chunk_start_offset):
            raise BagReadError(path, f"chunk index at {ci.chunk_start_offset} is out of the file")
        self.stream.seek(ci.chunk_start_offset)
        raw = self.stream.read(ci.chunk_length)
        try:
            op, _, _, _, size, crc, n = _CHUNK_HEAD.unpack_from(raw, 0)
            p = _CHUNK_HEAD.size + n
            compression = raw[_CHUNK_HEAD.size:p].decode()
            (length,) = struct.unpack_from("<Q", raw, p)
            p += 8
            if op != _CHUNK_OP or n < 0 or p + length > len(raw) or size > _MAX_CHUNK_BYTES:
                raise McapError("bad chunk record")
            data = _decompress(compression, raw[p:p + length], size)
            if len(data) != size:
                raise McapError(f"chunk has {len(data)} bytes, its header says {size}")
            if self.validate_crcs and crc and zlib.crc32(data) != crc:
                raise McapError("chunk CRC mismatch")
        except MAYBE_DAMAGE as err:
            if not is_damage(err):
                raise
            raise BagReadError(
                path, f"corrupt chunk at byte {ci.chunk_start_offset} ({type(err).__name__}: "
                f"{err})"
            ) from err
        out: list[BagMessage] = []
        append = out.append
        head, unpack = _RECORD_HEAD.size, _MESSAGE_HEAD.unpack_from
        p, n = 0, len(data)
        try:
            while p < n:
                op, length = _RECORD_HEAD.unpack_from(data, p)
                body = p + head
                p = body + length
                if p > n:
                    raise McapError("record runs past the end of its chunk")
                if op != _MESSAGE_OP:
                    continue
                if length < _MESSAGE_HEAD.size:
                    raise McapError("message record too short")
                cid, seq, log, pub = unpack(data, body)
                topic = channels.get(cid)
                if topic is None:
                    if cid not in self.summary.channels:
                        raise McapError(f"message on unknown channel {cid}")
                    continue
                if (start_ns is not None and log < start_ns) or (
                        end_ns is not None and log >= end_ns):
                    continue
                append(BagMessage(topic, log, pub, seq, data[body + 22:p], path))
        except (McapError, struct.error) as err:
            raise BagReadError(
                path, f"corrupt chunk at byte {ci.chunk_start_offset} ({type(err).__name__}: "
                f"{err})"
            ) from err
        return out

    def _unchunked(
        self, topics: set[str] | None, start_ns: int | None, end_ns: int | None, ordered: bool
    ) -> Iterator[BagMessage]:
        try:
            for _schema, channel, m in self.reader.iter_messages(
                topics=sorted(topics) if topics is not None else None,
                log_time_order=ordered, starting_at=start_ns, ending_before=end_ns,
            ):
                yield BagMessage(channel.topic, m.log_time, m.publish_time, m.sequence, m.data,
                                 self.path)
        except MAYBE_DAMAGE as err:
            if not is_damage(err):
                raise
            raise BagReadError(self.path, f"corrupt data ({type(err).__name__}: {err})") from err


def _qos(channel: Channel, path: Path) -> tuple[Qos, ...]:
    try:
        return profiles_from_yaml(channel.metadata.get("offered_qos_profiles", ""))
    except ValueError as err:
        raise BagReadError(path, f"bad offered_qos_profiles of {channel.topic}: {err}") from err


class BagReader:
    """Reads one bag; a context manager.

    Example::

        with BagReader("run1") as bag:
            for msg in bag.messages(["/joint_states"]):
                js = bag.decode(msg)
    """

    def __init__(self, path: str | Path) -> None:
        """Open the bag at ``path`` (a bag directory or one ``.mcap`` file).

        Raises:
            BagReadError: nothing readable there, or a storage file is missing/truncated/corrupt.
        """
        self.path = Path(path)
        self._stack = ExitStack()
        self._typestore: Any = None
        self._fast: dict[str, Callable[[bytes], cdr.Fields] | None] = {}
        self._mcaps: list[_McapFile] = []
        self._storage: list[_McapFile | Db3File] = []
        self.warnings: list[str] = []
        try:
            self._open()
        except BaseException:
            self._stack.close()
            raise

    def _open(self) -> None:
        path = self.path
        if path.is_file():
            self.metadata: BagMetadata | None = None
            if path.suffix not in (".mcap", ".db3"):
                raise BagReadError(path, "not a bag (expected a bag directory or an .mcap file)")
            self.files = [path]
        elif path.is_dir():
            self.metadata = read_metadata(path) if (path / METADATA_FILE).exists() else None
            if self.metadata is not None and self.metadata.relative_file_paths:
                self.files = [path / Path(p).name for p in self.metadata.relative_file_paths]
            else:
                self.files = (sorted(path.glob("*.mcap"), key=_natural_key)
                              or sorted(path.glob("*.db3"), key=_natural_key))
            if not self.files:
                if any(path.glob("*.mcap.*")) or any(path.glob("*.db3.*")):
                    raise BagSchemaError(
                        path, "file-compressed bags are not supported: decompress first"
                    )
                raise BagReadError(path, "no .mcap or .db3 file in this directory: not a bag")
        else:
            raise BagReadError(path, "no such file or directory")
        if self.metadata is not None and self.metadata.compression_mode:
            raise BagSchemaError(
                path, f"rosbag2 {self.metadata.compression_mode}-compressed bags are not supported"
            )
        self._storage = [
            Db3File(f, self._stack) if f.suffix == ".db3" else _McapFile(f, self._stack)
            for f in self.files
        ]
        self._mcaps = [f for f in self._storage if isinstance(f, _McapFile)]
        topics: dict[str, BagTopic] = {}
        for f in self._storage:
            for t in f.topics():
                if t.name in topics:
                    known = topics[t.name]
                    topics[t.name] = replace(
                        known, message_count=known.message_count + t.message_count
                    )
                else:
                    topics[t.name] = t
        self.topics: dict[str, BagTopic] = topics
        filled = [f for f in self._storage if f.message_count]
        self.message_count = sum(f.message_count for f in filled)
        self.start_ns = min((f.start_ns for f in filled), default=0)
        self.end_ns = max((f.end_ns for f in filled), default=0)
        self.warnings = self._disagreements()
        for w in self.warnings:
            if (str(path), w) not in _WARNED:  # once per process (play opens the bag twice)
                _WARNED.add((str(path), w))
                _log.warning("warning: %s: %s", path, w)

    def _disagreements(self) -> list[str]:
        """Where ``metadata.yaml`` and the storage files disagree (the data is believed)."""
        meta = self.metadata
        if meta is None:
            return []
        out: list[str] = []
        if meta.message_count != self.message_count:
            out.append(f"metadata.yaml says {meta.message_count} messages, the storage files "
                       f"hold {self.message_count}")
        if self.message_count and meta.message_count and (
                meta.starting_time_ns != self.start_ns
                or meta.starting_time_ns + meta.duration_ns != self.end_ns):
            out.append(
                f"metadata.yaml says {meta.starting_time_ns} ns + {meta.duration_ns / 1e9:.9g} "
                f"s, the data spans {self.start_ns} ns + {self.duration_ns / 1e9:.9g} s")
        listed = {t.name: t.message_count for t in meta.topics}
        differ = sorted(n for n, t in self.topics.items()
                        if n in listed and listed[n] != t.message_count)
        if differ:
            out.append("per-topic counts differ on " + ", ".join(
                f"{n} ({listed[n]} listed, {self.topics[n].message_count} stored)"
                for n in differ[:4]) + (" ..." if len(differ) > 4 else ""))
        unlisted = sorted(set(self.topics) - set(listed))
        if unlisted and meta.topics:
            out.append(f"topics not in metadata.yaml: {', '.join(unlisted[:6])}")
        if out:
            out.append("reading what the storage files hold")
        return ["; ".join(out)] if out else []

    # -- context manager ------------------------------------------------------------------

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._stack.close()

    # -- reading ---------------------------------------------------------------------------

    @property
    def duration_ns(self) -> int:
        """Time from the first to the last message (ns)."""
        return self.end_ns - self.start_ns if self.message_count else 0

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
        *,
        ordered: bool = True,
    ) -> Iterator[BagMessage]:
        """Serialized messages across all storage files.

        Args:
            topics: only these topics (default: all).
            start_ns: only messages with log time >= this (ns since epoch).
            end_ns: only messages with log time < this (ns since epoch).
            ordered: in log-time order (default); False gives storage order, file after file,
                which is cheaper for a caller that sorts anyway.

        Raises:
            BagReadError: corrupt data in a storage file.
        """
        wanted = set(topics) if topics is not None else None
        streams = [f.messages(wanted, start_ns, end_ns, ordered) for f in self._storage]
        if len(streams) == 1:
            yield from streams[0]
        elif not ordered:
            for stream in streams:
                yield from stream
        else:
            yield from heapq.merge(*streams, key=_LOG_TIME)

    def decode(self, message: BagMessage) -> Any:
        """Deserialize a message with the schema stored in the bag (rosbags objects).

        Trailing alignment padding (rmw_fastrtps reserves 8-byte alignment for float64
        sequences, also empty ones; rosbags' ``deserialize_cdr`` rejects the extra bytes as a
        size mismatch) of up to :data:`~hydro_iso.bag.cdr.MAX_GENERIC_TRAILING_BYTES` is
        accepted.

        Raises:
            BagSchemaError: the topic's schema cannot be parsed or the encoding is not CDR.
            BagReadError: the message bytes do not match the schema.
        """
        topic = self.topics[message.topic]
        store = self._types(topic)
        data = message.data
        msgdef = store.get_msgdef(topic.type)
        little_endian = len(data) > 1 and data[1] == 1
        func = msgdef.deserialize_cdr_le if little_endian else msgdef.deserialize_cdr_be
        try:
            obj, pos = func(data[4:], 0, msgdef.cls, store)
        except (struct.error, UnicodeDecodeError, ValueError, IndexError, TypeError,
                OverflowError, MemoryError) as err:
            pos, obj = len(data), err
        if (isinstance(obj, Exception) or pos + 4 > len(data)
                or len(data) - pos - 4 > cdr.MAX_GENERIC_TRAILING_BYTES):
            raise BagReadError(
                message.file or self.path, f"{message.topic} message at {message.log_time_ns} "
                f"ns does not match its schema {topic.type}"
            )
        return obj

    def decode_fields(self, message: BagMessage) -> cdr.Fields:
        """Decode a message of a type :mod:`hydro_iso.bag.cdr` knows into its field tuple.

        The hand-written decoder is used when the bag's schema of the type is the Jazzy
        definition (checked once per topic); otherwise, or when the bytes do not fit it, the
        message goes through :meth:`decode` and :func:`~hydro_iso.bag.cdr.from_rosbags`.

        Raises:
            KeyError: the topic's type has no field tuple in :mod:`hydro_iso.bag.cdr`.
            BagSchemaError: the topic's schema cannot be parsed or the encoding is not CDR.
            BagReadError: the message bytes do not match the schema.
        """
        topic = self.topics[message.topic]
        if message.topic not in self._fast:
            self._fast[message.topic] = self._fast_decoder(topic)
        fast = self._fast[message.topic]
        if fast is not None:
            try:
                return fast(message.data)
            except cdr.CdrError:
                pass
        return cdr.from_rosbags(topic.type, self.decode(message))

    def _fast_decoder(self, topic: BagTopic) -> Callable[[bytes], cdr.Fields] | None:
        """The fast decoder of ``topic`` if its schema is the standard one, else None."""
        from rosbags.typesys import get_types_from_msg
        from rosbags.typesys.base import TypesysError

        decoder = cdr.DECODERS[topic.type]  # KeyError: not a fast type
        if topic.serialization_format != "cdr":
            return None
        store = self._types(topic)  # also rejects schemas that conflict with Jazzy's
        if topic.schema_encoding in ("ros2msg", "msg") and topic.schema_text:
            try:
                types = get_types_from_msg(topic.schema_text, topic.type)
            except TypesysError:
                return None
            for name, (_consts, fields) in types.items():
                known = store.fielddefs.get(name)
                if known is None or list(known[1]) != list(fields):
                    return None
        return decoder

    def _types(self, topic: BagTopic) -> Any:
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore
        from rosbags.typesys.base import TypesysError

        if self._typestore is None:
            self._typestore = get_typestore(Stores.ROS2_JAZZY)
            self._registered: set[str] = set()
        where = self.files[0] if len(self.files) == 1 else self.path
        if topic.type in self._registered:
            return self._typestore
        if topic.serialization_format != "cdr":
            raise BagSchemaError(where, f"{topic.name}: encoding {topic.serialization_format!r}"
                                 " is not CDR")
        if topic.schema_encoding not in ("ros2msg", "msg") or not topic.schema_text:
            if topic.type not in self._typestore.fielddefs:
                raise BagSchemaError(where, f"{topic.name}: no ros2msg schema for {topic.type}")
        else:
            try:
                self._typestore.register(get_types_from_msg(topic.schema_text, topic.type))
            except TypesysError as err:
                first = str(err).strip().splitlines()[0][:80]
                raise BagSchemaError(
                    where, f"{topic.name}: cannot parse the schema of {topic.type} ({first})"
                ) from err
        self._registered.add(topic.type)
        return self._typestore
