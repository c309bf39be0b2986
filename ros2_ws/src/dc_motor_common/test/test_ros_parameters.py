"""DeclaredSettings declares a ParameterSet on a node and rebuilds it on a change at run time."""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
from typing import Iterator, List, Tuple

from dc_motor_common.parameters import parameter, ParameterSet
from dc_motor_common.ros_parameters import DeclaredSettings
import pytest
import rclpy
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter


@dataclass(frozen=True)
class Settings:
    """Two parameters, one of them writable."""

    sample_time: float = parameter(0.001, 'Sample period.', 's', lower=1e-6, upper=1.0)
    timeout: float = parameter(0.1, 'Timeout.', 's', lower=0.0, upper=10.0, read_only=False,
                               constraints='> 0')
    seed: int = parameter(0, 'Seed.', 'dimensionless', lower=0)

    def __post_init__(self) -> None:
        if not self.timeout > 0.0:
            raise ValueError(f'timeout = {self.timeout!r} is out of range: must be > 0 [s]')


PARAMETERS = ParameterSet(Settings)


@pytest.fixture
def context() -> Iterator[Context]:
    context = Context()
    rclpy.init(context=context, domain_id=int(os.environ.get('ROS_DOMAIN_ID', '0')))
    try:
        yield context
    finally:
        rclpy.shutdown(context=context)


def test_declared_with_descriptors_and_changed_with_reasons(context: Context) -> None:
    node = Node('declared', context=context,
                parameter_overrides=[Parameter('sample_time', value=0.002)])
    try:
        changes: List[Tuple[Settings, Settings]] = []
        declared = DeclaredSettings(node, PARAMETERS, lambda old, new: changes.append(
            (old, new)))
        assert declared.settings == Settings(sample_time=0.002)
        described = node.describe_parameter('timeout')
        assert (described.description, described.additional_constraints) == (
            'Timeout. [s]', '> 0')
        assert not described.read_only and node.describe_parameter('sample_time').read_only
        assert described.floating_point_range[0].to_value == 10.0
        seed = node.describe_parameter('seed').integer_range[0]
        assert (seed.from_value, seed.to_value) == (0, 2 ** 63 - 1)

        refused = node.set_parameters([Parameter('timeout', value=0.0)])[0]
        assert not refused.successful and refused.reason.startswith('timeout = 0.0')
        assert not node.set_parameters([Parameter('timeout', value=math.nan)])[0].successful
        assert not node.set_parameters([Parameter('sample_time', value=0.01)])[0].successful
        assert declared.settings.timeout == 0.1 and changes == []

        assert node.set_parameters([Parameter('timeout', value=0.5)])[0].successful
        assert declared.settings == Settings(sample_time=0.002, timeout=0.5)
        assert changes == [(Settings(sample_time=0.002), declared.settings)]
    finally:
        node.destroy_node()


@pytest.mark.parametrize(('override', 'error'), [
    (Parameter('timeout', value=0.0), ValueError),
    (Parameter('timeout', value=20.0), ParameterException),
    (Parameter('seed', value=1.0), ParameterException),
], ids=['refused-by-the-settings', 'out-of-the-range', 'wrong-type'])
def test_a_bad_override_destroys_the_node(context: Context, override: Parameter,
                                          error: type) -> None:
    node = Node('declared', context=context, parameter_overrides=[override])
    with pytest.raises(error):
        DeclaredSettings(node, PARAMETERS)
    with pytest.raises(Exception, match='destruction was requested'):  # InvalidHandle
        with node.handle:
            pass
