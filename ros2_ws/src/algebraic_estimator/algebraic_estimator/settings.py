"""Settings of the estimator node as one frozen dataclass, whose fields are its ROS parameters.

Pure Python (no rclpy): the core's settings (``EstimatorSettings``, every field a read-only
parameter of the same name) and the node's own, each declared with
``dc_motor_common.parameters``. ``PARAMETERS`` lists all of them, in order; the node declares
them with their descriptors, and ``CORE_PARAMETERS`` lists the core's alone (for a tool that
builds the core from the node's parameter files). Every validation error is a ``ValueError``
whose message starts with the ROS name of the offending parameter.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from dc_motor_common.parameters import group, parameter, ParameterSet, ParameterSettings

from .estimator import EstimatorSettings

__all__ = ['COMMAND_TYPES', 'CORE_PARAMETERS', 'PARAMETERS', 'VOLTAGE_SOURCES', 'NodeSettings']

#: Where the voltage of a sample comes from (the ``voltage_source`` parameter).
VOLTAGE_SOURCES = ('effort', 'applied_voltage', 'command')
#: Message types of voltage_command (``dc_motor_common.joint_io.COMMAND_TYPES``).
COMMAND_TYPES = ('JointState', 'Float64MultiArray')
# Largest max_abs_position [rad]: the identifier's normal equations hold squares of weighted
# sums of positions, which overflow above about 1e154 rad.
_MAX_POSITION_LIMIT = 1e100


@dataclass(frozen=True)
class NodeSettings(ParameterSettings):
    """Everything the estimator node is configured with: the core's settings and its own.

    Parameters
    ----------
    core : EstimatorSettings
        The core's settings, one read-only ROS parameter per field, of the same name: the
        estimator is built once (``~/restart`` only restarts identification).
    pairing_horizon : int
        A half of a sample (encoder or applied_voltage) whose other half has not come when
        the newest stamp is this many sample times later is discarded [samples], >= 1.
    ready_warn_time : float
        /diagnostics warns when identification has run this long in sample time without
        the estimator becoming ready [s], > 0.
    max_abs_position : float
        An encoder position larger than this in magnitude is taken as missing (counted as
        ``position_out_of_range``, then handed to the core as NaN) [rad], in (0, 1e100]. The
        default, 1e9 rad, is far beyond any run and far below where the identifier's sums of
        squares overflow (about 1e154 rad): a position of 1e300 rad would overflow them and
        put a velocity of 1e301 rad/s in the state estimates for a whole state window.
    joint_name : str
        The joint whose position (and effort) the node reads from JointState messages of one
        or several joints; not empty. A message without names is a single-joint one.
    voltage_source : str
        Where the voltage of a sample comes from, one of ``VOLTAGE_SOURCES``: ``'effort'``
        (the joint's effort in the encoder message), ``'applied_voltage'`` (the topic of that
        name, paired by stamp) or ``'command'`` (the command that answered the previous
        sample: the clamp and any delay of the real drive are then unseen).
    command_type : str
        Type of ``voltage_command`` with ``voltage_source = 'command'``, one of
        ``COMMAND_TYPES`` (``'JointState'``, stamped: exact pairing; ``'Float64MultiArray'``:
        the latest command received before the sample).

    Raises
    ------
    ValueError
        Naming the parameter, its value and the allowed range.
    """

    core: EstimatorSettings = group(EstimatorSettings)
    pairing_horizon: int = parameter(
        50, 'A half of a sample whose other half has not come when the newest stamp is this '
        'many sample times later is discarded and counted', 'samples', lower=1,
        upper=100_000, read_only=False)
    ready_warn_time: float = parameter(
        1.0, '/diagnostics warns when identification has run this long in sample time '
        'without becoming ready', 's', lower=0.0, upper=3600.0, read_only=False)
    max_abs_position: float = parameter(
        1e9, 'An encoder position larger than this in magnitude is taken as missing (bridged '
        'or rejected like NaN) and counted', 'rad', lower=0.0, upper=_MAX_POSITION_LIMIT,
        read_only=False)
    # Read-only: the subscriptions are made for them at start.
    joint_name: str = parameter(
        'motor', 'Joint whose position (and effort) is read from the JointState messages, '
        'selected by name among several joints', constraints='not empty')
    voltage_source: str = parameter(
        'applied_voltage', "Voltage of a sample: 'effort', the joint's effort in the same "
        "encoder message; 'applied_voltage', that topic's effort with the same stamp; "
        "'command', the command that answered the previous sample (for a driver that "
        "reports no voltage; the drive's clamp and delay are then unseen)",
        constraints=f'one of {VOLTAGE_SOURCES}')
    command_type: str = parameter(
        'JointState', "Type of voltage_command with voltage_source 'command': 'JointState' "
        "(stamped, paired exactly) or 'Float64MultiArray' (the latest one received)",
        constraints=f'one of {COMMAND_TYPES}')

    def __post_init__(self) -> None:
        """Validate the fields (see the class docstring)."""
        if not isinstance(self.core, EstimatorSettings):
            raise ValueError(f'core must be an EstimatorSettings, got {self.core!r}')
        if (isinstance(self.pairing_horizon, bool) or not isinstance(self.pairing_horizon, int)
                or not 1 <= self.pairing_horizon <= 100_000):
            raise ValueError(
                f'pairing_horizon = {self.pairing_horizon!r} is out of range: must be an '
                'integer in [1, 100000] [samples]')
        if (isinstance(self.ready_warn_time, bool) or not isinstance(self.ready_warn_time, float)
                or not (math.isfinite(self.ready_warn_time) and self.ready_warn_time > 0.0)):
            raise ValueError(
                f'ready_warn_time = {self.ready_warn_time!r} is out of range: must be finite '
                'and > 0 [s]')
        if (isinstance(self.max_abs_position, bool)
                or not isinstance(self.max_abs_position, float)
                or not 0.0 < self.max_abs_position <= _MAX_POSITION_LIMIT):
            raise ValueError(
                f'max_abs_position = {self.max_abs_position!r} is out of range: must be in '
                f'(0, {_MAX_POSITION_LIMIT:g}] [rad]')
        if not isinstance(self.joint_name, str) or not self.joint_name:
            raise ValueError(f'joint_name = {self.joint_name!r} is invalid: must not be empty')
        if self.voltage_source not in VOLTAGE_SOURCES:
            raise ValueError(f'voltage_source = {self.voltage_source!r} is invalid: must be '
                             f'one of {VOLTAGE_SOURCES}')
        if self.command_type not in COMMAND_TYPES:
            raise ValueError(f'command_type = {self.command_type!r} is invalid: must be one '
                             f'of {COMMAND_TYPES}')


#: The ROS parameters of the estimator node: the core's, then the node's own.
PARAMETERS: ParameterSet[NodeSettings] = NodeSettings.parameter_set()
#: The core's alone (``EstimatorSettings``).
CORE_PARAMETERS: ParameterSet[EstimatorSettings] = ParameterSet(EstimatorSettings)
