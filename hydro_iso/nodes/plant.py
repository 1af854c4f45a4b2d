# mypy: disable-error-code="no-untyped-call"
"""Plant node: the actuator and the machine, the loop's clock.

Per sample k it reports the core plant's output at t_k on ``/joint_states`` (stroke, stroke
velocity, piston force), ``/actuator/pressure_a|b``, ``/sim/machine`` and ``/machine/imu``
(the emulated machine accelerometer, :class:`~hydro_iso.core.damping.MachineAccelParams`), and
advances the core plant from t_k to t_k+1 with the valve current latched at t_k (the newest
command: the one computed from sample k-1, i.e. one sample of computation delay) and the ground
sampled at t_k and t_k+1 (cubic Hermite interpolant of displacement and velocity), taken from
``/sim/ground``.  Which command and which ground samples a step takes is decided by the
ROS-free units of :mod:`hydro_iso.core.pairing`; this node moves messages in and out.

* realtime: a deadline thread (:class:`~hydro_iso.nodes.timing.DeadlineLoop`) runs the
  samples at ``rate_hz`` on absolute deadlines of the steady clock.  Commands are latched by a
  :class:`~hydro_iso.core.watchdog.CommandHold`: the newest command is held (as a DAC
  does) until it is older than ``watchdog_timeout_s``, then the current ramps to zero over
  ``watchdog_ramp_s`` (defaults from the physics: docs/faults.md, "Why 0.1 s and 0.05 s").
  The first command after the start, a trip or a deactivation is approached from the safe
  state (bumpless); labelled commands that answer no sample of this run, duplicates and
  out-of-order ones are dropped, a late command that is the newest is applied.
  The loop starts when a ground sample is there (``ground_input = sim``), a
  ``/valve/commands`` writer and ``min_subscribers`` readers of ``/joint_states`` are
  matched, plus ``start_delay_s`` (or after ``start_timeout_s`` in any case): the controller
  must see the ground motion from its start, or its double integrator begins with a velocity
  error and drifts.
* lockstep: publishes ``/clock``; it advances k -> k+1 only when the ground sample stamped
  t_k+1 and the command answering sample k-1 (by its stamp label) have arrived.  The run then
  equals the offline :func:`~hydro_iso.core.loop.simulate` sample for sample.

``stop_at_duration`` ends the node after ``duration_s``; ``log_file`` receives the per-sample
log (:data:`~hydro_iso.nodes.runlog.PLANT_COLUMNS`) at exit.

Lifecycle (a managed node, as a hardware driver should be; ``/plant/change_state``,
``/plant/get_state``):

* unconfigured: parameters declared, nothing else; valve 0 A.
* configure: creates the model, publishers and subscriptions (no sample yet).
* activate: the loop starts (once the peers are there, see above) or resumes; commands are
  applied.
* deactivate: the valve ramps to 0 A (as the watchdog does), commands are ignored and no sample
  is published (the controller sees its feedback stop and freezes); the emulated physics keeps
  running, as a real machine would.
* cleanup: the loop stops, publishers and subscriptions are destroyed.  shutdown: the same.

``autostart`` (default true) configures and activates at start-up, so ``ros2 run`` and
``hydro-iso run`` behave as before.

Faults: invalid messages (non-finite or absurd values, wrong lengths or joint names, ground
stamps not after the previous one or more than ``max_stamp_skew_s`` from the wall clock) are
dropped and counted per topic; commands beyond the valve's full scale are clamped (counted);
/diagnostics says ERROR while the watchdog holds the valve at zero, WARN after dropped
messages, and is published at once when the watchdog state changes.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.duration import Duration
from rclpy.lifecycle import State, TransitionCallbackReturn
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu, JointState
from std_msgs.msg import Float64MultiArray

from hydro_iso import contract
from hydro_iso.core.command import sample_stamp_ns
from hydro_iso.core.control import Accelerometer
from hydro_iso.core.damping import MachineAccelParams, machine_accel
from hydro_iso.core.pairing import (
    LockstepPlant,
    PlantStepper,
    RecorderPacing,
    StampedGround,
    Stepped,
)
from hydro_iso.core.params import LoopParams, PlantNodeParams, PlantParams, check_rate
from hydro_iso.core.plant import GROUND_AT_REST, GroundSample, PlantOutput, PlantState, make_plant
from hydro_iso.core.watchdog import CommandHold, Rejections
from hydro_iso.nodes import convert, qos, wire
from hydro_iso.nodes.guard import InputGuard
from hydro_iso.nodes.modes import check_mode
from hydro_iso.nodes.params import NodeParameterError, SchemaLifecycleNode
from hydro_iso.nodes.runlog import PLANT_COLUMNS, SampleLog
from hydro_iso.nodes.spin import run_node
from hydro_iso.nodes.timing import (
    DeadlineLoop,
    PeriodStats,
    quantiles,
    steady_clock,
    timing_status,
    wall_offset_ns,
)

ACK_TIMEOUT_S = 3.0  # at exit: longest wait for lagging reliable readers (e.g. a recorder)
# realtime: the history holds only a few samples, so a lagging reader has little to fetch; a
# reader that was killed stays matched until its lease expires and would be waited for in full
REALTIME_ACK_TIMEOUT_S = 0.3
# lockstep with a recorder (its /recorder/progress): steps allowed ahead of the newest /clock it
# has written.  8 messages per step, so 50 steps stay below Fast DDS's shared-memory port
# (512 messages) and far below the writers' history (qos.LOCKSTEP_DEPTH = 1000); at ~2500
# steps/s it is 20 ms, ten of the recorder's 2 ms polls.
RECORDER_WINDOW_STEPS = 50
RECORDER_STALL_S = 5.0  # no progress this long while paced: warn and stop pacing


class PlantNode(InputGuard, SchemaLifecycleNode):
    """The emulated actuator (see the module docstring)."""

    schema_role = "plant"

    def __init__(self, node_name: str = "plant", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.params = self.declare_schema(PlantParams)
        self.loop_params = self.declare_schema(LoopParams)
        # the emulated machine accelerometer (/machine/imu, for active damping)
        self.machine_sensor = self.declare_schema(MachineAccelParams)
        own = self.declare_schema(PlantNodeParams)
        name = self.get_name()
        self.kind = own.plant
        self.mode = check_mode(name, own.mode)
        self.ground_input = own.ground_input
        self.stop_at_duration = own.stop_at_duration
        self.log_file = own.log_file
        self.keep_log = bool(self.log_file) or own.keep_log
        self.timeout_s = own.watchdog_timeout_s
        self.ramp_s = own.watchdog_ramp_s
        self.start_timeout_s = own.start_timeout_s
        min_subscribers = own.min_subscribers
        self.start_delay_s = own.start_delay_s
        self.spin_ns = round(1e3 * own.spin_wait_us)
        self.max_stamp_skew_s = own.max_stamp_skew_s
        autostart = own.autostart
        try:
            check_rate(self.loop_params.rate_hz, self.params)
        except ValueError as err:
            raise NodeParameterError(f"{name}: {err}") from err
        self.rate_hz = self.loop_params.rate_hz
        self.dt_s = 1.0 / self.rate_hz
        self.period_ns = round(1e9 / self.rate_hz)
        self.n_samples = (round(self.loop_params.duration_s * self.rate_hz)
                          if self.stop_at_duration else math.inf)
        self._diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS.name,
                                               qos.diagnostics_qos())
        self.timeout_periods = self.timeout_s * self.rate_hz
        self.hold = CommandHold(self.period_ns, self.timeout_periods, self.ramp_s,
                                self.params.valve_max_current_a)
        self.hold.disable()
        self.rejected = Rejections()
        self.log = SampleLog(PLANT_COLUMNS)
        self.stats = PeriodStats(self.period_ns, window=round(self.rate_hz),
                                keep_all=self.keep_log)
        self.commands = 0
        self.ground_on_time = 0  # realtime: samples whose ground had the sample's own stamp
        self.non_finite_states = 0
        self.samples_done = 0
        self.stepper: PlantStepper | None = None  # the model and its state (configure)
        self.lockstep: LockstepPlant | None = None
        self.lifecycle = "unconfigured"
        self.active = False
        self._done = False
        self._closed = False
        self._loop: DeadlineLoop | None = None
        self._lockstep_t0: float | None = None
        self._latency_ns: dict[int, int] = {}  # row -> e2e latency [ns]
        self._latency_lock = threading.Lock()
        self._latency_window: deque[float] = deque(maxlen=round(self.rate_hz))
        self._tripped_reported = False
        self._diag_due = False
        self._entities: list[Any] = []
        self._diag_last = 0.0
        self.create_timer(0.01, self._supervise, clock=steady_clock())
        self.get_logger().info(f"{self.mode}: {self.kind} plant at {self.rate_hz:g} Hz")
        own_readers = 1 + (self.mode == "realtime" and self.ground_input == "sim")
        self.min_subscribers = own_readers if min_subscribers < 0 else min_subscribers
        if autostart:
            self.trigger_configure()
            self.trigger_activate()
            if not self.active:
                raise NodeParameterError(f"{name}: autostart failed ({self.lifecycle})")

    @property
    def k(self) -> int:
        """The sample the plant is at (-1: not started)."""
        return -1 if self.stepper is None else self.stepper.k

    @property
    def out(self) -> PlantOutput | None:
        """The plant's output at sample :attr:`k`."""
        return None if self.stepper is None else self.stepper.output

    @property
    def state(self) -> PlantState | None:
        return None if self.stepper is None else self.stepper.state

    # -- lifecycle ----------------------------------------------------------------------------

    def on_configure(self, state: State) -> TransitionCallbackReturn:
        """Model, publishers, subscriptions; the loop starts at activation."""
        self._configure()
        self.lifecycle = "inactive"
        self._diag_due = True
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: State) -> TransitionCallbackReturn:
        """Apply commands (and start the loop once the peers are there)."""
        self.hold.enable()
        self.active = True
        self.lifecycle = "active"
        if self._loop is None and self._lockstep_t0 is None:
            self._created = time.monotonic()
            self._start_timer.reset()
        elif self.mode == "lockstep":
            self._advance()
        self._diag_due = True
        self.get_logger().info("active: applying valve commands")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: State) -> TransitionCallbackReturn:
        """Valve to 0 A (ramped), commands ignored, no samples published."""
        self.active = False
        self.hold.disable()
        self.lifecycle = "inactive"
        self._diag_due = True
        self.get_logger().info("inactive: valve ramped to 0 A, commands ignored")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: State) -> TransitionCallbackReturn:
        """Stop the loop and destroy publishers and subscriptions."""
        self._teardown()
        self.lifecycle = "unconfigured"
        self._diag_due = True
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: State) -> TransitionCallbackReturn:
        self.active = False
        self.hold.disable()
        self._stop_loop()
        self.lifecycle = "finalized"
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: State) -> TransitionCallbackReturn:
        self.active = False
        self.hold.disable()
        self._stop_loop()
        self.lifecycle = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def _configure(self) -> None:
        self.plant = make_plant(self.kind, self.params, self.dt_s,  # type: ignore[arg-type]
                                round(self.loop_params.substeps))
        lockstep = self.mode == "lockstep"
        sq = qos.sample_qos(lockstep)
        self._js_pub = self.create_publisher(JointState, contract.JOINT_STATES.name, sq)
        self._pa_pub = self.create_publisher(FluidPressure, contract.PRESSURE_A.name, sq)
        self._pb_pub = self.create_publisher(FluidPressure, contract.PRESSURE_B.name, sq)
        self._machine_pub = self.create_publisher(JointState, contract.SIM_MACHINE.name, sq)
        self._macc_pub = self.create_publisher(Imu, contract.MACHINE_IMU.name, sq)
        self._macc = Accelerometer(self.machine_sensor.sensor(), self.dt_s)
        self._clock_pub = (self.create_publisher(Clock, "/clock", qos.clock_qos())
                           if lockstep else None)
        # raw subscriptions and pre-serialized publishing (nodes.wire): the same bytes on the
        # wire at a third of rclpy's message-conversion cost
        self._cmd_sub = self.create_subscription(
            Float64MultiArray, contract.VALVE_COMMANDS.name, self._on_command,
            qos.command_qos(lockstep), raw=True)
        self._ground_sub = self.create_subscription(
            JointState, contract.SIM_GROUND.name, self._on_ground, sq, raw=True)
        # sample state (owned by the deadline thread in realtime, the executor in lockstep)
        if lockstep:
            self.lockstep = LockstepPlant(self.plant, self.rate_hz, self.ground_input == "sim",
                                          RECORDER_WINDOW_STEPS,
                                          RecorderPacing(RECORDER_STALL_S))
            self.stepper = self.lockstep.stepper
        else:
            self.stepper = PlantStepper(self.plant)
        self._held_a = 0.0
        # inputs
        self.ground_in = StampedGround()  # realtime
        self._stamp0_ns: int | None = None  # realtime: stamp of sample 0
        self._offset_ns = wall_offset_ns()
        self._created = time.monotonic()
        self._ready_since: float | None = None
        self._start_timer = self.create_timer(0.02, self._maybe_start, clock=steady_clock(),
                                              autostart=False)
        self._entities = [self._js_pub, self._pa_pub, self._pb_pub, self._machine_pub,
                          self._macc_pub, self._clock_pub, self._cmd_sub, self._ground_sub,
                          self._start_timer]
        # lockstep: flow control with a recorder (contract.RECORDER_PROGRESS)
        if lockstep:
            self._progress_sub = self.create_subscription(
                Clock, contract.RECORDER_PROGRESS.name, self._on_recorder_progress,
                qos.command_qos(), raw=True)
            self._entities.append(self._progress_sub)

    def _stop_loop(self) -> None:
        if self._loop is not None:
            self._loop.stop()
        self.hold.force_zero()

    def _teardown(self) -> None:
        self.active = False
        self.hold.disable()
        self._stop_loop()
        self._loop = None
        self._lockstep_t0 = None
        for entity in self._entities:
            if entity is None:
                continue
            if hasattr(entity, "cancel"):
                entity.cancel()
                self.destroy_timer(entity)
            elif hasattr(entity, "publish"):
                self.destroy_publisher(entity)
            else:
                self.destroy_subscription(entity)
        self._entities = []

    # -- inputs -------------------------------------------------------------------------------

    def _on_command(self, msg: bytes) -> None:
        now = time.perf_counter_ns()
        try:
            cmd = wire.command_value(msg)
        except convert.ConversionError as err:
            self._reject(contract.VALVE_COMMANDS.name, str(err))
            return
        if self.mode == "lockstep":
            self.commands += 1
            if cmd.answers_stamp_ns is None:
                self._reject(contract.VALVE_COMMANDS.name, "lockstep: no stamp label")
                return
            assert self.lockstep is not None
            self.lockstep.command(cmd.answers_stamp_ns, cmd.current_a)
            self._advance()
            return
        dropped = self.hold.command(cmd.current_a, now, cmd.answers_stamp_ns)
        if dropped:
            self._reject(contract.VALVE_COMMANDS.name, dropped)
            return
        self.commands += 1
        loop, stamp0 = self._loop, self._stamp0_ns
        if cmd.answers_stamp_ns is not None and loop is not None and stamp0 is not None:
            row, rest = divmod(cmd.answers_stamp_ns - stamp0, self.period_ns)
            if rest == 0 and row >= 0:  # a sample of this run: latency from its deadline
                latency = now - (loop.t0_ns + row * self.period_ns)
                with self._latency_lock:
                    if self.keep_log:  # kept per sample only for the log
                        self._latency_ns.setdefault(row, latency)
                self._latency_window.append(latency / 1e3)
        self._diagnostics_slack()  # the sample's command is in: ~1 ms until the next

    def _on_ground(self, msg: bytes) -> None:
        if self.ground_input == "none":
            return
        topic = contract.SIM_GROUND.name
        try:
            stamp, g = wire.ground_sample(msg)
        except convert.ConversionError as err:
            self._reject(topic, str(err))
            return
        if self.mode == "realtime":
            skew = (stamp - time.time_ns()) * 1e-9
            if self.max_stamp_skew_s > 0 and abs(skew) > self.max_stamp_skew_s:
                self._reject(topic, f"stamp {skew:+.3f} s from the wall clock")
                return
            why = self.ground_in.push(stamp, g)
            if why:
                self._reject(topic, why)
        else:
            assert self.lockstep is not None
            self.lockstep.ground(stamp, g)
            self._advance()

    # -- start --------------------------------------------------------------------------------

    def _peers_ready(self) -> bool:
        # matched endpoints, not just the graph: a command writer known to the graph but not
        # yet matched would leave the loop open at the start (and the PID winds up)
        commands = self._cmd_sub.get_publisher_count() > 0
        listeners = self._js_pub.get_subscription_count() >= self.min_subscribers
        if self.mode == "lockstep":
            # a recorder must be matched before the first step: the steps come faster than
            # its discovery, and a late joiner only gets the history depth
            ground = (self.ground_input == "none"
                      or self.count_publishers(self._ground_sub.topic_name) > 0)
            return commands and ground and listeners
        ground = self.ground_input == "none" or self.ground_in.newest is not None
        waited = time.monotonic() - self._created
        if waited > self.start_timeout_s:
            return ground
        return ground and commands and listeners

    def _maybe_start(self) -> None:
        if not self._peers_ready():
            return
        now = time.monotonic()
        if self._ready_since is None:
            self._ready_since = now
        if now - self._ready_since < self.start_delay_s:
            return
        self._start_timer.cancel()
        if self.mode == "lockstep":
            assert self._clock_pub is not None
            self._lockstep_t0 = time.monotonic()
            self._clock_pub.publish(wire.clock_bytes(sample_stamp_ns(0, self.rate_hz)))
            self._advance()
        else:
            self._loop = DeadlineLoop(self.period_ns, self._tick, stats=self.stats,
                                      spin_ns=self.spin_ns, name="plant-loop")
            self._loop.start()
        self.get_logger().info("loop started")

    # -- one sample ---------------------------------------------------------------------------

    def _publish_output(self, stamp_ns: int, out: PlantOutput) -> None:
        # the machine accelerometer first: with active damping the controller answers the
        # /joint_states sample once it has both
        self._macc_pub.publish(wire.imu_bytes(
            stamp_ns, self._macc.update(machine_accel(self.params, out)),
            contract.MACHINE_FRAME))
        self._js_pub.publish(wire.actuator_bytes(stamp_ns, out))
        self._pa_pub.publish(wire.pressure_bytes(stamp_ns, out.pressure_a_pa, "chamber_a"))
        self._pb_pub.publish(wire.pressure_bytes(stamp_ns, out.pressure_b_pa, "chamber_b"))
        self._machine_pub.publish(wire.machine_bytes(stamp_ns, out))

    def _log_row(self, k: int, stamp_ns: int, g: GroundSample, current_a: float,
                 out: PlantOutput, lateness_ns: float) -> None:
        self.samples_done += 1
        if not self.keep_log:  # nothing per sample is kept (long runs)
            return
        self.log.append(stamp_ns, k * self.dt_s, g.x_m, g.v_m_s, g.a_m_s2, current_a,
                        out.stroke_m, out.stroke_velocity_m_s, out.force_n, out.pressure_a_pa,
                        out.pressure_b_pa, out.x_machine_m, out.v_machine_m_s,
                        float(out.at_end_stop), lateness_ns, math.nan)

    def _ground_for(self, stamp_ns: int) -> GroundSample:
        """Realtime: the newest ground sample stamped at or before ``stamp_ns``."""
        g, on_time = self.ground_in.at(stamp_ns)
        if g is not None:
            self.ground_on_time += on_time
            return g
        assert self.stepper is not None
        return self.stepper.ground if self.k >= 0 else (self.ground_in.newest or GROUND_AT_REST)

    def _tick(self, k: int, deadline_ns: int) -> bool:
        """Realtime sample k (deadline on the steady clock): advance, report, latch."""
        stamp = deadline_ns + self._offset_ns
        g = self._ground_for(stamp) if self.ground_input == "sim" else GROUND_AT_REST
        st = self.stepper
        assert st is not None
        if st.k < 0:
            out = st.start(k, g)
        else:
            if not st.advance(k, self._held_a, g):
                # cannot happen with validated inputs; never let a NaN into the state
                self.non_finite_states += 1
                self.hold.disable()
            assert st.output is not None
            out = st.output
        if self._stamp0_ns is None:  # before the first publish: commands answering it count
            self._stamp0_ns = stamp - k * self.period_ns
            self.hold.start_run(self._stamp0_ns)
        if self.active:
            self._publish_output(stamp, out)
        self._held_a = self.hold.latch(time.perf_counter_ns())
        if self.hold.tripped != self._tripped_reported:
            self._tripped_reported = self.hold.tripped
            self._diag_due = True
        self._log_row(k, stamp, g, self._held_a, out, time.perf_counter_ns() - deadline_ns)
        if self.samples_done >= self.n_samples:
            self._done = True
            return False
        return True

    def _advance(self) -> None:
        """Lockstep: take every step whose inputs are there (:class:`LockstepPlant`)."""
        seq = self.lockstep
        assert seq is not None
        while not self._done and self._lockstep_t0 is not None and self.active:
            step = seq.advance()
            if isinstance(step, str):
                return  # resumed by the input it waits for
            if isinstance(step, Stepped):
                self.non_finite_states += not step.finite
                self._log_row(step.k, sample_stamp_ns(step.k, self.rate_hz), step.ground,
                              step.current_a, step.before, 0.0)
                self._held_a = step.current_a
                if self.samples_done >= self.n_samples:
                    self._done = True
                    return
            self._report_lockstep()

    def _on_recorder_progress(self, msg: bytes) -> None:
        try:
            recorded_ns = wire.clock_ns(msg)
        except convert.ConversionError as err:
            self._reject(contract.RECORDER_PROGRESS.name, str(err))
            return
        assert self.lockstep is not None
        self.lockstep.recorded(recorded_ns)
        self._advance()

    def _check_recorder(self) -> None:
        """Timer (lockstep): pace to a recorder while one publishes its progress; give up
        pacing (and say so) if it stops progressing for RECORDER_STALL_S."""
        assert self.lockstep is not None
        pacing = self.lockstep.pacing
        paced = self._progress_sub.get_publisher_count() > 0
        resume = False
        if pacing.matched(paced):
            resume = not paced
            self.get_logger().info("lockstep: paced by the recorder's progress" if paced
                                   else "lockstep: no recorder progress, not paced")
        if pacing.check_stall():
            resume = True
            self.get_logger().warning(
                f"lockstep: the recorder made no progress for {RECORDER_STALL_S:g} s; "
                "continuing unpaced (it may lose messages)")
        if resume:
            self._advance()

    def _report_lockstep(self) -> None:
        assert self._clock_pub is not None and self.stepper is not None
        out = self.stepper.output
        assert out is not None
        # /clock first: the ground sample it asks for is the next step's critical path (the
        # command answering this sample is needed one step later); 4 publishes earlier
        self._clock_pub.publish(wire.clock_bytes(sample_stamp_ns(self.k + 1, self.rate_hz)))
        self._publish_output(sample_stamp_ns(self.k, self.rate_hz), out)

    # -- results ------------------------------------------------------------------------------

    def log_arrays(self) -> dict[str, np.ndarray]:
        """The per-sample log so far (columns :data:`PLANT_COLUMNS`)."""
        arrays = self.log.arrays()
        lat = arrays["latency_ns"]
        with self._latency_lock:
            latencies = list(self._latency_ns.items())
        for row, value in latencies:
            if row < len(lat):
                lat[row] = value
        return arrays

    def timing_summary(self) -> dict[str, float]:
        """Achieved rate, lateness/jitter percentiles [us], overruns, e2e latency [us]."""
        out: dict[str, float] = dict(self.stats.snapshot().to_json())
        lat = np.array(self.stats.all_lateness_ns or [0], dtype=float) / 1e3
        out["lateness_all_p99_us"] = float(np.percentile(lat, 99))
        arrays = self.log_arrays()
        e2e = arrays["latency_ns"][np.isfinite(arrays["latency_ns"])] / 1e3
        if e2e.size:
            out.update(e2e_p50_us=float(np.percentile(e2e, 50)),
                       e2e_p99_us=float(np.percentile(e2e, 99)), e2e_max_us=float(e2e.max()),
                       e2e_answered=float(e2e.size / max(len(arrays["t_s"]), 1)))
        if self._lockstep_t0 is not None and self.samples_done:
            out["lockstep_steps_per_s"] = (self.samples_done
                                           / (time.monotonic() - self._lockstep_t0))
            assert self.lockstep is not None
            out["lockstep_recorder_wait_s"] = self.lockstep.pacing.wait_s
        out["watchdog_trips"] = float(self.hold.trips)
        out["ground_on_time"] = self.ground_on_time / max(self.samples_done, 1)
        return out

    # -- diagnostics / shutdown ---------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        self._diag_last = time.monotonic()
        problems = []
        if self._loop is not None and self._loop.error is not None:
            problems.append(f"sample loop failed: {self._loop.error!r}")
        lat = np.array(self._latency_window) if self._latency_window else np.zeros(1)
        extra = {
            "mode": self.mode, "plant": self.kind, "samples": str(self.samples_done),
            "commands": str(self.commands), "bad_messages": str(self.bad_messages),
            **{f"bad_messages{topic}": str(n) for topic, n in self.rejected.counts.items()},
            "last_bad_message": self.rejected.last_reason,
            "clamped_commands": str(self.hold.clamped), "lifecycle": self.lifecycle,
            "valve_current_a": f"{self.hold.output_a:.6g}",
            # steady-clock (CLOCK_MONOTONIC) instants of the latest watchdog trip, for tests
            "watchdog_trip_after_command_ns": str(self.hold.trip_after_command_ns),
            "watchdog_tripped_at_ns": str(self.hold.tripped_at_ns or 0),
            "watchdog_current_at_trip_a": f"{self.hold.current_at_trip_a:.6g}",
            "watchdog_safe_at_ns": str(self.hold.safe_at_ns or 0),
            "watchdog_resumed_at_ns": str(self.hold.resumed_at_ns or 0),
            "watchdog_resume_step_a": f"{self.hold.resume_step_a:.6g}",
            **dict(zip(("e2e_latency_p50_us", "e2e_latency_p99_us"),
                       (f"{v:.1f}" for v in quantiles(lat, (50.0, 99.0))), strict=True)),
            "watchdog_tripped": str(self.hold.tripped), "watchdog_trips": str(self.hold.trips),
            "ground_on_time": str(self.ground_on_time),
            "end_stop": str(bool(self.out is not None and self.out.at_end_stop)),
        }
        if self._lockstep_t0 is not None and self.samples_done:
            extra["lockstep_steps_per_s"] = \
                f"{self.samples_done / (time.monotonic() - self._lockstep_t0):.0f}"
        status = timing_status(f"{self.get_name()}: actuator plant", "plant",
                               self.stats.snapshot(), self.rate_hz, extra, problems)
        if self.non_finite_states:
            problems.append(f"{self.non_finite_states} non-finite model states discarded")
        new_bad = self.rejected.new_since_report()
        if not problems:
            if self.lifecycle != "active":
                status.level = DiagnosticStatus.OK
                status.message = f"{self.lifecycle}: valve at 0 A, commands ignored"
            elif self.mode == "lockstep" or self.k < 0:
                status.level = DiagnosticStatus.OK
                status.message = "waiting for peers" if self.k < 0 else \
                    f"lockstep, {self.samples_done} steps"
            elif self.hold.tripped:
                status.level = DiagnosticStatus.ERROR
                status.message = (f"watchdog: no valve commands for > "
                                  f"{self.timeout_s:g} s, current ramped to zero")
            if new_bad and status.level == DiagnosticStatus.OK:
                status.level = DiagnosticStatus.WARN
                status.message = (f"{new_bad} invalid messages dropped "
                                  f"({self.rejected.last_reason})")
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    def _supervise(self) -> None:
        """Timer: diagnostics at 1 Hz, and at once (at most 2 Hz) when the watchdog, the
        lifecycle state or the bad-message count changes."""
        if self.mode == "lockstep" and self._entities:
            self._check_recorder()
        self._diagnostics_due(slack=self._loop is not None and self.k >= 0
                              and self.lifecycle == "active" and not self.hold.tripped)

    @property
    def finished(self) -> bool:
        """True after ``duration_s`` (with ``stop_at_duration``) or if the loop failed."""
        return self._done or (self._loop is not None and self._loop.error is not None)

    def close(self) -> None:
        """Stop the sample loop and write the log (if ``log_file`` is set); idempotent."""
        if self._closed:
            return
        self._closed = True
        self.hold.disable()
        if self._loop is not None:
            self._loop.stop()
            if self._loop.error is not None and self.context.ok():  # not a shutdown race
                self.get_logger().error(f"sample loop failed: {self._loop.error!r}")
        self.hold.force_zero()
        if self.context.ok() and self.mode == "realtime" and self.samples_done:
            dropped = self.rejected.counts.get(contract.VALVE_COMMANDS.name, 0)
            self.get_logger().info(  # the exit summary's watchdog line
                f"watchdog: {self.hold.trips} trips (timeout {self.timeout_s:g} s, ramp "
                f"{self.ramp_s:g} s), {dropped} commands dropped; valve at 0 A")
        if self.log_file:  # first: a stop that escalates during the wait below keeps it
            meta = {"node": self.get_name(), "mode": self.mode, "plant": self.kind,
                    "rate_hz": self.rate_hz, "timing": self.timing_summary(),
                    "watchdog_events": self.hold.events}  # steady-clock ns, A
            self.log.save(self.log_file, meta, self.log_arrays())
        if self.context.ok():
            # reliable readers that lag (a recorder behind a lockstep run) get the backlog
            # still in the writers' history before this process goes away; one deadline for
            # all writers (a killed reader is never acknowledged: it would cost 5x the wait)
            deadline = time.monotonic() + (ACK_TIMEOUT_S if self.mode == "lockstep"
                                           else REALTIME_ACK_TIMEOUT_S)
            for pub in self._entities:  # the publishers of a configured plant (none else)
                left = deadline - time.monotonic()
                if hasattr(pub, "wait_for_all_acked") and left > 0:
                    pub.wait_for_all_acked(Duration(seconds=left))


def main(args: list[str] | None = None) -> int:
    """Console script ``hydro_iso_plant`` (``ros2 run hydro_iso plant``)."""
    return run_node(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
