"""Helpers shared by the subcommands: model options, loading, JSON and table output."""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydro_iso.config import ConfigError, load_controller, load_settings, number
from hydro_iso.core.params import ControllerParams, ParameterError, check_rate, with_changes


def add_model_arguments(parser: argparse.ArgumentParser, *, plant: bool = True) -> None:
    parser.add_argument("--controller", default="tuned",
                        help="none | paper | tuned | tuned_2khz | path to a YAML preset "
                             "(default: tuned)")
    parser.add_argument("--rate", type=float, default=None, metavar="HZ",
                        help="control and plant sample rate [Hz] (default: the preset's)")
    if plant:
        parser.add_argument("--plant", choices=("linear", "nonlinear"), default="nonlinear",
                            help="plant model (default: nonlinear)")
    parser.add_argument("--config", type=Path, default=None,
                        help="node defaults YAML (default: config/hydro_iso.yaml)")
    parser.add_argument("--driver-gain", type=float, default=None, metavar="A_PER_V",
                        help="valve driver gain [A/V] (default 0.002: +-10 V -> +-20 mA)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


@dataclass(frozen=True)
class Model:
    settings: Any
    ctrl: ControllerParams | None
    rate_hz: float


def load_model(args: argparse.Namespace) -> Model:
    """Settings, controller and rate of the model options, each checked (ConfigError or
    ParameterError naming the option); ``--plot`` paths are checked to be writable."""
    if getattr(args, "plot", None) is not None:
        check_output_file(args.plot, "--plot")
    if args.rate is not None:
        number(args.rate, "--rate", "", lo=0.0, hi=MAX_RATE_HZ, lo_open=True, unit="Hz")
    settings = load_settings(args.config)
    ctrl = load_controller(args.controller, args.rate)
    rate = float(args.rate if args.rate is not None
                 else (ctrl.control_rate_hz if ctrl else settings.loop.rate_hz))
    check_rate(rate, settings.plant, "--rate")
    if args.driver_gain is not None:
        plant = with_changes(settings.plant, valve_driver_a_per_v=args.driver_gain)
        settings = type(settings)(plant, settings.sensor, settings.loop)
    return Model(settings, ctrl, rate)


def json_safe(obj: object) -> object:
    """``obj`` with NaN/inf floats replaced by None and tuples by lists (JSON has no NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalar
        return json_safe(obj.item())
    return obj


def print_json(obj: object, indent: int | None = None) -> None:
    """Strict JSON (no NaN/Infinity: missing figures are null) on stdout."""
    print(json.dumps(json_safe(obj), allow_nan=False, indent=indent))


def fmt(value: object) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f"{value:.4g}"
    if isinstance(value, dict):
        return ", ".join(f"{k} {fmt(v)}" for k, v in value.items())
    return str(value)


def table(rows: Iterable[Sequence[object]], header: Sequence[str] | None = None) -> str:
    """A plain fixed-width text table."""
    body = [[fmt(c) for c in r] for r in rows]
    if header:
        body.insert(0, list(header))
    widths = [max(len(r[i]) for r in body if i < len(r)) for i in range(max(map(len, body)))]
    lines = ["  ".join(c.ljust(widths[i]) for i, c in enumerate(r)).rstrip() for r in body]
    if header:
        lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def one_line(err: object) -> str:
    """``err`` as one line (library messages may span several)."""
    return " ".join(str(err).split())


def fail(command: str, err: Exception | str) -> int:
    """One line on stderr, no traceback; exit code 2."""
    print(f"hydro-iso {command}: {one_line(err)}", file=sys.stderr)
    return 2


USER_ERRORS = (ConfigError, ParameterError, OSError)

MAX_RATE_HZ = 1e5
"""Largest sample rate (LoopParams.rate_hz's range)."""
RT_PRIORITY_RANGE = (0, 99)
"""SCHED_FIFO priorities on Linux are 1..99; 0 means normal scheduling."""
RUN_BYTES_PER_SAMPLE = 16_000
"""Peak memory of ``hydro-iso run`` per sample (all processes), an estimate: the offline
controlled and passive references cost what ``simulate`` does (measured, see
:data:`hydro_iso.config.SIMULATE_BYTES_PER_SAMPLE`), plus the plant's and controller's
per-sample logs and the ground emulator's motion; not measured on its own (on this loaded
machine the lockstep run for it did not finish)."""


def _writable_dir(d: Path, flag: str, path: Path) -> None:
    if not d.exists():
        raise ConfigError(f"{flag} {path}: folder {d} does not exist")
    if not d.is_dir():
        raise ConfigError(f"{flag} {path}: {d} is not a folder")
    try:  # try it: os.access says yes to root, also on /proc or a read-only mount
        with tempfile.TemporaryFile(dir=d):
            pass
    except OSError as err:
        raise ConfigError(f"{flag} {path}: folder {d} is not writable "
                          f"({err.strerror or err})") from err


def _nearest_existing(path: Path) -> Path:
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_output_file(path: Path, flag: str) -> None:
    """A file to (over)write: not a folder, in a writable folder (created if missing)."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{flag} {path}: is a folder, expected a file name")
    if path.exists() and not path.is_file():
        raise ConfigError(f"{flag} {path}: exists and is not a regular file")
    base = _nearest_existing(path.parent)
    _writable_dir(base, flag, path)


def check_output_dir(path: Path, flag: str) -> None:
    """A folder to write files into: an existing writable folder, or creatable."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise ConfigError(f"{flag} {path}: exists and is not a folder")
        _writable_dir(path, flag, path)
        return
    _writable_dir(_nearest_existing(path), flag, path)


def check_new_dir(path: Path, flag: str) -> None:
    """A folder to create (a bag): must not exist (or be an empty folder), in a writable
    folder."""
    path = Path(path)
    if path.exists():
        if not path.is_dir():
            raise ConfigError(f"{flag} {path}: exists and is not a folder")
        if any(path.iterdir()):
            raise ConfigError(f"{flag} {path}: already exists and is not empty (choose a new "
                              "name or remove it)")
        _writable_dir(path, flag, path)
        return
    _writable_dir(_nearest_existing(path), flag, path)


def check_rt_priority(value: int, flag: str = "--rt-priority") -> None:
    lo, hi = RT_PRIORITY_RANGE
    if not lo <= value <= hi:
        raise ConfigError(f"{flag} {value}: allowed {lo} (normal scheduling) to {hi} "
                          "(SCHED_FIFO)")


def check_run_arguments(args: argparse.Namespace) -> None:
    """Every argument of ``hydro-iso run``, before any process starts or memory is taken.

    Raises:
        ConfigError, ParameterError: the first bad argument, named.
    """
    from hydro_iso.config import load_case

    settings = load_settings()
    rate = settings.loop.rate_hz
    if args.rate is not None:
        rate = number(args.rate, "--rate", "", lo=0.0, hi=MAX_RATE_HZ, lo_open=True,
                      unit="Hz")
        check_rate(rate, settings.plant, "--rate")
    if args.duration is not None:
        number(args.duration, "--duration", "", lo=0.0, lo_open=True, unit="s")
    if args.rt_priority is not None:  # None: each node's own priority, by role
        check_rt_priority(args.rt_priority)
    if args.record is not None:
        check_new_dir(args.record, "--record")
    if args.work_dir is not None:
        check_output_dir(args.work_dir, "--work-dir")
    if args.ground_bag is not None and not Path(args.ground_bag).exists():
        raise ConfigError(f"--ground-bag {args.ground_bag}: no such file or folder")
    load_case(args.case, args.duration, rate, bytes_per_sample=RUN_BYTES_PER_SAMPLE)
    load_controller(args.controller, rate)


def recording_report(bag_dir: Path) -> dict[str, Any]:
    """What a run's recording holds and lost: messages and topics on disk, messages the
    recorder counted as dropped (sequence gaps), or the reason the bag cannot be read."""
    from hydro_iso.bag.errors import BagError
    from hydro_iso.bag.reader import BagReader

    try:
        with BagReader(bag_dir) as bag:
            dropped = (bag.metadata.custom_data.get("hydro_iso.dropped_messages")
                       if bag.metadata is not None else None)
            return {"bag": str(bag_dir), "messages": bag.message_count,
                    "topics": len(bag.topics),
                    "dropped_messages": int(dropped) if dropped is not None else None,
                    "finalised": bag.metadata is not None, "error": None}
    except (BagError, OSError, ValueError) as err:
        return {"bag": str(bag_dir), "messages": None, "topics": None,
                "dropped_messages": None, "finalised": False, "error": one_line(err)}


def format_recording(rec: dict[str, Any]) -> str:
    """One summary line for :func:`recording_report`."""
    if rec["error"] is not None:
        return f"  recording  NOT readable: {rec['error']}"
    dropped = rec["dropped_messages"]
    lost = ("dropped count unknown (no metadata.yaml: run hydro-iso bag recover)"
            if dropped is None else f"{dropped} dropped")
    return f"  recording  {rec['messages']} messages on {rec['topics']} topics, {lost} -> " \
           f"{rec['bag']}"
