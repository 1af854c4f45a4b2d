"""``hydro-iso bag info BAG`` and ``hydro-iso bag recover DIR``: inspect and repair bags."""

from __future__ import annotations

import argparse
import sys
from datetime import UTC, datetime
from pathlib import Path

HELP = "inspect a bag (info) or repair one whose recorder was killed (recover)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="bag_command", required=True, metavar="ACTION")
    info = sub.add_parser("info", help="duration, topics, types and message counts of a bag")
    info.add_argument("bag", metavar="BAG", type=Path, help="bag directory, .mcap or .db3 file")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    rec = sub.add_parser(
        "recover", help="turn a bag left by a killed recorder into a finalised, indexed bag"
    )
    rec.add_argument("bag", metavar="DIR", type=Path, help="bag directory")
    rec.add_argument("--delete-partial", action="store_true",
                     help="do not keep the damaged originals as <file>.partial")
    rec.add_argument("--json", action="store_true", help="print one JSON object")


def _time(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).isoformat(timespec="milliseconds")


def _info(path: Path, as_json: bool) -> int:
    from hydro_iso.bag.reader import BagReader
    from hydro_iso.cli.common import print_json

    with BagReader(path) as bag:
        dropped = (bag.metadata.custom_data.get("hydro_iso.dropped_messages")
                   if bag.metadata is not None else None)
        topics = sorted(bag.topics.values(), key=lambda t: t.name)
        if as_json:
            print_json({
                "path": str(path), "files": [str(f) for f in bag.files],
                "size_bytes": sum(f.stat().st_size for f in bag.files),
                "storage": sorted({f.suffix.lstrip(".") for f in bag.files}),
                "metadata_version": bag.metadata.version if bag.metadata else None,
                "duration_s": bag.duration_ns / 1e9,
                "start_ns": bag.start_ns if bag.message_count else None,
                "end_ns": bag.end_ns if bag.message_count else None,
                "message_count": bag.message_count, "dropped_messages": dropped,
                "topics": [{"name": t.name, "type": t.type, "message_count": t.message_count,
                            "serialization_format": t.serialization_format,
                            "type_hash": t.type_hash or None,
                            "offered_qos_profiles": [q.to_dict() for q in
                                                     t.offered_qos_profiles]}
                           for t in topics],
                "warnings": bag.warnings,
            })
            return 0
        print(f"Files:     {', '.join(f.name for f in bag.files)}")
        print(f"Size:      {sum(f.stat().st_size for f in bag.files) / 1e6:.3f} MB")
        print(f"Duration:  {bag.duration_ns / 1e9:.3f} s")
        if bag.message_count:
            print(f"Start:     {_time(bag.start_ns)} ({bag.start_ns} ns)")
            print(f"End:       {_time(bag.end_ns)} ({bag.end_ns} ns)")
        print(f"Messages:  {bag.message_count}")
        if dropped is not None:
            print(f"Dropped:   {dropped}")
        print("Topics:")
        width = max((len(t) for t in bag.topics), default=0)
        for t in topics:
            qos = t.offered_qos_profiles[0] if t.offered_qos_profiles else None
            q = f"{qos.reliability}/{qos.durability}" if qos else "-"
            print(f"  {t.name:<{width}}  {t.message_count:>9}  {t.type}  [{q}]")
    return 0


def _recover(path: Path, delete_partial: bool, as_json: bool) -> int:
    from hydro_iso.bag.recovery import recover
    from hydro_iso.cli.common import print_json

    report = recover(path, keep_partial=not delete_partial)
    if as_json:
        print_json({
            "path": str(path), "messages": report.messages,
            "topics": len(report.metadata.topics),
            "duration_s": report.metadata.duration_ns / 1e9,
            "files": [{"file": str(f.path), "messages": f.messages, "rewritten": f.rewritten,
                       "problem": f.problem or None} for f in report.files],
        })
        return 0
    for f in report.files:
        state = f"rewritten: {f.problem}" if f.rewritten else "complete, kept as is"
        print(f"  {f.path.name}: {f.messages} messages ({state})")
    print(f"recovered {report.messages} messages on {len(report.metadata.topics)} topics, "
          f"{report.metadata.duration_ns / 1e9:.3f} s -> {path}")
    return 0


def run(args: argparse.Namespace) -> int:
    from hydro_iso.bag.errors import BagError

    try:
        if args.bag_command == "info":
            return _info(args.bag, args.json)
        return _recover(args.bag, args.delete_partial, args.json)
    except BagError as err:
        print(f"hydro-iso bag {args.bag_command}: {err}", file=sys.stderr)
        return 2
