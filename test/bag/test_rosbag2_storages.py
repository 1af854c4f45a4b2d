"""Every bag rosbag2 writes opens: SQLite3 and MCAP, metadata v4-v9, split files, bags without
metadata.yaml, metadata that disagrees with the data, QoS in every form, unknown types.

Counts are checked against readers that share no code with :mod:`hydro_iso.bag`: raw SQL on
the ``.db3`` files, the ``mcap`` library's own reader, and rosbags.  The bags are real rosbag2
test resources (test/data/interop/, provenance in its READMEs), this project's own recording
(test/data/recorded/case2_lockstep, written by hydro_iso_recorder) and rosbags-convert's
conversions of it to SQLite3 and back.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
import subprocess
import sys
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from hydro_iso.bag.metadata import read_metadata, write_metadata
from hydro_iso.bag.qos import INFINITE_NS
from hydro_iso.bag.reader import BagReader
from hydro_iso.cli import main

DATA = Path(__file__).resolve().parents[1] / "data"
SQLITE = DATA / "interop" / "sqlite3"
RECORDED = DATA / "recorded" / "case2_lockstep"
CONVERT = str(Path(sys.executable).with_name("rosbags-convert"))  # in the venv with rosbags

REAL_DB3 = ["talker", "wbag", "cdr_test", "bag_with_topics_and_service_events",
            "multiple_files_no_metadata", "empty_bag", "convert_b_v5", "topics_and_services.db3"]


def sql_counts(bag: Path) -> Counter[str]:
    """Messages per topic name by plain SQL over every .db3 file (independent reader)."""
    files = [bag] if bag.is_file() else sorted(bag.glob("*.db3"))
    counts: Counter[str] = Counter()
    for f in files:
        con = sqlite3.connect(f"{f.resolve().as_uri()}?mode=ro&immutable=1", uri=True)
        try:
            for name, n in con.execute(
                    "SELECT t.name, count(m.id) FROM topics t LEFT JOIN messages m "
                    "ON m.topic_id = t.id GROUP BY t.id"):
                counts[name] += n
        finally:
            con.close()
    return counts


def sql_time_range(bag: Path) -> tuple[int, int]:
    lo, hi = [], []
    for f in sorted(bag.glob("*.db3")):
        con = sqlite3.connect(f"{f.resolve().as_uri()}?mode=ro&immutable=1", uri=True)
        a, b = con.execute("SELECT min(timestamp), max(timestamp) FROM messages").fetchone()
        con.close()
        if a is not None:
            lo.append(a)
            hi.append(b)
    return min(lo), max(hi)


def mcap_counts(bag: Path) -> Counter[str]:
    """Messages per topic with the mcap library's own reader (independent reader)."""
    counts: Counter[str] = Counter()
    for f in sorted(bag.glob("*.mcap")):
        with open(f, "rb") as stream:
            for _schema, channel, _msg in make_reader(stream).iter_messages():
                counts[channel.topic] += 1
    return counts


def reader_counts(bag: Path) -> tuple[Counter[str], Counter[str]]:
    """(counts from the topics' summaries, counts of the messages actually yielded)."""
    with BagReader(bag) as r:
        listed = Counter({n: t.message_count for n, t in r.topics.items()})
        yielded = Counter(m.topic for m in r.messages())
    return listed, yielded


def convert(src: Path, dst: Path, storage: str, version: int = 9) -> Path:
    proc = subprocess.run([CONVERT, "--src", str(src), "--dst", str(dst), "--dst-storage",
                           storage, "--dst-version", str(version)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return dst


@pytest.fixture(scope="module")
def converted(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The project's recording, converted by rosbags: MCAP -> SQLite3 (v8, v9) -> MCAP."""
    d = tmp_path_factory.mktemp("converted")
    out = {"mcap_recorder": RECORDED}
    out["db3_v9"] = convert(RECORDED, d / "db3_v9", "sqlite3", 9)
    out["db3_v8"] = convert(RECORDED, d / "db3_v8", "sqlite3", 8)
    out["mcap_from_db3"] = convert(out["db3_v9"], d / "mcap_from_db3", "mcap", 9)
    return out


def analyze_json(capsys: pytest.CaptureFixture[str], bag: Path) -> dict[str, Any]:
    assert main(["analyze", str(bag), "--json"]) == 0
    out: dict[str, Any] = json.loads(capsys.readouterr().out)
    return out


# -- real rosbag2 SQLite3 bags ----------------------------------------------------------------

@pytest.mark.parametrize("name", REAL_DB3)
def test_real_sqlite3_bags_open_with_the_counts_sql_finds(name: str) -> None:
    bag = SQLITE / name
    folder = bag if bag.is_dir() else bag.parent
    files_before = sorted(folder.iterdir())
    expected = sql_counts(bag)
    listed, yielded = reader_counts(bag)
    # reading writes nothing (SQLite's mode=ro makes -shm/-wal files beside WAL databases)
    assert sorted(folder.iterdir()) == files_before
    assert listed == expected
    assert yielded == Counter({k: v for k, v in expected.items() if v})
    with BagReader(bag) as r:
        times = [m.log_time_ns for m in r.messages()]
        assert times == sorted(times)
        assert r.message_count == sum(expected.values()) == len(times)
        # an empty selection selects nothing (rosbags' connections=[] meant "everything")
        assert list(r.messages([])) == []
        assert list(r.messages(["/not_in_this_bag"])) == []


def test_rosbags_agrees_where_it_can_read() -> None:
    from rosbags.rosbag2 import Reader

    # (rosbags 0.11.9 yields no message at all of talker/ and convert_b_v5/: its directory
    # reader matches metadata.yaml topics to the files' by QoS text, which differ there)
    for name in ("wbag", "cdr_test", "bag_with_topics_and_service_events"):
        with Reader(SQLITE / name) as r:
            theirs = Counter(c.topic for c, _t, _d in r.messages())
        assert reader_counts(SQLITE / name)[1] == theirs, name


def test_sqlite3_qos_ints_and_pre_galactic_infinity() -> None:
    with BagReader(SQLITE / "talker") as r:
        rosout = r.topics["/rosout"].offered_qos_profiles[0]
        topic = r.topics["/topic"].offered_qos_profiles[0]
    # QoS stored as a YAML string with integer policies (1 reliable, 1/2 transient/volatile)
    assert (rosout.reliability, rosout.durability) == ("reliable", "transient_local")
    assert (topic.reliability, topic.durability) == ("reliable", "volatile")
    assert rosout.lifespan_ns == 10 * 10**9
    # Foxy wrote "infinite" as 2147483647 s 4294967295 ns: rosbag2 maps it to infinity
    assert rosout.deadline_ns == INFINITE_NS and topic.lifespan_ns == INFINITE_NS
    assert rosout.liveliness == "automatic"


def test_narrow_metadata_window_the_data_is_believed(
        caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch) -> None:
    import hydro_iso.bag.reader as reader

    monkeypatch.setattr(reader, "_WARNED", set())  # warned once per process: not yet here
    bag = SQLITE / "wbag"  # five files, metadata says 2623 ns + 411 ns, data 1000..2998 ns
    meta = read_metadata(bag)
    assert (meta.starting_time_ns, meta.duration_ns, meta.message_count) == (2623, 411, 6074)
    with caplog.at_level("WARNING", logger="hydro_iso.bag"), BagReader(bag) as r:
        assert (r.start_ns, r.end_ns) == sql_time_range(bag) == (1000, 2998)
        # the window the player asks for holds every message
        assert sum(1 for _ in r.messages(start_ns=r.start_ns, end_ns=r.end_ns + 1)) == 6074
        assert len(r.warnings) == 1 and "metadata.yaml says 2623 ns" in r.warnings[0]
    assert "reading what the storage files hold" in caplog.text


def test_player_publishes_every_message_of_the_narrow_metadata_bag(ros_context: Any) -> None:
    from hydro_iso.bag.options import PlayerConfig
    from hydro_iso.nodes.player import PlayerNode

    player = PlayerNode(PlayerConfig(SQLITE / "wbag"), context=ros_context)
    try:
        assert player.play() == 6074  # was 1111: the metadata window
    finally:
        player.destroy_node()


def test_unknown_types_are_listed_and_refused_by_name(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    assert main(["bag", "info", str(SQLITE / "cdr_test"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert {t["name"]: (t["type"], t["message_count"]) for t in info["topics"]} == {
        "/test_topic": ("test_msgs/msg/BasicTypes", 3),
        "/array_topic": ("test_msgs/msg/Arrays", 4)}
    assert info["metadata_version"] == 7 and info["storage"] == ["db3"]
    # analyze and plot name the missing topics (no KeyError on a .db3)
    for cmd in (["analyze"], ["plot", "--out", "/nonexistent_h6/x"]):
        assert main([*cmd[:1], str(SQLITE / "talker"), *cmd[1:]]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err
        if cmd[0] == "analyze":
            assert "required topic /sim/ground" in err and "/rosout" in err
    # play refuses by name a type that is not installed (test_msgs is not)
    monkeypatch.setenv("ROS_DOMAIN_ID", "59")
    assert main(["play", str(SQLITE / "cdr_test")]) == 2
    err = capsys.readouterr().err
    assert "test_msgs/msg/BasicTypes is not installed" in err and err.count("\n") == 1


# -- this project's recording, converted both ways ------------------------------------------

def test_recording_converted_both_ways_keeps_counts_qos_and_isolation(
        converted: dict[str, Path], capsys: pytest.CaptureFixture[str]) -> None:
    expected = mcap_counts(RECORDED)
    assert sum(expected.values()) == 8039
    iso = {}
    for name, bag in converted.items():
        listed, yielded = reader_counts(bag)
        independent = sql_counts(bag) if name.startswith("db3") else mcap_counts(bag)
        assert yielded == independent == expected, name
        assert +listed == expected, name
        with BagReader(bag) as r:
            qos = r.topics["/sim/ground"].offered_qos_profiles
            assert r.warnings == [], (name, r.warnings)
        assert qos and (qos[0].reliability, qos[0].durability) == ("reliable",
                                                                   "transient_local"), name
        iso[name] = analyze_json(capsys, bag)["isolation"]["isolation_pct"]
    # the recorded loop: 65.04 % of the ground motion isolated, whatever the storage
    assert iso["mcap_recorder"] == pytest.approx(65.04, abs=0.01)
    assert len({round(v, 9) for v in iso.values()}) == 1, iso


@pytest.mark.parametrize("version", [4, 5, 6, 7, 8, 9])
def test_every_metadata_version_reads_the_same(version: int, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(RECORDED, bag)
    meta = read_metadata(bag)
    from dataclasses import replace
    write_metadata(bag, replace(meta, version=version))
    text = (bag / "metadata.yaml").read_text()
    assert f"version: {version}" in text
    # up to v8 rosbag2 stores the QoS as one YAML string with integer policies
    assert ("offered_qos_profiles: \"- history" in text
            or "offered_qos_profiles: \"" in text) == (version < 9)
    back = read_metadata(bag)
    assert [t.offered_qos_profiles for t in back.topics] == [
        t.offered_qos_profiles for t in meta.topics]
    with BagReader(bag) as r:
        assert r.warnings == []
        assert Counter(m.topic for m in r.messages()) == mcap_counts(RECORDED)


def test_split_mcap_without_metadata_and_narrow_metadata(tmp_path: Path) -> None:
    from hydro_iso.bag.writer import BagWriter, TopicSpec, WriterOptions

    bag = tmp_path / "split"
    with BagReader(RECORDED) as src:
        opts = WriterOptions(max_file_duration_ns=src.duration_ns // 4 + 1, compression="none")
        with BagWriter(bag, opts) as w:
            ids = {n: w.add_topic(TopicSpec(n, t.type, t.offered_qos_profiles, t.type_hash))
                   for n, t in src.topics.items()}
            for m in src.messages():
                w.write(ids[m.topic], m.data, m.log_time_ns, m.publish_time_ns)
    files = sorted(bag.glob("*.mcap"))
    assert len(files) >= 3
    expected = mcap_counts(RECORDED)
    assert mcap_counts(bag) == expected
    meta = read_metadata(bag)
    assert len(meta.relative_file_paths) == len(files)
    # no metadata.yaml: the files are found and read in order
    (bag / "metadata.yaml").rename(tmp_path / "kept.yaml")
    assert reader_counts(bag)[1] == expected
    # metadata narrower than the data, with a wrong count: the data wins, with a warning
    from dataclasses import replace
    write_metadata(bag, replace(meta, duration_ns=1000, message_count=5))
    with BagReader(bag) as r:
        assert Counter(m.topic for m in r.messages()) == expected
        assert r.warnings and "says 5 messages" in r.warnings[0]


def test_lone_db3_and_mcap_files_open(tmp_path: Path,
                                      converted: dict[str, Path]) -> None:
    lone = SQLITE / "topics_and_services.db3"
    assert reader_counts(lone)[1] == +sql_counts(lone)
    db3 = next(converted["db3_v9"].glob("*.db3"))
    assert reader_counts(db3)[1] == mcap_counts(RECORDED)


def test_bag_info_json_is_strict_on_every_sample(
        capsys: pytest.CaptureFixture[str], converted: dict[str, Path]) -> None:
    bags: list[Path] = [SQLITE / n for n in REAL_DB3] + list(converted.values())
    bags += [DATA / "interop" / "talker", DATA / "interop" / "mcap_more" / "rewriter_b_v6",
             DATA / "interop" / "bag_with_topics_and_service_events"]
    for bag in bags:
        assert main(["bag", "info", str(bag), "--json"]) == 0, bag
        out = capsys.readouterr().out
        info = json.loads(out, parse_constant=_reject)
        assert info["message_count"] == sum(t["message_count"] for t in info["topics"])


def _reject(token: str) -> Callable[[], None]:
    raise AssertionError(f"not strict JSON: {token}")


def test_requested_topic_that_cannot_be_recorded_is_an_error(
        ros_context: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``record --topics /odom`` without the type installed: an error that stops the recording
    (was one WARN and rc 0 with every /odom message lost).  The missing package is emulated by
    an import_message_type that fails for std_msgs/msg/String only."""
    import time

    from rclpy.node import Node
    from std_msgs.msg import String

    import hydro_iso.nodes.recorder as recorder
    from hydro_iso.bag.options import RecorderConfig

    real = recorder.import_message_type

    def fake(type_name: str) -> Any:
        if type_name == "std_msgs/msg/String":
            raise ImportError("No module named 'std_msgs' (emulated)")
        return real(type_name)

    monkeypatch.setattr(recorder, "import_message_type", fake)
    pub_node = Node("talker_h6", context=ros_context)
    pub = pub_node.create_publisher(String, "/chatter", 10)
    rec = recorder.RecorderNode(RecorderConfig(tmp_path / "bag", topics=("/chatter",),
                                               discovery_period_s=0.1),
                                context=ros_context).start()
    try:
        deadline = time.monotonic() + 10.0
        while rec.running and time.monotonic() < deadline:
            pub.publish(String(data="x"))
            time.sleep(0.05)
        assert not rec.running, "the recorder kept running without its requested topic"
        assert rec.error is not None and "requested topic /chatter cannot be recorded" in \
            rec.error and "std_msgs/msg/String" in rec.error
    finally:
        rec.stop()
        rec.destroy_node()
        pub_node.destroy_node()


def test_db3_with_pending_wal_reads_the_wal_too(tmp_path: Path) -> None:
    """A .db3 whose recorder died leaves messages in its -wal file: they are read too."""
    src = tmp_path / "live"
    shutil.copytree(SQLITE / "talker", src)
    db = src / "talker.db3"
    con = sqlite3.connect(db)
    con.execute("PRAGMA journal_mode=WAL")
    con.execute("PRAGMA wal_autocheckpoint=0")
    (tid,) = con.execute("SELECT id FROM topics WHERE name = '/topic'").fetchone()
    t_last = con.execute("SELECT max(timestamp) FROM messages").fetchone()[0]
    con.executemany("INSERT INTO messages (topic_id, timestamp, data) VALUES (?, ?, ?)",
                    [(tid, t_last + k, b"\x00\x01\x00\x00\x02\x00\x00\x00x\x00") for k in
                     range(1, 6)])
    con.commit()
    killed = tmp_path / "killed"  # the files as a killed recorder leaves them
    killed.mkdir()
    for f in src.iterdir():
        shutil.copy(f, killed / f.name)
    con.close()
    assert (killed / "talker.db3-wal").stat().st_size > 0
    with BagReader(killed) as r:
        assert r.topics["/topic"].message_count == 15
        assert sum(1 for m in r.messages(["/topic"])) == 15
        assert r.warnings and "says 20 messages, the storage files hold 25" in r.warnings[0]


def test_recover_sqlite3_bag_writes_metadata_from_the_data(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``bag recover`` on a .db3 bag (``ros2 bag record`` killed: no metadata.yaml, or a
    stale one): metadata.yaml from what the files hold, as ``ros2 bag reindex`` does."""
    from rosbags.rosbag2 import Reader

    bag = tmp_path / "wbag"
    shutil.copytree(SQLITE / "wbag", bag)
    (bag / "metadata.yaml").unlink()
    files_before = {p.name: p.read_bytes() for p in bag.iterdir()}
    rep = json.loads(_main_out(capsys, ["bag", "recover", str(bag), "--json"]))
    assert rep["messages"] == 6074 and not any(f["rewritten"] for f in rep["files"])
    assert {p.name: p.read_bytes() for p in bag.iterdir() if p.suffix == ".db3"} == \
        files_before  # the storage files are not touched
    meta = read_metadata(bag)
    assert meta.storage_identifier == "sqlite3" and meta.message_count == 6074
    assert (meta.starting_time_ns, meta.duration_ns) == (1000, 1998)
    assert [f.path for f in meta.files] == [f"wbag_{i}.db3" for i in range(5)]
    with BagReader(bag) as r:
        assert r.warnings == []
    with Reader(bag) as r:  # an independent reader takes the new metadata.yaml
        assert Counter(c.topic for c, _t, _d in r.messages()) == sql_counts(bag)


def _main_out(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    assert main(argv) == 0
    return capsys.readouterr().out
