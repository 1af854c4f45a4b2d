# mypy: disable-error-code="no-untyped-call"
"""Ground emulator node: the bridge-support motion and the accelerometer on it.

Publishes per sample ``/ground/imu`` (the measured acceleration, through the core
:class:`~hydro_iso.core.control.Accelerometer`) and ``/sim/ground`` (the true motion, the
plant's disturbance input), both stamped with the sample time.

* realtime: samples at ``accel_rate_hz`` from its own deadline thread.  With ``motion_start =
  first_joint_state`` (default) the ground is at rest until the first ``/joint_states``
  sample arrives, and the sampling is then phase-locked to the plant's grid: t = 0 of the
  motion is the first instant t0 of that grid (the sample's stamp plus whole periods) that can
  still be published ``sample_lead_us`` ahead, sample i is stamped ``t0 + i / accel_rate_hz``
  and published ``sample_lead_us`` before that instant (the motion is known in advance), so
  the plant has the ground of its own sample instant and the controller the accelerometer
  sample of it, as with a data-acquisition system that samples all channels synchronously.
  The values are then those of the offline run.  The grid instants between the last at-rest
  sample and t0 are published at rest at the lock, so the stamps run on without a gap.  (The
  motion used to start at the sample's own stamp: the at-rest samples published while it was
  on its way then stood in for the first motion samples, a ground velocity of ~13 um/s after
  7 ms that the controller's generator never saw, and a command offset of up to 7 mA for 5 s.)
  ``motion_start = immediate`` free-runs from start-up.
* lockstep (``use_sim_time``): one sample per ``/clock`` tick, at the tick's time, on the
  plant's grid (``t_k = k / accel_rate_hz``) so the values are those of the offline run.

Ground source: the ``case`` (analytic motion, the accelerometer emulated by the core
:class:`~hydro_iso.core.control.Accelerometer`), or with ``ground_bag`` the ground motion *and*
accelerometer samples of a recorded run
(:func:`~hydro_iso.bag.ground.load_recorded_ground`): both series are put on the recorded
run's motion time (t = 0 at its plant's first sample), evaluated at this run's sample instants
(the recorded samples themselves when the rates agree, interpolated otherwise) and published
with fresh stamps exactly as the emulated motion is, in both modes, so the timing contract (phase
lock, lead, lockstep handshake) is unchanged.  The recorded accelerometer output is replayed,
not re-emulated.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from hydro_iso import contract
from hydro_iso.config import load_case
from hydro_iso.core.command import GROUND_CATCH_UP_PERIODS
from hydro_iso.core.control import Accelerometer
from hydro_iso.core.ground import GroundMotion
from hydro_iso.core.params import GroundNodeParams, SensorParams
from hydro_iso.core.plant import GroundSample
from hydro_iso.core.recorded import RecordedGround
from hydro_iso.nodes import convert, qos, wire
from hydro_iso.nodes.modes import check_mode, sample_index, sample_stamp_ns
from hydro_iso.nodes.params import NodeParameterError, SchemaNode
from hydro_iso.nodes.spin import run_node
from hydro_iso.nodes.timing import (
    DeadlineLoop,
    PeriodStats,
    steady_clock,
    timing_status,
    wall_offset_ns,
)

_BLOCK = 1000  # lockstep: samples of the motion evaluated at once
_RT_BLOCK = 50  # realtime: ~0.12 ms per block for case 2 (1.2 ms per 1000)


class GroundEmulator(SchemaNode):
    """Emulated ground motion and ground accelerometer (see the module docstring)."""

    schema_role = "ground_emulator"

    def __init__(self, node_name: str = "ground_emulator", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.sensor = self.declare_schema(SensorParams)
        own = self.declare_schema(GroundNodeParams)
        case_name = own.case
        duration = own.duration_s
        self.mode = check_mode(self.get_name(), own.mode)
        self.motion_start = own.motion_start
        spin_us = own.spin_wait_us
        self.lead_ns = round(1e3 * own.sample_lead_us)
        ground_bag = own.ground_bag
        self.recorded: RecordedGround | None = None
        if ground_bag:
            self.recorded = self._load_recorded(ground_bag, duration)
            self.motion: GroundMotion = self.recorded
            source = f"ground recorded in {ground_bag} ({self.recorded.end_s:.3f} s)"
        else:
            case = load_case(case_name, duration if duration > 0.0 else None)
            self.motion = case.motion
            source = f"case {case.name}"
        self.rate_hz = self.sensor.accel_rate_hz
        self.accel = Accelerometer(self.sensor, 1.0 / self.rate_hz)
        lockstep = self.mode == "lockstep"
        self._imu_pub = self.create_publisher(Imu, contract.GROUND_IMU.name,
                                              qos.sample_qos(lockstep))
        self._ground_pub = self.create_publisher(JointState, contract.SIM_GROUND.name,
                                                 qos.sample_qos(lockstep))
        self._diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS.name,
                                               qos.diagnostics_qos())
        self.samples = 0
        self._last_stamp: int | None = None
        self._last_msgs: tuple[bytes, bytes] | None = None
        self._block: tuple[tuple[int, int, int], np.ndarray, np.ndarray, np.ndarray,
                           np.ndarray | None] | None = None
        self._origin_ns: int | None = None  # realtime: t = 0 of the motion [ns, wall clock]
        self._offset_ns = wall_offset_ns()
        self.stats = PeriodStats(round(1e9 / self.rate_hz))
        self._loop: DeadlineLoop | None = None
        if lockstep:
            self.create_subscription(Clock, "/clock", self._on_clock, qos.clock_qos(),
                                     raw=True)
        else:
            if self.motion_start == "first_joint_state":
                self._js_sub = self.create_subscription(
                    JointState, contract.JOINT_STATES.name, self._on_joint_states,
                    qos.sample_qos(), raw=True)
            else:
                self._origin_ns = time.time_ns()
            self._loop = DeadlineLoop(self.stats.period_ns, self._tick, stats=self.stats,
                                      spin_ns=round(spin_us * 1e3), name="ground-emulator",
                                      max_behind=GROUND_CATCH_UP_PERIODS)
            self._loop.start()
        self.create_timer(1.0, self._publish_diagnostics, clock=steady_clock())
        self.get_logger().info(
            f"{self.mode}: {source} at {self.rate_hz:g} Hz")

    def _load_recorded(self, bag: str, duration_s: float) -> RecordedGround:
        from hydro_iso.bag.ground import RecordedGroundError, load_recorded_ground

        try:
            recorded = load_recorded_ground(bag)
        except RecordedGroundError as err:
            raise NodeParameterError(f"{self.get_name()}: ground_bag: {err}") from err
        if duration_s > recorded.end_s + 1e-9:
            self.get_logger().warning(
                f"duration_s = {duration_s:g} s but {bag} holds {recorded.end_s:.3f} s of "
                "ground motion; the ground rests after that")
        return recorded

    # -- ground samples -----------------------------------------------------------------------

    def sample_at(self, t_s: float) -> tuple[GroundSample, float | None]:
        """The true ground motion at ``t_s`` [s] (motion time) and the recorded
        accelerometer output there (None: emulate it)."""
        x, v, a = self.motion.evaluate(t_s)
        imu = None if self.recorded is None else float(self.recorded.accelerometer(t_s)[0])
        return GroundSample(float(x[0]), float(v[0]), float(a[0])), imu

    def _grid_sample(self, k: int, base_ns: int = 0, block: int = _BLOCK
                     ) -> tuple[GroundSample, float | None]:
        """Sample k of the grid t_k = (base + k T), evaluated ``block`` samples at a time (the
        lockstep grid, base 0, is the offline loop's ``arange(n) * T``), and the recorded
        accelerometer output at t_k (None: emulate it)."""
        b = k // block
        key = (b, base_ns, block)
        if self._block is None or self._block[0] != key:
            if base_ns == 0:
                t = np.arange(b * block, (b + 1) * block) * (1.0 / self.rate_hz)
            else:
                t = (base_ns + np.arange(b * block, (b + 1) * block) * self.stats.period_ns) * 1e-9
            imu = None if self.recorded is None else self.recorded.accelerometer(t)
            self._block = (key, *self.motion.evaluate(t), imu)
        _, x, v, a, imus = self._block
        i = k - b * block
        return (GroundSample(float(x[i]), float(v[i]), float(a[i])),
                None if imus is None else float(imus[i]))

    def _publish(self, stamp_ns: int, g: GroundSample, imu_m_s2: float | None = None) -> None:
        """Publish one sample; the accelerometer is emulated unless ``imu_m_s2`` (recorded)."""
        measured = self.accel.update(g.a_m_s2) if imu_m_s2 is None else imu_m_s2
        # pre-serialized CDR (nodes.wire): a third of the cost of publish(message) here
        imu = wire.imu_bytes(stamp_ns, measured)
        ground = wire.ground_bytes(stamp_ns, g)
        if self.mode == "lockstep":  # /sim/ground first: the plant's next step waits for it
            self._ground_pub.publish(ground)  # (the controller needs this accelerometer
            self._imu_pub.publish(imu)  # sample only with the plant sample that follows)
        else:
            self._imu_pub.publish(imu)
            self._ground_pub.publish(ground)
        self._last_msgs = (imu, ground)
        self._last_stamp = stamp_ns
        self.samples += 1

    # -- lockstep -----------------------------------------------------------------------------

    def _on_clock(self, msg: bytes) -> None:
        try:
            stamp = wire.clock_ns(msg)
        except convert.ConversionError as err:
            self.get_logger().warning(f"dropped a /clock message: {err}")
            return
        if self._last_stamp is not None and stamp <= self._last_stamp:
            if stamp == self._last_stamp and self._last_msgs is not None:  # a repeated tick
                self._imu_pub.publish(self._last_msgs[0])
                self._ground_pub.publish(self._last_msgs[1])
            return
        k = sample_index(stamp, self.rate_hz)
        if sample_stamp_ns(k, self.rate_hz) == stamp and k >= 0:
            g, imu = self._grid_sample(k)
        else:
            g, imu = self.sample_at(stamp * 1e-9)
        self._publish(stamp, g, imu)

    # -- realtime -----------------------------------------------------------------------------

    def _on_joint_states(self, msg: bytes) -> None:
        if self._origin_ns is not None or self._loop is None:
            return
        try:
            origin = wire.header_stamp_ns(msg)
        except convert.ConversionError as err:
            self.get_logger().warning(f"dropped a /joint_states message: {err}")
            return
        period = self.stats.period_ns
        # t = 0 of the motion: the first instant of the plant's grid whose (lead) publication
        # time is safely in the future; before it the ground is at rest
        now_stamp = time.perf_counter_ns() + self._offset_ns
        i0 = max(0, -(-(now_stamp + 2 * period + self.lead_ns - origin) // period))
        self._origin_ns = origin + i0 * period
        self._loop.retime(self._origin_ns - self.lead_ns - self._offset_ns)
        self.get_logger().info(f"first /joint_states sample: ground motion starts {i0} periods "
                               f"after its stamp, phase-locked to the plant's grid")
        self.destroy_subscription(self._js_sub)

    def _tick(self, k: int, deadline_ns: int) -> bool:
        origin = self._origin_ns
        if self.motion_start == "immediate":
            assert origin is not None
            stamp = deadline_ns + self._offset_ns  # free-running: motion time = stamp - origin
            g, imu = self._grid_sample(k, stamp - k * self.stats.period_ns - origin,
                                       _RT_BLOCK)
        elif origin is None or self._loop is None or self._loop.epoch == 0:
            stamp = deadline_ns + self._offset_ns  # before the motion: at rest
            g, imu = self._at_rest()
        else:  # phase-locked: sample k of the motion grid, published lead_ns early
            if k == 0:
                self._publish_rest_to(origin)
            stamp = origin + sample_stamp_ns(k, self.rate_hz)
            g, imu = self._grid_sample(k, 0, _RT_BLOCK)
        self._publish(stamp, g, imu)
        return True

    def _at_rest(self) -> tuple[GroundSample, float | None]:
        return GroundSample(0.0, 0.0, 0.0), (None if self.recorded is None else 0.0)

    def _publish_rest_to(self, origin: int) -> None:
        """At the phase lock: the plant-grid instants between the at-rest grid's last stamp and
        the motion's t = 0, at rest, in order.  Without them the stamps jumped by 2-3 periods
        there, and the controller counted the samples as lost and restarted its command
        generator 20 ms into every run."""
        period = self.stats.period_ns
        last = self._last_stamp
        if last is None:
            return
        for m in range(min(0, (last - origin) // period + 1), 0):
            g, imu = self._at_rest()
            self._publish(origin + sample_stamp_ns(m, self.rate_hz), g, imu)

    # -- diagnostics / shutdown ---------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        problems = []
        if self._loop is not None and self._loop.error is not None:
            problems.append(f"sampling thread failed: {self._loop.error!r}")
        snap = self.stats.snapshot()
        extra = {"mode": self.mode, "published": str(self.samples),
                 "ground_source": "bag" if self.recorded is not None else "case",
                 "motion_started": str(self._origin_ns is not None or self.mode == "lockstep")}
        status = timing_status(f"{self.get_name()}: ground accelerometer", "ground_emulator",
                               snap, self.rate_hz, extra, problems)
        if self.mode == "lockstep":
            status.message = f"lockstep, {self.samples} samples" if not problems else \
                status.message
            status.level = status.ERROR if problems else status.OK
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    @property
    def finished(self) -> bool:
        return self._loop is not None and self._loop.error is not None

    def close(self) -> None:
        if self._loop is not None:
            self._loop.stop()


def main(args: list[str] | None = None) -> int:
    """Console script ``hydro_iso_ground_emulator`` (``ros2 run hydro_iso ground_emulator``)."""
    return run_node(GroundEmulator, args)


if __name__ == "__main__":
    raise SystemExit(main())
