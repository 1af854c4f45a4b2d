# mypy: disable-error-code="no-untyped-call"
"""The realtime ground emulator's phase lock: at rest on its own grid until the first
``/joint_states`` sample, then on the plant's grid from that sample's stamp, with no gap in the
stamps between the two (a gap of 2-3 periods used to restart the controller's command
generator at the start of every run)."""

from __future__ import annotations

import itertools
import time
from typing import Any

import pytest

from hydro_iso import contract
from hydro_iso.core.plant import PlantOutput
from hydro_iso.nodes import qos, wire

pytestmark = pytest.mark.ros

PERIOD_NS = 1_000_000


def _stamp_x(msg: Any) -> tuple[int, float]:  # raw: bytes
    stamp, g = wire.ground_sample(msg)
    return stamp, g.x_m


def test_the_stamps_run_on_without_a_gap_at_the_phase_lock(ros_context: object,
                                                          executor: object, spin: Any) -> None:
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from hydro_iso.nodes.ground_emulator import GroundEmulator

    ground = GroundEmulator(context=ros_context, parameter_overrides=[
        Parameter("case", value="case2"), Parameter("duration_s", value=2.0)])
    node = Node("phase_lock_probe", context=ros_context)  # type: ignore[arg-type]
    stamps: list[tuple[int, float]] = []
    node.create_subscription(
        JointState, contract.SIM_GROUND.name,
        lambda m: stamps.append(_stamp_x(m)),
        10_000, raw=True)  # deep: this executor shares the GIL with the emulator's thread
    js = node.create_publisher(JointState, contract.JOINT_STATES.name, qos.sample_qos())
    for n in (ground, node):
        executor.add_node(n)  # type: ignore[attr-defined]
    assert spin(executor, lambda: len(stamps) >= 100, 10.0), len(stamps)  # at rest, own grid
    origin = time.time_ns() + 300_000  # a plant sample instant, off the ground's own grid
    js.publish(wire.actuator_bytes(origin, PlantOutput(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                                       False)))
    assert spin(executor, lambda: any(s >= origin + 200 * PERIOD_NS for s, _ in stamps), 10.0)
    t = [s for s, _ in stamps]
    assert all(b > a for a, b in itertools.pairwise(t)), "stamps not increasing"
    # the first stamp on the plant's grid (at-rest ticks may still come after the origin: the
    # /joint_states sample arrives after its own instant)
    first = next(i for i, s in enumerate(t) if s >= origin and (s - origin) % PERIOD_NS == 0)
    grid = [(s - origin) // PERIOD_NS for s in t[first:]]
    # every sample of the plant's grid from there on, none skipped
    assert grid[:150] == list(range(grid[0], grid[0] + 150)), grid[:20]
    # from the at-rest grid to the plant's: less than one period (the controller sees no loss)
    assert 0 < t[first] - t[first - 1] < PERIOD_NS
    assert all(x == 0.0 for _, x in stamps[:first])  # at rest before the lock
