# mypy: disable-error-code="no-untyped-call"
"""Parameters: declared from the schema, changed live and bumplessly over the SetParameters
service, invalid values refused with the schema's message, read-only ones refused."""

from __future__ import annotations

import copy
from typing import Any

import pytest
from rclpy.parameter import Parameter

from hydro_iso.nodes.params import NodeParameterError

pytestmark = pytest.mark.ros


def set_remote(executor: Any, client_node: Any, spin: Any, name: str, value: float) -> Any:
    """Set ``/controller <name>`` through the SetParameters service; returns the result."""
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(client_node, "controller")
    assert client.wait_for_services(timeout_sec=5.0)
    future = client.set_parameters([Parameter(name, value=value)])
    assert spin(executor, future.done, 5.0)
    return future.result().results[0]


@pytest.fixture
def controller(ros_context: Any, executor: Any) -> Any:
    from rclpy.node import Node

    from hydro_iso.nodes.controller import Controller

    node = Controller(context=ros_context)
    client = Node("param_client", context=ros_context)
    executor.add_node(node)
    executor.add_node(client)
    return node, client


def test_descriptors_come_from_the_schema(controller: Any) -> None:
    node, _ = controller
    kp = node.describe_parameter("kp")
    assert "[V/V]" in kp.description and not kp.read_only
    assert kp.floating_point_range[0].from_value == 0.0
    assert kp.floating_point_range[0].to_value == 1e9
    rate = node.describe_parameter("control_rate_hz")
    assert rate.read_only and "[Hz]" in rate.description
    assert node.describe_parameter("highpass_hz").read_only  # command generator: restart


def test_live_gain_change_is_bumpless(controller: Any, executor: Any, spin: Any) -> None:
    node, client = controller
    step = node.step
    for k in range(50):  # give the PID some history
        step.pid.update(0.05 * (k % 7 - 3), 1e-7 * k)
    reference = copy.deepcopy(step.pid)
    result = set_remote(executor, client, spin, "kp", 0.5)
    assert result.successful, result.reason
    assert node.ctrl.kp == 0.5 and step.pid.params.kp == 0.5
    reference.set_params(node.ctrl)  # the core's bumpless change
    assert step.pid.integral == reference.integral
    assert step.pid.update(0.1, 1e-6) == reference.update(0.1, 1e-6)


@pytest.mark.parametrize(("name", "value", "reason"), [
    ("kp", -1.0, "kp = -1 V/V is out of range; allowed [0, 1e+09] V/V"),
    ("notch_hz", 600.0, "notch_hz = 600 Hz must be below the Nyquist frequency 500 Hz"),
    ("derivative_filter_hz", 0.0, "derivative_filter_hz = 0 Hz is out of range"),
    ("control_rate_hz", 2000.0, "Trying to set a read-only parameter: control_rate_hz"),
    ("highpass_hz", 1.0, "Trying to set a read-only parameter: highpass_hz"),
])
def test_invalid_or_read_only_values_are_refused(controller: Any, executor: Any, spin: Any,
                                                 name: str, value: float, reason: str) -> None:
    node, client = controller
    before = node.ctrl
    result = set_remote(executor, client, spin, name, value)
    assert not result.successful
    assert reason in result.reason
    assert node.ctrl == before and node.step.pid.params == before


def test_invalid_start_up_value_names_parameter_and_range(ros_context: Any) -> None:
    from hydro_iso.nodes.controller import Controller
    from hydro_iso.nodes.plant import PlantNode

    with pytest.raises(NodeParameterError, match=r"kp = -2 V/V is out of range"):
        Controller(context=ros_context, parameter_overrides=[Parameter("kp", value=-2.0)])
    with pytest.raises(NodeParameterError, match=r"mode = 'fast'; allowed: realtime, lockstep"):
        PlantNode(context=ros_context, parameter_overrides=[Parameter("mode", value="fast")])
