# mypy: disable-error-code="no-untyped-call"
"""Plant contract checker: run any plant or hardware driver against the hardware-facing topics.

The checker stands in for the controller: it subscribes to ``/joint_states`` and publishes
``/valve/commands`` (one command per feedback sample, labelled with its stamp), and checks

1. types and content: a JointState with the ``actuator`` joint, finite position / velocity /
   effort of plausible magnitude (|stroke| <= ``max_stroke_m``, |force| <= ``max_force_n``),
   increasing stamps;
2. rate: the feedback rate is within ``rate_tolerance`` of ``rate_hz``;
3. command step: with a current step of ``step_current_a`` the steady stroke moves in the sign
   of the current, by ``expected_gain_m_per_a`` within ``gain_tolerance`` (if given);
4. commands stop: the plant keeps publishing feedback, and (``expect_safe_stop``) the stroke
   returns towards its zero-command value within ``stop_s`` (current ramped to zero).

Use :func:`check_plant_contract` with an executor that also spins the plant if it runs in the
same process.  No physics here: the expected gain is the caller's (e.g.
``PlantParams().static_stroke_m_per_a``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rclpy.executors import Executor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hydro_iso import contract
from hydro_iso.nodes import convert, qos, wire


@dataclass(frozen=True)
class ContractConfig:
    """What the checker expects of a plant (SI units; times in seconds)."""

    joint_states_topic: str = contract.JOINT_STATES.name
    commands_topic: str = contract.VALVE_COMMANDS.name
    joint: str = contract.ACTUATOR_JOINT
    rate_hz: float = 1000.0
    rate_tolerance: float = 0.1
    step_current_a: float = 0.002
    expected_gain_m_per_a: float | None = None
    gain_tolerance: float = 0.3
    max_stroke_m: float = 1e-3
    max_velocity_m_s: float = 1.0
    max_force_n: float = 1e6
    settle_s: float = 0.25
    measure_s: float = 0.15
    stop_s: float = 0.4
    expect_safe_stop: bool = True


@dataclass(frozen=True)
class ContractReport:
    """What the checker measured; ``failures`` lists every violated expectation."""

    samples: int
    rate_hz: float
    baseline_stroke_m: float
    step_stroke_m: float
    gain_m_per_a: float
    stopped_stroke_m: float
    rate_after_stop_hz: float
    failures: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        return not self.failures

    def describe(self) -> str:
        head = (f"{self.samples} samples at {self.rate_hz:.1f} Hz; stroke "
                f"{self.baseline_stroke_m:.3g} -> {self.step_stroke_m:.3g} m (gain "
                f"{self.gain_m_per_a:.3g} m/A), after stop "
                f"{self.stopped_stroke_m:.3g} m at {self.rate_after_stop_hz:.1f} Hz")
        return head + "".join(f"\n  FAIL: {f}" for f in self.failures)


class PlantContractChecker(Node):
    """The checker node; phases: wait -> zero -> step -> stop -> done (wall time)."""

    def __init__(self, config: ContractConfig, node_name: str = "plant_contract_checker",
                 **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.config = config
        self._pub = self.create_publisher(Float64MultiArray, config.commands_topic,
                                          qos.command_qos())
        self.create_subscription(JointState, config.joint_states_topic, self._on_sample,
                                 qos.sample_qos(), raw=True)
        self.phase = "wait"
        self._phase_t0 = 0.0
        self._rx: dict[str, list[tuple[float, float]]] = {"zero": [], "step": [], "stop": []}
        self._last_stamp: int | None = None
        self.samples = 0
        self.failures: list[str] = []

    def _fail(self, text: str) -> None:
        if text not in self.failures and len(self.failures) < 20:
            self.failures.append(text)

    def _on_sample(self, msg: bytes) -> None:
        now = time.monotonic()
        cfg = self.config
        try:
            j = wire.joint_values(msg, cfg.joint)
        except convert.ConversionError as err:
            self._fail(f"{cfg.joint_states_topic}: {err}")
            return
        self.samples += 1
        for name, value, limit in (("position", j.position, cfg.max_stroke_m),
                                   ("velocity", j.velocity, cfg.max_velocity_m_s),
                                   ("effort", j.effort, cfg.max_force_n)):
            if not math.isfinite(value) or abs(value) > limit:
                self._fail(f"{name} = {value!r} is not finite or exceeds {limit:g}")
        if self._last_stamp is not None and j.stamp_ns <= self._last_stamp:
            self._fail(f"stamps not increasing ({j.stamp_ns} after {self._last_stamp})")
        self._last_stamp = j.stamp_ns
        if self.phase == "wait":
            self._enter("zero", now)
        elapsed = now - self._phase_t0
        if self.phase == "zero" and elapsed > cfg.settle_s + cfg.measure_s:
            self._enter("step", now)
        elif self.phase == "step" and elapsed > cfg.settle_s + cfg.measure_s:
            self._enter("stop", now)
        elif self.phase == "stop" and elapsed > cfg.stop_s:
            self.phase = "done"
        if self.phase in self._rx:
            self._rx[self.phase].append((now - self._phase_t0, j.position))
        if self.phase in ("zero", "step"):
            current = cfg.step_current_a if self.phase == "step" else 0.0
            self._pub.publish(convert.command_msg(current, j.stamp_ns))

    def _enter(self, phase: str, now: float) -> None:
        self.phase = phase
        self._phase_t0 = now

    @property
    def done(self) -> bool:
        return self.phase == "done"

    def report(self) -> ContractReport:
        cfg = self.config
        failures = list(self.failures)

        def steady(phase: str, start_s: float, end_s: float) -> float:
            vals = [x for t, x in self._rx[phase] if start_s <= t <= end_s]
            return float(np.mean(vals)) if vals else math.nan

        def rate(phase: str) -> float:
            ts = [t for t, _ in self._rx[phase]]
            return (len(ts) - 1) / (ts[-1] - ts[0]) if len(ts) > 2 and ts[-1] > ts[0] else 0.0

        window = (cfg.settle_s, cfg.settle_s + cfg.measure_s)
        base = steady("zero", *window)
        step = steady("step", *window)
        gain = (step - base) / cfg.step_current_a
        stopped = steady("stop", 0.75 * cfg.stop_s, cfg.stop_s)
        if math.isnan(stopped) and self._rx["stop"]:  # a stalled (loaded) host: newest samples
            stopped = float(np.mean([x for _, x in self._rx["stop"][-10:]]))
        r, r_stop = rate("zero"), rate("stop")
        if not self.done:
            failures.append(f"checker did not finish (phase {self.phase}, {self.samples} "
                            "samples)")
        if abs(r - cfg.rate_hz) > cfg.rate_tolerance * cfg.rate_hz:
            failures.append(f"feedback rate {r:.1f} Hz, expected {cfg.rate_hz:g} Hz "
                            f"+- {cfg.rate_tolerance:.0%}")
        if not gain > 0.0:
            failures.append(f"stroke moved by {step - base:.3g} m for +{cfg.step_current_a:g} A "
                            "(expected a positive stroke for a positive current)")
        elif cfg.expected_gain_m_per_a is not None and abs(
                gain / cfg.expected_gain_m_per_a - 1.0) > cfg.gain_tolerance:
            failures.append(f"steady gain {gain:.3g} m/A, expected {cfg.expected_gain_m_per_a:.3g}"
                            f" m/A +- {cfg.gain_tolerance:.0%}")
        if r_stop < 0.5 * cfg.rate_hz:
            failures.append(f"feedback at {r_stop:.1f} Hz after the commands stopped "
                            "(the plant must keep reporting)")
        if cfg.expect_safe_stop and not abs(stopped - base) < 0.5 * abs(step - base):
            failures.append(f"stroke {stopped:.3g} m {cfg.stop_s:g} s after the commands stopped"
                            f" (zero-command stroke {base:.3g} m): current not brought to zero")
        return ContractReport(self.samples, r, base, step, gain, stopped, r_stop,
                              tuple(failures))


def check_plant_contract(executor: Executor, config: ContractConfig | None = None,
                         timeout_s: float = 10.0, **node_kwargs: Any) -> ContractReport:
    """Run the checker on ``executor`` (spun here, with timeouts) and return its report.

    ``node_kwargs`` go to the checker node (e.g. ``context=``).
    """
    checker = PlantContractChecker(config or ContractConfig(), **node_kwargs)
    executor.add_node(checker)
    deadline = time.monotonic() + timeout_s
    try:
        while not checker.done and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        return checker.report()
    finally:
        executor.remove_node(checker)
        checker.destroy_node()
