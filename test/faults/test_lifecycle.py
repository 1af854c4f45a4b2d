# mypy: disable-error-code="no-untyped-call"
"""The plant as a managed node: transitions over /plant/change_state and /plant/get_state,
valve forced to zero outside ACTIVE, autostart for the existing usage."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import pytest
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.parameter import Parameter

from hydro_iso.nodes import wire

pytestmark = pytest.mark.ros


def spin_until(ex: Any, done: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not done():
        ex.spin_once(timeout_sec=0.05)
    return done()


def call(ex: Any, client: Any, request: Any) -> Any:
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(request)
    assert spin_until(ex, future.done)
    return future.result()


def test_transitions_over_the_lifecycle_services(ros_context: Any) -> None:
    from rclpy.experimental.events_executor import EventsExecutor
    from rclpy.node import Node

    from hydro_iso.nodes.plant import PlantNode

    plant = PlantNode(context=ros_context, parameter_overrides=[
        Parameter("autostart", value=False), Parameter("ground_input", value="none"),
        Parameter("start_timeout_s", value=0.0),
        Parameter("watchdog_timeout_s", value=100.0)])  # single commands hold (no trip)
    client_node = Node("lifecycle_client", context=ros_context)
    ex = EventsExecutor(context=ros_context)
    ex.add_node(plant)
    ex.add_node(client_node)
    change = client_node.create_client(ChangeState, "/plant/change_state")
    get = client_node.create_client(GetState, "/plant/get_state")

    def state() -> str:
        return str(call(ex, get, GetState.Request()).current_state.label)

    def transition(tid: int) -> bool:
        req = ChangeState.Request()
        req.transition.id = tid
        return bool(call(ex, change, req).success)

    try:
        assert state() == "unconfigured" and not plant.active
        plant.hold.command(0.01, time.perf_counter_ns())  # ignored: not active
        assert plant.hold.newest_a == 0.0
        assert transition(Transition.TRANSITION_CONFIGURE) and state() == "inactive"
        assert transition(Transition.TRANSITION_ACTIVATE) and state() == "active"
        assert spin_until(ex, lambda: plant.k >= 50), "loop did not start when activated"
        plant._on_command(wire.command_bytes(0.01))
        assert spin_until(ex, lambda: plant.hold.output_a == 0.01, 1.0)
        samples = plant.k
        assert transition(Transition.TRANSITION_DEACTIVATE) and state() == "inactive"
        assert spin_until(ex, lambda: plant.hold.output_a == 0.0, 1.0), "valve not ramped to 0"
        plant._on_command(wire.command_bytes(0.01))  # ignored while inactive
        assert spin_until(ex, lambda: plant.k > samples + 100, 2.0)  # physics runs on
        assert plant.hold.output_a == 0.0
        assert transition(Transition.TRANSITION_ACTIVATE) and state() == "active"
        plant._on_command(wire.command_bytes(0.005))
        assert spin_until(ex, lambda: plant.hold.output_a == 0.005, 1.0)
        assert transition(Transition.TRANSITION_DEACTIVATE)
        assert transition(Transition.TRANSITION_CLEANUP) and state() == "unconfigured"
        assert plant._loop is None and plant.hold.output_a == 0.0
        assert transition(Transition.TRANSITION_CONFIGURE) and state() == "inactive"
    finally:
        plant.close()
        ex.shutdown(timeout_sec=1.0)
        plant.destroy_node()
        client_node.destroy_node()


def test_autostart_is_the_default(ros_context: Any) -> None:
    from hydro_iso.nodes.plant import PlantNode

    plant = PlantNode(context=ros_context)
    try:
        assert plant.active and plant.lifecycle == "active" and plant.hold.enabled
    finally:
        plant.close()
        plant.destroy_node()
