# mypy: disable-error-code="no-untyped-call"
"""The sections of ``hydro-iso bench``: loop timing, throughput and the targets they must show.

Sections (each measured in this one invocation, one after the other, so the figures share the
machine load; ratios are against the baseline measured here):

* ``baseline``: the floor of this stack. Raw rclpy ping-pong round trip between two processes
  (std_msgs/Header, EventsExecutor, SCHED_FIFO as the nodes) and the latency of a 1 kHz
  publisher (deadline thread) to a subscriber in another process; publish() cost; CPU.
* ``realtime_1khz`` / ``realtime_2khz``: ``hydro-iso run case2`` for ``--seconds`` (three node
  processes plus the recorder); the 2 kHz run uses the ``tuned_2khz`` controller.  Wakeup
  latency and on-time cycles of the plant's deadline loop, e2e latency (sample deadline ->
  answering command at the plant), recorder drops (sequence gaps plus the plant's per-sample
  messages missing from the bag), CPU per process, and what the physics
  sees: the plant's watchdog trips, the isolation against the offline run of the same ground,
  controller, plant and rate (``core.loop.simulate``), and ``injected_band_ratio``: the
  machine's RMS velocity in the 63-400 Hz one-third-octave bands over the same in a lockstep
  run of the same case (run here), both over the case's steady-state window.
* ``lockstep``: steps/s (and x real time) across processes (median of two runs) and with all
  nodes in one process.
* ``lockstep_recorded``: the same across processes with the recorder (median of two runs),
  its ratio to ``lockstep`` and the messages it lost (sequence gaps plus loop messages
  missing from the bag).
* ``offline``: :mod:`hydro_iso.bench.offline` (nonlinear loop x real time, ratio to Radau).
* ``recorder``: :mod:`hydro_iso.bench.recorder` ramp: highest msg/s recorded without drops.

Every figure is compared with its target; a miss says by how much.  ``--quick`` runs a few
seconds per section (the test suite's smoke run: figures produced, not fast).
:func:`run_bench` returns the figures; ``hydro-iso bench`` (:mod:`hydro_iso.cli.bench`) prints
them.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hydro_iso.core.loop import Summary

DOMAIN_ENV = "HYDRO_ISO_BENCH_DOMAIN"
DEFAULT_DOMAIN = 110  # this suite's ROS domains: 100-119 (tests 100-109, the CLI 110-119)
RT_PRIORITY = 10


@dataclass(frozen=True)
class Target:
    """A figure's target: ``section.key`` ``op`` ``value`` (op ``>=`` or ``<=``)."""

    section: str
    key: str
    op: str
    value: float
    what: str

    def check(self, results: dict[str, Any]) -> dict[str, Any]:
        got = _lookup(results.get(self.section, {}), self.key)
        out: dict[str, Any] = {"figure": f"{self.section}.{self.key}", "target":
                               f"{self.op} {self.value:g}", "value": got, "what": self.what}
        if not isinstance(got, (int, float)) or not math.isfinite(got):
            out.update(met=False, miss="not measured")
            return out
        met = got >= self.value if self.op == ">=" else got <= self.value
        out["met"] = bool(met)
        if not met:
            out["miss"] = (f"{self.value - got:.4g} below" if self.op == ">="
                           else f"{got - self.value:.4g} above") + (
                f" ({got / self.value:.2f}x the target)" if self.value else "")
        return out


TARGETS = (
    Target("realtime_1khz", "watchdog_trips", "<=", 0.0, "plant watchdog trips"),
    Target("realtime_1khz", "isolation_shortfall_pct", "<=", 1.0,
           "offline isolation - realtime isolation [points]"),
    Target("realtime_1khz", "injected_band_ratio", "<=", 2.0,
           "63-400 Hz machine velocity, realtime / lockstep"),
    Target("realtime_1khz", "on_time_pct", ">=", 99.9, "plant cycles woken within one period"),
    Target("realtime_1khz", "wakeup_p99_us", "<=", 300.0, "plant wakeup latency p99"),
    Target("realtime_1khz", "e2e_p99_us", "<=", 1000.0, "sample -> command at the plant p99"),
    Target("realtime_1khz", "recorder_drops", "<=", 0.0, "messages the recorder lost"),
    Target("realtime_1khz", "cpu_pct.total", "<=", 100.0, "CPU of all processes, % of a core"),
    Target("realtime_2khz", "watchdog_trips", "<=", 0.0, "plant watchdog trips"),
    Target("realtime_2khz", "recorder_drops", "<=", 0.0, "messages the recorder lost"),
    Target("realtime_2khz", "isolation_shortfall_pct", "<=", 3.0,
           "offline isolation - realtime isolation [points]"),
    Target("realtime_2khz", "on_time_pct", ">=", 99.5, "plant cycles woken within one period"),
    Target("lockstep", "processes_x_realtime", ">=", 3.0, "three node processes"),
    Target("lockstep_recorded", "ratio_to_unrecorded", ">=", 0.8,
           "steps/s with the recorder / without"),
    Target("lockstep_recorded", "drops", "<=", 0.0, "messages the recorder lost"),
    Target("lockstep", "one_process_x_realtime", ">=", 10.0, "all nodes on one executor"),
    Target("offline", "nonlinear_x_realtime", ">=", 100.0, "nonlinear closed loop, 1 kHz"),
    Target("recorder", "max_sustained_msg_per_s", ">=", 14000.0,
           "no drops; 14 000 msg/s = the 7 loop topics at 2 kHz"),
)


def _lookup(d: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        if not isinstance(d, dict) or part not in d:
            return None
        d = d[part]
    return d


def _env(domain: int, priority: int) -> dict[str, str]:
    from hydro_iso.nodes.spin import RT_PRIORITY_ENV

    return {**os.environ, "ROS_DOMAIN_ID": str(domain),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", RT_PRIORITY_ENV: str(priority)}


def _start_child(role: str, count: int, rate_hz: float, env: dict[str, str]
                 ) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "hydro_iso.bench.roles", role, str(count), str(rate_hz)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, stdin=subprocess.DEVNULL,
        text=True)


def _child_result(p: subprocess.Popen[str], timeout_s: float) -> dict[str, Any]:
    try:
        out, err = p.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
    for line in reversed(out.strip().splitlines()):
        if line.startswith("{"):
            parsed: dict[str, Any] = json.loads(line)
            return parsed
    raise RuntimeError(f"bench child failed ({p.returncode}): {err[-2000:]}")


def bench_baseline(seconds: float, domain: int) -> dict[str, Any]:
    """Ping-pong RTT and 1 kHz stream latency between two processes (see the module doc)."""
    env = _env(domain, RT_PRIORITY)
    n = max(200, round(seconds * 1000))
    echo = _start_child("echo", 0, 0.0, env)
    ping = _start_child("ping", n, 1000.0, env)
    try:
        pinged = _child_result(ping, 60.0 + seconds * 3)
    finally:
        echo.send_signal(signal.SIGINT)
    echoed = _child_result(echo, 10.0)
    sub = _start_child("stream_sub", n, 1000.0, env)
    pub = _start_child("stream_pub", n, 1000.0, env)
    published = _child_result(pub, 60.0 + seconds * 3)
    received = _child_result(sub, 30.0)
    return {
        "rtt_p50_us": pinged["rtt_p50_us"], "rtt_p99_us": pinged["rtt_p99_us"],
        "rtt_max_us": pinged["rtt_max_us"], "pings": n, "pings_lost": pinged["lost"],
        "stream_latency_p50_us": received["latency_p50_us"],
        "stream_latency_p99_us": received["latency_p99_us"],
        "stream_latency_max_us": received["latency_max_us"],
        "stream_received": received["latency_n"], "stream_sent": n,
        "stream_wakeup_p99_us": published["wakeup_p99_us"],
        "publish_p50_us": published["publish_p50_us"],
        "publish_p99_us": published["publish_p99_us"],
        "cpu_pct": {"ping": pinged["cpu_pct"], "echo": echoed["cpu_pct"],
                    "stream_pub": published["cpu_pct"], "stream_sub": received["cpu_pct"]},
    }


# -- realtime ----------------------------------------------------------------------------------


def _diagnostics_by_node(bag: Path) -> dict[str, dict[str, str]]:
    """The last /diagnostics values of each node in a bag (hardware_id -> key -> value); for a
    loop node the last status with a finite ``on_time_pct`` (a status sent after its loop
    ended, e.g. at shutdown, has no cycles to report)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    from hydro_iso.bag.reader import BagReader

    last: dict[str, dict[str, str]] = {}
    with BagReader(bag) as r:
        for m in r.messages(["/diagnostics"]):
            msg = deserialize_message(m.data, DiagnosticArray)
            for st in msg.status:
                values = {kv.key: kv.value for kv in st.values}
                name = st.hardware_id or st.name
                if name in last and "on_time_pct" in last[name] and not _finite(
                        values.get("on_time_pct", "nan")):
                    continue
                last[name] = values
    return last


def _finite(text: str) -> bool:
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def _bag_losses(bag: Path, samples: int, topics: list[str]) -> tuple[int | None, int, int]:
    """What a recorder lost of a run of ``samples`` steps, from its bag: its own count of
    sequence gaps (None if the bag does not say), the messages of ``topics`` (each published
    once per step) missing from the bag (a recorder that falls behind and is stopped leaves no
    gap for what it never took), and the messages of ``topics`` in the bag."""
    from hydro_iso.bag.reader import BagReader

    with BagReader(bag) as r:
        custom = r.metadata.custom_data if r.metadata else {}
        gaps = custom.get("hydro_iso.dropped_messages")
        counts = [r.topics[name].message_count if name in r.topics else 0 for name in topics]
    return (None if gaps is None else int(gaps), sum(max(0, samples - n) for n in counts),
            sum(counts))


def _realtime_bag_drops(bag: Path, samples: float) -> tuple[int, int]:
    """Sequence gaps (-1 if the bag does not say) and the plant's per-sample messages missing
    from the bag of a realtime run of ``samples`` plant cycles."""
    from hydro_iso import contract

    per_sample = [t.name for t in (contract.JOINT_STATES, contract.PRESSURE_A,
                                   contract.PRESSURE_B, contract.SIM_MACHINE,
                                   contract.MACHINE_IMU)]
    gaps, missing, _ = _bag_losses(bag, int(samples) if math.isfinite(samples) else 0,
                                   per_sample)
    return (-1 if gaps is None else gaps), missing


def _loop_run(mode: str, rate_hz: float, controller: str, seconds: float, domain: int,
              work: Path, record: Path | None = None,
              env: dict[str, str] | None = None) -> Any:
    """``hydro-iso run case2`` (a :class:`~hydro_iso.runner.closed_loop.RunOutcome`); logs kept in
    ``work``."""

    from hydro_iso.runner.closed_loop import RunOptions, run_closed_loop

    # wall-time limit: start-up alone took 20-30 s with other sessions loading the machine
    limit_s = 90.0 + (seconds * rate_hz / 100.0 if mode == "lockstep" else 2.0 * seconds)
    out = run_closed_loop(RunOptions(
        "case2", mode, duration_s=seconds, rate_hz=rate_hz,  # type: ignore[arg-type]
        controller=controller, record=record, work_dir=work, timeout_s=limit_s,
        env={**(env or {}), "ROS_DOMAIN_ID": str(domain),
             "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}))  # scheduling: the nodes' roles
    return out


def _steady_machine_velocity(work: Path, steady_start_s: float, end_s: float,
                             rate_hz: float) -> Any:
    """The plant's logged absolute machine velocity [m/s] on the sample grid of
    ``[steady_start_s, end_s)``.  A realtime plant that skipped samples after an overrun
    logged no row for them (and more rows later): those grid points are interpolated
    linearly, so the record stays uniformly sampled for the spectrum."""
    import numpy as np

    from hydro_iso.nodes.runlog import load_log

    cols, _ = load_log(work / "plant.npz")
    k = np.rint(cols["t_s"] * rate_hz).astype(np.int64)
    grid = np.arange(round(steady_start_s * rate_hz), round(end_s * rate_hz))
    return np.interp(grid, k, cols["machine_velocity_m_s"])


def _isolation(summary: Summary | None) -> float:
    """The run's isolation from its RMS values: ``summary.isolation_pct`` for a stable loop,
    and the same figure for one the summary judged unstable (NaN there), so that the bench
    reports how far off it was (a 3 s 2 kHz run on 2 loaded cores can be judged unstable) and
    says so in ``loop_stable``."""
    from hydro_iso.core.isolation import isolation_pct_from_rms

    if summary is None:
        return math.nan
    return isolation_pct_from_rms(summary.rms_controlled_m, summary.rms_uncontrolled_m)


def bench_realtime(rate_hz: float, controller: str, seconds: float, domain: int,
                   env: dict[str, str] | None = None) -> dict[str, Any]:
    """``hydro-iso run case2`` at ``rate_hz`` with the recorder, then the same case in
    lockstep (no recorder) as the exact reference; the timing and physics figures."""
    from hydro_iso.analysis.spectra import INJECTED_BAND_HZ, injected_band_ratio
    from hydro_iso.config import load_case

    with tempfile.TemporaryDirectory(prefix="hydro-iso-bench-") as tmp:
        bag = Path(tmp) / "bag"
        out = _loop_run("realtime", rate_hz, controller, seconds, domain, Path(tmp) / "rt",
                        record=bag, env=env)
        ref = _loop_run("lockstep", rate_hz, controller, seconds, domain, Path(tmp) / "ls",
                        env=env)
        t = out.timing
        iso = _isolation(out.summary)
        offline = _isolation(out.offline)
        steady = load_case("case2", seconds).steady_start_s
        injected: float = math.nan
        injected_error = None
        try:
            v_rt = _steady_machine_velocity(Path(tmp) / "rt", steady, seconds, rate_hz)
            v_ls = _steady_machine_velocity(Path(tmp) / "ls", steady, seconds, rate_hz)
            injected = injected_band_ratio(v_rt, v_ls, rate_hz)
        except (OSError, KeyError, ValueError) as err:
            injected_error = f"injected_band_ratio: {err}"
        errors = [e.splitlines()[0] for e in (out.error, ref.error, injected_error) if e]
        gaps, missing = (_realtime_bag_drops(bag, t.get("samples", 0.0)) if bag.is_dir()
                          else (-1, -1))
        res: dict[str, Any] = {
            "rate_hz": rate_hz, "controller": controller, "seconds": seconds,
            "samples": t.get("samples", 0.0),
            "watchdog_trips": t.get("watchdog_trips", math.nan),
            "isolation_pct": iso,
            "loop_stable": out.summary is not None and out.summary.stable,
            "offline_isolation_pct": offline,
            "isolation_shortfall_pct": offline - iso,
            "lockstep_isolation_pct": _isolation(ref.summary),
            "injected_band_ratio": injected,
            "injected_band_hz": list(INJECTED_BAND_HZ),
            "on_time_pct": t.get("on_time_pct", math.nan),
            "wakeup_p50_us": t.get("wakeup_p50_us", math.nan),
            "wakeup_p99_us": t.get("wakeup_p99_us", math.nan),
            "wakeup_max_us": t.get("wakeup_max_us", math.nan),
            "compute_mean_us": t.get("compute_mean_us", math.nan),
            "compute_p99_us": t.get("compute_p99_us", math.nan),
            "e2e_p50_us": t.get("e2e_p50_us", math.nan),
            "e2e_p99_us": t.get("e2e_p99_us", math.nan),
            "e2e_max_us": t.get("e2e_max_us", math.nan),
            "page_faults_minor": t.get("minor_faults", math.nan),
            "recorder_drops": gaps + missing if gaps >= 0 else -1,
            "recorder_gaps": gaps,
            "recorder_missing": missing,
            "cpu_pct": {**out.cpu_pct, "total": sum(out.cpu_pct.values())},
            "lockstep_reference_steps_per_s": ref.timing.get("lockstep_steps_per_s", math.nan),
            "error": "; ".join(errors) if errors else None,
        }
        if bag.is_dir():
            nodes = _diagnostics_by_node(bag)
            res["nodes"] = {
                name: {k: float(v) for k, v in values.items() if k in (
                    "on_time_pct", "wakeup_mean_us", "wakeup_p99_us", "wakeup_max_us",
                    "compute_mean_us", "compute_p99_us", "minor_faults", "major_faults")}
                for name, values in nodes.items() if "on_time_pct" in values}
    return res


# -- lockstep ----------------------------------------------------------------------------------


def _lockstep_in_process(seconds: float, domain: int) -> float:
    """Steps/s with the three nodes on one EventsExecutor in this process, which runs (from
    before rclpy.init, so the DDS threads too) at the plant's SCHED_FIFO priority, as the
    node processes do; normal scheduling again afterwards."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from hydro_iso.config import load_controller
    from hydro_iso.nodes.controller import Controller
    from hydro_iso.nodes.ground_emulator import GroundEmulator
    from hydro_iso.nodes.plant import PlantNode
    from hydro_iso.nodes.spin import (
        ROLE_RT_PRIORITY,
        make_executor,
        set_process_priority,
        set_realtime_priority,
        spin_until,
    )

    set_realtime_priority(ROLE_RT_PRIORITY["plant"])  # no permission: runs as it is
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    ex = make_executor("events", ctx)
    nodes: list[Any] = []
    try:
        ctrl = load_controller("tuned", 1000.0)
        assert ctrl is not None
        lock = [Parameter("mode", value="lockstep")]
        sim = [Parameter("use_sim_time", value=True)]
        gains = [Parameter(k, value=float(getattr(ctrl, k)))
                 for k in ("kp", "ki_per_s", "feedforward_gain")]
        nodes = [
            GroundEmulator(context=ctx, parameter_overrides=[
                *lock, *sim, Parameter("case", value="case2"),
                Parameter("duration_s", value=seconds)]),
            Controller(context=ctx, parameter_overrides=[*lock, *sim, *gains]),
            PlantNode(context=ctx, parameter_overrides=[
                *lock, Parameter("duration_s", value=seconds),
                Parameter("steady_start_s", value=seconds / 2),
                Parameter("stop_at_duration", value=True)]),
        ]
        for node in nodes:
            ex.add_node(node)
        plant = nodes[-1]
        limit = time.monotonic() + 60.0 + 10 * seconds
        spin_until(ex, lambda: plant.finished or time.monotonic() > limit, ctx)
        return float(plant.timing_summary().get("lockstep_steps_per_s", math.nan))
    finally:
        for node in nodes:
            node.close()
            ex.remove_node(node)
            node.destroy_node()
        ex.shutdown(timeout_sec=1.0)
        ctx.try_shutdown()
        set_process_priority(0)


LOCKSTEP_RUNS = 2  # runs per lockstep figure (median): one run varies by ~20 % on a busy box


def _median(values: list[float]) -> float:
    finite = sorted(v for v in values if math.isfinite(v))
    if not finite:
        return math.nan
    mid = len(finite) // 2
    return finite[mid] if len(finite) % 2 else 0.5 * (finite[mid - 1] + finite[mid])


def _lockstep_processes(seconds: float, domain: int, record: bool
                        ) -> tuple[float, list[str], dict[str, Any]]:
    """One lockstep run across processes: (steps/s, errors, recording figures)."""
    rate = 1000.0
    with tempfile.TemporaryDirectory(prefix="hydro-iso-bench-") as tmp:
        bag = Path(tmp) / "bag" if record else None
        out = _loop_run("lockstep", rate, "tuned", seconds, domain, Path(tmp) / "work",
                        record=bag)
        steps = float(out.timing.get("lockstep_steps_per_s", math.nan))
        errors = [out.error.splitlines()[0]] if out.error else []
        rec: dict[str, Any] = {}
        if bag is not None:
            if bag.is_dir():
                rec = _recorded_loop_messages(bag, round(seconds * rate))
            else:
                errors.append("no bag recorded")
            # share of the loop's time spent waiting for the recorder's progress
            waited = float(out.timing.get("lockstep_recorder_wait_s", math.nan))
            rec["recorder_wait_pct"] = 100.0 * waited * steps / (seconds * rate)
    return steps, errors, rec


def _recorded_loop_messages(bag: Path, samples: int) -> dict[str, Any]:
    """What the recorder lost of a lockstep run of ``samples`` steps: sequence gaps (the
    recorder's own count) plus loop messages missing from the bag (every loop topic carries
    at least one message per step; a loss at the end leaves no gap)."""
    from hydro_iso import contract

    loop_topics = [t.name for t in contract.ALL_TOPICS if t is not contract.DIAGNOSTICS]
    gaps_said, missing, messages = _bag_losses(bag, samples, [*loop_topics, "/clock"])
    gaps = 0 if gaps_said is None else gaps_said
    return {"gaps": gaps, "missing": missing, "drops": gaps + missing, "messages": messages}


def bench_lockstep(seconds: float, domain: int, n_runs: int = LOCKSTEP_RUNS) -> dict[str, Any]:
    runs = [_lockstep_processes(seconds, domain, record=False) for _ in range(n_runs)]
    procs = _median([r[0] for r in runs])
    one = _lockstep_in_process(seconds, domain)
    errors = [e for r in runs for e in r[1]]
    return {"seconds": seconds, "processes_steps_per_s": procs,
            "processes_runs_steps_per_s": [r[0] for r in runs],
            "processes_x_realtime": procs / 1000.0, "one_process_steps_per_s": one,
            "one_process_x_realtime": one / 1000.0,
            "error": errors[0] if errors else None}


def bench_lockstep_recorded(seconds: float, domain: int, unrecorded_steps_per_s: float | None,
                            n_runs: int = LOCKSTEP_RUNS) -> dict[str, Any]:
    """Lockstep across processes with the recorder: steps/s, its ratio to the same without
    (the ``lockstep`` section's figure, or runs made here) and the messages lost."""
    runs = [_lockstep_processes(seconds, domain, record=True) for _ in range(n_runs)]
    if unrecorded_steps_per_s is None or not math.isfinite(unrecorded_steps_per_s):
        unrecorded_steps_per_s = _median([
            _lockstep_processes(seconds, domain, record=False)[0] for _ in range(n_runs)])
    steps = _median([r[0] for r in runs])
    errors = [e for r in runs for e in r[1]]
    figures = [r[2] for r in runs]
    return {"seconds": seconds, "steps_per_s": steps,
            "runs_steps_per_s": [r[0] for r in runs],
            "unrecorded_steps_per_s": unrecorded_steps_per_s,
            "ratio_to_unrecorded": steps / unrecorded_steps_per_s,
            "drops": sum(f.get("drops", 0) for f in figures) if figures else -1,
            "recorder_wait_pct": _median([f.get("recorder_wait_pct", math.nan)
                                          for f in figures]),
            "messages": sum(f.get("messages", 0) for f in figures),
            "runs": figures, "error": errors[0] if errors else None}


# -- offline, recorder ---------------------------------------------------------------------------


def bench_offline(seconds: float, quick: bool) -> dict[str, Any]:
    from hydro_iso.bench.offline import measure

    res: dict[str, Any] = measure(
        seconds, 0.05 if quick else 0.3, 1000.0, 1 if quick else 3)
    return {k: v for k, v in res.items() if k not in ("target_x_realtime", "target_met")}


def bench_recorder(rates: list[float], seconds: float, domain: int) -> dict[str, Any]:
    from hydro_iso.bench.recorder import run_step

    steps = []
    with tempfile.TemporaryDirectory(prefix="hydro-iso-bench-rec-") as tmp:
        for rate in rates:
            step = run_step(rate, 10, 2, seconds, Path(tmp), domain=domain)
            steps.append(step)
            if step.dropped:
                break
    ok = [s for s in steps if s.dropped == 0 and s.sent > 0]
    best = max(ok, key=lambda s: s.achieved_total_rate_hz) if ok else None
    return {"topics": 10, "publisher_processes": 2,
            "max_sustained_msg_per_s": best.achieved_total_rate_hz if best else 0,
            "max_rate_per_topic_hz": best.rate_per_topic_hz if best else 0,
            "cpu_us_per_message": best.cpu_us_per_message if best else math.nan,
            "steps": [{"rate_per_topic_hz": s.rate_per_topic_hz, "sent": s.sent,
                       "recorded": s.recorded, "dropped": s.dropped} for s in steps],
            "limited_by": "drops" if len(ok) < len(steps) else "highest rate tried"}


# -- the command ---------------------------------------------------------------------------------


def machine_load() -> dict[str, Any]:
    """Load average and CPU count (the figures depend on them)."""
    one, five, fifteen = os.getloadavg()
    return {"loadavg_1_5_15": [round(one, 2), round(five, 2), round(fifteen, 2)],
            "cpus": os.cpu_count()}


SECTIONS = ("baseline", "realtime_1khz", "realtime_2khz", "lockstep", "lockstep_recorded",
            "offline", "recorder")
DEFAULT_SECONDS = 30.0  # realtime sections: the steady window then holds ~28 1-s Welch segments


def run_bench(quick: bool, domain: int, only: list[str] | None = None,
              log: Callable[[str], None] | None = None,
              seconds: float | None = None) -> dict[str, Any]:
    """All sections (or ``only`` these); the result dict printed by ``hydro-iso bench``.
    ``seconds``: length of the realtime sections (default 3 with ``quick``, else 30)."""
    rt_s = seconds if seconds is not None else (3.0 if quick else DEFAULT_SECONDS)
    ls_s, ls_runs = (0.5, 1) if quick else (5.0, LOCKSTEP_RUNS)
    results: dict[str, Any] = {"quick": quick, "seconds": rt_s, "load_before": machine_load()}
    sections: dict[str, Callable[[], dict[str, Any]]] = {
        "baseline": lambda: bench_baseline(1.0 if quick else 5.0, domain),
        "realtime_1khz": lambda: bench_realtime(1000.0, "tuned", rt_s, domain),
        "realtime_2khz": lambda: bench_realtime(2000.0, "tuned_2khz", rt_s, domain),
        "lockstep": lambda: bench_lockstep(ls_s, domain, ls_runs),
        "lockstep_recorded": lambda: bench_lockstep_recorded(
            ls_s, domain, results.get("lockstep", {}).get("processes_steps_per_s"), ls_runs),
        "offline": lambda: bench_offline(1.0 if quick else 10.0, quick),
        "recorder": lambda: bench_recorder([500.0] if quick else [2000.0, 4000.0, 6000.0],
                                           1.0 if quick else 3.0, domain),
    }
    for name, fn in sections.items():
        if only and name not in only:
            continue
        if log:
            log(f"bench: {name} ...")
        t0 = time.monotonic()
        try:
            results[name] = fn()
        except Exception as err:  # a failing section is reported, the others still run
            results[name] = {"error": f"{type(err).__name__}: {err}"}
        results[name]["wall_s"] = round(time.monotonic() - t0, 1)
    results["load_after"] = machine_load()
    base = results.get("baseline", {})
    rt = results.get("realtime_1khz", {})
    if "rtt_p50_us" in base and "e2e_p50_us" in rt:
        results["ratios"] = {  # against the floor measured in this invocation
            "e2e_p50_over_rtt_p50": rt["e2e_p50_us"] / base["rtt_p50_us"],
            "e2e_p99_over_rtt_p99": rt["e2e_p99_us"] / base["rtt_p99_us"]}
    results["targets"] = [t.check(results) for t in TARGETS
                          if not only or t.section in only]
    return results


