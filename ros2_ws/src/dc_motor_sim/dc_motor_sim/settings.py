"""Settings of the motor_sim node as one frozen dataclass, whose fields are its ROS parameters.

Pure Python (no rclpy): each field is declared with ``dc_motor_common.parameters`` (the
motor, the encoder and the plant options with the fields of their core dataclasses), and
``PARAMETERS`` lists them; the node declares them with their descriptors and builds a
``SimSettings`` from their values with ``SimSettings.from_parameters``. Every validation error
is a ``ValueError`` whose message starts with the ROS name of the offending parameter.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Optional

from dc_motor_common.parameters import group, parameter, ParameterSet, ParameterSettings
from dc_motor_sim.plant_parameters import EncoderParameters, MotorParameters, PlantOptions

__all__ = ['LOCKSTEP', 'MODES', 'PARAMETERS', 'REALTIME', 'SimSettings']

LOCKSTEP = 'lockstep'
REALTIME = 'realtime'
MODES = (LOCKSTEP, REALTIME)

# Relative tolerance [dimensionless] under which duration / sample_time counts as an integer,
# so that duration = 1.0 at sample_time = 0.001 gives N = 1000 and not 1001.
_WHOLE_SAMPLES_TOLERANCE = 1e-9


def _finite(name: str, value: object, lower: Optional[float], strict: bool, unit: str) -> None:
    """Raise ValueError unless ``value`` is a finite real number above ``lower``.

    Parameters
    ----------
    name : str
        ROS name of the parameter, for the message.
    value : object
        Value to check.
    lower : float or None
        Lower bound in ``unit``; None for no bound.
    strict : bool
        True if the bound is exclusive.
    unit : str
        Unit of the parameter, for the message.

    Raises
    ------
    ValueError
        If the value is not a real number (bool included), not finite or out of range.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{name} = {value!r} must be a real number [{unit}]')
    in_range = lower is None or (value > lower if strict else value >= lower)
    if not (math.isfinite(value) and in_range):
        bound = '' if lower is None else f' and {">" if strict else ">="} {lower:g}'
        raise ValueError(f'{name} = {value!r} is out of range: must be finite{bound} [{unit}]')


@dataclass(frozen=True)
class SimSettings(ParameterSettings):
    """Everything the motor_sim node is configured with.

    Parameters
    ----------
    motor : MotorParameters
        A [rad/(s^2 V)], B [1/s], mu [rad/s^2] and voltage_limit [V] (ROS parameters ``A``,
        ``B``, ``mu``, ``voltage_limit``). Table 1 of the paper by default.
    encoder : EncoderParameters
        ROS parameters ``encoder.counts_per_revolution`` [counts], ``encoder.gear_ratio``
        [dimensionless], ``encoder.noise_std`` [rad], ``encoder.seed``, and the fault
        ``fault.encoder_frozen_from`` [s].
    plant : PlantOptions
        Departures from the paper's model, ROS parameters ``plant.electrical_lag`` [s],
        ``plant.command_delay`` [samples], ``plant.breakaway_ratio``,
        ``plant.friction_asymmetry`` [dimensionless] and ``plant.offset`` [rad/s^2]; none by
        default.
    sample_time : float
        Sample period [s], > 0 and at least 1 ns. 1 kHz by default.
    mode : str
        ``'lockstep'`` (each step waits for the command answering the previous sample) or
        ``'realtime'`` (steps follow the wall clock).
    initial_position : float
        Position of the output at t = 0 [rad], finite.
    initial_velocity : float
        Velocity of the output at t = 0 [rad/s], finite.
    command_timeout : float
        Real-time mode: after this long without a valid command the voltage drops to 0 V [s],
        >= 0; 0 disables the timeout.
    duration : float
        Simulated time after which the sim stops stepping [s], >= 0; 0 runs until stopped.
    joint_name : str
        Name of the joint in every JointState the node publishes; not empty.
    publish_clock : bool
        True to publish the simulated time on ``/clock``.
    publish_applied_voltage : bool
        True to publish the applied voltage also on ``applied_voltage``, apart from the
        ``encoder`` message that carries it as ``effort`` (the two-topic form of a driver).
    wait_for_subscribers : int
        Lock-step: matched subscriptions of ``encoder`` needed before sample 0 is published,
        >= 0 (ROS parameter ``lockstep.wait_for_subscribers``).
    resend_period : float
        Lock-step: wall time without the answering command after which the current sample is
        published again [s], > 0 (ROS parameter ``lockstep.resend_period``).
    realtime_wait_for_subscribers : int
        Real time: matched subscriptions of ``encoder`` (and a ``voltage_command``
        publisher) needed before sample 0, >= 0; 0 starts at once (ROS parameter
        ``realtime.wait_for_subscribers``).
    ground_truth_decimation : int
        Real time: ``ground_truth`` carries every this many-th sample and the last one
        [samples], >= 0; 0 publishes none (ROS parameter
        ``realtime.ground_truth_decimation``). Lock-step publishes every sample.
    clock_decimation : int
        Real time: ``/clock`` carries every this many-th sample time and the last one
        [samples], >= 0; 0 publishes none (ROS parameter ``realtime.clock_decimation``).
        Lock-step publishes every sample time.
    reversed_wiring : bool
        Fault: the motor is wired the other way round, so the plant runs with -A (ROS
        parameter ``fault.reversed_wiring``); ``plant_motor`` is what it runs.

    Raises
    ------
    ValueError
        If a field is invalid; the message starts with the ROS name of the parameter and gives
        the value and the allowed range.

    Notes
    -----
    The stamp of sample k is ``k * sample_period_ns`` integer nanoseconds, so that stamps do
    not drift however long the run. The motor is stepped with ``sample_time`` itself.
    """

    motor: MotorParameters = group(MotorParameters)
    encoder: EncoderParameters = group(
        EncoderParameters, 'encoder.', names={'frozen_from': 'fault.encoder_frozen_from'})
    plant: PlantOptions = group(PlantOptions, 'plant.')
    sample_time: float = parameter(
        0.001, 'Sample period of the encoder and of the command hold', 's', lower=1e-6,
        upper=1.0)
    mode: str = parameter(
        LOCKSTEP, "'lockstep': each step waits for the command answering the previous "
        "sample; 'realtime': steps follow the wall clock",
        constraints="one of 'lockstep', 'realtime'")
    initial_position: float = parameter(0.0, 'Position of the output at t = 0', 'rad',
                                        constraints='finite')
    initial_velocity: float = parameter(0.0, 'Velocity of the output at t = 0', 'rad/s',
                                        constraints='finite')
    command_timeout: float = parameter(
        0.1, 'Real-time mode: without a valid command for this long the voltage drops to '
        '0 V; 0 disables it', 's', lower=0.0, read_only=False)
    duration: float = parameter(
        0.0, 'Simulated time after which the sim stops stepping and idles; 0 runs until '
        'stopped', 's', lower=0.0)
    joint_name: str = parameter(
        'motor', 'Joint name in every JointState published, and the joint whose effort a '
        'voltage_command of several joints gives', constraints='not empty')
    publish_clock: bool = parameter(True, 'Publish the simulated time on /clock')
    publish_applied_voltage: bool = parameter(
        True, 'Publish the applied voltage also on applied_voltage (the two-topic form), '
        'besides the effort of each encoder message')
    wait_for_subscribers: int = parameter(
        1, 'Lock-step: matched subscriptions of encoder needed before sample 0 is published',
        'subscriptions', lower=0, upper=1000, name='lockstep.wait_for_subscribers')
    resend_period: float = parameter(
        0.5, 'Lock-step: wall time without the answering command after which the current '
        'sample is published again', 's', lower=0.0, constraints='> 0',
        name='lockstep.resend_period')
    realtime_wait_for_subscribers: int = parameter(
        0, 'Real time: matched subscriptions of encoder (and a voltage_command publisher) '
        'needed before sample 0; 0 = start at once, as a drive does', 'subscriptions',
        lower=0, upper=1000, name='realtime.wait_for_subscribers')
    ground_truth_decimation: int = parameter(
        10, 'Real time: ground_truth carries every this many-th sample and the last one; '
        '0 = none; lock-step publishes every sample', 'samples', lower=0, upper=1_000_000,
        name='realtime.ground_truth_decimation')
    clock_decimation: int = parameter(
        10, 'Real time: /clock carries every this many-th sample time and the last one; '
        '0 = none; lock-step publishes every sample time', 'samples', lower=0,
        upper=1_000_000, name='realtime.clock_decimation')
    reversed_wiring: bool = parameter(
        False, 'Fault: the motor is wired the other way round, so a positive voltage turns '
        'it backwards (the plant runs with -A; ground_truth/parameters publishes -A)',
        name='fault.reversed_wiring')

    def __post_init__(self) -> None:
        """Validate the fields (see the class docstring)."""
        if not isinstance(self.motor, MotorParameters):
            raise ValueError(f'motor must be a MotorParameters, got {self.motor!r}')
        if not isinstance(self.encoder, EncoderParameters):
            raise ValueError(f'encoder must be an EncoderParameters, got {self.encoder!r}')
        if not isinstance(self.plant, PlantOptions):
            raise ValueError(f'plant must be a PlantOptions, got {self.plant!r}')
        if not isinstance(self.reversed_wiring, bool):
            raise ValueError(f'fault.reversed_wiring = {self.reversed_wiring!r} must be a bool')
        _finite('sample_time', self.sample_time, 0.0, True, 's')
        if round(self.sample_time * 1e9) < 1:
            raise ValueError(
                f'sample_time = {self.sample_time!r} is out of range: must be >= 1e-09 [s]')
        if self.mode not in MODES:
            raise ValueError(f'mode = {self.mode!r} is invalid: must be one of {MODES}')
        _finite('initial_position', self.initial_position, None, False, 'rad')
        _finite('initial_velocity', self.initial_velocity, None, False, 'rad/s')
        _finite('command_timeout', self.command_timeout, 0.0, False, 's')
        _finite('duration', self.duration, 0.0, False, 's')
        if not isinstance(self.joint_name, str) or not self.joint_name:
            raise ValueError(f'joint_name = {self.joint_name!r} is invalid: must not be empty')
        if not isinstance(self.publish_clock, bool):
            raise ValueError(f'publish_clock = {self.publish_clock!r} must be a bool')
        if not isinstance(self.publish_applied_voltage, bool):
            raise ValueError(f'publish_applied_voltage = {self.publish_applied_voltage!r} '
                             'must be a bool')
        if (isinstance(self.wait_for_subscribers, bool)
                or not isinstance(self.wait_for_subscribers, int)
                or self.wait_for_subscribers < 0):
            raise ValueError(
                f'lockstep.wait_for_subscribers = {self.wait_for_subscribers!r} is out of '
                'range: must be an integer >= 0 [subscriptions]')
        _finite('lockstep.resend_period', self.resend_period, 0.0, True, 's')
        for name, value in (('realtime.wait_for_subscribers', self.realtime_wait_for_subscribers),
                            ('realtime.ground_truth_decimation', self.ground_truth_decimation),
                            ('realtime.clock_decimation', self.clock_decimation)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f'{name} = {value!r} is out of range: must be an integer '
                                 '>= 0 [samples]')

    @property
    def plant_motor(self) -> MotorParameters:
        """Parameters the plant runs with: ``motor``, with A negated if ``reversed_wiring``."""
        if self.reversed_wiring:
            return replace(self.motor, A=-self.motor.A)
        return self.motor

    @property
    def sample_period_ns(self) -> int:
        """Sample period in integer nanoseconds, round(sample_time * 1e9) [ns]."""
        return round(self.sample_time * 1e9)

    @property
    def final_sample(self) -> Optional[int]:
        """Index N of the last sample, the first with t_N >= duration; None if unbounded.

        A run of ``duration`` seconds publishes the N + 1 samples k = 0..N.
        """
        if self.duration == 0.0:
            return None
        ratio = self.duration / self.sample_time
        whole = round(ratio)
        if abs(ratio - whole) <= _WHOLE_SAMPLES_TOLERANCE * max(1.0, ratio):
            return max(whole, 1)
        return math.ceil(ratio)

    def stamp_ns(self, sample: int) -> int:
        """Stamp of sample k, t_k = k * sample_period_ns [ns]."""
        return sample * self.sample_period_ns


#: The ROS parameters of the motor_sim node, in the order of the fields.
PARAMETERS: ParameterSet[SimSettings] = SimSettings.parameter_set()
