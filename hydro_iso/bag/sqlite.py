"""rosbag2 SQLite3 (``.db3``) storage files, read with the standard library's :mod:`sqlite3`.

Every schema ``ros2 bag record`` has written since Foxy is read: the ``topics`` table (with or
without ``offered_qos_profiles`` and ``type_description_hash``), ``messages`` (``topic_id``,
``timestamp``, ``data``), and, from Iron on, ``message_definitions`` (the schema text per type)
and ``schema``/``metadata``.

This replaces rosbags' SQLite3 reader, whose quirks broke every ``.db3`` bag: it returns QoS
policies as Enums, treats an empty connection list as "all connections", and takes the time
window and counts from ``metadata.yaml`` (a multi-file bag whose metadata window is narrower
than its data lost four fifths of its messages on replay).  Here counts, times and topics come
from the file itself; :class:`~hydro_iso.bag.reader.BagReader` compares them with
``metadata.yaml`` and warns when they disagree.  Timestamps are the receive (log) times; a
``.db3`` has no send time, so ``publish_time_ns`` is the same value and ``sequence`` is 0.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator
from contextlib import ExitStack, closing
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hydro_iso.bag.errors import BagReadError
from hydro_iso.bag.qos import Qos, profiles_from_yaml

if TYPE_CHECKING:
    from hydro_iso.bag.reader import BagMessage, BagTopic

_BATCH = 512


def _connect(path: Path) -> sqlite3.Connection:
    """A read-only connection that writes nothing beside the file.

    A finished bag is opened ``immutable`` (SQLite then creates no ``-shm``/``-wal`` files,
    which ``mode=ro`` does for rosbag2's WAL-mode databases).  A bag with a non-empty
    ``-wal`` (its recorder did not close it) is opened ``mode=ro`` so the WAL's messages are
    read too; that needs the folder to be writable.
    """
    uri = path.resolve().as_uri()
    wal = path.with_name(path.name + "-wal")
    pending = wal.is_file() and wal.stat().st_size > 0
    modes = ("mode=ro", "mode=ro&immutable=1") if pending else ("mode=ro&immutable=1",)
    last: Exception | None = None
    for mode in modes:
        try:
            con = sqlite3.connect(f"{uri}?{mode}", uri=True, check_same_thread=False)
            con.execute("SELECT count(*) FROM sqlite_master").fetchone()
            return con
        except sqlite3.DatabaseError as err:
            last = err
    raise BagReadError(path, f"not a readable SQLite3 database ({last})")


class Db3File:
    """One open ``.db3`` storage file: topics, counts and time range from its tables."""

    def __init__(self, path: Path, stack: ExitStack) -> None:
        self.path = path
        if not path.exists():
            raise BagReadError(path, "storage file is missing")
        if path.is_dir():
            raise BagReadError(path, "is a directory, not a SQLite3 file")
        self.con = _connect(path)
        stack.callback(self.con.close)
        try:
            self._read_tables()
        except sqlite3.DatabaseError as err:
            raise BagReadError(path, f"corrupt SQLite3 bag ({err})") from err

    def _columns(self, table: str) -> set[str]:
        return {str(r[1]) for r in self.con.execute(f"PRAGMA table_info({table})")}

    def _read_tables(self) -> None:
        tables = {str(r[0]) for r in self.con.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table'")}
        missing = {"topics", "messages"} - tables
        if missing:
            raise BagReadError(self.path, f"not a rosbag2 SQLite3 file (no table "
                               f"{', '.join(sorted(missing))})")
        cols = self._columns("topics")
        qos_col = "offered_qos_profiles" if "offered_qos_profiles" in cols else "''"
        hash_col = "type_description_hash" if "type_description_hash" in cols else "''"
        rows = self.con.execute(
            f"SELECT id, name, type, serialization_format, {qos_col}, {hash_col} FROM topics"
        ).fetchall()
        defs: dict[str, tuple[str, str]] = {}
        if "message_definitions" in tables:
            for ttype, enc, text in self.con.execute(
                    "SELECT topic_type, encoding, encoded_message_definition "
                    "FROM message_definitions"):
                defs[str(ttype)] = (str(enc), str(text))
        counts = dict(self.con.execute(
            "SELECT topic_id, count(*) FROM messages GROUP BY topic_id").fetchall())
        t_min, t_max = self.con.execute(
            "SELECT min(timestamp), max(timestamp) FROM messages").fetchone()
        self.ids: dict[int, str] = {}
        self.topic_list: list[tuple[str, str, str, tuple[Qos, ...], str, int, str, str]] = []
        for tid, name, ttype, fmt, qos_text, thash in rows:
            try:
                qos = profiles_from_yaml(str(qos_text or ""))
            except ValueError as err:
                raise BagReadError(self.path, f"bad offered_qos_profiles of {name}: {err}") \
                    from err
            enc, text = defs.get(str(ttype), ("", ""))
            if enc in ("", "unknown") or not text.strip():
                enc, text = "", ""
            self.ids[int(tid)] = str(name)
            self.topic_list.append((str(name), str(ttype), str(fmt), qos, str(thash or ""),
                                    int(counts.get(tid, 0)), enc, text))
        stray = set(counts) - set(self.ids)
        if stray:
            raise BagReadError(self.path, f"{sum(counts[t] for t in stray)} messages refer to "
                               f"topic ids {sorted(stray)} the topics table does not have")
        self.message_count = int(sum(counts.values()))
        self.start_ns = int(t_min) if t_min is not None else 0
        self.end_ns = int(t_max) if t_max is not None else 0

    def topics(self) -> Iterator[BagTopic]:
        from hydro_iso.bag.reader import BagTopic

        for name, ttype, fmt, qos, thash, count, enc, text in self.topic_list:
            yield BagTopic(name=name, type=ttype, serialization_format=fmt,
                           offered_qos_profiles=qos, type_hash=thash, message_count=count,
                           schema_encoding=enc, schema_text=text)

    def messages(self, topics: set[str] | None, start_ns: int | None, end_ns: int | None,
                 ordered: bool) -> Iterator[BagMessage]:
        """Messages of this file: in timestamp order, or with ``ordered=False`` in row order."""
        from hydro_iso.bag.reader import BagMessage

        ids = {i: n for i, n in self.ids.items() if topics is None or n in topics}
        if not ids:
            return  # an empty selection selects nothing (rosbags: everything)
        where = [f"topic_id IN ({','.join(str(i) for i in ids)})"]
        params: list[Any] = []
        if start_ns is not None:
            where.append("timestamp >= ?")
            params.append(start_ns)
        if end_ns is not None:
            where.append("timestamp < ?")
            params.append(end_ns)
        order = "timestamp, id" if ordered else "id"
        sql = (f"SELECT topic_id, timestamp, data FROM messages WHERE {' AND '.join(where)} "
               f"ORDER BY {order}")
        path = self.path
        try:
            with closing(self.con.execute(sql, params)) as cur:
                while batch := cur.fetchmany(_BATCH):
                    for tid, t, data in batch:
                        t = int(t)
                        yield BagMessage(ids[tid], t, t, 0, bytes(data), path)
        except sqlite3.DatabaseError as err:
            raise BagReadError(path, f"corrupt SQLite3 data ({err})") from err
