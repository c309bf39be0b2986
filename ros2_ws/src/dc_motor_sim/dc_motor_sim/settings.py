"""Settings of the motor_sim node as one frozen dataclass, and the table of its ROS parameters.

Pure Python (no rclpy): the node in ``dc_motor_sim.node`` declares one ROS parameter per entry
of ``PARAMETERS``, with the defaults of ``SimSettings()``, and builds a ``SimSettings`` from
their values with ``SimSettings.from_parameters``. Every validation error is a ``ValueError``
whose message starts with the ROS name of the offending parameter.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Any, Dict, Mapping, Optional, TypeVar, Union

from dc_motor_sim.motor import EncoderParameters, MotorParameters, PlantOptions

__all__ = ['LOCKSTEP', 'MODES', 'PARAMETERS', 'REALTIME', 'ParameterSpec', 'SimSettings']

ParameterValue = Union[bool, int, float, str]
_Core = TypeVar('_Core', MotorParameters, EncoderParameters, PlantOptions)

LOCKSTEP = 'lockstep'
REALTIME = 'realtime'
MODES = (LOCKSTEP, REALTIME)

# ROS parameter name -> field of MotorParameters / EncoderParameters.
_MOTOR_FIELDS = {'A': 'A', 'B': 'B', 'mu': 'mu', 'voltage_limit': 'voltage_limit'}
_ENCODER_FIELDS = {
    'encoder.counts_per_revolution': 'counts_per_revolution',
    'encoder.gear_ratio': 'gear_ratio',
    'encoder.noise_std': 'noise_std',
    'encoder.seed': 'seed',
    'fault.encoder_frozen_from': 'frozen_from',
}
_PLANT_FIELDS = {
    'plant.electrical_lag': 'electrical_lag',
    'plant.command_delay': 'command_delay',
    'plant.breakaway_ratio': 'breakaway_ratio',
    'plant.friction_asymmetry': 'friction_asymmetry',
    'plant.offset': 'offset',
}
# ROS parameter name -> field of SimSettings, for the scalar fields.
_SCALAR_FIELDS = {
    'sample_time': 'sample_time',
    'mode': 'mode',
    'initial_position': 'initial_position',
    'initial_velocity': 'initial_velocity',
    'command_timeout': 'command_timeout',
    'duration': 'duration',
    'joint_name': 'joint_name',
    'publish_clock': 'publish_clock',
    'publish_applied_voltage': 'publish_applied_voltage',
    'lockstep.wait_for_subscribers': 'wait_for_subscribers',
    'lockstep.resend_period': 'resend_period',
    'realtime.ground_truth_decimation': 'ground_truth_decimation',
    'realtime.clock_decimation': 'clock_decimation',
    'fault.reversed_wiring': 'reversed_wiring',
}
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
class SimSettings:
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

    motor: MotorParameters = field(default_factory=MotorParameters)
    encoder: EncoderParameters = field(default_factory=EncoderParameters)
    plant: PlantOptions = field(default_factory=PlantOptions)
    sample_time: float = 0.001
    mode: str = LOCKSTEP
    initial_position: float = 0.0
    initial_velocity: float = 0.0
    command_timeout: float = 0.1
    duration: float = 0.0
    joint_name: str = 'motor'
    publish_clock: bool = True
    publish_applied_voltage: bool = True
    wait_for_subscribers: int = 1
    resend_period: float = 0.5
    ground_truth_decimation: int = 10
    clock_decimation: int = 10
    reversed_wiring: bool = False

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
        for name, value in (('realtime.ground_truth_decimation', self.ground_truth_decimation),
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

    def parameter_values(self) -> dict[str, ParameterValue]:
        """Values of the settings keyed by ROS parameter name (the inverse of from_parameters).

        Returns
        -------
        dict
            One entry per entry of ``PARAMETERS``, in that order.
        """
        values: dict[str, ParameterValue] = {}
        for name, attribute in _MOTOR_FIELDS.items():
            values[name] = getattr(self.motor, attribute)
        for name, attribute in _ENCODER_FIELDS.items():
            values[name] = getattr(self.encoder, attribute)
        for name, attribute in _PLANT_FIELDS.items():
            values[name] = getattr(self.plant, attribute)
        for name, attribute in _SCALAR_FIELDS.items():
            values[name] = getattr(self, attribute)
        return {spec.name: values[spec.name] for spec in PARAMETERS}

    @classmethod
    def from_parameters(cls, values: Mapping[str, object],
                        base: Optional[SimSettings] = None) -> SimSettings:
        """Build settings from ROS parameter values.

        Parameters
        ----------
        values : Mapping[str, object]
            Values keyed by ROS parameter name; names that are not settings are ignored.
        base : SimSettings, optional
            Settings that the missing names are taken from; ``SimSettings()`` by default.

        Returns
        -------
        SimSettings
            The validated settings.

        Raises
        ------
        ValueError
            If a value is invalid; the message starts with the ROS name of the parameter.
        """
        base = cls() if base is None else base
        motor = _build(base.motor, _MOTOR_FIELDS, values)
        encoder = _build(base.encoder, _ENCODER_FIELDS, values)
        plant = _build(base.plant, _PLANT_FIELDS, values)
        scalars: Dict[str, Any] = {
            attribute: values[name] for name, attribute in _SCALAR_FIELDS.items()
            if name in values}
        return replace(base, motor=motor, encoder=encoder, plant=plant, **scalars)


def _build(base: _Core, names: Mapping[str, str], values: Mapping[str, object]) -> _Core:
    """Rebuild ``base`` (a MotorParameters, EncoderParameters or PlantOptions) with values.

    Each given field is checked on its own first, so that the error names the ROS parameter
    even though the dataclass of the motor core only knows its field names.
    """
    changes: Dict[str, Any] = {
        attribute: values[name] for name, attribute in names.items() if name in values}
    for name, attribute in names.items():
        if attribute in changes:
            try:
                replace(base, **{attribute: changes[attribute]})
            except (TypeError, ValueError) as error:
                raise ValueError(f'{name}: {error}') from error
    return replace(base, **changes)


@dataclass(frozen=True)
class ParameterSpec:
    """How one ROS parameter of the node is described (pure data for a ParameterDescriptor).

    Parameters
    ----------
    name : str
        ROS name.
    description : str
        What it is, with its unit.
    lower, upper : int or float, optional
        Inclusive range for the descriptor (the dataclass checks strict bounds itself).
    read_only : bool
        True if a change at run time makes no sense.
    constraints : str
        Further constraints in words (``additional_constraints`` of the descriptor).
    """

    name: str
    description: str
    lower: Optional[Union[int, float]] = None
    upper: Optional[Union[int, float]] = None
    read_only: bool = True
    constraints: str = ''


_INF = math.inf
_INT64_MAX = 2 ** 63 - 1

PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec('A', 'Gain from applied voltage to acceleration, k/(n J) [rad/(s^2 V)]. '
                  'A change models a change of load; it takes effect at the next step.',
                  0.0, _INF, read_only=False, constraints='> 0'),
    ParameterSpec('B', 'Viscous friction over inertia, nu/J [1/s]. Takes effect at the next '
                  'step.', 0.0, _INF, read_only=False),
    ParameterSpec('mu', 'Coulomb friction over inertia, Gamma_c/(n J) [rad/s^2]. Takes effect '
                  'at the next step.', 0.0, _INF, read_only=False),
    ParameterSpec('voltage_limit', 'Saturation of the servo-amplifier: commands are clamped '
                  'to [-voltage_limit, voltage_limit] [V].', 0.0, _INF, constraints='> 0'),
    ParameterSpec('sample_time', 'Sample period of the encoder and of the command hold [s].',
                  1e-6, 1.0),
    ParameterSpec('mode', "'lockstep': each step waits for the command answering the previous "
                  "sample; 'realtime': steps follow the wall clock.",
                  constraints="one of 'lockstep', 'realtime'"),
    ParameterSpec('initial_position', 'Position of the output at t = 0 [rad].',
                  constraints='finite'),
    ParameterSpec('initial_velocity', 'Velocity of the output at t = 0 [rad/s].',
                  constraints='finite'),
    ParameterSpec('encoder.counts_per_revolution', 'Encoder counts per revolution of the motor '
                  'shaft [counts]; 0 = no quantization.', 0, _INT64_MAX),
    ParameterSpec('encoder.gear_ratio', 'Gear reduction n, motor turns per output turn '
                  '[dimensionless].', 0.0, _INF, constraints='> 0'),
    ParameterSpec('encoder.noise_std', 'Standard deviation of the Gaussian noise added to the '
                  'measured position [rad].', 0.0, _INF),
    ParameterSpec('encoder.seed', 'Seed of the PCG64 generator of the encoder noise.',
                  0, _INT64_MAX),
    ParameterSpec('command_timeout', 'Real-time mode: without a valid command for this long '
                  'the voltage drops to 0 V [s]; 0 disables it.', 0.0, _INF, read_only=False),
    ParameterSpec('duration', 'Simulated time after which the sim stops stepping and idles '
                  '[s]; 0 runs until stopped.', 0.0, _INF),
    ParameterSpec('joint_name', 'Joint name in every JointState published, and the joint '
                  'whose effort a voltage_command of several joints gives.',
                  constraints='not empty'),
    ParameterSpec('publish_clock', 'Publish the simulated time on /clock.'),
    ParameterSpec('publish_applied_voltage', 'Publish the applied voltage also on '
                  'applied_voltage (the two-topic form), besides the effort of each encoder '
                  'message.'),
    ParameterSpec('lockstep.wait_for_subscribers', 'Lock-step: matched subscriptions of encoder '
                  'needed before sample 0 is published [subscriptions].', 0, 1000),
    ParameterSpec('lockstep.resend_period', 'Lock-step: wall time without the answering '
                  'command after which the current sample is published again [s].',
                  0.0, _INF, constraints='> 0'),
    ParameterSpec('realtime.ground_truth_decimation', 'Real time: ground_truth carries every '
                  'this many-th sample and the last one [samples]; 0 = none. It is for review '
                  'only, off the path of the loop. Lock-step publishes every sample.',
                  0, 1_000_000),
    ParameterSpec('realtime.clock_decimation', 'Real time: /clock carries every this many-th '
                  'sample time and the last one [samples]; 0 = none. Lock-step publishes '
                  'every sample time.', 0, 1_000_000),
    ParameterSpec('plant.electrical_lag', 'Off-model plant: time constant L/R of the '
                  'first-order lag from voltage to torque [s]; 0 = none (the model of the paper). '
                  'Typical DC motors: 5e-5 to 1e-3.', 0.0, 1.0),
    ParameterSpec('plant.command_delay', 'Off-model plant: samples by which each command is '
                  'applied late [samples]; applied_voltage still reports the command.',
                  0, 1000),
    ParameterSpec('plant.breakaway_ratio', 'Off-model plant: breakaway (static) friction over '
                  'Coulomb friction [dimensionless]; at rest the motor stays until the drive '
                  'exceeds it. 1 = the stiction of the model.', 1.0, _INF),
    ParameterSpec('plant.friction_asymmetry', 'Off-model plant: Coulomb friction is '
                  'mu (1 + value) moving forwards and mu (1 - value) backwards '
                  '[dimensionless].', -1.0, 1.0, constraints='> -1 and < 1'),
    ParameterSpec('plant.offset', 'Off-model plant: constant acceleration of a load torque '
                  'added to the drive (a weight, a preload) [rad/s^2].', -_INF, _INF,
                  constraints='finite'),
    ParameterSpec('fault.encoder_frozen_from', 'Fault: from this simulated time on the '
                  'encoder repeats its last reading while the motor goes on [s]; .inf = '
                  'never.', 0.0, _INF),
    ParameterSpec('fault.reversed_wiring', 'Fault: the motor is wired the other way round, so '
                  'a positive voltage turns it backwards (the plant runs with -A; '
                  'ground_truth/parameters publishes -A).'),
)
