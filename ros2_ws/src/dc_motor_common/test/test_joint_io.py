"""One joint out of JointState messages, and the command in either message type."""

import math

from dc_motor_common.joint_io import (
    command_message, command_type, CommandMessage, joint_index, joint_value, read_command)
from dc_motor_common.ros_common import stamp_to_ns
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray


@pytest.mark.parametrize(('names', 'expected'), [
    ([], 0),
    (['motor'], 0),
    (['base', 'wrist', 'motor'], 2),
    (['base', 'motor', 'motor'], 1),
    (['base', 'wrist'], None),
    (['Motor'], None),
], ids=['unnamed', 'single', 'last-of-three', 'first-of-equal', 'absent', 'case-matters'])
def test_joint_index_finds_the_joint_by_name(names, expected) -> None:
    assert joint_index(names, 'motor') == expected


def test_joint_value_tells_an_absent_interface_from_a_nan() -> None:
    assert joint_value([1.0, 2.0, 3.0], 2) == 3.0
    assert joint_value([1.0], 2) is None  # the array does not reach the joint
    assert joint_value([], 0) is None
    value = joint_value([math.nan], 0)
    assert value is not None and math.isnan(value)


def test_a_joint_state_command_round_trips_with_its_stamp() -> None:
    msg = command_message('JointState', 'motor', 1_234_000_567, -2.5)
    assert isinstance(msg, JointState)
    assert list(msg.name) == ['motor'] and list(msg.effort) == [-2.5]
    assert stamp_to_ns(msg.header.stamp) == 1_234_000_567
    assert read_command(msg, 'motor') == (-2.5, 1_234_000_567)
    assert read_command(msg, 'other') == (None, 1_234_000_567)


def test_a_float64_multi_array_command_has_one_value_and_no_stamp() -> None:
    msg = command_message('Float64MultiArray', 'motor', 1_000_000, 3.25)
    assert isinstance(msg, Float64MultiArray)
    assert list(msg.data) == [3.25]
    assert read_command(msg, 'motor') == (3.25, None)
    assert read_command(Float64MultiArray(), 'motor') == (None, None)


def test_command_type_names_the_message_class() -> None:
    assert command_type('JointState') is JointState
    assert command_type('Float64MultiArray') is Float64MultiArray
    with pytest.raises(ValueError, match='^command_type'):
        command_type('Float64')


@pytest.mark.parametrize('name', ['JointState', 'Float64MultiArray'])
def test_a_refilled_command_message_equals_a_new_one(name) -> None:
    command = CommandMessage(name, 'motor')
    for stamp, voltage in ((1_000_000, 3.25), (2_999_999_999, -0.5), (0, 0.0)):
        assert command.fill(stamp, voltage) == command_message(name, 'motor', stamp, voltage)
    with pytest.raises(ValueError, match='^command_type'):
        CommandMessage('Float64', 'motor')
