"""The rclpy side of :mod:`dc_motor_common.parameters`: descriptors, declaration, changes.

A node declares the parameters of its settings dataclass with one :class:`DeclaredSettings`
and reads the settings in effect from it; a change at run time is rebuilt and validated in
the on-set-parameters callback (refused with the reason), and adopted after it.
"""

from __future__ import annotations

from typing import Callable, Dict, Generic, List, Optional, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter as RosParameter

from .parameters import Parameter, ParameterSet

__all__ = ['DeclaredSettings', 'descriptor']

S = TypeVar('S')


def descriptor(item: Parameter) -> ParameterDescriptor:
    """Return the descriptor of a parameter: description with unit, range, read-only."""
    described = ParameterDescriptor(
        name=item.name, description=item.spec.text, read_only=item.spec.read_only,
        additional_constraints=item.spec.constraints)
    bounds = item.bounds
    if bounds is not None:
        lower, upper = bounds
        if item.type_name == 'integer':
            described.integer_range = [IntegerRange(
                from_value=int(lower), to_value=int(upper), step=1)]
        else:
            described.floating_point_range = [FloatingPointRange(
                from_value=float(lower), to_value=float(upper), step=0.0)]
    return described


class DeclaredSettings(Generic[S]):
    """The parameters of a settings dataclass, declared on a node, and the settings in effect.

    Parameters
    ----------
    node : rclpy.node.Node
        The node; every parameter of ``parameters`` is declared on it with its default and
        descriptor (overrides from the command line or ``parameter_overrides`` apply).
    parameters : ParameterSet
        The parameters of the settings dataclass.
    on_change : callable, optional
        Called with (old settings, new settings) after an accepted change at run time that
        changed them.

    Raises
    ------
    ValueError
        If the declared values give invalid settings (the message names the parameter); the
        node is destroyed first.
    rclpy.exceptions.ParameterException
        If an override has the wrong type or is outside its descriptor range; the node is
        destroyed first.
    """

    def __init__(self, node: Node, parameters: ParameterSet[S],
                 on_change: Optional[Callable[[S, S], None]] = None) -> None:
        self._parameters = parameters
        self._on_change = on_change
        try:
            values = {item.name: node.declare_parameter(
                item.name, item.default, descriptor(item)).value
                for item in parameters.parameters}
            self._settings = parameters.build(values)
        except Exception:
            node.destroy_node()
            raise
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    @property
    def settings(self) -> S:
        """The settings in effect."""
        return self._settings

    def _values(self, changed: List[RosParameter]) -> Dict[str, object]:
        return {item.name: item.value for item in changed if item.name in self._parameters}

    def _validate(self, changed: List[RosParameter]) -> SetParametersResult:
        """Refuse a change that would give invalid settings, with the reason."""
        try:
            self._parameters.build(self._values(changed), base=self._settings)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, changed: List[RosParameter]) -> None:
        """Adopt an accepted change and tell the node."""
        values = self._values(changed)
        if not values:
            return
        old = self._settings
        self._settings = self._parameters.build(values, base=old)
        if self._on_change is not None and self._settings != old:
            self._on_change(old, self._settings)
