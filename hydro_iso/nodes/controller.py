# mypy: disable-error-code="no-untyped-call"
"""Controller node: command generator + PID, one core call per message.

Each ``/ground/imu`` sample goes to :meth:`SupervisedController.ground`, each
``/joint_states`` sample to :meth:`SupervisedController.feedback`, whose valve current is
published on ``/valve/commands`` at once, labelled with the stamp of the feedback sample (see
:mod:`.convert`).  The command generator integrates the ground samples on their stamps (in
stamp order, a repeated or skipped sample counted, never drifting):

* realtime: before the PID of feedback sample k, every buffered ground sample stamped at or
  before t_k is integrated (later ones wait for the next feedback sample), so the command is
  that of the ground at t_k (predicted from the state when that sample is late).
* lockstep: waits for the ``/ground/imu`` sample stamped t_k and processes feedback samples
  strictly in stamp order: the calls, and so the numbers, of the offline loop.

Gains change live and bumplessly (``ros2 param set /controller kp 0.5``); values are
validated by :class:`~hydro_iso.core.params.ControllerParams` and an invalid value is refused
with its ParameterError text.  The command-generator settings and the two plant constants it
needs (transducer and valve-driver gains, stroke limit) are read-only.

Faults: the command path and its supervision are one ROS-free object,
:class:`~hydro_iso.core.command.SupervisedController` (the same one ``hydro-iso simulate`` runs
with ``--fault``); this node only passes messages in and publishes what comes out:

* invalid messages (non-finite, absurd, wrong lengths or joint names, stamps more than
  ``max_stamp_skew_s`` from the wall clock) are dropped, counted per topic and reported on
  ``/diagnostics`` (WARN); ground samples are integrated on their stamps: duplicates and
  out-of-order samples are dropped and counted, short gaps filled, long gaps restart the
  command generator from rest (bumpless), late samples get a predicted command;
* ground sensor silent (newest sample older than ``ground_timeout_periods``) or frozen
  (``ground_frozen_samples`` identical values): the command ramps to 0 V over
  ``ground_fade_s``, WARN; the generator restarts when samples return;
* a command out of its physical range (more stroke than ``stroke_limit_m``, or the output at
  its limit for ``pinned_limit_s``): WARN and a bumpless restart of the generator;
* feedback lost (none for ``feedback_timeout_periods``) or resumed after such a gap: the PID is
  reset and the command ramps in from 0 V (no wind-up, a restarted plant is not slammed);
  /diagnostics says ERROR while feedback is missing.  Stale feedback samples are not answered.
"""

from __future__ import annotations

import time
from collections import deque
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray

from hydro_iso import contract
from hydro_iso.core.command import GROUND_QUEUE_DEPTH, SupervisedController, Supervision
from hydro_iso.core.damping import enabled as damping_enabled
from hydro_iso.core.pairing import LockstepController
from hydro_iso.core.params import (
    ControllerNodeParams,
    ControllerParams,
    PlantParams,
    SensorParams,
)
from hydro_iso.core.watchdog import Rejections
from hydro_iso.nodes import convert, qos, wire
from hydro_iso.nodes.guard import DIAG_PERIOD_S, InputGuard
from hydro_iso.nodes.modes import check_mode
from hydro_iso.nodes.params import SchemaNode
from hydro_iso.nodes.runlog import CONTROLLER_COLUMNS, SampleLog
from hydro_iso.nodes.spin import run_node
from hydro_iso.nodes.timing import PeriodStats, quantiles, steady_clock, timing_status


class Controller(InputGuard, SchemaNode):
    """PID controller of the isolator (see the module docstring)."""

    schema_role = "controller"

    def __init__(self, node_name: str = "controller", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.ctrl = self.declare_schema(ControllerParams, on_change=self._on_gains)
        self.sensor = self.declare_schema(SensorParams)
        self.plant_consts = self.declare_schema(PlantParams)
        own = self.declare_schema(ControllerNodeParams)
        self.enabled = own.enabled
        self.mode = check_mode(self.get_name(), own.mode)
        self.log_file = own.log_file
        self.keep_log = bool(self.log_file) or own.keep_log
        self.feedback_timeout_periods = own.feedback_timeout_periods
        self.ground_timeout_periods = own.ground_timeout_periods
        self.ground_frozen_samples = own.ground_frozen_samples
        self.ground_fade_s = own.ground_fade_s
        self.max_stamp_skew_s = own.max_stamp_skew_s
        self.rate_hz = self.ctrl.control_rate_hz
        self.core = SupervisedController(
            self.plant_consts, self.ctrl if self.enabled else None, self.sensor,
            Supervision(self.feedback_timeout_periods, self.ground_timeout_periods,
                        round(self.ground_frozen_samples), self.ground_fade_s))
        lockstep = self.mode == "lockstep"
        self._cmd_pub = self.create_publisher(Float64MultiArray, contract.VALVE_COMMANDS.name,
                                              qos.command_qos(lockstep))
        self._diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS.name,
                                               qos.diagnostics_qos())
        # raw subscriptions and a pre-serialized command (nodes.wire): the same bytes on the
        # wire at a third of rclpy's message-conversion cost
        self.create_subscription(JointState, contract.JOINT_STATES.name, self._on_joint_states,
                                 qos.sample_qos(lockstep), raw=True)
        imu_qos = qos.sample_qos(lockstep)
        if not lockstep:  # every ground sample counts (double integration): a deep queue
            imu_qos.depth = GROUND_QUEUE_DEPTH
        self.create_subscription(Imu, contract.GROUND_IMU.name, self._on_imu, imu_qos,
                                 raw=True)
        # active damping: the machine accelerometer of each feedback sample (by stamp)
        self.damped = self.enabled and damping_enabled(self.ctrl)
        self._macc_by_stamp: dict[int, float] = {}  # realtime: the newest few
        self._macc_last: float | None = None  # realtime: the newest, if the sample's is late
        if self.damped:
            self.create_subscription(Imu, contract.MACHINE_IMU.name, self._on_machine_imu,
                                     qos.sample_qos(lockstep), raw=True)
        self.log = SampleLog(CONTROLLER_COLUMNS)
        # lockstep: which sample is answered when (with damping: once its machine sample is in)
        self.lockstep = LockstepController(machine=self.damped)
        self._last_stamp: int | None = None
        self.samples = 0
        self.saturations = 0
        self.rejected = Rejections()
        self._compute_us: deque[float] = deque(maxlen=1000)
        self.stats = PeriodStats(round(1e9 / self.rate_hz))
        self._closed = False
        self._diag_due = False
        self._diag_last = 0.0
        if self.mode == "lockstep":
            self.create_timer(DIAG_PERIOD_S, self._publish_diagnostics, clock=steady_clock())
        else:
            self.create_timer(0.005, self._supervise, clock=steady_clock())
        self.get_logger().info(f"{self.mode}: {'PID' if self.enabled else 'passive (0 A)'} at "
                               f"{self.rate_hz:g} Hz")

    @property
    def step(self) -> SupervisedController:
        """The core controller (command path, PID, supervision)."""
        return self.core

    # -- parameters ---------------------------------------------------------------------------

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """The schema's validation, and active damping switched on or off only at start-up
        (the /machine/imu subscription and the lockstep handshake depend on it)."""
        result = super()._on_set_parameters(params)
        damped = getattr(self, "damped", None)  # None while the parameters are declared
        if not result.successful or damped is None or not self.enabled:
            return result
        new = self._candidates(params).get(ControllerParams)
        if new is not None and damping_enabled(new) != damped:
            return SetParametersResult(successful=False, reason=(
                "damping_gain_v_per_m_s2: active damping is switched "
                f"{'off' if damped else 'on'} only at start-up (it needs /machine/imu); "
                "restart the controller with the gain in its parameter file"))
        return result

    def _on_gains(self, new: ControllerParams) -> None:
        self.ctrl = new
        self.core.set_params(new)
        self.get_logger().info("controller parameters changed (bumpless)")

    # -- samples ------------------------------------------------------------------------------

    def _skewed(self, stamp_ns: int) -> str:
        """Realtime: why ``stamp_ns`` is implausibly far from the wall clock ('' = fine)."""
        if self.mode != "realtime" or self.max_stamp_skew_s <= 0:
            return ""
        skew = (stamp_ns - time.time_ns()) * 1e-9
        if abs(skew) > self.max_stamp_skew_s:
            return (f"stamp {skew:+.3f} s from the wall clock (limit "
                    f"{self.max_stamp_skew_s:g} s)")
        return ""

    def _imu_sample(self, topic: str, msg: bytes) -> tuple[int, float] | None:
        """(stamp [ns], acceleration [m/s^2]) of an Imu message, or None (counted, dropped)."""
        try:
            return wire.imu_accel(msg)
        except convert.ConversionError as err:
            self._reject(topic, str(err))
            return None

    def _on_imu(self, msg: bytes) -> None:
        topic = contract.GROUND_IMU.name
        sample = self._imu_sample(topic, msg)
        if sample is None:
            return
        stamp, accel = sample
        if self.mode == "lockstep":
            self.lockstep.ground(stamp, accel)
            self._drain()
            return
        skew = self._skewed(stamp)
        if skew:
            self._reject(topic, skew)
            return
        why = self.core.ground(stamp, accel)
        if why:
            self._reject(topic, why)
        if self.core.events:
            self._log_events()

    def _on_machine_imu(self, msg: bytes) -> None:
        sample = self._imu_sample(contract.MACHINE_IMU.name, msg)
        if sample is None:
            return
        stamp, accel = sample
        if self.mode == "lockstep":
            self.lockstep.machine(stamp, accel)
            self._drain()
            return
        self._macc_by_stamp[stamp] = accel
        self._macc_last = accel
        if len(self._macc_by_stamp) > 16:  # realtime: keep the newest few
            del self._macc_by_stamp[min(self._macc_by_stamp)]

    def _on_joint_states(self, msg: bytes) -> None:
        topic = contract.JOINT_STATES.name
        try:
            j = wire.joint_values(msg, contract.ACTUATOR_JOINT)
        except convert.ConversionError as err:
            self._reject(topic, str(err))
            return
        if self.mode == "lockstep":
            if self.lockstep.feedback(j.stamp_ns, j.position):
                self._drain()
            return
        skew = self._skewed(j.stamp_ns)
        if skew:
            self._reject(topic, skew)
            return
        if self._last_stamp is not None and j.stamp_ns <= self._last_stamp:
            self._reject(topic, "stamp not after the previous sample (repeated or old)")
            return
        t0 = time.perf_counter_ns()
        now = time.time_ns()
        # wakeup: callback start (wall clock) - the sample's stamp (the plant's deadline)
        self.stats.add(now, j.stamp_ns)
        # active damping: the machine acceleration of this sample (not there yet: the newest)
        macc = self._macc_by_stamp.pop(j.stamp_ns, self._macc_last) if self.damped else None
        current = self.core.feedback(j.stamp_ns, j.position, now, macc)
        if current is None:
            self._reject(topic, f"stale sample ({(now - j.stamp_ns) / 1e6:.0f} ms old)")
        else:
            self._publish_command(j.stamp_ns, current, t0)
        if self.core.events:
            self._log_events()
        self._diagnostics_slack()  # the command is out: ~1 ms until the next sample

    def _log_events(self) -> None:
        log = self.get_logger()
        for level, text in self.core.drain_events():
            self._diag_due = True
            if level == "error":
                log.error(text)
            elif level == "warn":
                log.warning(text)
            else:
                log.info(text)

    def _supervise(self) -> None:
        """Realtime timer: feedback lost?  Diagnostics at 1 Hz, and at once (at most 2 Hz)
        on a state change."""
        self.core.check(time.time_ns())
        if self.core.events:
            self._log_events()
        self._diagnostics_due(slack=not self.core.feedback_sup.lost and self.samples > 0)

    def _drain(self) -> None:
        """Lockstep: process pending feedback samples in stamp order while their ground
        sample is there (the calls of the offline loop, in its order)."""
        for stamp, accel, stroke, macc in self.lockstep.ready():
            t0 = time.perf_counter_ns()
            self.core.ground(stamp, accel)
            current = self.core.feedback(stamp, stroke, stamp, macc)
            self.core.drain_events()  # lockstep: no faults to report (the offline sequence)
            self._publish_command(stamp, 0.0 if current is None else current, t0)

    def _publish_command(self, stamp_ns: int, current: float, t0: int) -> None:
        """Publish the command answering feedback sample ``stamp_ns`` at once."""
        self._cmd_pub.publish(wire.command_bytes(current, stamp_ns))
        dt = time.perf_counter_ns() - t0
        self.stats.add_compute(dt)
        core = self.core
        saturated = core.saturated
        self.saturations += saturated
        self._last_stamp = stamp_ns
        self.samples += 1
        self._compute_us.append(dt / 1e3)
        if self.keep_log:  # else nothing per sample is kept (long runs)
            self.log.append(stamp_ns, core.command_v, core.feedback_v, core.output_v, current,
                            float(saturated), dt)

    # -- diagnostics / shutdown ---------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        self._diag_last = time.monotonic()
        snap = self.stats.snapshot()
        comp = np.array(self._compute_us) if self._compute_us else np.zeros(1)
        core = self.core
        counts = core.counts
        path = core.path
        fsup = core.feedback_sup
        extra = {
            "mode": self.mode, "enabled": str(self.enabled), "samples": str(self.samples),
            "saturations": str(self.saturations), "stale_ground_samples": str(counts.late),
            "bad_messages": str(self.bad_messages),
            **{f"bad_messages{topic}": str(n) for topic, n in self.rejected.counts.items()},
            "last_bad_message": self.rejected.last_reason,
            "feedback_lost": str(fsup.lost), "feedback_losses": str(fsup.losses),
            "ground_fault": path.fault or "none",
            "ground_faults": str(path.faults),
            "reinitialisations": str(counts.reinitialisations),
            "ground_duplicates": str(counts.duplicates),
            "ground_out_of_order": str(counts.out_of_order),
            "ground_lost": str(counts.lost), "ground_filled": str(counts.filled),
            "ground_late": str(counts.late), "ground_held": str(counts.held),
            "command_restarts": str(counts.restarts),
            "command_range_restarts": str(counts.range_restarts),
            "stale_feedback": str(counts.stale_feedback),
            **dict(zip(("compute_p50_us", "compute_p99_us", "compute_max_us"),
                       (f"{v:.1f}" for v in quantiles(comp, (50.0, 99.0, 100.0))),
                       strict=True)),
        }
        status = timing_status(f"{self.get_name()}: PID controller", "controller", snap,
                               self.rate_hz, extra)
        if self.mode == "lockstep" or self.samples == 0:
            status.level = status.OK
            status.message = f"{self.mode}, {self.samples} samples"
        new_bad = self.rejected.new_since_report()
        if fsup.lost:
            status.level = status.ERROR
            status.message = "no feedback on /joint_states: PID reset, not commanding"
        elif path.fault:
            status.level = max(status.level, status.WARN)
            status.message = (f"ground sensor {path.fault}: not compensating, command "
                              "ramped to 0 V")
        elif new_bad:
            status.level = max(status.level, status.WARN)
            status.message = f"{new_bad} invalid messages dropped ({self.rejected.last_reason})"
        if self.saturations:
            status.values.append(KeyValue(key="health", value="saturating"))
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    @property
    def finished(self) -> bool:
        return False

    def close(self) -> None:
        """Write the per-sample log (if ``log_file`` is set); safe to call twice."""
        if self._closed:
            return
        self._closed = True
        if self.log_file:
            self.log.save(self.log_file, {"node": self.get_name(), "mode": self.mode,
                                          "rate_hz": self.rate_hz})


def main(args: list[str] | None = None) -> int:
    """Console script ``hydro_iso_controller`` (``ros2 run hydro_iso controller``)."""
    return run_node(Controller, args)


if __name__ == "__main__":
    raise SystemExit(main())
