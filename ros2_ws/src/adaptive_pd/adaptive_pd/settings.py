"""Settings of the controller node as one frozen dataclass, whose fields are its ROS parameters.

Pure Python (no rclpy): each field is declared with ``dc_motor_common.parameters`` (the law
and the reference with the fields of their core dataclasses), and ``PARAMETERS`` lists them;
the node declares them with their descriptors and builds a ``ControllerSettings`` from their
values with ``ControllerSettings.from_parameters``. Every validation error is a
``ValueError`` whose message starts with the ROS name of the offending parameter (or names
every parameter of a combined constraint, such as ``a > B0/2``).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from dc_motor_common.parameters import group, parameter, ParameterSet, ParameterSettings

from .control import AdaptivePD
from .control_parameters import AdaptivePDParameters
from .reference import BezierReference
from .safety_settings import SafetySettings

__all__ = ['APPLIED_VOLTAGE_SOURCES', 'COMMAND_TYPES', 'PARAMETERS', 'ControllerSettings']

#: Message types of voltage_command (dc_motor_common.joint_io.COMMAND_TYPES).
COMMAND_TYPES = ('JointState', 'Float64MultiArray')
#: Where the safety checks take the applied voltage from (``applied_voltage_source``).
APPLIED_VOLTAGE_SOURCES = ('command', 'effort')
# Largest max_abs_position [rad]: beyond it kp * position could overflow.
_MAX_POSITION_LIMIT = 1e100


def _positive(name: str, value: object, unit: str) -> None:
    """Raise ValueError unless ``value`` is a finite float > 0 (bool and int refused)."""
    if isinstance(value, bool) or not isinstance(value, float):
        raise ValueError(f'{name} = {value!r} must be a floating-point number [{unit}]')
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} = {value!r} is out of range: must be finite and > 0 [{unit}]')


@dataclass(frozen=True)
class ControllerSettings(ParameterSettings):
    """Everything the controller node is configured with.

    Parameters
    ----------
    law : AdaptivePDParameters
        One ROS parameter per field, of the same name: ``a`` [1/s], ``A0`` [rad/(V s^2)],
        ``B0`` [1/s], ``voltage_limit`` [V], ``compensation``, ``velocity_band`` [rad/s],
        ``command_band`` [V], ``velocity_noise_budget`` [V], ``kp_budget_power``,
        ``position_source``, ``refine_tolerance``, ``chatter_samples``. The paper's
        values by default (a = 10 1/s, A0 = B0 = 1).
    reference : BezierReference
        ROS parameters ``reference.start`` [rad], ``reference.end`` [rad],
        ``reference.start_time`` [s], ``reference.duration`` [s]. The paper's move from
        0.2 rad to 1.2 rad in 1 s by default.
    safety : SafetySettings
        ROS parameters ``safety.<field>``: the limits of :mod:`adaptive_pd.safety`, on by
        default with wide values.
    estimate_timeout : float
        Wall time an encoder sample waits for the estimate with the same stamp before it is
        answered without one [s], > 0. The only parameter that may change at run time.
    time_restart_threshold : float
        An encoder stamp this much older than the newest one or more is a restart of the
        time base (a restarted simulator): the controller starts over [s], > 0. A smaller step
        back is an out-of-order sample, answered with the held command.
    max_abs_position : float
        An encoder position larger than this in magnitude is no position: the sample is
        answered at once with the held command, like a non-finite one, and counted [rad], in
        (0, 1e100]. The default, 1e9 rad, is far beyond any run.
    joint_name : str
        The joint whose position is read from the encoder's JointState (selected by name
        among several joints) and named in every JointState voltage_command; not empty.
    state_decimation : int
        ``~/state`` carries every this many-th answered sample [samples], >= 0; 0 publishes
        none. 1 (every sample) by default; a real-time deployment sets 10 or 0: the state is
        for review, off the path of the loop.
    command_type : str
        Message type of voltage_command, one of ``COMMAND_TYPES``: ``'JointState'``
        (``effort = [V]``, stamped with the sample it answers) or ``'Float64MultiArray'``
        (``data = [V]``, no stamp: what a ros2_control forward_command_controller takes).
    applied_voltage_source : str
        Where the safety checks take the voltage applied up to a sample from, one of
        ``APPLIED_VOLTAGE_SOURCES``: ``'command'`` (the command that answered the previous
        sample) or ``'effort'`` (the joint's effort in the encoder message, for a drive that
        reports the voltage it applied over the interval, as ``motor_sim`` does).

    Raises
    ------
    ValueError
        If a field is invalid; the message starts with the ROS name of the parameter and gives
        the value and the allowed range.
    """

    law: AdaptivePDParameters = group(AdaptivePDParameters)
    reference: BezierReference = group(BezierReference, 'reference.')
    safety: SafetySettings = group(SafetySettings, 'safety.')
    estimate_timeout: float = parameter(
        0.05, 'Wall time an encoder sample waits for the estimate with its stamp before it is '
        'answered without one (initial gains, no compensation); may change at run time',
        's', lower=0.0, upper=3600.0, read_only=False, constraints='> 0')
    time_restart_threshold: float = parameter(
        0.01, 'An encoder stamp older than the newest by at least this is a restart of the '
        'time base and restarts the controller; a smaller step back is an out-of-order '
        'sample', 's', lower=0.0, constraints='> 0')
    max_abs_position: float = parameter(
        1e9, 'An encoder position larger than this in magnitude is no position: answered '
        'with the held command, like a non-finite one', 'rad', lower=0.0,
        upper=_MAX_POSITION_LIMIT, constraints='> 0')
    joint_name: str = parameter(
        'motor', 'The joint read from the encoder JointState (by name, among several) and '
        'named in every JointState voltage_command', constraints='not empty')
    state_decimation: int = parameter(
        1, '~/state carries every this many-th answered sample (0: none); for review, off the '
        'path of the loop in real time', 'samples', lower=0, upper=1_000_000,
        constraints='>= 0')
    command_type: str = parameter(
        'JointState', "Message type of voltage_command: 'JointState' (effort, stamped with "
        "the sample) or 'Float64MultiArray' (data, for a forward_command_controller)",
        constraints="one of 'JointState', 'Float64MultiArray'")
    applied_voltage_source: str = parameter(
        'command', "Voltage the safety checks take as applied up to a sample: 'command', "
        "the command that answered the previous sample; 'effort', the joint's effort in the "
        'encoder message (a drive that reports the voltage it applied: in real time a late '
        'command leaves it different from the previous command)',
        constraints=f'one of {APPLIED_VOLTAGE_SOURCES}')

    def __post_init__(self) -> None:
        """Validate the fields (see the class docstring)."""
        if not isinstance(self.law, AdaptivePDParameters):
            raise ValueError(f'law must be an AdaptivePDParameters, got {self.law!r}')
        if not isinstance(self.reference, BezierReference):
            raise ValueError(f'reference must be a BezierReference, got {self.reference!r}')
        if not isinstance(self.safety, SafetySettings):
            raise ValueError(f'safety must be a SafetySettings, got {self.safety!r}')
        _positive('estimate_timeout', self.estimate_timeout, 's')
        _positive('time_restart_threshold', self.time_restart_threshold, 's')
        _positive('max_abs_position', self.max_abs_position, 'rad')
        if (isinstance(self.state_decimation, bool) or not isinstance(self.state_decimation, int)
                or self.state_decimation < 0):
            raise ValueError(f'state_decimation = {self.state_decimation!r} is out of range: '
                             'must be an integer >= 0 [samples]')
        if self.max_abs_position > _MAX_POSITION_LIMIT:
            raise ValueError(
                f'max_abs_position = {self.max_abs_position!r} is out of range: must be <= '
                f'{_MAX_POSITION_LIMIT:g} [rad]')
        if not isinstance(self.joint_name, str) or not self.joint_name:
            raise ValueError(f'joint_name = {self.joint_name!r} is invalid: must not be empty')
        if self.command_type not in COMMAND_TYPES:
            raise ValueError(f'command_type = {self.command_type!r} is invalid: must be one '
                             f'of {COMMAND_TYPES}')
        if self.applied_voltage_source not in APPLIED_VOLTAGE_SOURCES:
            raise ValueError(f'applied_voltage_source = {self.applied_voltage_source!r} is '
                             f'invalid: must be one of {APPLIED_VOLTAGE_SOURCES}')

    def make_controller(self) -> AdaptivePD:
        """Build a controller core in its initial state from these settings."""
        return AdaptivePD.from_parameters(self.law, reference=self.reference,
                                          safety=self.safety)


#: The ROS parameters of the controller node, in the order of the fields.
PARAMETERS: ParameterSet[ControllerSettings] = ControllerSettings.parameter_set()
