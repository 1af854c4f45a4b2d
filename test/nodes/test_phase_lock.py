# mypy: disable-error-code="no-untyped-call"
"""The realtime ground emulator's phase lock: at rest on its own grid until the first
``/joint_states`` sample, then on the plant's grid, with no gap in the stamps between the two (a
gap of 2-3 periods used to restart the controller's command generator at the start of every
run), and the motion starting from rest at a grid instant after every at-rest sample (it used
to start at the sample's stamp: the at-rest samples published while that sample was on its way
stood in for the first motion samples, a velocity step the controller never saw)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest

from hydro_iso import contract
from hydro_iso.config import load_case
from hydro_iso.core.plant import PlantOutput
from hydro_iso.nodes import qos, wire

pytestmark = pytest.mark.ros

PERIOD_NS = 1_000_000


def _stamp_xv(msg: Any) -> tuple[int, float, float]:  # raw: bytes
    stamp, g = wire.ground_sample(msg)
    return stamp, g.x_m, g.v_m_s


#: how long the first /joint_states sample was on its way: a start-up on a busy machine
#: (7 ms in a user-path run that then commanded 5-7 mA off zero for 3 s)
DELIVERY_NS = 8_000_000


def test_the_motion_starts_from_rest_on_the_plant_grid_without_a_gap(
        ros_context: object, executor: object, spin: Any) -> None:
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from hydro_iso.nodes.ground_emulator import GroundEmulator

    ground = GroundEmulator(context=ros_context, parameter_overrides=[
        Parameter("case", value="case2"), Parameter("duration_s", value=2.0)])
    node = Node("phase_lock_probe", context=ros_context)  # type: ignore[arg-type]
    samples: list[tuple[int, float, float]] = []
    node.create_subscription(
        JointState, contract.SIM_GROUND.name,
        lambda m: samples.append(_stamp_xv(m)),
        10_000, raw=True)  # deep: this executor shares the GIL with the emulator's thread
    js = node.create_publisher(JointState, contract.JOINT_STATES.name, qos.sample_qos())
    for n in (ground, node):
        executor.add_node(n)  # type: ignore[attr-defined]
    assert spin(executor, lambda: len(samples) >= 100, 10.0), len(samples)  # at rest, own grid
    # a plant sample instant off the ground's own grid, that arrives DELIVERY_NS late
    plant_ns = time.time_ns() + 300_000 - DELIVERY_NS
    js.publish(wire.actuator_bytes(plant_ns, PlantOutput(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                                         False)))
    assert spin(executor, lambda: any(s >= plant_ns + 300 * PERIOD_NS for s, *_ in samples),
                10.0)
    t = np.array([s for s, *_ in samples], dtype=np.int64)
    x = np.array([v[1] for v in samples])
    v = np.array([v[2] for v in samples])
    assert np.all(np.diff(t) > 0), "stamps not increasing"
    # the motion's t = 0: one period before its first moving sample, on the plant's grid
    t0 = int(t[np.nonzero(x)[0][0]]) - PERIOD_NS
    assert (t0 - plant_ns) % PERIOD_NS == 0, (t0 - plant_ns) / PERIOD_NS
    at_rest = t < t0
    assert at_rest.sum() >= 100
    # every sample is the case's motion at its own stamp: at rest up to t0 (the at-rest samples
    # stamped after the /joint_states sample too), then the fade-in from rest
    want_x, want_v, _ = load_case("case2", 2.0).motion.evaluate((t - t0) * 1e-9)
    scale_x, scale_v = float(np.max(np.abs(want_x))), float(np.max(np.abs(want_v)))
    np.testing.assert_allclose(x, want_x, rtol=0.0, atol=1e-9 * scale_x)
    np.testing.assert_allclose(v, want_v, rtol=0.0, atol=1e-9 * scale_v)
    # from the last at-rest stamp on: every instant of the plant's grid, none skipped
    first = int(np.nonzero((t >= plant_ns) & ((t - plant_ns) % PERIOD_NS == 0))[0][0])
    grid = (t[first:] - plant_ns) // PERIOD_NS
    assert np.array_equal(grid[:250], np.arange(grid[0], grid[0] + 250)), grid[:20]
    # from the at-rest grid to the plant's: less than one period (the controller sees no loss)
    assert 0 < t[first] - t[first - 1] < PERIOD_NS
