# mypy: disable-error-code="no-untyped-call"
"""Excitation node: drives the valve open loop with a multisine, for ``hydro-iso identify``.

It takes the controller's place on the loop's topics and nothing else: each ``/joint_states``
sample k is answered at once on ``/valve/commands`` with the current of the multisine
(:class:`~hydro_iso.core.excitation.Multisine`) at t_k - t_0 (t_0 = the first sample's stamp),
labelled with the sample's stamp exactly as the controller labels its commands, so the plant's
watchdog, the lockstep handshake and a hardware driver behind the same topics see an ordinary
controller.  After ``duration_s`` it answers 0 A (the valve at rest; stop it when done).  The
passive plant is stable (the leakage K_ce makes the stroke per current type 0), so no
stabilising loop is needed.

The signal is checked against the actuator at start-up (:func:`~hydro_iso.core.excitation.check`
on the declared plant parameters: current, Nyquist, whole samples per period, at least three
periods, predicted stroke and load pressure within half their limits); a signal that fails is
refused with the reasons.  Band, amplitude, lines and duration are logged.

Run it like the controller, e.g. in lockstep with a quiet ground and a recorder::

    ros2 run hydro_iso excitation --ros-args -p mode:=lockstep -p duration_s:=5.0
"""

from __future__ import annotations

from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from hydro_iso import contract
from hydro_iso.core import excitation as exc
from hydro_iso.core.params import ExcitationNodeParams, PlantParams
from hydro_iso.core.watchdog import Rejections
from hydro_iso.nodes import convert, qos, wire
from hydro_iso.nodes.guard import DIAG_PERIOD_S, InputGuard
from hydro_iso.nodes.modes import check_mode
from hydro_iso.nodes.params import NodeParameterError, SchemaNode
from hydro_iso.nodes.spin import run_node
from hydro_iso.nodes.timing import steady_clock


def multisine(own: ExcitationNodeParams) -> exc.Multisine:
    """The signal the node's parameters describe."""
    return exc.Multisine(own.excitation_amplitude_a, own.excitation_f_lo_hz,
                         own.excitation_f_hi_hz, own.excitation_period_s,
                         own.excitation_lines_per_octave)


#: defaults: 0.4 mA over 2-450 Hz, 1 s period (the bring-up test's signal: ~4 um of stroke)
DEFAULT = multisine(ExcitationNodeParams())


class Excitation(InputGuard, SchemaNode):
    """Open-loop multisine on the valve (see the module docstring)."""

    schema_role = "excitation"

    def __init__(self, node_name: str = "excitation", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        name = self.get_name()
        self.plant = self.declare_schema(PlantParams)
        own = self.declare_schema(ExcitationNodeParams)
        self.mode = check_mode(name, own.mode)
        self.rate_hz = own.rate_hz
        self.duration_s = own.duration_s
        self.signal = multisine(own)
        try:
            bad = exc.check(self.signal, self.plant, self.rate_hz, self.duration_s)
        except exc.ExcitationError as err:
            bad = [str(err)]
        if bad:
            raise NodeParameterError(f"{name}: excitation refused: {'; '.join(bad)}")
        n_period = round(self.signal.period_s * self.rate_hz)
        self.table = self.signal.evaluate(np.arange(n_period) / self.rate_hz)
        self.n_samples = round(self.duration_s * self.rate_hz)
        self.rejected = Rejections()
        self._diag_due = False
        self.samples = 0
        self._t0_ns: int | None = None
        self._last_ns: int | None = None
        lockstep = self.mode == "lockstep"
        self._cmd_pub = self.create_publisher(Float64MultiArray, contract.VALVE_COMMANDS.name,
                                              qos.command_qos(lockstep))
        self._diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS.name,
                                               qos.diagnostics_qos())
        self.create_subscription(JointState, contract.JOINT_STATES.name, self._on_joint_states,
                                 qos.sample_qos(lockstep), raw=True)
        self.create_timer(DIAG_PERIOD_S, self._publish_diagnostics, clock=steady_clock())
        s = self.signal
        self.get_logger().info(
            f"{self.mode}: multisine {s.f_lo_hz:g}-{s.f_hi_hz:g} Hz, {s.lines_hz().size} lines, "
            f"{s.amplitude_a * 1e3:g} mA peak, period {s.period_s:g} s, for {self.duration_s:g} "
            "s, then 0 A (checked against the plant's limits)")

    def current_at(self, k: int) -> float:
        """The valve current [A] answering sample k of the run."""
        return float(self.table[k % self.table.size]) if 0 <= k < self.n_samples else 0.0

    def _on_joint_states(self, msg: bytes) -> None:
        topic = contract.JOINT_STATES.name
        try:
            j = wire.joint_values(msg, contract.ACTUATOR_JOINT)
        except convert.ConversionError as err:
            self._reject(topic, str(err))
            return
        if self._last_ns is not None and j.stamp_ns <= self._last_ns:
            self._reject(topic, "stamp not after the previous sample (repeated or old)")
            return
        if self._t0_ns is None:
            self._t0_ns = j.stamp_ns
        self._last_ns = j.stamp_ns
        k = round((j.stamp_ns - self._t0_ns) * self.rate_hz * 1e-9)
        self._cmd_pub.publish(wire.command_bytes(self.current_at(k), j.stamp_ns))
        self.samples += 1
        if k == self.n_samples:
            self.get_logger().info(f"excitation done after {self.duration_s:g} s: 0 A")

    def _publish_diagnostics(self) -> None:
        done = self.samples >= self.n_samples
        values = {"mode": self.mode, "samples": str(self.samples),
                  "bad_messages": str(self.bad_messages), "done": str(done)}
        status = DiagnosticStatus(
            level=DiagnosticStatus.WARN if self.rejected.new_since_report() else
            DiagnosticStatus.OK, name=f"{self.get_name()}: valve excitation",
            hardware_id="excitation",
            message="done: 0 A" if done else f"exciting, {self.samples} samples",
            values=[KeyValue(key=k, value=v) for k, v in values.items()])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self._diag_pub.publish(msg)

    @property
    def finished(self) -> bool:
        return False

    def close(self) -> None:
        """Nothing to write (the recorder keeps the run)."""


def main(args: list[str] | None = None) -> int:
    """Console script ``hydro_iso_excitation`` (``ros2 run hydro_iso excitation``)."""
    return run_node(Excitation, args)


if __name__ == "__main__":
    raise SystemExit(main())
