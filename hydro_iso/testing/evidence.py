# mypy: disable-error-code="no-untyped-call"
"""What the fault scenarios judge, read from the run's files and the probe's record: the
plant's and controller's logs (watchdog trips, commands, delivery, isolation over a window
against the passive mount on the same logged ground), a bag's per-topic counts, and
:class:`Observation` (what the probe node saw, monotonic ns).  No processes, no ROS: each
function works on files or lists, so it can be tested offline.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydro_iso import contract

PERIOD_MS = 1.0
FULL_SCALE_A = 0.02
LOOP_TOPICS: dict[str, float] = {  # the loop's 1 kHz topics: name -> publish rate [Hz]
    t: 1e3 / PERIOD_MS for t in (
        contract.GROUND_IMU.name, contract.JOINT_STATES.name, contract.VALVE_COMMANDS.name,
        "/actuator/pressure_a", "/actuator/pressure_b", "/sim/ground", "/sim/machine")
}


@dataclass
class Observation:
    """What the probe saw (monotonic ns)."""

    commands: list[tuple[int, float]] = field(default_factory=list)
    feedback: list[int] = field(default_factory=list)
    diagnostics: list[tuple[int, str, int, dict[str, str]]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def diag(self, node: str, since_ns: int = 0) -> list[tuple[int, int, dict[str, str]]]:
        with self.lock:
            return [(t, lvl, v) for t, name, lvl, v in self.diagnostics
                    if name.startswith(f"{node}:") and t >= since_ns]

    def latest(self, node: str) -> dict[str, str]:
        rows = self.diag(node)
        return rows[-1][2] if rows else {}

    def first_level(self, node: str, level: int, since_ns: int) -> int | None:
        for t, lvl, _ in self.diag(node, since_ns):
            if lvl >= level:
                return t
        return None


def trip_after(obs: Observation, since_ns: int, until_ns: int | None = None
                ) -> dict[str, float]:
    """The plant's first watchdog trip after ``since_ns`` from its /diagnostics: tripped_at,
    safe_at [monotonic ns], current at the trip [A], delay after the last command [ns]."""
    rows = [v for t, lvl, v in obs.diag("plant", since_ns)
            if int(v.get("watchdog_tripped_at_ns", "0") or 0) > since_ns]
    if not rows:
        return {}
    first = rows[0]["watchdog_tripped_at_ns"]
    same = [v for v in rows if v["watchdog_tripped_at_ns"] == first]
    safe = next((int(v["watchdog_safe_at_ns"]) for v in same
                 if int(v.get("watchdog_safe_at_ns", "0") or 0) > 0), 0)
    return {"tripped_at_ns": float(first), "safe_at_ns": float(safe),
            "current_a": num(same[0], "watchdog_current_at_trip_a"),
            "after_command_ns": num(same[0], "watchdog_trip_after_command_ns")}


def logged_trip_after(work: Path, since_ns: int) -> dict[str, float]:
    """The first watchdog trip after ``since_ns`` from the plant's log (its CommandHold events,
    lossless, unlike the probe's view of /diagnostics on a loaded machine): tripped_at,
    safe_at, resumed_at [monotonic ns], current at the trip and resumption step [A], delay
    after the last command [ns]; {} without a log or such a trip."""
    from hydro_iso.nodes.runlog import load_log

    path = work / "plant.npz"
    if not path.exists():
        return {}
    _, meta = load_log(path)
    for e in meta.get("watchdog_events", []):
        if e["tripped_at_ns"] > since_ns:
            return {"tripped_at_ns": float(e["tripped_at_ns"]),
                    "safe_at_ns": float(e["safe_at_ns"]) if e["safe_at_ns"] else math.nan,
                    "current_a": float(e["current_a"]),
                    "after_command_ns": float(e["after_command_ns"]),
                    "resumed_at_ns": float(e["resumed_at_ns"]) if e["resumed_at_ns"]
                    else math.nan, "resume_step_a": float(e["resume_step_a"])}
    return {}


def resumed_after(obs: Observation, since_ns: int) -> tuple[float, float]:
    """(resumed_at [monotonic ns], current step [A]) of the first resumption after since."""
    for _, _, v in obs.diag("plant", since_ns):
        at = int(v.get("watchdog_resumed_at_ns", "0") or 0)
        if at > since_ns:
            return float(at), num(v, "watchdog_resume_step_a")
    return math.nan, math.nan


def ms(a: int | None, b: int | None) -> float:
    return (a - b) / 1e6 if a and b else math.nan


def num(values: dict[str, str], key: str) -> float:
    try:
        return float(values.get(key, "nan"))
    except ValueError:
        return math.nan


def saturated_fraction(commands: list[float]) -> float:
    """Share of ``commands`` [A] at the valve's full scale (the controller's output limit)."""
    if not commands:
        return math.nan
    return sum(abs(c) >= FULL_SCALE_A * (1 - 1e-9) for c in commands) / len(commands)


def wall_ns(monotonic_ns: int) -> int:
    """The wall-clock time (the samples' stamps) of a CLOCK_MONOTONIC instant (same host)."""
    return monotonic_ns + time.time_ns() - time.monotonic_ns()


def passive_machine_m(log: dict[str, Any], kind: str) -> Any:
    """The machine motion [m] the passive mount (valve at 0 A) would have had on the ground
    the plant logged, from rest at its first sample: the reference for isolation."""
    import numpy as np

    from hydro_iso.config import load_settings
    from hydro_iso.core.plant import GroundSample, make_plant

    settings = load_settings()
    plant = make_plant(kind, settings.plant, 1e-3 * PERIOD_MS,  # type: ignore[arg-type]
                       round(settings.loop.substeps))
    gx, gv, ga = (log[c].tolist() for c in ("ground_m", "ground_velocity_m_s",
                                             "ground_accel_m_s2"))
    ground = [GroundSample(*g) for g in zip(gx, gv, ga, strict=True)]
    out = np.empty(len(ground))
    if not ground:
        return out
    state = plant.initial_state(ground[0])
    out[0] = plant.output(state).x_machine_m
    for k in range(1, len(ground)):
        state = plant.step(state, 0.0, ground[k - 1], ground[k])
        out[k] = plant.output(state).x_machine_m
    return out


def isolation_pct(work: Path, windows_wall_ns: list[tuple[int, int]]) -> list[float]:
    """Isolation [%] over each window (wall-clock stamps) of the plant's log: 100 (1 - RMS
    machine / RMS passive machine), means removed, as :func:`hydro_iso.core.loop.summarize`
    but on a window; NaN for a window with fewer than 100 samples."""
    from hydro_iso.core.isolation import ac_rms, isolation_pct_from_rms
    from hydro_iso.nodes.runlog import load_log

    log, meta = load_log(work / "plant.npz")
    passive = passive_machine_m(log, str(meta.get("plant", "linear")))
    stamps, machine = log["stamp_ns"], log["machine_m"]
    out = []
    for a, b in windows_wall_ns:
        w = (stamps >= a) & (stamps < b)
        if w.sum() < 100:
            out.append(math.nan)
            continue
        out.append(isolation_pct_from_rms(ac_rms(machine[w]), ac_rms(passive[w])))
    return out


def outside(stamps: Any, intervals: Sequence[tuple[int, int]]) -> Any:
    """Mask of the ``stamps`` (wall ns) that lie in none of ``intervals`` [a, b)."""
    import numpy as np

    stamps = np.asarray(stamps, dtype=np.int64)
    keep = np.ones(stamps.shape, dtype=bool)
    for a, b in intervals:
        keep &= (stamps < a) | (stamps >= b)
    return keep


def logged_commands(work: Path, from_wall_ns: int) -> tuple[list[float], list[int]]:
    """(valve currents [A] the controller computed for the samples stamped at or after
    ``from_wall_ns``, in order; their stamps [wall ns]) from its log (lossless, unlike the
    probe's KEEP_LAST 1 subscription on a loaded machine)."""
    from hydro_iso.nodes.runlog import load_log

    path = work / "controller.npz"
    if not path.exists():
        return [], []
    log, _ = load_log(path)
    keep = log["stamp_ns"] >= from_wall_ns
    return log["current_a"][keep].tolist(), log["stamp_ns"][keep].tolist()


def delivery(work: Path, from_wall_ns: int, to_wall_ns: int) -> tuple[float, float, float]:
    """Over [from, to] (wall-clock stamps): (plant samples published, the share the controller
    answered (its log: lossless), the share of those answers that reached the plant (its log's
    latency column) - i.e. how much of the loop's own traffic the KEEP_LAST queues delivered)."""
    import numpy as np

    from hydro_iso.nodes.runlog import load_log

    plant, _ = load_log(work / "plant.npz")
    ctrl, _ = load_log(work / "controller.npz")
    ps = plant["stamp_ns"]
    w = (ps >= from_wall_ns) & (ps <= to_wall_ns)
    samples = float(w.sum())
    cs = ctrl["stamp_ns"]
    answered = float(((cs >= from_wall_ns) & (cs <= to_wall_ns)).sum())
    reached = float(np.isfinite(plant["latency_ns"][w]).sum())
    return samples, answered / max(samples, 1.0), reached / max(answered, 1.0)


def bag_per_topic(bag: Path) -> dict[str, tuple[int, int, int, int]]:
    """topic -> (messages, first log time, last log time, sequence gaps) of a readable bag."""
    from hydro_iso.bag.reader import BagReader

    out: dict[str, list[int]] = {}
    with BagReader(bag) as reader:
        for m in reader.messages(LOOP_TOPICS, ordered=False):
            row = out.setdefault(m.topic, [0, m.log_time_ns, m.log_time_ns, 0, m.sequence])
            row[0] += 1
            row[1] = min(row[1], m.log_time_ns)
            row[2] = max(row[2], m.log_time_ns)
            if row[0] > 1 and m.sequence != row[4] + 1:
                row[3] += 1
            row[4] = m.sequence
    return {k: (v[0], v[1], v[2], v[3]) for k, v in out.items()}


def plant_samples(work: Path, from_ns: int, to_ns: int, node: str = "plant",
                  excluded: Sequence[tuple[int, int]] = ()) -> int:
    """Samples the plant (or controller) logged with stamps in [from_ns, to_ns] (wall ns),
    not counting those stamped inside an ``excluded`` interval [a, b)."""
    from hydro_iso.nodes.runlog import load_log

    log, _ = load_log(work / f"{node}.npz")
    stamps = log["stamp_ns"]
    return int(((stamps >= from_ns) & (stamps <= to_ns) & outside(stamps, excluded)).sum())
