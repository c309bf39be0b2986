"""Settings of the controller node as one frozen dataclass, and the table of its ROS parameters.

Pure Python (no rclpy): the node in ``adaptive_pd.node`` declares one ROS parameter per entry
of ``PARAMETERS``, with the defaults of ``ControllerSettings()``, and builds a
``ControllerSettings`` from their values with ``ControllerSettings.from_parameters``. Every
validation error is a ``ValueError`` whose message starts with the ROS name of the offending
parameter (or names every parameter of a combined constraint, such as ``a > B0/2``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
import inspect
import math
from typing import Any, Mapping, Optional, TypeVar, Union

from .control import AdaptivePD, AdaptivePDParameters
from .reference import BezierReference

__all__ = ['PARAMETERS', 'ControllerSettings', 'ParameterSpec']

ParameterValue = Union[bool, int, float, str]
_CoreT = TypeVar('_CoreT', AdaptivePDParameters, BezierReference)

# ROS parameter name -> field of AdaptivePDParameters / BezierReference. Every field of the
# law is a parameter of the same name, so a field added to the core becomes one by itself.
_LAW_FIELDS = {law_field.name: law_field.name for law_field in fields(AdaptivePDParameters)}
_REFERENCE_FIELDS = {
    'reference.start': 'start',
    'reference.end': 'end',
    'reference.start_time': 'start_time',
    'reference.duration': 'duration',
}
# ROS parameter name -> field of ControllerSettings, for the node-level fields.
_SCALAR_FIELDS = {
    'estimate_timeout': 'estimate_timeout',
    'time_restart_threshold': 'time_restart_threshold',
    'max_abs_position': 'max_abs_position',
    'joint_name': 'joint_name',
    'command_type': 'command_type',
}
#: Message types of voltage_command (dc_motor_common.joint_io.COMMAND_TYPES).
COMMAND_TYPES = ('JointState', 'Float64MultiArray')
# Largest max_abs_position [rad]: beyond it kp * position could overflow.
_MAX_POSITION_LIMIT = 1e100


def _positive(name: str, value: object, unit: str) -> None:
    """Raise ValueError unless ``value`` is a finite float > 0 (bool and int refused)."""
    if isinstance(value, bool) or not isinstance(value, float):
        raise ValueError(f'{name} = {value!r} must be a floating-point number [{unit}]')
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f'{name} = {value!r} is out of range: must be finite and > 0 [{unit}]')


@dataclass(frozen=True)
class ControllerSettings:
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
    command_type : str
        Message type of voltage_command, one of ``COMMAND_TYPES``: ``'JointState'``
        (``effort = [V]``, stamped with the sample it answers) or ``'Float64MultiArray'``
        (``data = [V]``, no stamp: what a ros2_control forward_command_controller takes).

    Raises
    ------
    ValueError
        If a field is invalid; the message starts with the ROS name of the parameter and gives
        the value and the allowed range.
    """

    law: AdaptivePDParameters = field(default_factory=AdaptivePDParameters)
    reference: BezierReference = field(default_factory=BezierReference)
    estimate_timeout: float = 0.05
    time_restart_threshold: float = 0.01
    max_abs_position: float = 1e9
    joint_name: str = 'motor'
    command_type: str = 'JointState'

    def __post_init__(self) -> None:
        """Validate the fields (see the class docstring)."""
        if not isinstance(self.law, AdaptivePDParameters):
            raise ValueError(f'law must be an AdaptivePDParameters, got {self.law!r}')
        if not isinstance(self.reference, BezierReference):
            raise ValueError(f'reference must be a BezierReference, got {self.reference!r}')
        _positive('estimate_timeout', self.estimate_timeout, 's')
        _positive('time_restart_threshold', self.time_restart_threshold, 's')
        _positive('max_abs_position', self.max_abs_position, 'rad')
        if self.max_abs_position > _MAX_POSITION_LIMIT:
            raise ValueError(
                f'max_abs_position = {self.max_abs_position!r} is out of range: must be <= '
                f'{_MAX_POSITION_LIMIT:g} [rad]')
        if not isinstance(self.joint_name, str) or not self.joint_name:
            raise ValueError(f'joint_name = {self.joint_name!r} is invalid: must not be empty')
        if self.command_type not in COMMAND_TYPES:
            raise ValueError(f'command_type = {self.command_type!r} is invalid: must be one '
                             f'of {COMMAND_TYPES}')

    def make_controller(self) -> AdaptivePD:
        """Build a controller core in its initial state from these settings."""
        return AdaptivePD.from_parameters(self.law, reference=self.reference)

    def parameter_values(self) -> dict[str, ParameterValue]:
        """Values of the settings keyed by ROS parameter name (the inverse of from_parameters).

        Returns
        -------
        dict
            One entry per entry of ``PARAMETERS``, in that order.
        """
        values: dict[str, ParameterValue] = {}
        for name, attribute in _LAW_FIELDS.items():
            values[name] = getattr(self.law, attribute)
        for name, attribute in _REFERENCE_FIELDS.items():
            values[name] = getattr(self.reference, attribute)
        for name, attribute in _SCALAR_FIELDS.items():
            values[name] = getattr(self, attribute)
        return {spec.name: values[spec.name] for spec in PARAMETERS}

    @classmethod
    def from_parameters(cls, values: Mapping[str, Any],
                        base: Optional[ControllerSettings] = None) -> ControllerSettings:
        """Build settings from ROS parameter values.

        Parameters
        ----------
        values : Mapping[str, Any]
            Values keyed by ROS parameter name; names that are not settings are ignored.
        base : ControllerSettings, optional
            Settings that the missing names are taken from; ``ControllerSettings()`` by
            default.

        Returns
        -------
        ControllerSettings
            The validated settings.

        Raises
        ------
        ValueError
            If a value is invalid; the message starts with the ROS name of the parameter.
        """
        base = cls() if base is None else base
        law = _build(base.law, _LAW_FIELDS, values)
        reference = _build(base.reference, _REFERENCE_FIELDS, values)
        scalars = {attribute: values[name] for name, attribute in _SCALAR_FIELDS.items()
                   if name in values}
        return replace(base, law=law, reference=reference, **scalars)


def _build(base: _CoreT, names: Mapping[str, str], values: Mapping[str, Any]) -> _CoreT:
    """Rebuild ``base`` (AdaptivePDParameters or BezierReference) with the given values.

    Types are checked first. If the combined change is invalid, each value is tried on its
    own, so that the error names the ROS parameter even though the cores only know their field
    names; a constraint between fields (``a > B0/2``) that only the combination breaks is
    reported with the names of all the changed parameters.
    """
    changes = {attribute: values[name] for name, attribute in names.items() if name in values}
    for name, attribute in names.items():
        if attribute in changes:
            value = changes[attribute]
            expected = type(getattr(base, attribute))
            if type(value) is not expected:
                raise ValueError(
                    f'{name} = {value!r} has the wrong type: must be {expected.__name__}')
    try:
        return replace(base, **changes)
    except ValueError as combined:
        for name, attribute in names.items():
            if attribute in changes:
                try:
                    replace(base, **{attribute: changes[attribute]})
                except ValueError as error:
                    raise ValueError(f'{name}: {error}') from error
        changed = ', '.join(name for name, attribute in names.items() if attribute in changes)
        raise ValueError(f'{changed}: {combined}') from combined


@dataclass(frozen=True)
class ParameterSpec:
    """How one ROS parameter of the node is described (pure data for a ParameterDescriptor).

    Parameters
    ----------
    name : str
        ROS name.
    description : str
        What it is, with its unit.
    lower, upper : float, optional
        Inclusive range for the descriptor (the dataclasses check strict bounds themselves).
    read_only : bool
        True if a change at run time makes no sense.
    constraints : str
        Further constraints in words (``additional_constraints`` of the descriptor).
    """

    name: str
    description: str
    lower: Optional[float] = None
    upper: Optional[float] = None
    read_only: bool = True
    constraints: str = ''


_INF = math.inf

# Descriptions of the law's fields; a field missing here is described from the docstring of
# AdaptivePDParameters (see _law_spec).
_LAW_SPECS: dict[str, ParameterSpec] = {spec.name: spec for spec in (
    ParameterSpec('a', 'Closed-loop double pole at -a of the pole-placement PD design [1/s] '
                  '(paper eqs. 44-46).', 0.0, _INF, constraints='> 0 and > B0/2'),
    ParameterSpec('A0', 'Initial model gain used until the estimator is ready '
                  '[rad/(V s^2)]; the paper uses 1.', 0.0, _INF, constraints='> 0'),
    ParameterSpec('B0', 'Initial model viscous coefficient used until the estimator is ready '
                  '[1/s]; the paper uses 1.', -_INF, _INF, constraints='finite, < 2 a'),
    ParameterSpec('voltage_limit', 'Clamp of the command to [-voltage_limit, voltage_limit] '
                  '[V], the range of the amplifier.', 0.0, _INF, constraints='> 0'),
    ParameterSpec('compensation', 'Add the Coulomb friction compensation mu/A once the '
                  "identified gains are active (switch s1 of the paper's Fig. 2)."),
    ParameterSpec('velocity_band', 'Least velocity band of the compensation sign, widened to '
                  'three deviations of the velocity estimate [rad/s]; 0 is the plain sign.',
                  0.0, _INF),
    ParameterSpec('command_band', 'Least PD-command band of the compensation sign at '
                  'standstill, widened to three deviations of the noise on the PD command '
                  '[V]; 0 is the plain sign.', 0.0, _INF),
    ParameterSpec('velocity_noise_budget', 'Before the switch, kv is limited to '
                  'velocity_noise_budget / velocity_std so that the noise of the velocity '
                  'estimate puts at most this much noise on the command [V]; 0 disables the '
                  "limit (the paper's kv0 always).", 0.0, _INF),
    ParameterSpec('kp_budget_power', 'Before the switch, when the budget lowers kv, kp is '
                  'lowered with it: kp = kp0 (kv / kv0)^kp_budget_power, so that the loop does '
                  'not overshoot and reverse [dimensionless]; 0 keeps kp0.', 0.0, _INF),
    ParameterSpec('position_source', "Position in the error: 'estimate', the estimator's "
                  'position (the measurement, averaged over the samples since the stop at '
                  'rest) when it is within six noise deviations of the measurement; '
                  "'measured', the encoder sample always (the paper's).",
                  constraints="'estimate' or 'measured'"),
    ParameterSpec('refine_tolerance', 'Once switched, a ready estimate whose A, B, mu and c '
                  'are each within this relative distance of the latched ones replaces them '
                  '(gains and compensation follow the refinements); further ones are ignored '
                  "[dimensionless]; 0 latches once (the paper's).", 0.0, _INF),
    ParameterSpec('chatter_samples', 'Before the switch, after this many commands in a row on '
                  'alternate rails (the sampled velocity loop of the initial gains is unstable) '
                  'kv0 is halved and kp0 divided by sqrt(2) [samples]; 0 never cuts.',
                  0, 1000000),
)}


def _law_spec(name: str) -> ParameterSpec:
    """Return the spec of a law field: from _LAW_SPECS, else from the core's docstring."""
    if name in _LAW_SPECS:
        return _LAW_SPECS[name]
    lines = inspect.cleandoc(AdaptivePDParameters.__doc__ or '').splitlines()
    text: list[str] = []
    for index, line in enumerate(lines):
        if line.split(' : ', 1)[0] == name:
            for following in lines[index + 1:]:
                if not following.startswith(' '):
                    break
                text.append(following.strip())
            break
    return ParameterSpec(name, ' '.join(text) or f'AdaptivePDParameters.{name}')


PARAMETERS: tuple[ParameterSpec, ...] = tuple(_law_spec(name) for name in _LAW_FIELDS) + (
    ParameterSpec('reference.start', 'Position the Bezier reference holds before its start '
                  "time [rad]; the paper's 0.2 rad offset.", constraints='finite'),
    ParameterSpec('reference.end', 'Position the Bezier reference holds after the move '
                  '[rad].', constraints='finite'),
    ParameterSpec('reference.start_time', 'Time at which the move starts [s], in the time of '
                  'the encoder stamps.', constraints='finite'),
    ParameterSpec('reference.duration', 'Duration of the move [s].', 0.0, _INF,
                  constraints='> 0'),
    ParameterSpec('estimate_timeout', 'Wall time an encoder sample waits for the estimate '
                  'with its stamp before it is answered without one (initial gains, no '
                  'compensation) [s]. May change at run time.', 0.0, 3600.0,
                  read_only=False, constraints='> 0'),
    ParameterSpec('time_restart_threshold', 'An encoder stamp older than the newest by at '
                  'least this is a restart of the time base and restarts the controller [s]; '
                  'a smaller step back is an out-of-order sample.', 0.0, _INF,
                  constraints='> 0'),
    ParameterSpec('max_abs_position', 'An encoder position larger than this in magnitude is '
                  'no position: answered with the held command, like a non-finite one [rad].',
                  0.0, _MAX_POSITION_LIMIT, constraints='> 0'),
    ParameterSpec('joint_name', 'Joint whose position is read from the encoder JointState '
                  '(selected by name among several joints), and named in every JointState '
                  'voltage_command.', constraints='not empty'),
    ParameterSpec('command_type', "Message type of voltage_command: 'JointState' (effort, "
                  "stamped with the sample it answers) or 'Float64MultiArray' (data, no "
                  'stamp), the command of a ros2_control forward_command_controller.',
                  constraints="one of 'JointState', 'Float64MultiArray'"),
)
