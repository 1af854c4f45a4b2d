# mypy: disable-error-code="no-untyped-call"
"""ROS parameters declared from the core schema (:mod:`hydro_iso.core.params`).

:class:`SchemaNode` declares the fields of a parameter dataclass, as its node's entry of
:data:`~hydro_iso.core.params.NODE_SCHEMA` lists them (one call per group), each with the type of
its :class:`~hydro_iso.core.params.Spec` (DOUBLE, INTEGER, BOOL, STRING) and a descriptor built
from it (description with the unit, ``FloatingPointRange`` / ``IntegerRange``, the choices of a
string in ``additional_constraints``, ``read_only``); it validates values with the dataclass
constructor and keeps a typed snapshot (``self.schema(ControllerParams)``) instead of reading
parameters one by one.  An invalid value, at start-up or by a ``SetParameters`` call, is
rejected with the :class:`~hydro_iso.core.params.ParameterError` text (parameter, value,
allowed range); read-only parameters are rejected by rclpy with "Trying to set a read-only
parameter".

Integers are accepted for double parameters (``ros2 param set /controller kp 1`` and ``kp: 1``
in a YAML file send an INTEGER): they are converted to DOUBLE before rclpy's type check.  At
start-up a whole double (``substeps: 2.0``) is accepted for an INTEGER parameter and a
fractional one is refused as not a whole number; a live DOUBLE for an INTEGER parameter is
refused by rclpy's type check.  A value of another type (a string or bool for a number) is
refused with the parameter, the value and the expected type.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.lifecycle import LifecycleNode
from rclpy.node import Node
from rclpy.parameter import Parameter

from hydro_iso.core.params import NODE_SCHEMA, Group, ParameterError, Spec, from_mapping

T = TypeVar("T")

_BIG = 1.7976931348623157e308  # sys.float_info.max
_INT64 = (-(2**63), 2**63 - 1)

PARAMETER_TYPE: Mapping[type, Parameter.Type] = {
    float: Parameter.Type.DOUBLE, int: Parameter.Type.INTEGER, bool: Parameter.Type.BOOL,
    str: Parameter.Type.STRING}
"""The ROS parameter type of each schema kind."""


class NodeParameterError(ValueError):
    """A node's start-up parameters are invalid; the message is the ParameterError text."""


def descriptor(spec: Spec, read_only: bool = False, with_range: bool = True
               ) -> ParameterDescriptor:
    """A ParameterDescriptor from a schema :class:`Spec` (the unit goes in the description)."""
    unit = f" [{spec.unit}]" if spec.unit else ""
    d = ParameterDescriptor(description=f"{spec.description}{unit}",
                            read_only=read_only or spec.read_only,
                            type=PARAMETER_TYPE[spec.kind].value)
    if with_range and spec.kind is float:
        lo = spec.lo if math.isfinite(spec.lo) else -_BIG
        hi = spec.hi if math.isfinite(spec.hi) else _BIG
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    if with_range and spec.kind is int:
        lo_i = int(spec.lo) if math.isfinite(spec.lo) else _INT64[0]
        hi_i = int(spec.hi) if math.isfinite(spec.hi) else _INT64[1]
        d.integer_range = [IntegerRange(from_value=lo_i, to_value=hi_i, step=1)]
    if spec.lo_open:
        d.additional_constraints = f"must be > {spec.lo:g} {spec.unit}"
    if spec.choices:
        d.additional_constraints = f"one of: {', '.join(spec.choices)}"
    return d


@dataclass
class _Schema:
    cls: type
    specs: dict[str, Spec]
    value: Any


def as_double(param: Parameter) -> Parameter:
    """An INTEGER parameter as the equal DOUBLE one (others unchanged)."""
    if param.type_ == Parameter.Type.INTEGER:
        return Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
    return param


class SchemaMixin:
    """Parameters from the core schema, for a Node or a LifecycleNode (see the module).

    ``schema_role`` (a key of :data:`~hydro_iso.core.params.NODE_SCHEMA`) names the node's
    entry; it is the role, not the node's name, which a remap may change."""

    schema_role: str = ""

    # provided by rclpy's Node
    _parameter_overrides: dict[str, Parameter]
    declare_parameter: Any
    get_name: Any
    set_descriptor: Any
    has_parameter: Any
    describe_parameter: Any
    get_parameter: Any
    add_on_set_parameters_callback: Any
    add_post_set_parameters_callback: Any

    def _init_schema(self) -> None:
        self._schemas: dict[type, _Schema] = {}
        self._schema_hooks: dict[type, Callable[[Any], None]] = {}
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._post_set_parameters)

    def _declare(self, name: str, default: Any, spec: Spec) -> Parameter:
        """declare_parameter with the override converted to the parameter's type where that
        loses nothing (:meth:`Spec.coerce`), a fractional one for an integer and a
        wrong-typed one refused as a :class:`NodeParameterError`."""
        override = self._parameter_overrides.get(name)
        if override is not None:
            value = spec.coerce(override.value)
            if spec.kind is int and isinstance(value, float):
                try:
                    spec.check(name, value)  # not whole, or not finite
                except ParameterError as err:
                    raise NodeParameterError(f"{self.get_name()}: {err}") from err
            if type(value) is not type(override.value):
                self._parameter_overrides[name] = Parameter(name, value=value)
        # writable and without a range until the values are validated, so an invalid
        # start-up value gets the schema's message (set_descriptor then adds both)
        d = descriptor(replace(spec, read_only=False), with_range=False)
        try:
            param: Parameter = self.declare_parameter(name, default, d)
        except InvalidParameterTypeException as err:
            shown = override.value if override is not None else "?"
            raise NodeParameterError(
                f"{self.get_name()}: {name} = {shown!r} has the wrong type; expected "
                f"{spec.kind.__name__}") from err
        return param

    def _group(self, cls: type) -> Group:
        for group in NODE_SCHEMA.get(self.schema_role, ()):
            if group.cls is cls:
                return group
        raise KeyError(f"{cls.__name__} is not in NODE_SCHEMA[{self.schema_role!r}]")

    # -- declaration ------------------------------------------------------------------------

    def declare_schema(self, cls: type[T], *, on_change: Callable[[T], None] | None = None,
                       defaults: Mapping[str, Any] | None = None) -> T:
        """Declare the group ``cls`` of the node's :data:`NODE_SCHEMA` entry and return the
        validated snapshot.

        ``defaults`` replaces schema defaults (``rt_priority``: by role).  ``on_change`` is
        called with the new snapshot after a successful live change of a writable field.

        Raises:
            NodeParameterError: a start-up value (params file or ``-p``) is invalid.
        """
        values: dict[str, Any] = {}
        declared: dict[str, Spec] = {}
        for name, (spec, default) in self._group(cls).specs().items():
            if defaults is not None and name in defaults:
                default = defaults[name]
            values[name] = self._declare(name, default, spec).value
            declared[name] = spec
        try:
            snapshot = from_mapping(cls, values, where=self.get_name())
        except ParameterError as err:
            raise NodeParameterError(f"{self.get_name()}: {err}") from err
        for name, spec in declared.items():
            self.set_descriptor(name, descriptor(spec))
        self._schemas[cls] = _Schema(cls, declared, snapshot)
        if on_change is not None:
            self._schema_hooks[cls] = on_change
        return snapshot

    def schema(self, cls: type[T]) -> T:
        """The current validated snapshot of ``cls``."""
        value: T = self._schemas[cls].value
        return value

    # -- live changes -----------------------------------------------------------------------

    def _candidates(self, params: Iterable[Parameter]) -> dict[type, Any]:
        """Snapshots with ``params`` applied; raises ParameterError on an invalid value."""
        out: dict[type, Any] = {}
        for cls, sch in self._schemas.items():
            changes = {p.name: sch.specs[p.name].coerce(p.value) for p in params
                       if p.name in sch.specs}
            if changes:
                out[cls] = replace(sch.value, **changes)
        return out

    def _prevalidate(self, params: list[Parameter]) -> SetParametersResult | None:
        """The ParameterError result for invalid writable values, before rclpy's range check."""
        writable = []
        for p in params:
            if not self.has_parameter(p.name) or self.describe_parameter(p.name).read_only:
                return None  # let rclpy report undeclared / read-only
            writable.append(p)
        try:
            self._candidates(writable)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return None

    def set_parameters_atomically(self, parameter_list: list[Parameter]
                                  ) -> SetParametersResult:
        """As rclpy, but an invalid value is rejected with the schema's ParameterError text
        (this is the path of the ``SetParameters`` and ``SetParametersAtomically`` services)."""
        parameter_list = [self._coerce(p) for p in parameter_list]
        rejected = self._prevalidate(parameter_list)
        if rejected is not None:
            return rejected
        result: SetParametersResult = super().set_parameters_atomically(  # type: ignore[misc]
            parameter_list)
        return result

    def _coerce(self, param: Parameter) -> Parameter:
        """An INTEGER value for a declared DOUBLE parameter becomes a DOUBLE."""
        if (param.type_ == Parameter.Type.INTEGER and self.has_parameter(param.name)
                and self.get_parameter(param.name).type_ == Parameter.Type.DOUBLE):
            return as_double(param)
        return param

    def set_parameters(self, parameter_list: list[Parameter]) -> list[SetParametersResult]:
        """As rclpy's, one parameter at a time, with the schema's validation messages."""
        return [self.set_parameters_atomically([p]) for p in parameter_list]

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        try:
            self._candidates(params)
        except ParameterError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _post_set_parameters(self, params: list[Parameter]) -> None:
        for cls, new in self._candidates(params).items():
            self._schemas[cls].value = new
            hook = self._schema_hooks.get(cls)
            if hook is not None:
                hook(new)

    def declared_schema(self) -> dict[str, Spec]:
        """Name -> spec of every parameter declared from the schema so far."""
        out: dict[str, Spec] = {}
        for sch in self._schemas.values():
            out.update(sch.specs)
        return out


class SchemaNode(SchemaMixin, Node):
    """A Node whose numeric parameters come from parameter dataclasses of the core schema."""

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._init_schema()


class SchemaLifecycleNode(SchemaMixin, LifecycleNode):
    """A managed (lifecycle) node with schema parameters (the plant, hardware drivers)."""

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._init_schema()
