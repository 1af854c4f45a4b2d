# mypy: disable-error-code="no-untyped-call"
"""hydro_iso.bag.mcapchunks.Writer against mcap-python's Writer: the same bytes for the same
calls (it keeps mcap-python's records and summary and replaces only the message path, through
mcap-python's private chunk builder), and files mcap-python's reader validates."""

from __future__ import annotations

import io
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from hydro_iso.bag.mcapchunks import Writer

#: one call: ("msg", channel index, log time, publish time, sequence, payload size),
#: ("channel",), ("flush",) or ("metadata",)
Call = tuple[Any, ...]

calls_strategy = st.lists(
    st.one_of(
        st.tuples(st.just("msg"), st.integers(0, 5), st.integers(0, 2**40),
                  st.integers(0, 2**64 - 1), st.integers(0, 2**32 - 1), st.integers(0, 600)),
        st.tuples(st.just("channel")),
        st.tuples(st.just("flush")),
        st.tuples(st.just("metadata")),
    ),
    max_size=300,
)


def _write(cls: type[McapWriter], calls: list[Call], chunk_size: int,
           compression: CompressionType) -> bytes:
    out = io.BytesIO()
    w = cls(out, chunk_size=chunk_size, compression=compression)
    w.start(profile="ros2", library="test")
    schema = w.register_schema("pkg/msg/A", "ros2msg", b"float64 x\n")
    channels = [w.register_channel("/a", "cdr", schema, {"k": "v"})]
    for call in calls:
        if call[0] == "msg":
            _, ch, log, pub, seq, size = call
            data = bytes((log + i) % 251 for i in range(size))
            w.add_message(channels[ch % len(channels)], log, data, pub, seq)
        elif call[0] == "channel":
            channels.append(w.register_channel(f"/c{len(channels)}", "cdr", schema))
        elif call[0] == "flush":
            w.flush()
        else:
            w.add_metadata("rosbag2", {"serialized_metadata": str(len(channels))})
    w.finish()
    return out.getvalue()


@settings(max_examples=150, deadline=None)
@given(calls=calls_strategy, chunk_size=st.sampled_from([64, 1000, 1 << 20]),
       compression=st.sampled_from([CompressionType.NONE, CompressionType.ZSTD]))
def test_same_bytes_as_mcap_python(calls: list[Call], chunk_size: int,
                                   compression: CompressionType) -> None:
    assert (_write(Writer, calls, chunk_size, compression)
            == _write(McapWriter, calls, chunk_size, compression))


def test_many_messages_in_several_chunks_read_back_with_crcs_checked() -> None:
    calls: list[Call] = [("channel",), ("channel",)]
    calls += [("msg", k % 3, 1_000_000 + 1000 * k - (k % 7) * 3000, 5 + k, k, 40 + k % 90)
              for k in range(5000)]
    calls[2500:2500] = [("flush",)]
    for compression in (CompressionType.ZSTD, CompressionType.NONE):
        data = _write(Writer, calls, 32 * 1024, compression)
        assert data == _write(McapWriter, calls, 32 * 1024, compression)
        reader = make_reader(io.BytesIO(data), validate_crcs=True)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == 5000
        assert summary.statistics.chunk_count > 3  # the backstop split it at chunk_size
        got = [(m.log_time, m.sequence) for _, _, m in reader.iter_messages(log_time_order=False)]
        assert got == [(c[2], c[4]) for c in calls if c[0] == "msg"]


def test_an_unchunked_writer_is_refused() -> None:
    with pytest.raises(ValueError, match="chunks"):
        Writer(io.BytesIO(), use_chunking=False)
