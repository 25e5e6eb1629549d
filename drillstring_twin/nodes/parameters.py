"""One way for every node to declare, validate and accept its parameters.

A node lists its :class:`~drillstring_twin.nodes.parameter_spec.ParameterSpec` table and
gives a :class:`ParameterGate` two functions: ``validate`` (the whole candidate set of
values, returns the reason for a refusal or None) and ``accept`` (called with the new
values once a change has been accepted). The gate declares every parameter with its
descriptor (type, range, read-only, documentation), logs and counts what the descriptors
refuse, refuses an inconsistent set with its reason, and hands accepted sets on.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from .parameter_spec import Apply, ParameterSpec, ParameterValue

_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
    tuple: ParameterType.PARAMETER_STRING_ARRAY,
}


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """The ROS descriptor of a parameter spec (type, range, read-only, documentation)."""
    result = ParameterDescriptor(
        name=spec.name,
        type=_TYPES[type(spec.default)],
        description=f"{spec.description} [{spec.unit}]; a change applies: {spec.apply.value}",
        read_only=spec.apply is Apply.START_UP,
    )
    if spec.choices:
        result.additional_constraints = "one of: " + ", ".join(spec.choices)
    if spec.low is not None and spec.high is not None:
        if isinstance(spec.default, int) and not isinstance(spec.default, bool):
            result.integer_range = [
                IntegerRange(from_value=int(spec.low), to_value=int(spec.high), step=1)
            ]
        else:
            result.floating_point_range = [
                FloatingPointRange(from_value=spec.low, to_value=spec.high, step=0.0)
            ]
    return result


Validate = Callable[[Mapping[str, ParameterValue]], str | None]
"""Why a full candidate set of values is refused, or None when it is consistent."""

Accept = Callable[[Mapping[str, ParameterValue], list[Parameter]], None]
"""Receives the accepted values and the parameters that changed."""

Refuse = Callable[[str], None]
"""Receives the reason of every refusal (to count and log it)."""


class ParameterGate:
    """Declares a node's parameters from specs and routes every change through checks.

    Declaring raises what rclpy raises for a bad start-up value (an out-of-range value in
    a params file, a wrong type); ``validate`` is then the caller's to run on
    :attr:`values` (start-up values are not passed through it here).
    """

    def __init__(
        self,
        node: Node,
        specs: Mapping[str, ParameterSpec],
        validate: Validate,
        accept: Accept,
        refuse: Refuse,
    ) -> None:
        self._specs = dict(specs)
        self._validate = validate
        self._accept = accept
        self._refuse = refuse
        for spec in self._specs.values():
            node.declare_parameter(spec.name, spec.default, descriptor(spec))
        self._values: dict[str, ParameterValue] = {
            name: node.get_parameter(name).value for name in self._specs
        }
        node.add_pre_set_parameters_callback(self._audit)
        node.add_on_set_parameters_callback(self._check)
        node.add_post_set_parameters_callback(self._commit)

    @property
    def values(self) -> dict[str, ParameterValue]:
        """The accepted value of every parameter (a copy)."""
        return dict(self._values)

    def _audit(self, parameters: list[Parameter]) -> list[Parameter]:
        """Report what the descriptors (type, range, read-only) are about to refuse."""
        for parameter in parameters:
            spec = self._specs.get(parameter.name)
            if spec is None:
                continue
            if spec.apply is Apply.START_UP:
                self._refuse(f"{spec.name} is read-only: it applies at start-up only")
                continue
            reason = spec.descriptor_refusal(parameter.value)
            if reason is not None:
                self._refuse(reason)
        return parameters

    def _candidate(self, parameters: list[Parameter]) -> dict[str, Any]:
        values: dict[str, Any] = dict(self._values)
        values.update({p.name: p.value for p in parameters if p.name in self._specs})
        return values

    def _check(self, parameters: list[Parameter]) -> SetParametersResult:
        reason = self._validate(self._candidate(parameters))
        if reason is not None:
            self._refuse(reason)
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _commit(self, parameters: list[Parameter]) -> None:
        self._values = self._candidate(parameters)
        changed = [p for p in parameters if p.name in self._specs]
        self._accept(self._values, changed)
