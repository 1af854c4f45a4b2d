# mypy: disable-error-code="no-untyped-call"
"""Parameters: integers accepted for doubles (start-up and live, as `ros2 param set /controller
kp 1` sends), every invalid value refused with parameter, value and range, loop unaffected."""

from __future__ import annotations

from typing import Any

import pytest
from rclpy.parameter import Parameter

from hydro_iso.nodes.params import NodeParameterError

pytestmark = pytest.mark.ros


def test_integer_for_a_double_parameter_is_accepted_live_and_at_start_up(
        ros_context: Any) -> None:
    from hydro_iso.nodes.controller import Controller

    node = Controller(context=ros_context, parameter_overrides=[Parameter("kp", value=1)])
    try:
        assert node.ctrl.kp == 1.0 and node.get_parameter("kp").type_ == Parameter.Type.DOUBLE
        result = node.set_parameters_atomically([Parameter("kp", value=2)])  # service path
        assert result.successful, result.reason
        assert node.step.pid is not None
        assert node.ctrl.kp == 2.0 and node.step.pid.params.kp == 2.0
        assert node.get_parameter("kp").type_ == Parameter.Type.DOUBLE
        bad = node.set_parameters_atomically([Parameter("kp", value=-3)])
        assert not bad.successful and "kp = -3 V/V is out of range" in bad.reason
        assert node.ctrl.kp == 2.0
        wrong = node.set_parameters_atomically([Parameter("kp", value="fast")])
        assert not wrong.successful and node.ctrl.kp == 2.0
    finally:
        node.destroy_node()


@pytest.mark.parametrize(("node", "name", "value", "message"), [
    ("controller", "kp", "x", r"kp = 'x' has the wrong type; expected float"),
    ("controller", "kp", float("nan"), r"kp = nan is not finite"),
    ("controller", "feedback_timeout_periods", 0.5,
     r"feedback_timeout_periods = 0.5 periods is out of range; allowed \[1, 1e\+06\]"),
    ("controller", "ground_frozen_samples", 2.5, r"ground_frozen_samples = 2.5 samples is not"),
    ("plant", "watchdog_timeout_s", 0.0,
     r"watchdog_timeout_s = 0 s is out of range; allowed \(0, 3600\] s"),
    ("plant", "watchdog_ramp_s", -1, r"watchdog_ramp_s = -1 s is out of range"),
    ("plant", "min_subscribers", 1.5, r"min_subscribers = 1.5 1 is not a whole number"),
    ("plant", "autostart", "yes", r"autostart = 'yes' has the wrong type"),
    ("plant", "mass_kg", 0.0, r"mass_kg = 0 kg is out of range"),
])
def test_invalid_start_up_values_name_parameter_value_and_range(
        ros_context: Any, node: str, name: str, value: Any, message: str) -> None:
    from hydro_iso.nodes.controller import Controller
    from hydro_iso.nodes.plant import PlantNode

    cls = Controller if node == "controller" else PlantNode
    with pytest.raises(NodeParameterError, match=message):
        cls(context=ros_context, parameter_overrides=[Parameter(name, value=value)])
