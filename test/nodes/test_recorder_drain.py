"""The recorder's last drain (after a stop request) writes what was queued before the request and
leaves the rest: publishers may run on at any rate, and a drain that chased them need not end."""

from __future__ import annotations

import itertools
from types import SimpleNamespace
from typing import Any

import pytest

pytestmark = pytest.mark.ros  # imports rclpy through the recorder module


class _EndlessQueue:
    """A subscription handle whose queue never empties: one message per call, each received
    1 ms after the previous one, from t = 1 s on."""

    def __init__(self) -> None:
        self.taken = 0
        self._seq = itertools.count(1)

    def __enter__(self) -> _EndlessQueue:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def take_message(self, msg_type: Any, raw: bool) -> tuple[bytes, dict[str, int]] | None:
        seq = next(self._seq)
        self.taken += 1
        if self.taken > 100_000:  # the unbounded drain: fail instead of hanging the suite
            raise AssertionError("the drain chased a queue that never empties")
        rx = 1_000_000_000 + seq * 1_000_000
        return b"x", {"received_timestamp": rx, "source_timestamp": rx,
                      "publication_sequence_number": seq}


def test_the_last_drain_ends_at_the_stop_request() -> None:
    from hydro_iso.nodes.recorder import RecorderNode

    handle = _EndlessQueue()
    written: list[int] = []
    rec = SimpleNamespace(sub=SimpleNamespace(handle=handle), msg_type=object, topic_id=0,
                          name="/joint_states", publishers=1, last_seq=-1, dropped=0)
    node = SimpleNamespace(
        _writer=SimpleNamespace(write=lambda tid, data, rx, tx, seq=0: written.append(rx)),
        _recorded={"/joint_states": rec}, _from_executor=[], _clock_written=None,
        _drain_executor_queue=lambda: 0)
    stop_ns = 1_000_000_000 + 50 * 1_000_000  # the 50th message arrived at the request
    n = RecorderNode._drain(node, stop_ns)  # type: ignore[arg-type]
    # the 50 queued before the request, and the first one after it (taken, so written)
    assert n == 51 and len(written) == 51
    assert written[-2] == stop_ns and written[-1] > stop_ns
    assert rec.dropped == 0 and rec.last_seq == 51


class _Queue:
    """A subscription handle holding ``n`` messages."""

    def __init__(self, n: int) -> None:
        self.left = n

    def __enter__(self) -> _Queue:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def take_message(self, msg_type: Any, raw: bool) -> tuple[bytes, dict[str, int]] | None:
        if self.left == 0:
            return None
        self.left -= 1
        return b"x", {}


def test_unsubscribing_empties_every_queue_and_ends_every_subscription_once() -> None:
    """After the last drain (or a storage error) the recorder takes what its readers still hold
    and destroys them, so no reader grows behind the bag's last writes or the node's teardown
    (a full-disk recorder was once still alive 10 s later, its receive thread behind)."""
    from hydro_iso.nodes.recorder import RecorderNode

    queues = {name: _Queue(n) for name, n in (("/joint_states", 4000), ("/clock", 0))}
    subs = {name: SimpleNamespace(handle=q) for name, q in queues.items()}
    destroyed: list[object] = []
    node = SimpleNamespace(
        _unsubscribed=False, destroy_subscription=destroyed.append,
        _recorded={name: SimpleNamespace(sub=sub, msg_type=object) for name, sub in subs.items()})
    RecorderNode._unsubscribe(node)  # type: ignore[arg-type]
    assert [q.left for q in queues.values()] == [0, 0]
    assert destroyed == list(subs.values())
    queues["/joint_states"].left = 5  # a second call (close after a storage error) does nothing
    RecorderNode._unsubscribe(node)  # type: ignore[arg-type]
    assert queues["/joint_states"].left == 5 and len(destroyed) == 2
