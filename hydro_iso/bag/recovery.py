"""Recover a bag whose recorder died (SIGKILL, power loss): turn what reached disk into a
finalised, indexed bag with a correct ``metadata.yaml``.

A killed recorder leaves its last ``.mcap`` without summary, indexes or footer, possibly cut
inside a chunk, and ``metadata.yaml`` missing or stale.  Every ``.mcap`` of the directory is
read record by record (``mcap.stream_reader.StreamReader``, chunk CRCs checked) up to the
first damaged or missing byte; a file that is already complete is kept as it is.  Damaged
files are rewritten from the records read (schemas, channels with their metadata, messages
with their times and sequence numbers) plus a ``rosbag2`` metadata record; the original is
kept next to it as ``<file>.partial`` unless ``keep_partial=False``.

Recovering needs room for the rewritten file: on a full disk (``ENOSPC``) :func:`recover`
raises :class:`~hydro_iso.bag.errors.BagWriteError`, removes its temporary file and leaves the
bag as it was (free space, or copy the bag elsewhere, and run it again).
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from hydro_iso.bag.errors import MAYBE_DAMAGE, BagReadError, BagWriteError, is_damage
from hydro_iso.bag.metadata import (
    METADATA_FILE,
    NO_MESSAGES_START_NS,
    BagMetadata,
    FileInfo,
    TopicInfo,
    read_metadata,
    write_metadata,
)
from hydro_iso.bag.qos import profiles_from_yaml
from hydro_iso.bag.writer import LIBRARY, METADATA_RECORD, PROFILE

PARTIAL_SUFFIX: Final = ".partial"
_INDEX = re.compile(r"_(\d+)\.mcap$")


@dataclass(frozen=True)
class FileRecovery:
    """Outcome for one storage file: messages kept, whether it had to be rewritten, and why."""

    path: Path
    messages: int
    rewritten: bool
    problem: str = ""


@dataclass(frozen=True)
class RecoveryReport:
    """Outcome for a bag: per-file results and the new metadata."""

    bag_dir: Path
    files: tuple[FileRecovery, ...]
    metadata: BagMetadata

    @property
    def messages(self) -> int:
        """Messages in the recovered bag."""
        return self.metadata.message_count


@dataclass
class _TopicAcc:
    type: str
    qos_yaml: str
    type_hash: str
    count: int = 0


@dataclass
class _FileScan:
    path: Path
    complete: bool
    count: int = 0
    first_ns: int = NO_MESSAGES_START_NS
    last_ns: int = 0
    problem: str = ""


def _storage_files(bag_dir: Path) -> list[Path]:
    def key(p: Path) -> tuple[int, str]:
        m = _INDEX.search(p.name)
        return (int(m.group(1)) if m else -1, p.name)

    return sorted((p for p in bag_dir.glob("*.mcap") if p.is_file()), key=key)


def _records(path: Path) -> Iterator[Schema | Channel | Message]:
    """Schema, Channel and Message records up to the first damage (which raises MAYBE_DAMAGE)."""
    with open(path, "rb") as f:
        for record in StreamReader(f, validate_crcs=True).records:
            if isinstance(record, Schema | Channel | Message):
                yield record


def _acc(topics: dict[str, _TopicAcc], channel: Channel, schema: Schema | None) -> _TopicAcc:
    return topics.setdefault(
        channel.topic,
        _TopicAcc(
            schema.name if schema else "",
            channel.metadata.get("offered_qos_profiles", ""),
            channel.metadata.get("topic_type_hash", ""),
        ),
    )


def _scan(path: Path, topics: dict[str, _TopicAcc]) -> _FileScan:
    """Count the messages per topic of one file (from its summary if it is complete)."""
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except MAYBE_DAMAGE as err:
        if not is_damage(err):
            raise
        summary = None
    if summary is not None and summary.statistics is not None:
        stats = summary.statistics
        for cid, channel in summary.channels.items():
            acc = _acc(topics, channel, summary.schemas.get(channel.schema_id))
            acc.count += stats.channel_message_counts.get(cid, 0)
        scan = _FileScan(path, True, stats.message_count)
        if stats.message_count:
            scan.first_ns, scan.last_ns = stats.message_start_time, stats.message_end_time
        return scan
    scan = _FileScan(path, False, problem="no summary (recorder did not finish the file)")
    schemas: dict[int, Schema] = {}
    channels: dict[int, _TopicAcc] = {}
    try:
        for rec in _records(path):
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                if rec.schema_id == 0 or rec.schema_id in schemas:
                    channels[rec.id] = _acc(topics, rec, schemas.get(rec.schema_id))
            elif (topic := channels.get(rec.channel_id)) is not None:
                topic.count += 1
                scan.count += 1
                scan.first_ns = min(scan.first_ns, rec.log_time)
                scan.last_ns = max(scan.last_ns, rec.log_time)
    except MAYBE_DAMAGE as err:
        if not is_damage(err):
            raise
        scan.problem = f"cut off or damaged ({type(err).__name__}: {err})"
    return scan


def _rewrite(path: Path, serialized_metadata: str) -> Path:
    """Write the readable records of a damaged file to a new, finalised file; returns it."""
    tmp = path.with_name(f".{path.name}.recovering")
    schemas: dict[int, Schema] = {}
    new_schema: dict[int, int] = {}
    new_channel: dict[int, int] = {}
    with open(tmp, "wb") as out:
        writer = McapWriter(out, compression=CompressionType.ZSTD)
        writer.start(profile=PROFILE, library=LIBRARY)
        try:
            for rec in _records(path):
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    if rec.id in new_channel or (rec.schema_id and rec.schema_id not in schemas):
                        continue
                    if rec.schema_id and rec.schema_id not in new_schema:
                        s = schemas[rec.schema_id]
                        new_schema[rec.schema_id] = writer.register_schema(
                            s.name, s.encoding, s.data
                        )
                    new_channel[rec.id] = writer.register_channel(
                        rec.topic, rec.message_encoding, new_schema.get(rec.schema_id, 0),
                        dict(rec.metadata),
                    )
                elif (cid := new_channel.get(rec.channel_id)) is not None:
                    writer.add_message(
                        cid, rec.log_time, rec.data, rec.publish_time, rec.sequence
                    )
        except MAYBE_DAMAGE as err:
            if not is_damage(err):
                raise
            # _scan saw the same damage; everything before it is written
        writer.add_metadata(METADATA_RECORD, {"serialized_metadata": serialized_metadata})
        writer.finish()  # type: ignore[no-untyped-call]
    return tmp


def _old_metadata(bag: Path) -> BagMetadata | None:
    """The bag's metadata.yaml before recovery, or None if it is missing or unreadable."""
    if not (bag / METADATA_FILE).exists():
        return None
    try:
        return read_metadata(bag)
    except BagReadError:
        return None


def recover(bag_dir: str | Path, *, keep_partial: bool = True) -> RecoveryReport:
    """Recover ``bag_dir`` in place and rewrite its ``metadata.yaml``.

    Args:
        bag_dir: the bag directory.
        keep_partial: keep each rewritten original as ``<file>.partial``.

    Raises:
        BagReadError: ``bag_dir`` is not a directory or holds no ``.mcap`` file.
        BagWriteError: the recovered file or metadata.yaml cannot be written (disk full,
            read-only); the bag is left as it was, except files already rewritten.
    """
    bag = Path(bag_dir)
    if not bag.is_dir():
        raise BagReadError(bag, "not a bag directory")
    paths = _storage_files(bag)
    if not paths and any(bag.glob("*.db3")):
        return _recover_db3(bag)
    if not paths:
        raise BagReadError(bag, "no .mcap or .db3 file to recover")
    old = _old_metadata(bag)
    topics: dict[str, _TopicAcc] = {}
    scans = [_scan(p, topics) for p in paths]
    with_msgs = [s for s in scans if s.count]
    first = min((s.first_ns for s in with_msgs), default=NO_MESSAGES_START_NS)
    last = max((s.last_ns for s in with_msgs), default=0)
    total = sum(s.count for s in scans)
    metadata = BagMetadata(
        duration_ns=last - first if total else 0,
        starting_time_ns=first,
        message_count=total,
        topics=tuple(
            TopicInfo(
                name=name, type=acc.type, offered_qos_profiles=profiles_from_yaml(acc.qos_yaml),
                type_description_hash=acc.type_hash, message_count=acc.count,
            )
            for name, acc in topics.items()
        ),
        relative_file_paths=tuple(p.name for p in paths),
        files=tuple(
            FileInfo(s.path.name, s.first_ns, s.last_ns - s.first_ns if s.count else 0, s.count)
            for s in scans
        ),
        custom_data=dict(old.custom_data) if old else {},
        ros_distro=old.ros_distro if old and old.ros_distro else "jazzy",
    )
    results = []
    for s in scans:
        if not s.complete:
            try:
                tmp = _rewrite(s.path, metadata.serialized())
            except OSError as err:
                s.path.with_name(f".{s.path.name}.recovering").unlink(missing_ok=True)
                raise BagWriteError(s.path, f"cannot write the recovered file "
                                    f"({err.strerror or err}); the bag is unchanged: free "
                                    "space (or copy the bag elsewhere) and recover "
                                    "again") from err
            if keep_partial:
                os.replace(s.path, s.path.with_name(s.path.name + PARTIAL_SUFFIX))
            os.replace(tmp, s.path)
        results.append(FileRecovery(s.path, s.count, not s.complete, s.problem))
    try:
        write_metadata(bag, metadata)
    except OSError as err:
        bag.joinpath(f".{METADATA_FILE}.tmp").unlink(missing_ok=True)
        raise BagWriteError(bag, f"cannot write {METADATA_FILE} ({err.strerror or err})"
                            ) from err
    return RecoveryReport(bag, tuple(results), metadata)


def _recover_db3(bag: Path) -> RecoveryReport:
    """A SQLite3 bag: the files are kept as they are (SQLite's own journal makes a killed
    recorder's file readable, its ``-wal`` included); ``metadata.yaml`` is written from what
    they hold, as ``ros2 bag reindex`` does."""
    from hydro_iso.bag.reader import BagReader
    from hydro_iso.bag.sqlite import Db3File

    old = _old_metadata(bag)
    (bag / METADATA_FILE).unlink(missing_ok=True)  # the files decide which files there are
    try:
        with BagReader(bag) as reader:
            storage = [f for f in reader._storage if isinstance(f, Db3File)]
            metadata = BagMetadata(
                duration_ns=reader.duration_ns,
                starting_time_ns=reader.start_ns if reader.message_count
                else NO_MESSAGES_START_NS,
                message_count=reader.message_count,
                topics=tuple(
                    TopicInfo(name=t.name, type=t.type,
                              serialization_format=t.serialization_format,
                              offered_qos_profiles=t.offered_qos_profiles,
                              type_description_hash=t.type_hash, message_count=t.message_count)
                    for t in reader.topics.values()),
                relative_file_paths=tuple(f.path.name for f in storage),
                files=tuple(FileInfo(f.path.name, f.start_ns, f.end_ns - f.start_ns,
                                     f.message_count) for f in storage),
                storage_identifier="sqlite3",
                custom_data=dict(old.custom_data) if old else {},
                ros_distro=old.ros_distro if old and old.ros_distro else "jazzy",
            )
    except BaseException:
        if old is not None:  # leave the bag as it was
            write_metadata(bag, old)
        raise
    try:
        write_metadata(bag, metadata)
    except OSError as err:
        bag.joinpath(f".{METADATA_FILE}.tmp").unlink(missing_ok=True)
        raise BagWriteError(bag, f"cannot write {METADATA_FILE} ({err.strerror or err})"
                            ) from err
    return RecoveryReport(bag, tuple(FileRecovery(f.path, f.message_count, False)
                                     for f in storage), metadata)
