"""The closed loop as node processes: :func:`run_closed_loop` and what it returns.

Starts ``hydro_iso_ground_emulator``, ``hydro_iso_controller`` and ``hydro_iso_plant`` (and
``hydro_iso_recorder DIR`` when :attr:`RunOptions.record` is set) through
:mod:`hydro_iso.runner.processes` with ``config/hydro_iso.yaml`` plus a generated parameter
file, waits for the plant to finish the duration, stops the others (SIGINT, then SIGTERM, then
SIGKILL) and computes the same summary as an offline simulation from the per-sample logs the
plant and the controller write at exit.  The uncontrolled reference is the offline passive run
for the same ground motion.

:attr:`RunOptions.ground_bag` replays the ground motion and accelerometer samples recorded in a
bag instead of emulating the case (the case still gives the duration and the steady-state
window); the offline references then run on the same recorded samples.  Without
:attr:`RunOptions.work_dir` the logs go to a temporary folder that is removed after a
successful run (kept, and named, when the run failed).

Used by ``hydro-iso run`` / ``demo`` / ``bench`` (which only parse arguments and print) and by
the tests.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import yaml

from hydro_iso.config import (
    Case,
    ConfigError,
    Settings,
    config_dir,
    load_case,
    load_controller,
    load_settings,
)
from hydro_iso.core.ground import GroundMotion
from hydro_iso.core.loop import Summary, simulate, summarize
from hydro_iso.core.params import (
    DEFAULT_PLANT_MODEL,
    ControllerParams,
    check_rate,
    specs,
)

NODES = ("ground_emulator", "controller", "plant")
CPU_FROM_S = 2.0  # CPU use is measured from this long after the start (imports excluded)


@dataclass(frozen=True)
class RunOptions:
    """What ``hydro-iso run`` runs.  ``duration_s``/``rate_hz`` None: the case's / config's."""

    case: str = "case2"
    mode: Literal["realtime", "lockstep"] = "realtime"
    duration_s: float | None = None
    rate_hz: float | None = None
    controller: str = "tuned"
    plant: Literal["linear", "nonlinear"] = DEFAULT_PLANT_MODEL  # type: ignore[assignment]
    record: Path | None = None
    work_dir: Path | None = None  # logs and parameter file; a temporary folder if None
    ground_bag: Path | None = None  # replay the ground recorded in this bag instead of the case
    env: dict[str, str] = field(default_factory=dict)  # extra environment for the nodes
    timeout_s: float | None = None  # wall-time limit for the plant; derived if None
    rt_priority: int | None = None  # SCHED_FIFO priority of every node (None: by role, as
    # the nodes choose it under ros2 run; 0: normal scheduling)
    ros_args: tuple[str, ...] = ()  # appended to every node's --ros-args (e.g. remappings)


@dataclass(frozen=True)
class RunOutcome:
    """Result of a run: the summary, the plant's timing figures and the processes' exits."""

    summary: Summary | None
    timing: dict[str, float]
    exit_codes: dict[str, int]
    cpu_pct: dict[str, float]
    work_dir: Path | None  # None: the temporary log folder was removed
    wall_s: float
    error: str | None = None
    offline: Summary | None = None  # the same run offline (same ground, controller, plant)

    def to_json(self) -> dict[str, Any]:
        return {"summary": self.summary.to_json() if self.summary else None,
                "offline": self.offline.to_json() if self.offline else None,
                "timing": self.timing, "cpu_pct": self.cpu_pct, "exit_codes": self.exit_codes,
                "work_dir": str(self.work_dir) if self.work_dir else None,
                "wall_s": self.wall_s, "error": self.error}


def _case_arg(name: str) -> str:
    p = Path(name)
    return str(p.resolve()) if p.suffix in (".yaml", ".yml") or p.exists() else name


def _node_parameters(opts: RunOptions, rate_hz: float, duration_s: float, steady_s: float,
                     work: Path) -> dict[str, Any]:
    """The generated ``ros__parameters`` overlay for the three nodes: the run's choices
    (case, controller, plant model, rate, duration, mode, logs), each also a ``-p`` of the
    README's ``ros2 run`` lines; start-up and scheduling are the nodes' own defaults."""
    lockstep = opts.mode == "lockstep"
    ctrl = load_controller(opts.controller, rate_hz)
    ctrl_values: dict[str, Any] = {}
    if ctrl is not None:
        ctrl_values = {k: float(getattr(ctrl, k)) for k in specs(ctrl)}
    else:
        ctrl_values = {"control_rate_hz": float(rate_hz)}
    common: dict[str, Any] = {"mode": opts.mode, "use_sim_time": lockstep,
                              "accel_rate_hz": float(rate_hz)}
    if opts.rt_priority is not None:
        common["rt_priority"] = int(opts.rt_priority)
    plant_extra: dict[str, Any] = {}
    if opts.record is not None:
        # the recorder must have the first sample: one more reader of /joint_states, and a
        # margin for it to subscribe to the other topics (it polls the graph every 0.5 s)
        own = 1 if lockstep else 2
        plant_extra = {"min_subscribers": own + 1, "start_delay_s": 1.5}
    ground_bag = str(opts.ground_bag.resolve()) if opts.ground_bag is not None else ""
    return {
        "ground_emulator": {"ros__parameters": {
            **common, "case": _case_arg(opts.case), "duration_s": float(duration_s),
            "ground_bag": ground_bag}},
        "controller": {"ros__parameters": {
            **common, **ctrl_values, "enabled": ctrl is not None,
            "log_file": str(work / "controller.npz")}},
        "plant": {"ros__parameters": {
            "mode": opts.mode, "rate_hz": float(rate_hz), "duration_s": float(duration_s),
            "steady_start_s": float(steady_s), "plant": opts.plant, "stop_at_duration": True,
            "log_file": str(work / "plant.npz"),
            **({"rt_priority": int(opts.rt_priority)} if opts.rt_priority is not None else {}),
            **plant_extra}},
    }


def _cpu_percent(since: tuple[float, dict[str, float | None]] | None,
                 until: tuple[float, dict[str, float | None]] | None) -> dict[str, float]:
    """CPU use [% of one core] of each process between two readings."""
    if since is None or until is None or until[0] - since[0] < 0.2:
        return {}
    dt = until[0] - since[0]
    out = {}
    for name, before in since[1].items():
        now = until[1].get(name)
        if now is not None and before is not None:
            out[name] = 100.0 * (now - before) / dt
    return out


def ground_of(opts: RunOptions, duration_s: float) -> GroundMotion:
    """The ground motion a run is driven by: the case's, or the one recorded in
    ``opts.ground_bag`` (checked to cover ``duration_s``).

    Raises:
        ConfigError: the bag cannot be replayed or is too short.
    """
    if opts.ground_bag is None:
        return load_case(opts.case, opts.duration_s).motion
    from hydro_iso.bag.ground import RecordedGroundError, load_recorded_ground

    try:
        recorded = load_recorded_ground(opts.ground_bag)
    except RecordedGroundError as err:
        raise ConfigError(f"--ground-bag: {err}") from err
    if duration_s > recorded.end_s + 1e-9:
        raise ConfigError(f"--ground-bag: {opts.ground_bag} holds {recorded.end_s:.3f} s of "
                          f"ground motion, the run needs {duration_s:g} s (use --duration)")
    return recorded


def run_closed_loop(opts: RunOptions) -> RunOutcome:
    """Run the three nodes (and the recorder) as processes; see the module docstring.

    Raises:
        ConfigError, ParameterError: invalid case, controller, rate or ground bag.
    """
    settings = load_settings()
    case = load_case(opts.case, opts.duration_s)
    rate = float(opts.rate_hz or settings.loop.rate_hz)
    check_rate(rate, settings.plant)
    motion = ground_of(opts, case.duration_s)
    controller = load_controller(opts.controller, rate)
    temporary = opts.work_dir is None
    work = opts.work_dir or Path(tempfile.mkdtemp(prefix="hydro-iso-run-"))
    try:
        out = _run_processes(opts, work, settings, case, rate, motion, controller)
    except BaseException:
        if temporary:
            shutil.rmtree(work, ignore_errors=True)
        raise
    if temporary and out.error is None:  # a failed run keeps its logs for the user to read
        shutil.rmtree(work, ignore_errors=True)
        out = replace(out, work_dir=None)
    return out


def _run_processes(opts: RunOptions, work: Path, settings: Settings, case: Case, rate: float,
                   motion: GroundMotion, controller: ControllerParams | None) -> RunOutcome:
    # imported here: `hydro-iso --help` and the offline subcommands stay free of rclpy
    from hydro_iso.nodes.runlog import load_log, sim_result
    from hydro_iso.runner import processes

    work.mkdir(parents=True, exist_ok=True)
    for stale in ("plant.npz", "controller.npz"):
        (work / stale).unlink(missing_ok=True)
    overlay = work / "parameters.yaml"
    overlay.write_text(yaml.safe_dump(
        _node_parameters(opts, rate, case.duration_s, case.steady_start_s, work),
        sort_keys=False))
    defaults = config_dir() / "hydro_iso.yaml"
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # discovery on this host
    env.update(opts.env)  # (transports and scheduling: the node processes choose them)
    ros_args = ["--ros-args", "--params-file", str(defaults), "--params-file", str(overlay),
                *opts.ros_args]
    started: list[processes.NodeProcess] = []
    t0 = time.monotonic()
    error: str | None = None
    cpu: dict[str, float] = {}
    try:
        if opts.record is not None:
            started.append(processes.start(
                "recorder", [*processes.executable("hydro_iso_recorder"), str(opts.record)],
                work, env))
        for node in NODES:
            started.append(processes.start(
                node, [*processes.executable(f"hydro_iso_{node}"), *ros_args], work, env))
        plant = started[-1]
        limit = opts.timeout_s or (30.0 + (case.duration_s if opts.mode == "realtime"
                                           else case.duration_s * rate / 200.0))
        deadline = time.monotonic() + limit
        cpu0: tuple[float, dict[str, float | None]] | None = None
        cpu_last = cpu0
        while plant.running() and time.monotonic() < deadline:
            if cpu0 is None and time.monotonic() - t0 > CPU_FROM_S:
                cpu0 = (time.monotonic(), {p.name: p.cpu_s() for p in started})
            elif cpu0 is not None:  # the latest reading of each process before it exits
                cpu_last = (time.monotonic(), {p.name: p.cpu_s() for p in started})
            # the plant itself ends the run (the loop's condition); its peers must not end
            # before it (checking the plant here raced with its normal exit)
            dead = [p for p in started if p is not plant and not p.running()]
            if dead:
                error = f"{dead[0].name} exited early ({dead[0].returncode}):\n{dead[0].output()}"
                break
            plant.wait(0.2)
        if plant.running() and error is None:
            error = f"plant did not finish within {limit:.0f} s:\n{plant.output()}"
        elif error is None and plant.returncode not in (0, None):
            error = f"plant exited with code {plant.returncode}:\n{plant.output()}"
        cpu = _cpu_percent(cpu0, cpu_last)
    finally:
        plant_first = [p for p in started if p.name == "plant"]
        codes = processes.stop_all(plant_first, int_timeout_s=5.0)
        codes.update(processes.stop_all([p for p in started if p.name != "plant"],
                                        int_timeout_s=10.0))
    wall = time.monotonic() - t0
    plant_log = work / "plant.npz"
    if not plant_log.is_file():
        return RunOutcome(None, {}, codes, cpu, work, wall,
                          error or "the plant wrote no log:\n"
                          + next(p.output() for p in started if p.name == "plant"))
    cols, meta = load_log(plant_log)
    ctrl_log = work / "controller.npz"
    ctrl_cols = load_log(ctrl_log)[0] if ctrl_log.is_file() else None
    run = sim_result(cols, rate, ctrl_cols)
    substeps = round(settings.loop.substeps)
    passive = simulate(motion, case.duration_s, rate, settings.plant, None, settings.sensor,
                       opts.plant, substeps)
    offline_run = simulate(motion, case.duration_s, rate, settings.plant, controller,
                           settings.sensor, opts.plant, substeps)
    offline = summarize(offline_run, passive, settings.plant, case.steady_start_s)
    complete = len(run.t_s) == len(passive.t_s)
    summary = summarize(run, passive, settings.plant, case.steady_start_s) if complete else None
    if not complete and error is None:
        error = f"the plant logged {len(run.t_s)} of {len(passive.t_s)} samples"
    return RunOutcome(summary, dict(meta.get("timing", {})), codes, cpu, work, wall, error,
                      offline)


