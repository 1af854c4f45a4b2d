# mypy: disable-error-code="no-untyped-call"
"""One parameter schema: the shipped YAML and a YAML of every parameter, generated from the
schema with values other than the defaults, go through each loop node (a real rclpy node, the
file parsed by rcl as ``--params-file`` is) and through ``load_settings``; every declared
parameter has the schema's type, range, read-only flag and description, and nothing else is
declared.  An INTEGER parameter refuses a DOUBLE live, as rclpy does."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from rclpy.parameter import Parameter

from hydro_iso.config import (
    ROS_OWN_PARAMETERS,
    ConfigError,
    config_dir,
    defaults_document,
    load_settings,
    read_yaml,
    ros_parameters,
)
from hydro_iso.core.params import (
    NODE_SCHEMA,
    Group,
    SensorParams,
    Spec,
    node_specs,
)
from hydro_iso.nodes.params import PARAMETER_TYPE, NodeParameterError, SchemaNode

from .conftest import next_domain

pytestmark = pytest.mark.ros

ROLES = tuple(NODE_SCHEMA)


def node_class(role: str) -> type:
    from hydro_iso.nodes.controller import Controller
    from hydro_iso.nodes.excitation import Excitation
    from hydro_iso.nodes.ground_emulator import GroundEmulator
    from hydro_iso.nodes.plant import PlantNode

    classes: dict[str, type] = {"plant": PlantNode, "controller": Controller,
                                "ground_emulator": GroundEmulator, "excitation": Excitation}
    return classes[role]


def other_value(spec: Spec, default: Any) -> Any:
    """A valid value of the parameter's type that differs from ``default`` (where one does;
    the plant's lockstep mode and the linear model keep the node startable without peers)."""
    if spec.kind is bool:
        return not default
    if spec.kind is str:
        others = [c for c in spec.choices if c != default]
        return others[0] if others else default
    lo = spec.lo if math.isfinite(spec.lo) else default - 1
    hi = spec.hi if math.isfinite(spec.hi) else default + 1
    if spec.kind is int:
        return int(default + 1) if default + 1 <= hi else int(default - 1)
    value = default * 1.1 if default != 0 else 0.5 * (max(lo, 0.0) + min(hi, 1.0))
    return value if lo < value <= hi else default


def everything_document(tmp_path: Path) -> dict[str, Any]:
    """Every parameter of every node, from the schema, with values other than the defaults
    that still make a consistent, startable set of nodes."""
    doc = defaults_document(everything=True)
    for role in ROLES:
        vals = doc[role]["ros__parameters"]
        for name, (spec, default) in node_specs(role).items():
            vals[name] = other_value(spec, default)
        # (autostart takes its other value, false: the plant is closed without being configured)
        keep = {"plant": {"ground_input": "none", "rate_hz": 1000.0, "duration_s": 3.0,
                          "steady_start_s": 1.5, "rt_priority": 0, "cpus": "all"},
                "controller": {"control_rate_hz": 1000.0, "accel_rate_hz": 1000.0,
                               "rt_priority": 0, "cpus": "all"},
                "ground_emulator": {"accel_rate_hz": 1000.0, "case": "case2", "ground_bag": "",
                                    "motion_start": "immediate", "rt_priority": 0,
                                    "cpus": "all"},
                # a multisine the node's checks accept: whole samples per period, lines below
                # Nyquist, current and pressure within what the valve holds
                "excitation": {"rate_hz": 1000.0, "excitation_period_s": 1.5,
                               "excitation_f_hi_hz": 400.0, "rt_priority": 0, "cpus": "all"}}[role]
        vals.update(keep)
        for name in ("log_file",):
            if name in vals:
                vals[name] = str(tmp_path / f"{role}.npz")
    # consistency the per-parameter ranges do not express (Nyquist, notch inside the band)
    ctrl = doc["controller"]["ros__parameters"]
    ctrl.update({"derivative_filter_hz": 220.0, "notch_hz": 176.0})
    return doc


@pytest.fixture
def params_node(tmp_path: Path) -> Iterator[Callable[[str, dict[str, Any]], Any]]:
    """Build a node of a role from a parameter file, in its own context (``--params-file``
    parsed by rcl); every node and context is closed afterwards."""
    import rclpy
    from rclpy.context import Context

    made: list[tuple[Any, Any]] = []

    def make(role: str, document: dict[str, Any]) -> Any:
        path = tmp_path / f"{role}_{len(made)}.yaml"
        path.write_text(yaml.safe_dump(document, sort_keys=False))
        ctx = Context()
        rclpy.init(args=["--ros-args", "--params-file", str(path)], context=ctx,
                   domain_id=next_domain())
        made.append((ctx, None))
        node = node_class(role)(context=ctx)
        made[-1] = (ctx, node)
        return node

    yield make
    for ctx, node in made:
        if node is not None:
            node.close()
            node.destroy_node()
        ctx.try_shutdown()


def with_rt_priority(node: Any, role: str) -> Any:
    """Declare ``rt_priority`` as ``run_node`` does (normal scheduling: nothing to move)."""
    from hydro_iso.nodes.spin import ProcessSetup, declare_rt_priority

    declare_rt_priority(node, ProcessSetup(role, 0, None, None))
    return node


def check_declared(node: Any, role: str, expected: dict[str, Any]) -> None:
    """The node declares exactly the schema's parameters of ``role`` (plus rclpy's
    ``use_sim_time``), each with the schema's descriptor and the file's value."""
    declared = set(node._parameters) - ROS_OWN_PARAMETERS
    schema = node_specs(role)
    assert declared == set(schema), (sorted(declared - set(schema)),
                                     sorted(set(schema) - declared))
    for name, (spec, _) in schema.items():
        d = node.describe_parameter(name)
        value = node.get_parameter(name)
        assert d.type == PARAMETER_TYPE[spec.kind].value, name
        assert value.type_ == PARAMETER_TYPE[spec.kind], name
        assert d.read_only == spec.read_only, name
        assert d.description.startswith(spec.description), name
        if spec.unit:
            assert d.description.endswith(f"[{spec.unit}]"), name
        if spec.kind is float:
            r = d.floating_point_range[0]
            big = 1.7976931348623157e308
            assert r.from_value == (spec.lo if math.isfinite(spec.lo) else -big), name
            assert r.to_value == (spec.hi if math.isfinite(spec.hi) else big), name
        elif spec.kind is int:
            r = d.integer_range[0]
            assert (r.from_value, r.to_value, r.step) == (spec.lo, spec.hi, 1), name
        else:
            assert not d.floating_point_range and not d.integer_range, name
        if spec.choices:
            assert all(c in d.additional_constraints for c in spec.choices), name
        assert value.value == expected[name] and type(value.value) is spec.kind, (
            name, value.value, expected[name])


@pytest.mark.parametrize("role", ROLES)
def test_shipped_yaml_goes_through_every_node_with_the_schema_types(
        params_node: Any, role: str) -> None:
    shipped = read_yaml(config_dir() / "hydro_iso.yaml")
    expected = {**ros_parameters(shipped, role), "rt_priority": 0, "cpus": "auto"}
    node = with_rt_priority(params_node(role, shipped), role)
    check_declared(node, role, expected)


@pytest.mark.parametrize("role", ROLES)
def test_a_yaml_of_every_parameter_goes_through_every_node(
        params_node: Any, tmp_path: Path, role: str) -> None:
    doc = everything_document(tmp_path)
    node = with_rt_priority(params_node(role, doc), role)
    expected = doc[role]["ros__parameters"]
    check_declared(node, role, expected)
    defaults = {n: d for n, (_, d) in node_specs(role).items()}
    changed = [n for n in expected if expected[n] != defaults[n]]
    assert len(changed) > 0.6 * len(expected), changed  # the file is not the defaults again


def test_load_settings_takes_both_files_and_what_the_nodes_take(tmp_path: Path) -> None:
    shipped = load_settings()
    assert shipped.loop.substeps == 2 and isinstance(shipped.loop.substeps, int)
    assert isinstance(shipped.sensor.seed, int)
    every = tmp_path / "every.yaml"
    doc = everything_document(tmp_path)
    every.write_text(yaml.safe_dump(doc))
    s = load_settings(every)
    plant = doc["plant"]["ros__parameters"]
    assert s.plant.mass_kg == plant["mass_kg"] and s.loop.substeps == plant["substeps"]
    assert s.sensor.seed == doc["controller"]["ros__parameters"]["seed"]
    ramp = tmp_path / "ramp.yaml"  # the issue's example: the plant node took it, load_settings not
    ramp.write_text("plant:\n  ros__parameters:\n    watchdog_ramp_s: 0.2\n    substeps: 3.0\n")
    assert load_settings(ramp).loop.substeps == 3


@pytest.mark.parametrize(("text", "message"), [
    ("plant:\n  ros__parameters:\n    substeps: 2.5\n",
     r"substeps = 2.5 1 is not a whole number; allowed integers in \[1, 1000\]"),
    ("controller:\n  ros__parameters:\n    seed: '3'\n", r"seed = '3' is not a number"),
    ("plant:\n  ros__parameters:\n    autostart: 'yes'\n", r"autostart = 'yes' is not a bool"),
    ("plant:\n  ros__parameters:\n    mode: fast\n", r"mode = 'fast'; allowed: realtime, "),
    ("ground_emulator:\n  ros__parameters:\n    motion_start: never\n",
     r"motion_start = 'never'; allowed: first_joint_state, immediate"),
    ("ground_emulator:\n  ros__parameters:\n    sample_lead_us: -1.0\n",
     r"sample_lead_us = -1 us is out of range"),
    ("plant:\n  ros__parameters:\n    case: case1\n", r"unknown parameter of plant 'case'"),
    ("controller:\n  ros__parameters:\n    watchdog_ramp_s: 0.2\n",
     r"unknown parameter of controller 'watchdog_ramp_s'"),
])
def test_load_settings_refuses_what_the_nodes_refuse(tmp_path: Path, text: str,
                                                     message: str) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(ConfigError, match=rf"bad.yaml: {message}"):
        load_settings(bad)


@pytest.mark.parametrize(("role", "name", "value", "message"), [
    ("plant", "substeps", 2.5, r"substeps = 2.5 1 is not a whole number"),
    ("controller", "seed", "3", r"seed = '3' has the wrong type; expected int"),
    ("ground_emulator", "motion_start", "never", r"motion_start = 'never'; allowed"),
    ("ground_emulator", "sample_lead_us", -1.0, r"sample_lead_us = -1 us is out of range"),
])
def test_nodes_refuse_the_same_start_up_values(ros_context: Any, role: str, name: str,
                                               value: Any, message: str) -> None:
    with pytest.raises(NodeParameterError, match=message):
        node_class(role)(context=ros_context, parameter_overrides=[Parameter(name, value=value)])


def test_a_whole_double_for_an_integer_is_taken_at_start_up(ros_context: Any) -> None:
    from hydro_iso.nodes.controller import Controller

    node = Controller(context=ros_context, parameter_overrides=[
        Parameter("seed", value=7.0), Parameter("gap_fill_samples", value=3)])
    try:
        assert node.sensor.seed == 7 and node.get_parameter("seed").type_ == Parameter.Type.INTEGER
        assert node.sensor.gap_fill_samples == 3
    finally:
        node.close()
        node.destroy_node()


class _Probe(SchemaNode):
    """A node whose integer parameters are writable (no loop node has one)."""

    schema_role = "probe"

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("probe", **kwargs)
        self.sensor = self.declare_schema(SensorParams)


def test_an_integer_parameter_refuses_a_double_live_as_rclpy_does(
        ros_context: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(NODE_SCHEMA, "probe", (Group(SensorParams, writable=True),))
    node = _Probe(context=ros_context)
    try:
        assert node.describe_parameter("seed").type == Parameter.Type.INTEGER.value
        double = node.set_parameters_atomically([Parameter("seed", value=2.0)])
        assert not double.successful and "Wrong parameter type" in double.reason
        assert node.sensor.seed == 1
        ok = node.set_parameters_atomically([Parameter("seed", value=2)])
        assert ok.successful, ok.reason
        assert node.schema(SensorParams).seed == 2
        out = node.set_parameters_atomically([Parameter("gap_fill_samples", value=5000)])
        assert not out.successful and "gap_fill_samples = 5000 samples is out of range" in (
            out.reason)
        as_int = node.set_parameters_atomically([Parameter("highpass_hz", value=1)])
        assert as_int.successful and node.get_parameter("highpass_hz").value == 1.0
    finally:
        node.destroy_node()


def test_schema_defaults_are_the_code_defaults() -> None:
    """The defaults the node code still names elsewhere agree with the schema."""
    from hydro_iso.core.command import Supervision
    from hydro_iso.core.watchdog import WATCHDOG_RAMP_S, WATCHDOG_TIMEOUT_S
    from hydro_iso.nodes.spin import ROLE_RT_PRIORITY

    plant = node_specs("plant")
    assert plant["watchdog_timeout_s"][1] == WATCHDOG_TIMEOUT_S
    assert plant["watchdog_ramp_s"][1] == WATCHDOG_RAMP_S
    ctrl = node_specs("controller")
    sup = Supervision()
    for name in ("feedback_timeout_periods", "ground_timeout_periods",
                 "ground_frozen_samples", "ground_fade_s"):
        assert ctrl[name][1] == getattr(sup, name), name
    text = plant["rt_priority"][0].description
    for role, prio in ROLE_RT_PRIORITY.items():
        if role in NODE_SCHEMA:
            assert f"{role} {prio}" in text, (role, text)


def test_every_parameter_is_described_and_numbers_have_units() -> None:
    for role in ROLES:
        for name, (spec, default) in node_specs(role).items():
            assert spec.description, name
            assert bool(spec.unit) == (spec.kind in (float, int)), name
            spec.check(name, default)
            assert type(default) is spec.kind, name


def test_the_issues_integer_parameters_are_integers() -> None:
    """The counts the issue found declared as doubles (``1.0`` in ``ros2 param dump``)."""
    ints = {"seed", "substeps", "gap_fill_samples", "min_subscribers", "ground_frozen_samples",
            "rt_priority", "machine_accel_seed"}
    for role in ROLES:
        for name, (spec, _) in node_specs(role).items():
            assert (spec.kind is int) == (name in ints), (role, name)


def test_descriptors_and_sets_over_the_parameter_services(
        ros_context: Any, executor: Any, spin: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    """What ``ros2 param describe`` and ``ros2 param set`` see: the DescribeParameters and
    SetParameters services of a running node."""
    from rclpy.node import Node
    from rclpy.parameter_client import AsyncParameterClient

    from hydro_iso.nodes.controller import Controller

    monkeypatch.setitem(NODE_SCHEMA, "probe", (Group(SensorParams, writable=True),))
    nodes = [Controller(context=ros_context), _Probe(context=ros_context),
             Node("param_client", context=ros_context)]
    for node in nodes:
        executor.add_node(node)
    controller = AsyncParameterClient(nodes[2], "controller")
    probe = AsyncParameterClient(nodes[2], "probe")
    assert controller.wait_for_services(timeout_sec=5.0)
    assert probe.wait_for_services(timeout_sec=5.0)
    names = ["seed", "kp", "mode", "enabled", "ground_frozen_samples"]
    future = controller.describe_parameters(names)
    assert spin(executor, future.done, 5.0)
    got = {d.name: d for d in future.result().descriptors}
    specs = node_specs("controller")
    for name in names:
        spec = specs[name][0]
        assert got[name].type == PARAMETER_TYPE[spec.kind].value, name
        assert got[name].read_only == spec.read_only, name
        assert got[name].description.startswith(spec.description), name
    assert got["seed"].integer_range[0].to_value == 2**31
    assert got["kp"].floating_point_range[0].to_value == 1e9
    assert "realtime, lockstep" in got["mode"].additional_constraints
    future = probe.set_parameters([Parameter("seed", value=2.0)])  # ros2 param set /probe seed 2.0
    assert spin(executor, future.done, 5.0)
    assert not future.result().results[0].successful
    future = probe.set_parameters([Parameter("seed", value=2)])
    assert spin(executor, future.done, 5.0)
    assert future.result().results[0].successful and nodes[1].schema(SensorParams).seed == 2
