"""One joint's values out of JointState messages, and the command as either message type.

The driver contract of the graph (docs/interfaces.md) follows ros2_control:

- ``joint_state_broadcaster`` publishes every joint of a robot in one ``sensor_msgs/JointState``
  whose order is not guaranteed; a joint without a state interface has no entry in that
  array (the array is empty or shorter than ``name``). The nodes select their joint by name
  with ``joint_index`` and read one array with ``joint_value``.
- A ``forward_command_controller`` takes ``std_msgs/Float64MultiArray`` (one value per joint
  of that controller, no stamp); the graph's own drivers take a stamped ``JointState`` whose
  ``effort`` is the voltage. ``command_message`` builds either, ``read_command`` reads either.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence, Tuple, Type

from dc_motor_common.ros_common import NS_PER_S, stamp_to_ns, time_msg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

__all__ = [
    'COMMAND_TYPES', 'FLOAT64_MULTI_ARRAY', 'JOINT_STATE', 'CommandMessage', 'command_message',
    'command_type', 'joint_index', 'joint_value', 'read_command']

#: Names of the two command message types, as the ``command_type`` parameters take them.
JOINT_STATE = 'JointState'
FLOAT64_MULTI_ARRAY = 'Float64MultiArray'
COMMAND_TYPES = (JOINT_STATE, FLOAT64_MULTI_ARRAY)


def joint_index(names: Sequence[str], joint_name: str) -> Optional[int]:
    """Return the index of ``joint_name`` in the ``name`` array of a JointState.

    Parameters
    ----------
    names : sequence of str
        ``msg.name``. An empty one is a single-joint message that names no joint: index 0.
    joint_name : str
        The joint to find; the first of equal names counts.

    Returns
    -------
    int or None
        The index, or None if the message names joints and this one is not among them.
    """
    if len(names) == 0 or names[0] == joint_name:
        return 0  # the single-joint driver: no search
    for index, name in enumerate(names):
        if name == joint_name:
            return index
    return None


def joint_value(values: Sequence[float], index: int) -> Optional[float]:
    """Return ``values[index]`` as a float, or None where the array does not reach the joint.

    Parameters
    ----------
    values : sequence of float
        ``msg.position``, ``msg.velocity`` or ``msg.effort`` of a JointState.
    index : int
        From ``joint_index``.

    Returns
    -------
    float or None
        None means the joint has no such interface in this message (not a NaN value, which is
        returned as it is).
    """
    return float(values[index]) if index < len(values) else None


def command_type(name: str) -> Type[Any]:
    """Return the message class of a ``command_type`` parameter value.

    Raises
    ------
    ValueError
        If ``name`` is not one of ``COMMAND_TYPES``.
    """
    if name == JOINT_STATE:
        return JointState
    if name == FLOAT64_MULTI_ARRAY:
        return Float64MultiArray
    raise ValueError(f'command_type = {name!r} is invalid: must be one of {COMMAND_TYPES}')


def command_message(name: str, joint_name: str, stamp_ns: int, voltage_v: float) -> Any:
    """Return the command of one sample as a message of type ``name``.

    Parameters
    ----------
    name : str
        ``'JointState'``: ``name = [joint_name]``, ``effort = [voltage_v]``, stamped
        ``stamp_ns`` (the sample it answers). ``'Float64MultiArray'``: ``data = [voltage_v]``,
        the form a forward_command_controller of this one joint takes; it has no stamp.
    joint_name : str
        The joint.
    stamp_ns : int
        Stamp of the sample answered [ns].
    voltage_v : float
        The command [V].
    """
    if name == FLOAT64_MULTI_ARRAY:
        return Float64MultiArray(data=[voltage_v])
    msg = JointState(name=[joint_name], effort=[voltage_v])
    msg.header.stamp = time_msg(stamp_ns)
    return msg


class CommandMessage:
    """The command message of a controller, refilled for every sample.

    ``fill`` gives the message ``command_message`` would build, without building one: a
    message's constructor costs several times its publish's conversion in rclpy, and the
    publish copies the message, so that one instance serves every sample.

    Parameters
    ----------
    name : str
        ``'JointState'`` or ``'Float64MultiArray'``, as for ``command_message``.
    joint_name : str
        The joint of a JointState command.

    Raises
    ------
    ValueError
        If ``name`` is not one of ``COMMAND_TYPES``.
    """

    def __init__(self, name: str, joint_name: str) -> None:
        command_type(name)
        self._stamped = name == JOINT_STATE
        self._message = command_message(name, joint_name, 0, 0.0)

    def fill(self, stamp_ns: int, voltage_v: float) -> Any:
        """Return the message with the command ``voltage_v`` [V] of sample ``stamp_ns`` [ns]."""
        msg = self._message
        if self._stamped:
            msg.effort[0] = voltage_v
            stamp = msg.header.stamp
            stamp.sec, stamp.nanosec = divmod(stamp_ns, NS_PER_S)
        else:
            msg.data[0] = voltage_v
        return msg


def read_command(msg: Any, joint_name: str) -> Tuple[Optional[float], Optional[int]]:
    """Return the voltage [V] and the stamp [ns] of a command message of either type.

    Parameters
    ----------
    msg : JointState or Float64MultiArray
        A JointState command gives the ``effort`` of ``joint_name`` and its stamp; a
        Float64MultiArray gives ``data[0]`` and no stamp.
    joint_name : str
        The joint of a JointState command.

    Returns
    -------
    tuple
        (voltage or None, stamp or None). The voltage is None when the message has none for
        the joint (not named, or an empty array); a non-finite one is returned as it is.
    """
    if isinstance(msg, Float64MultiArray):
        return (float(msg.data[0]) if len(msg.data) else None), None
    stamp = stamp_to_ns(msg.header.stamp)
    index = joint_index(msg.name, joint_name)
    return (None if index is None else joint_value(msg.effort, index)), stamp
