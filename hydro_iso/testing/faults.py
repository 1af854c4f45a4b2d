# mypy: disable-error-code="no-untyped-call"
"""Fault scenarios on the running loop: the node executables as processes, faults injected with
signals or bad messages, the reaction measured from /diagnostics and /valve/commands.

Each scenario starts ground_emulator, controller and plant (realtime, case 2, tuned controller)
through :mod:`hydro_iso.runner.processes` on its own ROS domain with localhost-only discovery,
plus an in-process probe node, injects one fault about ``t_fault_s`` after the first sample and
returns a :class:`ScenarioResult`: what was injected, what was measured (ms, A, counts) and the
failures against the stated behaviour.  The processes and the probe are
:mod:`hydro_iso.testing.loop`, the readings of logs and bags :mod:`hydro_iso.testing.evidence`,
the full disk :mod:`hydro_iso.testing.disk`; this module injects and judges.  ``hydro-iso
faults`` prints them; test/faults asserts them.  Times come from CLOCK_MONOTONIC, which the
plant's watchdog also uses (same host).
"""

from __future__ import annotations

import math
import re
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hydro_iso import contract
from hydro_iso.core.watchdog import WATCHDOG_RAMP_S, WATCHDOG_TIMEOUT_S
from hydro_iso.nodes import convert
from hydro_iso.testing.disk import fill_disk, small_tmpfs
from hydro_iso.testing.evidence import (
    FULL_SCALE_A,
    LOOP_TOPICS,
    PERIOD_MS,
    bag_per_topic,
    delivery,
    isolation_pct,
    logged_commands,
    logged_trip_after,
    ms,
    num,
    outside,
    plant_samples,
    resumed_after,
    saturated_fraction,
    trip_after,
    wall_ns,
)
from hydro_iso.testing.loop import RESTART_TIMEOUT_S, Loop, running_loop, start_recorder
from hydro_iso.testing.stalls import Interval, clean_window, last_clean_window, stalled_ns

RAMP_S = WATCHDOG_RAMP_S  # the plant's defaults (watchdog_timeout_s, watchdog_ramp_s)
TIMEOUT_S = WATCHDOG_TIMEOUT_S
#: restart scenarios: judged over the first commands after the restart, and the isolation
#: (1 - RMS machine / RMS passive machine, same logged ground) over a 1 s window starting
#: RECOVERY_S after the restarted node's first command, against a reference window
RESTART_COMMANDS = 300
MAX_SATURATED_FRACTION = 0.05
RECOVERY_S = 0.5
ISOLATION_WINDOW_S = 1.0
ISOLATION_TOLERANCE_PCT = 5.0  # points below the reference window (as issue 9's acceptance)
#: the windows hold no platform stall (testing.stalls) and start SETTLE_S or more after one:
#: the loop missed 20-30 samples in each and settled in ~0.25 s (plant logs, 2026-12-24)
SETTLE_S = 0.3
#: how long a restarted node is watched after its first sample: room for a clean window
#: (the platform stalled in bursts about every 2 s)
RESTART_OBSERVE_S = 4.0


@dataclass(frozen=True)
class ScenarioResult:
    """One scenario: ``measured`` values are ms, A or counts as their names say."""

    name: str
    injected: str
    expected: str
    measured: dict[str, float]
    failures: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return not self.failures

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "injected": self.injected, "expected": self.expected,
                "measured": self.measured, "ok": self.ok, "failures": list(self.failures)}


def _check(failures: list[str], ok: bool, text: str) -> None:
    if not ok:
        failures.append(text)


def _platform(m: dict[str, float], stalls: list[Interval]) -> None:
    """The platform stalls the canaries saw during the scenario (count, total, longest)."""
    m["platform_stalls"] = float(len(stalls))
    m["platform_stalled_ms"] = sum(b - a for a, b in stalls) / 1e6
    m["platform_stall_max_ms"] = max((b - a for a, b in stalls), default=0) / 1e6


def _restart_windows(work: Path, m: dict[str, float], stalls: list[Interval],
                     after: tuple[int, int], ref: tuple[int, int], ref_last: bool) -> None:
    """Isolation over the first clean 1 s window in ``after`` (wall ns bounds) and over the
    reference window: the last (``ref_last``) or first clean one in ``ref``; NaN where the
    platform left no clean window.  Their starts (s after the bounds' starts) go into ``m``."""
    s1, settle = round(1e9 * ISOLATION_WINDOW_S), round(1e9 * SETTLE_S)
    w_after = clean_window(after[0], s1, after[1], stalls, settle)
    w_ref = (last_clean_window(ref[1], s1, ref[0], stalls, settle) if ref_last
             else clean_window(ref[0], s1, ref[1], stalls, settle))
    windows = [(w, w + s1) for w in (w_after, w_ref) if w is not None]
    values = iter(isolation_pct(work, windows))
    m["isolation_after_restart_pct"] = next(values) if w_after is not None else math.nan
    m["isolation_reference_pct"] = next(values) if w_ref is not None else math.nan
    m["isolation_window_after_s"] = (w_after - after[0]) / 1e9 if w_after else math.nan
    m["isolation_window_reference_s"] = (w_ref - ref[0]) / 1e9 if w_ref else math.nan


def _settling(stalls: list[Interval]) -> list[Interval]:
    """The platform stalls with the loop's SETTLE_S after each (its commands then answer a
    disturbance the platform made, not the scenario's fault)."""
    return [(a, b + round(1e9 * SETTLE_S)) for a, b in stalls]


def _restart_commands(work: Path, from_wall_ns: int, stalls: list[Interval]
                      ) -> tuple[list[float], list[float], int | None]:
    """The restarted loop's commands from its log: every one (in order), those judged (outside
    platform stalls and their settling: a 30 ms stop of the machine saturates a few commands
    of any loop), and the stamp of the first."""
    every, stamps = logged_commands(work, from_wall_ns)
    keep = outside(stamps, _settling(stalls))
    return every, [c for c, k in zip(every, keep, strict=True) if k], \
        (stamps[0] if stamps else None)


def _rate(work: Path, a: int, b: int, stalls: list[Interval], node: str = "plant") -> float:
    """Samples ``node`` logged in [a, b) wall ns outside platform stalls, per second the
    platform ran (a sample stamped inside a stall was taken late, when it ran again)."""
    n = plant_samples(work, a, b - 1, node, excluded=stalls)
    return n * 1e9 / max(1, (b - a) - stalled_ns(a, b, stalls))


def _judge_restart(f: list[str], m: dict[str, float], what: str) -> None:
    """The restart acceptance: at most 5 % of the first 300 commands at full scale, and the
    isolation RECOVERY_S after the first command within ISOLATION_TOLERANCE_PCT of the
    reference window's."""
    frac = m["saturated_fraction_first_300"]
    _check(f, m["commands_after_restart"] >= RESTART_COMMANDS,
           f"only {m['commands_after_restart']:.0f} commands after the {what} restart")
    _check(f, frac <= MAX_SATURATED_FRACTION,
           f"{100 * frac:.1f} % of the first {RESTART_COMMANDS} commands after the {what} "
           f"restart at full scale (limit {100 * MAX_SATURATED_FRACTION:g} %)")
    after, ref = m["isolation_after_restart_pct"], m["isolation_reference_pct"]
    w = m["isolation_window_after_s"]
    _check(f, after >= ref - ISOLATION_TOLERANCE_PCT,
           f"isolation {after:.1f} % over [{w:.2f}, {w + ISOLATION_WINDOW_S:.2f}] s after the "
           f"{what} restart, {ref:.1f} % in the reference window (tolerance "
           f"{ISOLATION_TOLERANCE_PCT:g} points; NaN: every window held a platform stall, "
           f"{m['platform_stalls']:.0f} seen)")


def controller_stall(work: Path, domain_id: int, t_fault_s: float = 1.0,
                     stall_s: float = 1.0) -> ScenarioResult:
    """SIGSTOP the controller, SIGCONT it ``stall_s`` later."""
    with running_loop(work, domain_id) as loop:
        time.sleep(t_fault_s)
        ctrl = loop.procs["controller"]
        t_stop = time.monotonic_ns()
        ctrl.popen.send_signal(signal.SIGSTOP)
        time.sleep(stall_s)
        t_cont = time.monotonic_ns()
        ctrl.popen.send_signal(signal.SIGCONT)
        time.sleep(1.0)
        diag = loop.obs.latest("plant")
        trip = trip_after(loop.obs, t_stop)
        resumed, step = resumed_after(loop.obs, t_cont)
        t_error = loop.obs.first_level("plant", 2, t_stop)
        with loop.obs.lock:
            before = [c for t, c in loop.obs.commands if t < t_stop]
        codes = loop.close()
    logged = logged_trip_after(work, t_stop)
    if logged:  # the plant's own record; the probe may miss reports on a loaded machine
        trip = logged
        resumed, step = logged["resumed_at_ns"], logged["resume_step_a"]
    after, _ = logged_commands(work, wall_ns(t_cont))  # samples stamped after SIGCONT
    m = {
        "detect_after_last_command_ms": trip.get("after_command_ns", math.nan) / 1e6,
        "detect_after_sigstop_ms": (trip.get("tripped_at_ns", math.nan) - t_stop) / 1e6,
        "safe_state_after_sigstop_ms": (trip.get("safe_at_ns", math.nan) - t_stop) / 1e6,
        "current_at_detection_a": trip.get("current_a", math.nan),
        "diagnostics_error_after_sigstop_ms": ms(t_error, t_stop),
        "recovery_after_sigcont_ms": (resumed - t_cont) / 1e6,
        "current_step_at_resumption_a": step,
        "last_command_before_a": before[-1] if before else math.nan,
        "commands_after_resumption": float(len(after)),
        "saturated_fraction_first_300_after": saturated_fraction(after[:RESTART_COMMANDS]),
        "watchdog_trips_total": num(diag, "watchdog_trips"),
    }
    f: list[str] = []
    # the timeout runs from the first sample after the last command (<= 1 period later) and
    # is checked at the samples (+1 period)
    limit_ms = 1e3 * TIMEOUT_S + 2 * PERIOD_MS
    _check(f, m["detect_after_last_command_ms"] <= limit_ms + 0.5,
           f"detection {m['detect_after_last_command_ms']:.2f} ms after the last command "
           f"(limit {limit_ms:g} ms: the {1e3 * TIMEOUT_S:g} ms timeout + the sample grid)")
    ramp_ms = 1e3 * RAMP_S * abs(m["current_at_detection_a"]) / FULL_SCALE_A + 2 * PERIOD_MS
    _check(f, m["safe_state_after_sigstop_ms"] - m["detect_after_sigstop_ms"] <= ramp_ms,
           f"ramp to 0 A took longer than {ramp_ms:.1f} ms")
    _check(f, m["safe_state_after_sigstop_ms"] <= 1e3 * (TIMEOUT_S + RAMP_S) + 2 * PERIOD_MS,
           f"0 A {m['safe_state_after_sigstop_ms']:.1f} ms after SIGSTOP (limit timeout + "
           "ramp + 2 periods)")
    _check(f, not math.isnan(m["diagnostics_error_after_sigstop_ms"]),
           "no ERROR on /diagnostics from the plant")
    _check(f, m["commands_after_resumption"] > 500, "the loop did not resume")
    # resumption starts from the safe state (0 A): the first latched current is one step of
    # the decaying offset (ramp_s / 5) towards the controller's command, <= 10 % of it
    _check(f, abs(m["current_step_at_resumption_a"]) <= 0.25 * FULL_SCALE_A,
           f"current step {m['current_step_at_resumption_a']:.4g} A at resumption "
           "(not approached from the safe state?)")
    _check(f, all(c == 0 for c in codes.values()), f"exit codes {codes}")
    return ScenarioResult(
        "controller_stall", f"SIGSTOP controller at t={t_fault_s:g} s, SIGCONT at "
        f"t={t_fault_s + stall_s:g} s",
        f"plant trips {1e3 * TIMEOUT_S:g} ms after the first unanswered sample (+2 grid), "
        f"ramps to 0 A at full scale per {1e3 * RAMP_S:g} ms, ERROR on /diagnostics, resumes "
        "from 0 A (<= 5 mA step)", m, tuple(f))


def controller_killed(work: Path, domain_id: int, t_fault_s: float = 1.0) -> ScenarioResult:
    """SIGKILL the controller; the plant must end in the safe state and keep reporting."""
    with running_loop(work, domain_id) as loop:
        time.sleep(t_fault_s)
        t_kill = time.monotonic_ns()
        loop.procs["controller"].popen.kill()
        # the plant reports at 1 Hz plus at most every 0.5 s on a change: wait (bounded) for a
        # report that shows the valve at 0 A after the trip rather than reading whatever
        # came last
        deadline = time.monotonic() + 3.0
        time.sleep(1.0)
        while time.monotonic() < deadline:
            diag = loop.obs.latest("plant")
            if (num(diag, "valve_current_a") == 0.0
                    and int(diag.get("watchdog_safe_at_ns", "0") or 0) > t_kill):
                break
            time.sleep(0.05)
        diag = loop.obs.latest("plant")
        trip = trip_after(loop.obs, t_kill)
        with loop.obs.lock:
            feedback_after = sum(1 for t in loop.obs.feedback
                                 if t > t_kill + round(2e9 * (TIMEOUT_S + RAMP_S)))
            last_fb = loop.obs.feedback[-1] if loop.obs.feedback else 0
        t_error = loop.obs.first_level("plant", 2, t_kill)
        loop.close()
    window_s = (last_fb - t_kill) / 1e9 - 2 * (TIMEOUT_S + RAMP_S)
    feedback_rate = feedback_after / window_s if window_s > 0.3 else math.nan
    trip = logged_trip_after(work, t_kill) or trip
    current_now = num(diag, "valve_current_a")
    if (work / "plant.npz").exists():  # the plant's own record of its samples (lossless)
        from hydro_iso.nodes.runlog import load_log

        log, _ = load_log(work / "plant.npz")
        st = log["stamp_ns"]
        late = st > wall_ns(t_kill) + round(2e9 * (TIMEOUT_S + RAMP_S))
        if late.sum() > 1:
            feedback_rate = (late.sum() - 1) / ((st[late][-1] - st[late][0]) / 1e9)
        current_now = float(log["current_a"][-1]) if st.size else current_now
    m = {
        "detect_after_last_command_ms": trip.get("after_command_ns", math.nan) / 1e6,
        "detect_after_kill_ms": (trip.get("tripped_at_ns", math.nan) - t_kill) / 1e6,
        "safe_state_after_kill_ms": (trip.get("safe_at_ns", math.nan) - t_kill) / 1e6,
        "current_at_detection_a": trip.get("current_a", math.nan),
        "valve_current_now_a": current_now,
        "diagnostics_error_after_kill_ms": ms(t_error, t_kill),
        "feedback_rate_after_safe_state_hz": feedback_rate,
    }
    f: list[str] = []
    limit_ms = 1e3 * TIMEOUT_S + 2 * PERIOD_MS + 0.5
    _check(f, m["detect_after_last_command_ms"] <= limit_ms,
           f"detection {m['detect_after_last_command_ms']:.2f} ms after the last command "
           f"(limit {limit_ms:g} ms)")
    _check(f, m["valve_current_now_a"] == 0.0, "valve current not zero")
    _check(f, m["safe_state_after_kill_ms"] <= 1e3 * (TIMEOUT_S + RAMP_S) + 5 * PERIOD_MS,
           f"0 A {m['safe_state_after_kill_ms']:.1f} ms after the kill (limit timeout + ramp "
           "+ 5 periods)")
    _check(f, not math.isnan(m["diagnostics_error_after_kill_ms"]), "no ERROR diagnostics")
    _check(f, m["feedback_rate_after_safe_state_hz"] >= 500,
           f"the plant stopped reporting ({m['feedback_rate_after_safe_state_hz']:.0f} Hz)")
    return ScenarioResult("controller_killed", f"SIGKILL controller at t={t_fault_s:g} s",
                          f"valve at 0 A within the {1e3 * TIMEOUT_S:g} ms timeout + "
                          f"{1e3 * RAMP_S:g} ms ramp, ERROR, feedback continues", m, tuple(f))


def controller_restarted(work: Path, domain_id: int, t_fault_s: float = 4.0,
                         restart_after_s: float = 0.5, after_s: float = RESTART_OBSERVE_S
                         ) -> ScenarioResult:
    """SIGKILL the controller at ``t_fault_s`` (after the start-up transient), start a new
    controller process ``restart_after_s`` later while plant and ground emulator run on."""
    with running_loop(work, domain_id) as loop:
        time.sleep(t_fault_s)
        t_kill = time.monotonic_ns()
        loop.procs["controller"].popen.kill()
        loop.procs["controller"].popen.wait()
        time.sleep(restart_after_s)
        t_restart = time.monotonic_ns()
        loop.start("controller")
        deadline = time.monotonic() + RESTART_TIMEOUT_S
        first: int | None = None
        while time.monotonic() < deadline:
            with loop.obs.lock:
                first = next((t for t, _ in loop.obs.commands if t > t_restart), None)
            if first is not None and time.monotonic_ns() > first + round(
                    1e9 * max(after_s, RECOVERY_S + ISOLATION_WINDOW_S) + 1e8):
                break
            time.sleep(0.05)
        trip = trip_after(loop.obs, t_kill)
        with loop.obs.lock:
            before = [c for t, c in loop.obs.commands if t < t_kill][-RESTART_COMMANDS:]
        codes = loop.close()
    trip = logged_trip_after(work, t_kill) or trip
    wall_kill = wall_ns(t_kill)
    stalls = loop.platform_stalls
    every, after, wall_first = _restart_commands(work, wall_ns(t_restart), stalls)
    m = {
        "safe_state_after_kill_ms": (trip.get("safe_at_ns", math.nan) - t_kill) / 1e6,
        "first_command_after_start_ms": ms(first, t_restart),
        "first_command_after_restart_a": every[0] if every else math.nan,
        "commands_after_restart": float(len(every)),
        "saturated_fraction_300_before_kill": saturated_fraction(before),
        "saturated_fraction_first_300": saturated_fraction(after[:RESTART_COMMANDS]),
    }
    _platform(m, stalls)
    # after: from RECOVERY_S after the new controller's first command to the end of the
    # watch; reference: the last clean second before the kill, 1 s or more into the run
    first_wall = wall_first or 0
    _restart_windows(work, m, stalls,
                     (first_wall + round(1e9 * RECOVERY_S), first_wall + round(1e9 * after_s)),
                     (wall_kill - round(1e9 * (t_fault_s - 1.0)), wall_kill), ref_last=True)
    f: list[str] = []
    _check(f, m["safe_state_after_kill_ms"] <= 1e3 * (TIMEOUT_S + RAMP_S) + 5 * PERIOD_MS,
           "the valve was not at 0 A within timeout + ramp after the kill")
    _judge_restart(f, m, "controller")
    _check(f, all(c == 0 for c in codes.values()), f"exit codes {codes}")
    return ScenarioResult(
        "controller_restarted", f"SIGKILL controller at t={t_fault_s:g} s, a new controller "
        f"process {restart_after_s:g} s later (plant and ground emulator run on)",
        f"<= {100 * MAX_SATURATED_FRACTION:g} % of its first {RESTART_COMMANDS} commands at "
        f"full scale; isolation over the first {ISOLATION_WINDOW_S:g} s window from "
        f"{RECOVERY_S:g} s after its first command within {ISOLATION_TOLERANCE_PCT:g} points of "
        f"the last {ISOLATION_WINDOW_S:g} s before the kill (windows free of platform stalls)",
        m, tuple(f))


def _controller_rows(loop: Loop, since: int) -> list[tuple[int, int, dict[str, str]]]:
    return loop.obs.diag("controller", since)


def ground_stall(work: Path, domain_id: int, t_fault_s: float = 1.0,
                 stall_s: float = 1.0) -> ScenarioResult:
    """SIGSTOP the ground emulator (sensor silent), SIGCONT it later."""
    with running_loop(work, domain_id) as loop:
        time.sleep(t_fault_s)
        emu = loop.procs["ground_emulator"]
        t_stop = time.monotonic_ns()
        emu.popen.send_signal(signal.SIGSTOP)
        time.sleep(stall_s)
        t_cont = time.monotonic_ns()
        emu.popen.send_signal(signal.SIGCONT)
        time.sleep(1.0)
        # the report of the recovery (diagnostics at most 2 Hz) may still be on its way
        deadline = time.monotonic_ns() + 2_000_000_000
        rows = _controller_rows(loop, t_stop)
        while time.monotonic_ns() < deadline and not any(
                t > t_cont and v.get("ground_fault") == "none" for t, _, v in rows):
            time.sleep(0.05)
            rows = _controller_rows(loop, t_stop)
        wall_stop = time.time_ns() - (time.monotonic_ns() - t_stop)  # stamps are wall time
        wall_cont = wall_stop + (t_cont - t_stop)
        codes = loop.close()
    import numpy as np

    from hydro_iso.nodes.runlog import load_log

    log, _ = load_log(work / "controller.npz")
    stamp, uc = log["stamp_ns"], log["command_v"]
    du = np.abs(np.diff(uc))
    normal = du[stamp[1:] < wall_stop]
    during = du[(stamp[1:] >= wall_stop) & (stamp[1:] < wall_cont)]
    late = np.abs(uc[(stamp > wall_stop + 300_000_000) & (stamp < wall_cont)])
    t_warn = next((t for t, lvl, v in rows if v.get("ground_fault") not in (None, "none")),
                  None)
    t_back = next((t for t, lvl, v in rows if t > t_cont and v.get("ground_fault") == "none"),
                  None)
    m = {
        "warn_after_sigstop_ms": ms(t_warn, t_stop),
        "recovered_after_sigcont_ms": ms(t_back, t_cont),
        "max_command_step_before_fault_v": float(normal.max()) if normal.size else math.nan,
        "max_command_step_during_fault_v": float(during.max()) if during.size else math.nan,
        "max_command_0.3_s_after_fault_v": float(late.max()) if late.size else math.nan,
        "ground_faults": num(rows[-1][2], "ground_faults") if rows else math.nan,
    }
    f: list[str] = []
    _check(f, not math.isnan(m["warn_after_sigstop_ms"]), "no ground fault reported")
    _check(f, not math.isnan(m["recovered_after_sigcont_ms"]), "no recovery reported")
    _check(f, m["max_command_step_during_fault_v"] <= 2 * m["max_command_step_before_fault_v"],
           "the command u_c jumped during the fallback")
    _check(f, m["max_command_0.3_s_after_fault_v"] <= 1e-3,
           "the command u_c did not decay to 0 V (holding position)")
    _check(f, all(c == 0 for c in codes.values()), f"exit codes {codes}")
    return ScenarioResult(
        "ground_stall", f"SIGSTOP ground_emulator at t={t_fault_s:g} s, SIGCONT at "
        f"t={t_fault_s + stall_s:g} s",
        "controller reports the silent sensor (WARN), command fades to 0 V without a jump, "
        "recovers (integrator restarted) when samples return", m, tuple(f))


def ground_frozen(work: Path, domain_id: int, t_fault_s: float = 1.0,
                  frozen_s: float = 1.0) -> ScenarioResult:
    """SIGSTOP the ground emulator and publish its last value with fresh stamps instead."""
    with running_loop(work, domain_id, {"controller": {"ground_frozen_samples": 100}}) as loop:
        time.sleep(t_fault_s)
        emu = loop.procs["ground_emulator"]
        t_stop = time.monotonic_ns()
        emu.popen.send_signal(signal.SIGSTOP)
        end = time.monotonic() + frozen_s
        while time.monotonic() < end:  # a stuck sensor: same value, fresh stamps
            loop.bad_imu.publish(convert.imu_msg(time.time_ns(), 0.123))
            time.sleep(0.001)
        emu.popen.send_signal(signal.SIGCONT)
        time.sleep(0.5)
        rows = _controller_rows(loop, t_stop)
        codes = loop.close()
    t_frozen = next((t for t, lvl, v in rows if v.get("ground_fault") == "frozen"), None)
    m = {"frozen_reported_after_ms": ms(t_frozen, t_stop),
         "ground_faults": num(rows[-1][2], "ground_faults") if rows else math.nan}
    f: list[str] = []
    _check(f, t_frozen is not None, "frozen sensor not reported")
    _check(f, all(c == 0 for c in codes.values()), f"exit codes {codes}")
    return ScenarioResult("ground_frozen", "SIGSTOP ground_emulator, publish a constant "
                          "acceleration with fresh stamps for 1 s",
                          "controller reports a frozen sensor and stops compensating", m,
                          tuple(f))


def plant_killed(work: Path, domain_id: int, t_fault_s: float = 1.0,
                 restart_after_s: float = 1.0, after_s: float = RESTART_OBSERVE_S + 1.0
                 ) -> ScenarioResult:
    """SIGKILL the plant; start a new one ``restart_after_s`` later.  Its isolation after the
    restart is judged against a later window of the same plant process (the killed one's log
    is lost): the last clean second up to ``after_s`` after its first sample, starting 2.2 s
    or more after it (past any start-up transient)."""
    with running_loop(work, domain_id) as loop:
        time.sleep(t_fault_s)
        t_kill = time.monotonic_ns()
        with loop.obs.lock:
            before = [c for _, c in loop.obs.commands][-RESTART_COMMANDS:]
        loop.procs["plant"].popen.kill()
        loop.procs["plant"].popen.wait()
        time.sleep(restart_after_s)
        lost = any(v.get("feedback_lost") == "True"
                   for _, _, v in loop.obs.diag("controller", t_kill))
        t_restart = time.monotonic_ns()
        loop.start("plant")
        deadline = time.monotonic() + RESTART_TIMEOUT_S
        first_fb: int | None = None
        while time.monotonic() < deadline:
            with loop.obs.lock:
                first_fb = next((t for t in loop.obs.feedback if t > t_restart), None)
            if first_fb is not None and time.monotonic_ns() > first_fb + round(
                    1e9 * after_s + 1e8):
                break
            time.sleep(0.05)
        rows = _controller_rows(loop, t_kill)
        plant_diag = loop.obs.latest("plant")
        codes = loop.close()
    t_err = next((t for t, lvl, v in rows if lvl >= 2), None)
    # from the controller's own ERROR (feedback lost) to the restart: samples still queued
    # when the plant died may be processed before it (late on a loaded machine), none after
    samples_during = {v.get("samples") for t, lvl, v in rows
                      if t_err is not None and t_err <= t < t_restart}
    from hydro_iso.nodes.runlog import load_log

    plant_log, _ = load_log(work / "plant.npz")  # the new plant's (the killed one wrote none)
    stamp0 = int(plant_log["stamp_ns"][0]) if plant_log["stamp_ns"].size else 0
    stalls = loop.platform_stalls
    every, after, wall_first = _restart_commands(work, stamp0, stalls)  # answering its samples
    m = {
        "controller_error_after_kill_ms": ms(t_err, t_kill),
        "feedback_lost_reported": float(lost),
        "controller_sample_counts_while_dead": float(len(samples_during)),
        "first_feedback_after_start_ms": ms(first_fb, t_restart),
        "first_command_after_restart_a": every[0] if every else math.nan,
        "saturated_fraction_300_before_kill": saturated_fraction(before),
        "saturated_fraction_first_300": saturated_fraction(after[:RESTART_COMMANDS]),
        "commands_after_restart": float(len(every)),
        "plant_dropped_commands": num(plant_diag, f"bad_messages{contract.VALVE_COMMANDS.name}")
        if f"bad_messages{contract.VALVE_COMMANDS.name}" in plant_diag else 0.0,
    }
    _platform(m, stalls)
    first_wall = wall_first or 0
    _restart_windows(work, m, stalls,
                     (first_wall + round(1e9 * RECOVERY_S), stamp0 + round(1e9 * after_s)),
                     (stamp0 + round(1e9 * 2.2), stamp0 + round(1e9 * after_s)), ref_last=True)
    f: list[str] = []
    _check(f, not math.isnan(m["controller_error_after_kill_ms"]), "no ERROR from controller")
    _check(f, m["feedback_lost_reported"] == 1.0, "feedback loss not reported")
    # the PID runs only on feedback samples: an unchanged sample count while the controller
    # knows the plant is dead proves it did not integrate
    _check(f, m["controller_sample_counts_while_dead"] <= 1, "the PID ran without feedback")
    _judge_restart(f, m, "plant")
    _check(f, codes.get("controller") == 0, f"exit codes {codes}")
    return ScenarioResult(
        "plant_killed", f"SIGKILL plant at t={t_fault_s:g} s, new plant {restart_after_s:g} s "
        "later", "controller reports ERROR, PID frozen (no wind-up); the new plant starts at "
        f"0 A; <= {100 * MAX_SATURATED_FRACTION:g} % of the first {RESTART_COMMANDS} commands "
        f"at full scale; isolation over the first {ISOLATION_WINDOW_S:g} s window from "
        f"{RECOVERY_S:g} s after the first command within {ISOLATION_TOLERANCE_PCT:g} points "
        f"of the last in [2.2, {after_s:g}] s (windows free of platform stalls)", m, tuple(f))


def bad_messages(work: Path, domain_id: int, t_fault_s: float = 1.0,
                 n: int = 300) -> ScenarioResult:
    """Publish NaN / absurd / malformed messages on the loop's topics while it runs.

    Every bad message a node *receives* must be dropped and counted; how many it receives
    depends on its queue (KEEP_LAST 10 for samples, 1 for commands) and on how far its
    executor lags on a loaded machine, so the expected counts are scaled by the share of the
    loop's own traffic the same queues delivered over the burst (from the nodes' logs)."""
    import numpy as np
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from hydro_iso.nodes.runlog import load_log

    with running_loop(work, domain_id) as loop:
        time.sleep(t_fault_s)
        t0 = time.monotonic_ns()
        for i in range(n):
            now = time.time_ns()
            loop.bad_cmd.publish(Float64MultiArray(data=[math.nan] if i % 2 else [1e9]))
            loop.bad_imu.publish(convert.imu_msg(now, math.inf if i % 2 else 1e7))
            js = JointState(name=["actuator"], position=[math.nan])
            js.header.stamp = convert.to_time(now + 10**12)
            loop.bad_js.publish(js if i % 2 else convert.joint_msg(now, "wrong", 0.0, 0.0, 0.0))
            time.sleep(0.002)
        t1 = time.monotonic_ns()
        time.sleep(1.5)
        plant, ctrl = loop.obs.latest("plant"), loop.obs.latest("controller")
        with loop.obs.lock:
            late = [c for t, c in loop.obs.commands if t > t0]
        warn = loop.obs.first_level("controller", 1, t0)
        codes = loop.close()
    w0, w1 = wall_ns(t0), wall_ns(t1)
    samples, answered, reached = delivery(work, w0, w1)
    plant_log, _ = load_log(work / "plant.npz")
    ctrl_log, _ = load_log(work / "controller.npz")
    after = ctrl_log["stamp_ns"] > w0
    currents = plant_log["current_a"][plant_log["stamp_ns"] > w0]
    m = {"sent_per_topic": float(n), "burst_s": (t1 - t0) / 1e9,
         "plant_bad_messages": num(plant, "bad_messages"),
         "controller_bad_messages": num(ctrl, "bad_messages"),
         "loop_samples_during_burst": samples,
         "controller_answered_share": answered, "commands_reaching_plant_share": reached,
         "non_finite_controller_commands": float(
             (~np.isfinite(ctrl_log["current_a"][after])).sum()
             + sum(not math.isfinite(c) for c in late)),
         "max_abs_valve_current_a": float(np.abs(currents).max()) if currents.size
         else math.nan,
         "controller_commands_meanwhile": float(after.sum()),
         "controller_warn_after_ms": ms(warn, t0)}
    f: list[str] = []
    # /valve/commands is KEEP_LAST 1: a command overwritten before the plant takes it is
    # never received; half of what its queue delivers of the controller's own (the bad ones
    # interleave with them at twice the spacing)
    plant_expected = 0.5 * reached * n
    _check(f, m["plant_bad_messages"] >= plant_expected,
           f"plant counted {m['plant_bad_messages']:.0f} bad commands, expected >= "
           f"{plant_expected:.0f} ({100 * reached:.0f} % of the controller's reached it)")
    _check(f, m["non_finite_controller_commands"] == 0, "a NaN got through to the valve")
    _check(f, m["max_abs_valve_current_a"] <= FULL_SCALE_A, "the valve current left its range")
    # at least half the samples answered while the burst and the following 1.5 s ran
    _check(f, m["controller_commands_meanwhile"] > 0.5 * (m["burst_s"] + 1.5) / (1e-3 * PERIOD_MS),
           f"the loop stopped ({m['controller_commands_meanwhile']:.0f} commands)")
    ctrl_expected = 0.9 * answered * 2 * n
    _check(f, m["controller_bad_messages"] >= ctrl_expected,
           f"controller counted {m['controller_bad_messages']:.0f} bad samples, expected >= "
           f"{ctrl_expected:.0f} (it answered {100 * answered:.0f} % of the loop's samples)")
    _check(f, all(c == 0 for c in codes.values()), f"a node crashed: {codes}")
    return ScenarioResult("bad_messages", f"{n} NaN/absurd/malformed messages on each of "
                          "/valve/commands, /ground/imu, /joint_states at 500 Hz",
                          "dropped, counted (every one received: scaled by what the same "
                          "queues delivered of the loop's own), reported; no crash, no NaN or "
                          "out-of-range current at the valve; the loop runs on", m, tuple(f))


FLUSH_INTERVAL_S = 0.5  # the recorder's default --flush-interval
POLL_PERIOD_S = 0.002  # the recorder's take-thread poll period (RecorderConfig)
#: a kill during a flush also loses the chunk being written: measured up to 14 ms beyond the
#: flush interval; allowed: one poll period + 48 ms of chunk writing
LOSS_MARGIN_S = POLL_PERIOD_S + 0.048
_STORED = re.compile(r"(\d+) of (\d+) messages reached the disk")


def recorder_killed(work: Path, domain_id: int, t_fault_s: float = 1.5) -> ScenarioResult:
    """SIGKILL the recorder ``t_fault_s`` after it started recording the running loop, then
    ``bag recover`` the bag; compare what was saved with what was sent, per loop topic."""
    from hydro_iso.bag.recovery import recover

    bag = work / "bag"
    with running_loop(work, domain_id) as loop:
        rec = start_recorder(loop, bag)  # default flush interval (0.5 s)
        time.sleep(t_fault_s)
        t_kill_wall = time.time_ns()
        rec.popen.kill()
        rec.popen.wait()
        time.sleep(1.1)
        codes = loop.close()
    s1 = 1_000_000_000  # plant samples in the second before and after the kill (its log),
    stalls = loop.platform_stalls  # per second the platform ran
    rate_before = _rate(work, t_kill_wall - s1, t_kill_wall, stalls)
    rate_after = _rate(work, t_kill_wall, t_kill_wall + s1, stalls)
    killed_code = codes.pop("recorder", 0)
    finalised = (bag / "metadata.yaml").exists()
    report = recover(bag)
    per_topic = bag_per_topic(bag)
    m: dict[str, float] = {"flush_interval_s": FLUSH_INTERVAL_S,
                           "recovered_messages_total": float(report.messages)}
    worst_s = 0.0
    gaps = 0
    for topic, rate in LOOP_TOPICS.items():
        saved, first, last, topic_gaps = per_topic.get(topic, (0, 0, 0, 0))
        if not saved:
            m[f"{topic}_saved"] = 0.0
            worst_s = math.inf
            continue
        sent = (plant_samples(work, first - 1_000_000, t_kill_wall)
                if topic == contract.JOINT_STATES.name
                else round((t_kill_wall - first) / 1e9 * rate) + 1)
        lost_s = (t_kill_wall - last) / 1e9
        m[f"{topic}_saved"] = float(saved)
        m[f"{topic}_sent"] = float(sent)
        m[f"{topic}_lost"] = float(sent - saved)
        m[f"{topic}_lost_s"] = lost_s
        worst_s = max(worst_s, lost_s)
        gaps += topic_gaps
    m.update({"lost_s_max": worst_s, "sequence_gaps": float(gaps),
              "plant_rate_before_kill_hz": rate_before,
              "plant_rate_after_kill_hz": rate_after})
    _platform(m, stalls)
    limit_s = FLUSH_INTERVAL_S + LOSS_MARGIN_S
    f: list[str] = []
    _check(f, killed_code == -signal.SIGKILL, f"recorder exit {killed_code}, not SIGKILL")
    _check(f, not finalised, "a killed recorder cannot have finalised the bag")
    _check(f, worst_s <= limit_s, f"lost {worst_s:.3f} s of a topic (limit {limit_s:g} s: "
           "flush interval + one poll period)")
    _check(f, gaps == 0, f"{gaps} sequence gaps before the cut")
    # killing a DDS participant makes the others clean up its shared-memory segments: the
    # plant may skip a few tens of samples once (measured 2-5 %), but must keep running
    _check(f, rate_after >= 0.95 * rate_before and rate_after >= 950,
           f"plant rate {rate_after:.1f} Hz after the kill ({rate_before:.1f} Hz before)")
    _check(f, all(c == 0 for c in codes.values()), f"exit codes {codes}")
    return ScenarioResult(
        "recorder_killed", f"SIGKILL the recorder (all topics, --flush-interval "
        f"{FLUSH_INTERVAL_S:g}) {t_fault_s:g} s after it started recording, then bag recover",
        f"at most {FLUSH_INTERVAL_S:g} s + {LOSS_MARGIN_S * 1e3:g} ms (poll period + the chunk "
        "being written) lost per "
        "topic, no gap before the cut, the loop runs on at its rate", m, tuple(f))


def disk_full(work: Path, domain_id: int, t_fault_s: float = 1.0) -> ScenarioResult:
    """Fill the recorder's file system (a 4 MiB tmpfs) ``t_fault_s`` after it started
    recording the running loop; the recorder must report and exit, the loop run on."""
    from hydro_iso.bag.errors import BagWriteError
    from hydro_iso.bag.recovery import recover

    with small_tmpfs(work / "disk") as disk:
        bag = disk / "bag"
        with running_loop(work, domain_id) as loop:
            rec = start_recorder(loop, bag)
            time.sleep(t_fault_s)
            t_fill = time.monotonic_ns()
            fill_disk(disk)
            # the stop is timed from the full disk: filling it (this process, at normal
            # priority, beside the SCHED_FIFO loop) is the harness's time, not the recorder's
            t_full, t_full_wall = time.monotonic_ns(), time.time_ns()
            code = rec.wait(10.0)
            t_exit, t_exit_wall = time.monotonic_ns(), time.time_ns()
            time.sleep(1.1)
            t_error = loop.obs.first_level("recorder", 2, t_full)
            codes = loop.close()
        # samples in the second before the fill and after the exit (logs), per second the
        s1 = 1_000_000_000  # platform ran
        stalls = loop.platform_stalls
        before_w, after_w = (t_full_wall - s1, t_full_wall), (t_exit_wall, t_exit_wall + s1)
        rate_before = _rate(work, *before_w, stalls)
        rate_after = _rate(work, *after_w, stalls)
        commands_after = _rate(work, *after_w, stalls, "controller")
        codes.pop("recorder", None)
        out = rec.output(20_000)
        stored = _STORED.search(out)
        on_disk = int(stored.group(1)) if stored else -1
        written = int(stored.group(2)) if stored else -1
        lost_s = re.search(r"lost \(([\d.]+) s\)", out)
        try:
            recover(bag)
            recover_full = "succeeded"
        except BagWriteError as err:
            recover_full = str(err)
        (disk / "filler").unlink()
        report = recover(bag)
        per_topic = bag_per_topic(bag)
    m = {
        "recorder_exit_code": float(code) if code is not None else math.nan,
        "fill_ms": (t_full - t_fill) / 1e6,
        "time_to_stop_ms": (t_exit - t_full) / 1e6,
        # what the judgement takes: the machine's own stops are not the recorder's
        "time_to_stop_outside_stalls_ms": (
            (t_exit - t_full) - stalled_ns(t_full_wall, t_exit_wall, stalls)) / 1e6,
        "diagnostics_error_after_full_ms": ms(t_error, t_full),
        "messages_written": float(written),
        "messages_on_disk": float(on_disk),
        "messages_lost": float(written - on_disk),
        "seconds_lost": float(lost_s.group(1)) if lost_s else math.nan,
        "recovered_messages": float(report.messages),
        "recovered_joint_states": float(per_topic.get(contract.JOINT_STATES.name,
                                                      (0, 0, 0, 0))[0]),
        "plant_rate_before_hz": rate_before,
        "plant_rate_after_hz": rate_after,
        "commands_in_1_s_after": float(commands_after),
    }
    _platform(m, stalls)
    f: list[str] = []
    _check(f, code == 1, f"recorder exit code {code} (expected 1)")
    _check(f, "ERROR" in out and "storage error" in out and "No space left" in out,
           "no ERROR line naming the full disk in the recorder's output")
    _check(f, "Traceback" not in out, "the recorder crashed with a traceback")
    _check(f, t_error is not None, "no ERROR status from the recorder on /diagnostics")
    _check(f, m["time_to_stop_outside_stalls_ms"] <= 1e3 * (FLUSH_INTERVAL_S + 1.0),
           "the recorder took longer than a flush interval + 1 s to stop (outside platform "
           "stalls)")
    _check(f, "free space" in recover_full, f"recover on the full disk: {recover_full}")
    _check(f, on_disk > 0 and report.messages == on_disk,
           f"recovered {report.messages} messages, the recorder said {on_disk} reached disk")
    _check(f, rate_after >= 0.95 * rate_before and rate_after >= 950,
           f"plant rate {rate_after:.1f} Hz after ({rate_before:.1f} Hz before)")
    _check(f, commands_after >= 990, f"the controller computed {commands_after:.0f} commands per "
           "second (of the platform running) in the second after the recorder's exit")
    _check(f, all(c == 0 for c in codes.values()), f"exit codes {codes}")
    return ScenarioResult(
        "disk_full", f"fill the recorder's 4 MiB tmpfs {t_fault_s:g} s after it started "
        "recording the loop",
        "recorder logs ERROR, publishes an ERROR status, exits 1 saying what reached the disk; "
        "bag recover restores exactly that once there is space; the loop runs on", m, tuple(f))


SCENARIOS: dict[str, Callable[[Path, int], ScenarioResult]] = {
    "controller_stall": controller_stall,
    "controller_killed": controller_killed,
    "controller_restarted": controller_restarted,
    "ground_stall": ground_stall,
    "ground_frozen": ground_frozen,
    "plant_killed": plant_killed,
    "bad_messages": bad_messages,
    "recorder_killed": recorder_killed,
    "disk_full": disk_full,
}
