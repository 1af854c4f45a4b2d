# mypy: disable-error-code="no-untyped-call"
"""mcap-python's ``Writer`` with a faster message path (the recorder's per-message cost).

:class:`Writer` writes the same bytes as ``mcap.writer.Writer`` (pinned: mcap 1.6.0) for the
same calls: header, schemas, channels, chunks, message indexes, metadata, summary and footer
all stay mcap-python's.  Only :meth:`Writer.add_message` differs: it packs the Message record
with one precompiled ``struct`` into a ``bytearray`` chunk and appends ``(log_time, offset)`` to
the channel's index list, where mcap-python builds a ``Message`` dataclass, writes it field by
field through a ``BytesIO`` and updates the file statistics on every call.  The statistics are
summed once per chunk instead, when mcap-python finishes the chunk.

Why (measured on the 2-core VM, 2026-12-24; docs/performance.md): mcap-python's
``add_message`` cost 6.6-11.7 us per 220-byte message against 2.5-2.7 us here (zstd included),
and the recorder's take thread spent ~60 % of its time in the bag writer at 1 kHz (py-spy).
The recorder's CPU per message fell from 25.5 to 21.0 us (``hydro-iso bench --only recorder``).

The chunk builder is mcap-python's private state (``Writer.__chunk_builder`` and the three
names in :meth:`Writer.__init__`), so :mod:`test.bag.test_mcapchunks` compares this writer's
bytes with mcap-python's for the same calls: a new mcap version that changes them fails that
test (or this constructor), not a recording.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import IO, Any, Final

from mcap.data_stream import RecordBuilder
from mcap.records import Channel, MessageIndex, Schema, Statistics
from mcap.writer import Writer as _McapWriter

#: opcode, record length, channel id, sequence, log time, publish time (MCAP Message record)
_MESSAGE_HEAD: Final = struct.Struct("<BQHIQQ")
_MESSAGE_OP: Final = 0x05
_MESSAGE_FIELDS_BYTES: Final = 22  # channel id 2, sequence 4, two times 8 + 8
_MESSAGE_INDEX_OP: Final = 0x07


class _MessageIndex(MessageIndex):
    """mcap-python's MessageIndex record, written in one ``struct.pack`` call."""

    def write(self, stream: RecordBuilder) -> None:
        n = len(self.records)
        flat = [v for entry in self.records for v in entry]
        stream.write(struct.pack(f"<BQHI{2 * n}Q", _MESSAGE_INDEX_OP, 6 + 16 * n,
                                 self.channel_id, 16 * n, *flat))


class _ChunkBuilder:
    """What mcap-python's ``Writer`` uses of its ``ChunkBuilder``, with a ``bytearray``
    buffer; folds its messages into ``statistics`` when the chunk is finished (:meth:`end`)."""

    def __init__(self, statistics: Statistics) -> None:
        self.statistics = statistics
        self.buffer = bytearray()
        self.index: dict[int, list[tuple[int, int]]] = {}
        self.num_messages = 0
        self.message_start_time = 0
        self.message_end_time = 0

    @property
    def count(self) -> int:
        return len(self.buffer)

    @property
    def message_indices(self) -> dict[int, MessageIndex]:
        return {ch: _MessageIndex(ch, entries) for ch, entries in self.index.items()}

    def add_channel(self, channel: Channel) -> None:
        self._add_record(channel)

    def add_schema(self, schema: Schema) -> None:
        self._add_record(schema)

    def _add_record(self, record: Channel | Schema) -> None:
        builder = RecordBuilder()
        record.write(builder)
        self.buffer += builder.end()

    def add(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
            sequence: int) -> None:
        buffer = self.buffer
        entries = self.index.get(channel_id)
        if entries is None:
            entries = self.index[channel_id] = []
        entries.append((log_time, len(buffer)))
        buffer += _MESSAGE_HEAD.pack(_MESSAGE_OP, _MESSAGE_FIELDS_BYTES + len(data), channel_id,
                                     sequence, log_time, publish_time)
        buffer += data
        if self.num_messages == 0 or log_time < self.message_start_time:
            self.message_start_time = log_time
        if log_time > self.message_end_time:
            self.message_end_time = log_time
        self.num_messages += 1

    def end(self) -> bytes:
        """The chunk's records; its messages counted into the file statistics (mcap-python
        calls this once per chunk with messages, then :meth:`reset`)."""
        stats = self.statistics
        if self.num_messages:
            if stats.message_count == 0 or self.message_start_time < stats.message_start_time:
                stats.message_start_time = self.message_start_time
            stats.message_end_time = max(stats.message_end_time, self.message_end_time)
            for ch, entries in self.index.items():
                stats.channel_message_counts[ch] += len(entries)
            stats.message_count += self.num_messages
            self.num_messages = 0  # counted once (mcap-python reads the index after this)
        data = bytes(self.buffer)
        self.buffer = bytearray()
        return data

    def reset(self) -> None:
        self.buffer = bytearray()
        self.index = {}
        self.num_messages = 0
        self.message_start_time = 0
        self.message_end_time = 0


class Writer(_McapWriter):
    """``mcap.writer.Writer`` (same arguments, same output) with a faster
    :meth:`add_message`."""

    def __init__(self, output: IO[Any], **kwargs: Any) -> None:
        if not kwargs.get("use_chunking", True):
            raise ValueError("this writer always writes chunks")
        super().__init__(output, **kwargs)
        self._chunk = _ChunkBuilder(self._Writer__statistics)  # type: ignore[attr-defined]
        self._Writer__chunk_builder = self._chunk
        self._chunk_limit: int = self._Writer__chunk_size  # type: ignore[attr-defined]
        self._finish_chunk: Callable[[], None] = (
            self._Writer__finalize_chunk)  # type: ignore[attr-defined]

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        chunk = self._chunk
        chunk.add(channel_id, log_time, data, publish_time, sequence)
        if len(chunk.buffer) > self._chunk_limit:  # as mcap-python's __maybe_finalize_chunk
            self._finish_chunk()
