# mypy: disable-error-code="no-untyped-call"
"""The user's path, driven from a test: the node executables that ``ros2 run`` starts, with the
README's parameter files only, started one by one like a user in four terminals, then judged
from the bag with the project's own analysis against the offline loop.

* :func:`readme_commands` reads the ``ros2 run hydro_iso ...`` lines of the README's "The node
  suite" section and turns them into the venv's executables (``ros2 run hydro_iso plant`` ->
  ``.venv/bin/hydro_iso_plant``; ``config/...`` relative to the checkout), so the test follows
  the README.
* :func:`run_loop` starts the recorder (``hydro_iso_recorder BAG``, all topics, the README's
  ``hydro-iso record``) first, then the loop nodes in a given order with given gaps, waits for
  the ground motion to start, keeps the loop running, stops the loop nodes with SIGINT and then
  the recorder.
* :func:`evaluate` reads the bag: it recovers the motion time (t = 0 of the ground motion) from
  the recorded ``/sim/ground`` samples (they are the analytic motion at ``i / rate``, exactly
  the offline run's values), runs the offline loop (:func:`hydro_iso.core.loop.simulate`) for
  the same case, plant model (read from the plant's ``/diagnostics``) and controller, and
  computes the live isolation with :func:`hydro_iso.analysis.report.analyze_signals` against
  the offline uncontrolled machine over the same steady-state window, and the offline isolation
  over that window too.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import shlex
import signal
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hydro_iso import contract
from hydro_iso.analysis.isolation import isolation
from hydro_iso.analysis.report import analyze_signals
from hydro_iso.analysis.series import JointSeries, ScalarSeries, Signals, align, time_s
from hydro_iso.analysis.usage import limit_usage
from hydro_iso.bag.reader import BagReader
from hydro_iso.bag.signals import load_signals
from hydro_iso.config import load_case, load_settings, read_yaml, ros_parameters
from hydro_iso.core.loop import SimResult, simulate
from hydro_iso.core.params import ControllerParams
from hydro_iso.runner import processes

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
LOOP_NODES = ("ground_emulator", "plant", "controller")
#: The ground emulator logs this once it has the first /joint_states sample: the motion's t = 0.
MOTION_STARTED = "ground motion starts"
#: start-up allowance per step: 4 Python processes starting at once on a loaded 2-core machine
START_TIMEOUT_S = 60.0
CASE = "case2"  # the ground emulator's default case (no `case` in the README's files)
#: node -> environment assignments written before ``ros2 run`` on its README line
README_ENV: dict[str, dict[str, str]] = {}


# -- the README's command lines -----------------------------------------------------------------

def readme_commands(readme: Path = README) -> dict[str, list[str]]:
    """node -> argv of the README's ``ros2 run hydro_iso <node> ...`` lines ("The node suite"),
    as the venv's executable plus the same arguments (``config/`` paths made absolute)."""
    text = readme.read_text()
    start = text.find("\n## The node suite")
    if start < 0:
        raise AssertionError(f"{readme}: no '## The node suite' section")
    end = text.find("\n## ", start + 1)
    section = text[start:end if end > 0 else len(text)].replace("\\\n", " ")
    commands: dict[str, list[str]] = {}
    for line in section.splitlines():
        words = shlex.split(line.strip()) if "ros2 run hydro_iso " in line else []
        env = {}
        while words and re.fullmatch(r"[A-Z_][A-Z0-9_]*=\S*", words[0]):  # VAR=value ros2 run
            key, _, value = words.pop(0).partition("=")
            env[key] = value
        if len(words) < 4 or words[:3] != ["ros2", "run", "hydro_iso"]:
            continue
        args = [str(REPO / w) if w.startswith("config/") else w for w in words[4:]]
        for w in args:
            if w.endswith((".yaml", ".yml")) and not Path(w).is_file():
                raise AssertionError(f"README line {line.strip()!r}: {w} does not exist")
        commands[words[3]] = [*processes.executable(f"hydro_iso_{words[3]}"), *args]
        README_ENV[words[3]] = env
    missing = [n for n in LOOP_NODES if n not in commands]
    if missing:
        raise AssertionError(f"{readme}: no 'ros2 run hydro_iso {missing[0]}' line in "
                             "'The node suite'")
    return commands


def params_files(argv: Sequence[str]) -> list[Path]:
    """The ``--params-file`` arguments of one command line."""
    return [Path(argv[i + 1]) for i, w in enumerate(argv[:-1]) if w == "--params-file"]


def user_env(domain: int) -> dict[str, str]:
    """What a user's shell gives the nodes: the environment plus the test's own domain, with
    discovery on this host.  Nothing of ``hydro-iso run``'s (no RT priority, no transport)."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("HYDRO_ISO_RT_PRIORITY", "FASTDDS_BUILTIN_TRANSPORTS")}
    env["ROS_DOMAIN_ID"] = str(domain)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    return env


# -- running the loop ---------------------------------------------------------------------------

@dataclass
class LoopRun:
    """One run of the user's path: what was started, how it ended, where the bag is."""

    order: tuple[str, ...]
    gaps_s: tuple[float, ...]
    bag: Path
    logs: dict[str, str] = field(default_factory=dict)
    exit_codes: dict[str, int] = field(default_factory=dict)
    motion_seen_ns: int = 0  # wall time the ground emulator reported the motion's start
    end_ns: int = 0  # wall time just before the loop nodes were signalled
    error: str | None = None
    during: Any = None  # what the ``during`` callback returned


def wait_for_text(proc: processes.NodeProcess, text: str, timeout_s: float) -> bool:
    """Poll the process's output for ``text`` (False on timeout or if the process ended)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in proc.output(1_000_000):
            return True
        if not proc.running():
            return text in proc.output(1_000_000)
        time.sleep(0.02)
    return False


def run_loop(work: Path, domain: int, order: Sequence[str], gaps_s: Sequence[float],
             loop_s: float = 10.0, during: Callable[[], Any] | None = None,
             tail_s: float = 1.5) -> LoopRun:
    """Recorder first, then ``order`` with ``gaps_s[i]`` between the i-th and the next start;
    the loop runs ``loop_s`` after the motion started, and with ``during`` (called in this
    thread once the motion has started) at least ``tail_s`` after it returns (so a 1 Hz status
    covers its end); SIGINT to the loop nodes, then the recorder."""
    commands = readme_commands()
    env = user_env(domain)
    work.mkdir(parents=True, exist_ok=True)
    run = LoopRun(tuple(order), tuple(gaps_s), work / "bag")
    started: dict[str, processes.NodeProcess] = {}
    try:
        rec = processes.start("recorder", [*processes.executable("hydro_iso_recorder"),
                                           str(run.bag)], work, env)
        started["recorder"] = rec
        # a user starts the recorder, sees it is up (it records its own node's topics at
        # once), then starts the loop
        if not wait_for_text(rec, "recording /", START_TIMEOUT_S):
            run.error = f"recorder not up within {START_TIMEOUT_S:g} s: {rec.output()}"
            return run
        for i, name in enumerate(order):
            started[name] = processes.start(name, commands[name], work,
                                            {**env, **README_ENV.get(name, {})})
            if i < len(gaps_s):
                time.sleep(gaps_s[i])
        if not wait_for_text(started["ground_emulator"], MOTION_STARTED, START_TIMEOUT_S):
            run.error = (f"the ground motion did not start within {START_TIMEOUT_S:g} s (no "
                         f"{MOTION_STARTED!r} from the ground emulator)")
            return run
        run.motion_seen_ns = time.time_ns()
        t_end = time.monotonic() + loop_s
        if during is not None:
            run.during = during()
            t_end = max(t_end, time.monotonic() + tail_s)
        time.sleep(max(0.0, t_end - time.monotonic()))
        dead = [n for n, p in started.items() if not p.running()]
        if dead:
            run.error = f"{', '.join(dead)} exited during the run"
        run.end_ns = time.time_ns()
    finally:
        loop = [p for n, p in started.items() if n != "recorder"]
        run.exit_codes = processes.stop_all(loop, int_timeout_s=10.0)
        if "recorder" in started:
            run.exit_codes["recorder"] = started["recorder"].stop(int_timeout_s=15.0)
        for n, p in started.items():
            run.logs[n] = p.output(1_000_000)
    return run


# -- judging a run ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Figures:
    """What one run gave, next to the offline loop over the same window."""

    plant: str  # plant model the plant node ran (its /diagnostics)
    window_s: tuple[float, float]  # steady-state window in motion time [s]
    isolation_pct: float  # live, from the bag, against the offline uncontrolled machine
    offline_isolation_pct: float  # offline, same case, plant, controller and window
    current_at_limit: float  # fraction of the window's valve commands at the 20 mA limit
    commands_in_window: int
    ground_max_error_m: float  # recorded /sim/ground against the offline ground
    #: fraction of the window's samples the bag holds, per topic (the recorder's losses)
    recorded_fraction: dict[str, float]
    watchdog_trips: int  # the plant's last /diagnostics
    period_max_us: float  # the plant's whole-run period maximum (its last /diagnostics)
    #: per plant status: (log time [ns], upper bound of the period over its 1000-sample window
    #: = nominal + period_jitter_max [us], samples counted so far)
    window_period_max_us: list[tuple[int, float, int]]
    origin_ns: int  # stamp of the motion's t = 0

    def line(self) -> str:
        return (f"{self.plant}: isolation {self.isolation_pct:.2f} % (offline "
                f"{self.offline_isolation_pct:.2f} %), current at limit "
                f"{100 * self.current_at_limit:.2f} %, trips {self.watchdog_trips}, plant "
                f"period max {self.period_max_us / 1e3:.2f} ms, window "
                f"{self.window_s[0]:.2f}-{self.window_s[1]:.2f} s, in the bag "
                + ", ".join(f"{t} {100 * f:.1f} %" for t, f in self.recorded_fraction.items()))


def plant_statuses(bag: Path) -> list[tuple[int, dict[str, str]]]:
    """(log time [ns], key -> value) of every plant status on ``/diagnostics``."""
    out = []
    with BagReader(bag) as reader:
        if contract.DIAGNOSTICS.name not in reader.topics:
            return []
        for m in reader.messages([contract.DIAGNOSTICS.name]):
            for status in reader.decode(m).status:
                if status.hardware_id == "plant":
                    out.append((m.log_time_ns, {kv.key: kv.value for kv in status.values}))
    return out


def motion_origin_ns(ground: JointSeries, t_s: np.ndarray, x_m: np.ndarray,
                     v_m_s: np.ndarray, rate_hz: float) -> int:
    """The stamp of motion time 0: the recorded ground samples in motion are the analytic
    motion at ``i / rate``.  Sample i of the offline grid that equals (position, velocity) of a
    recorded sample in motion gives ``stamp - i / rate``; an earlier one must agree.  (Before
    the motion starts the ground emulator publishes rest samples on its own grid: skipped.)"""
    period_ns = round(1e9 / rate_hz)
    scale = max(float(np.max(np.abs(x_m))), 1e-12)
    vscale = max(float(np.max(np.abs(v_m_s))), 1e-12)
    moving = np.nonzero((ground.position_m != 0.0) | (ground.velocity_m_s != 0.0))[0]
    if moving.size < 2:
        raise AssertionError(f"the bag holds {moving.size} /sim/ground samples in motion")

    def index_of(j: int) -> int | None:
        err = np.abs(x_m - ground.position_m[j]) / scale + \
            np.abs(v_m_s - ground.velocity_m_s[j]) / vscale
        i = int(np.argmin(err))
        return i if err[i] < 1e-9 else None

    last = moving.size - 1
    for q in (0.9, 0.75, 0.5, 0.25):
        j, k = int(moving[round(q * last)]), int(moving[round(q * last / 2)])
        i, i_k = index_of(j), index_of(k)
        if j == k or i is None or i_k is None:
            continue
        origin = int(ground.stamp_ns[j]) - i * period_ns
        if int(ground.stamp_ns[k]) - i_k * period_ns == origin:
            return origin
    raise AssertionError("the recorded /sim/ground is not the offline motion of "
                         f"{CASE} at sample instants i / {rate_hz:g} Hz")


def _cut_joint(s: JointSeries, keep: np.ndarray) -> JointSeries:
    return dataclasses.replace(s, log_time_ns=s.log_time_ns[keep], stamp_ns=s.stamp_ns[keep],
                               position_m=s.position_m[keep], velocity_m_s=s.velocity_m_s[keep],
                               effort=s.effort[keep])


def _cut_scalar(s: ScalarSeries, keep: np.ndarray) -> ScalarSeries:
    return dataclasses.replace(s, log_time_ns=s.log_time_ns[keep],
                               stamp_ns=None if s.stamp_ns is None else s.stamp_ns[keep],
                               value=s.value[keep])


def window_signals(sig: Signals, lo_ns: int, hi_ns: int) -> Signals:
    """The samples stamped in [lo_ns, hi_ns] (commands, without a stamp, by their time_s)."""
    def joint(s: JointSeries | None) -> JointSeries | None:
        return None if s is None else _cut_joint(s, (s.stamp_ns >= lo_ns) & (s.stamp_ns <= hi_ns))

    def scalar(s: ScalarSeries | None) -> ScalarSeries | None:
        if s is None:
            return None
        t = time_s(sig, s, 0) * 1e9
        return _cut_scalar(s, (t >= lo_ns - 0.5e6) & (t <= hi_ns + 0.5e6))

    g, m = joint(sig.ground), joint(sig.machine)
    assert g is not None and m is not None
    return dataclasses.replace(
        sig, ground=g, machine=m, actuator=joint(sig.actuator),
        valve_current_a=scalar(sig.valve_current_a), pressure_a_pa=scalar(sig.pressure_a_pa),
        pressure_b_pa=scalar(sig.pressure_b_pa), ground_accel_m_s2=scalar(sig.ground_accel_m_s2))


def ground_case(commands: dict[str, list[str]]) -> str:
    """The case the ground emulator emulates: its ``case`` in the README's files, else its
    default."""
    case = CASE
    for path in params_files(commands["ground_emulator"]):
        case = str(ros_parameters(read_yaml(path), "ground_emulator").get("case", case))
    return case


def controller_params(commands: dict[str, list[str]]) -> ControllerParams:
    """The controller's gains from its README parameter files, later files overriding."""
    values: dict[str, Any] = {}
    for path in params_files(commands["controller"]):
        values.update(ros_parameters(read_yaml(path), "controller"))
    fields = {f.name for f in dataclasses.fields(ControllerParams)}
    return ControllerParams(**{k: float(v) for k, v in values.items() if k in fields})


_OFFLINE: dict[tuple[str, int], tuple[SimResult, SimResult]] = {}


def offline(plant: str, n_samples: int) -> tuple[SimResult, SimResult]:
    """(controlled, passive) offline runs of the README's case, plant and controller."""
    key = (plant, n_samples)
    if key not in _OFFLINE:
        commands = readme_commands()
        settings = load_settings(params_files(commands["plant"])[0])
        case = load_case(ground_case(commands))
        ctrl = controller_params(commands)
        rate = ctrl.control_rate_hz
        duration = n_samples / rate
        _OFFLINE.clear()
        _OFFLINE[key] = (
            simulate(case.motion, duration, rate, settings.plant, ctrl, settings.sensor,
                     plant),  # type: ignore[arg-type]
            simulate(case.motion, duration, rate, settings.plant, None, settings.sensor,
                     plant))  # type: ignore[arg-type]
    return _OFFLINE[key]


def evaluate(run: LoopRun, window_start_s: float | None = None,
             min_recorded: float = 0.99) -> Figures:
    """Judge one run from its bag (see the module docstring).  A bag holding less than
    ``min_recorded`` of the window's samples of a loop topic cannot judge the run: that raises
    (the recorder's losses are then the finding)."""
    statuses = plant_statuses(run.bag)
    if not statuses:
        raise AssertionError(f"no plant /diagnostics in {run.bag}")
    plant = statuses[-1][1].get("plant", "")
    if plant not in ("linear", "nonlinear"):
        raise AssertionError(f"plant /diagnostics name no model: {statuses[-1][1]}")
    case = load_case(ground_case(readme_commands()))
    start = case.steady_start_s if window_start_s is None else window_start_s
    sig = load_signals(run.bag)
    rate = 1000.0
    period_ns = round(1e9 / rate)
    # the motion's t = 0 from the record itself, on a first offline grid long enough
    series = [x for x in (sig.ground, sig.machine, sig.actuator) if x is not None and len(x)]
    with BagReader(run.bag) as reader:
        bag_s = reader.duration_ns * 1e-9
    span_s = max(bag_s, (max(int(x.stamp_ns.max()) for x in series)
                         - min(int(x.stamp_ns.min()) for x in series)) * 1e-9) + 2.0
    probe_n = round(span_s * rate)
    t_grid = np.arange(probe_n) / rate
    gx, gv, _ = case.motion.evaluate(t_grid)
    origin = motion_origin_ns(sig.ground, t_grid, gx, gv, rate)
    end_s = (run.end_ns - origin) * 1e-9 - 0.05
    if end_s <= start + 1.0:
        raise AssertionError(f"the loop ran only {end_s:.2f} s of motion")
    i_lo, i_hi = math.ceil(start * rate), math.floor(end_s * rate)
    lo_ns, hi_ns = origin + i_lo * period_ns, origin + i_hi * period_ns
    cut = window_signals(sig, lo_ns, hi_ns)
    run_off, passive = offline(plant, i_hi + 2)
    al = align(cut)
    idx = np.rint(((al.t0_ns - origin) + al.t_s * 1e9) / period_ns).astype(int)
    off_grid = np.abs(((al.t0_ns - origin) + al.t_s * 1e9) / period_ns - idx).max()
    if off_grid > 1e-3:
        raise AssertionError(f"the recorded samples are off the motion grid by {off_grid:.3g} "
                             "periods")
    expected = i_hi - i_lo + 1
    recorded = {s.topic: len(s) / expected for s in (cut.ground, cut.machine, cut.actuator)
                if s is not None}
    if min(recorded.values(), default=0.0) < min_recorded:
        said = run.logs.get("recorder", "").strip().splitlines()[-1:] or ["(no output)"]
        raise AssertionError(
            "the bag cannot judge the run: it holds " + ", ".join(
                f"{t} {100 * f:.1f} %" for t, f in recorded.items())
            + f" of the window's samples (recorder: {said[0]})")
    live = analyze_signals(cut, t_start_s=0.0, uncontrolled_m=passive.machine_m[idx])
    ground_err = float(np.max(np.abs(al.ground_m - run_off.ground_m[idx])))
    w = slice(i_lo, i_hi + 1)
    off = isolation(run_off.machine_m[w], passive.machine_m[w], run_off.t_s[w], start,
                    reference="uncontrolled")
    commands = cut.valve_current_a
    if commands is None or len(commands) == 0:
        raise AssertionError("no /valve/commands in the steady-state window")
    limit = load_settings().plant
    at_limit = limit_usage(commands.value, limit.valve_input_limit_v * limit.valve_driver_a_per_v,
                           "current", "A").fraction_at_limit
    last = statuses[-1][1]
    windowed = [(t, 1e-3 * period_ns + float(v.get("period_jitter_max_us", "nan")),
                 int(v.get("samples", "0"))) for t, v in statuses]
    return Figures(
        plant=plant, window_s=(i_lo / rate, i_hi / rate),
        isolation_pct=live.isolation.isolation_pct, offline_isolation_pct=off.isolation_pct,
        current_at_limit=at_limit, commands_in_window=len(commands),
        ground_max_error_m=ground_err, recorded_fraction=recorded,
        watchdog_trips=int(last.get("watchdog_trips", "-1")),
        period_max_us=float(last.get("period_max_us", "nan")), window_period_max_us=windowed,
        origin_ns=origin)


# -- log checks ---------------------------------------------------------------------------------

TRACEBACK = "Traceback (most recent call last)"
FATAL = re.compile(r"\[FATAL\]")
ROSOUT = "Failed to publish log message to rosout"


def log_problems(text: str) -> list[str]:
    """Tracebacks, FATAL lines and rosout errors in one process's output."""
    problems = []
    if TRACEBACK in text:
        problems.append("traceback")
    if FATAL.search(text):
        problems.append("FATAL")
    if ROSOUT in text:
        problems.append("rosout error")
    return problems


def iter_orders() -> Iterator[tuple[str, ...]]:
    import itertools

    yield from itertools.permutations(LOOP_NODES)


def interrupt(proc: processes.NodeProcess) -> None:
    proc.popen.send_signal(signal.SIGINT)


def python() -> str:
    return sys.executable
