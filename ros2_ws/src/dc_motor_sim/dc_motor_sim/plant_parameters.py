"""Parameters of the simulated plant: the motor, its departures from the paper, the encoder.

Pure Python (the standard library and the pure ``dc_motor_common.parameters``, whose field
declarations carry the unit, range and description of each ROS parameter), no ROS imports.
Each dataclass is frozen and validates its fields on construction: a ``TypeError`` for a
wrong type, a ``ValueError`` naming the field, the value and the allowed range.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import numbers

from dc_motor_common.parameters import parameter

__all__ = ['EncoderParameters', 'MotorParameters', 'PlantOptions']


def _real(owner: str, name: str, value: object, lower: float, strict: bool, unit: str) -> float:
    """Return ``value`` as a float after checking that it is finite and above ``lower``.

    Parameters
    ----------
    owner : str
        Class name used in the message.
    name : str
        Field name used in the message.
    value : object
        Value to check.
    lower : float
        Lower bound, in the unit of the field.
    strict : bool
        True if ``value`` must be strictly greater than ``lower``.
    unit : str
        Unit of the field, for the message.

    Returns
    -------
    float
        ``value`` converted to a Python float.

    Raises
    ------
    TypeError
        If ``value`` is not a real number (bool is rejected).
    ValueError
        If ``value`` is not finite or is out of range.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f'{owner}.{name} must be a real number [{unit}], got {value!r}')
    number = float(value)
    relation = '>' if strict else '>='
    in_range = number > lower if strict else number >= lower
    if not (math.isfinite(number) and in_range):
        raise ValueError(
            f'{owner}.{name} = {value!r} is out of range: must be finite and '
            f'{relation} {lower:g} [{unit}]')
    return number


def _integer(owner: str, name: str, value: object, lower: int, meaning: str) -> int:
    """Return ``value`` as an int after checking that it is an integer >= ``lower``.

    Parameters
    ----------
    owner : str
        Class name used in the message.
    name : str
        Field name used in the message.
    value : object
        Value to check.
    lower : int
        Smallest allowed value.
    meaning : str
        What the field counts, for the message.

    Returns
    -------
    int
        ``value`` converted to a Python int.

    Raises
    ------
    TypeError
        If ``value`` is not an integer (bool is rejected, and so is 1000.0).
    ValueError
        If ``value`` is below ``lower``.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f'{owner}.{name} must be an integer [{meaning}], got {value!r}')
    number = int(value)
    if number < lower:
        raise ValueError(
            f'{owner}.{name} = {value!r} is out of range: must be an integer >= {lower} '
            f'[{meaning}]')
    return number


def _nonzero(owner: str, name: str, value: object, unit: str) -> float:
    """Return ``value`` as a float after checking that it is finite and not zero.

    Raises
    ------
    TypeError
        If ``value`` is not a real number (bool is rejected).
    ValueError
        If ``value`` is zero or not finite.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f'{owner}.{name} must be a real number [{unit}], got {value!r}')
    number = float(value)
    if not (math.isfinite(number) and number != 0.0):
        raise ValueError(
            f'{owner}.{name} = {value!r} is out of range: must be finite and != 0 [{unit}]')
    return number


@dataclass(frozen=True)
class MotorParameters:
    """Parameters of the motor and its servo-amplifier, in the form of eq. (4) of the paper.

    Parameters
    ----------
    A : float
        Gain from the applied voltage to the acceleration of the output, k / (n J)
        [rad/(s^2 V)], finite and != 0. Table 1: 61.13. A < 0 is a motor wired the other way
        round: a positive voltage turns it backwards.
    B : float
        Viscous friction over inertia, nu / J [1/s], >= 0. Table 1: 15.15.
    mu : float
        Coulomb friction over inertia, Gamma_c / (n J) [rad/s^2], >= 0. Table 1: 34.74.
    voltage_limit : float
        Saturation of the servo-amplifier [V], > 0: commands are clamped to
        [-voltage_limit, voltage_limit]. Section 4 of the paper: 10.

    Raises
    ------
    TypeError
        If a field is not a real number.
    ValueError
        If a field is not finite or is out of range; the message names the field, the value
        and the allowed range.

    Notes
    -----
    Fields are stored as Python floats whatever real type they were given as. The paper gives
    A, B and mu with mixed-up units ([N/(V kg m)], [N s/(kg m)], [N/(kg m)]); the units above
    are the ones that make eq. (4) consistent with theta in rad.
    """

    A: float = parameter(
        61.13, 'Gain from the applied voltage to the acceleration, k/(n J); a change (a new '
        'load) takes effect at the next step', 'rad/(s^2 V)', lower=0.0, read_only=False,
        constraints='> 0')
    B: float = parameter(
        15.15, 'Viscous friction over inertia, nu/J; a change takes effect at the next step',
        '1/s', lower=0.0, read_only=False)
    mu: float = parameter(
        34.74, 'Coulomb friction over inertia, Gamma_c/(n J); a change takes effect at the '
        'next step', 'rad/s^2', lower=0.0, read_only=False)
    voltage_limit: float = parameter(
        10.0, 'Saturation of the servo-amplifier: commands are clamped to [-voltage_limit, '
        'voltage_limit]', 'V', lower=0.0, constraints='> 0')

    def __post_init__(self) -> None:
        """Validate and normalize the fields (see the class docstring)."""
        owner = type(self).__name__
        object.__setattr__(self, 'A', _nonzero(owner, 'A', self.A, 'rad/(s^2 V)'))
        checks = (
            ('B', 0.0, False, '1/s'),
            ('mu', 0.0, False, 'rad/s^2'),
            ('voltage_limit', 0.0, True, 'V'),
        )
        for name, lower, strict, unit in checks:
            value = _real(owner, name, getattr(self, name), lower, strict, unit)
            object.__setattr__(self, name, value)

    @classmethod
    def from_physical(cls, k: float, n: float, J: float, nu: float, coulomb_torque: float,
                      voltage_limit: float = 10.0) -> MotorParameters:
        """Build the parameters from the physical constants of eq. (1) of the paper.

        Parameters
        ----------
        k : float
            Electromechanical constant of the motor and servo-amplifier, k = k_m k_e
            [N m/V], > 0. Table 1: 0.21.
        n : float
            Reduction ratio of the gear, motor shaft turns per output turn [dimensionless],
            > 0. Table 1: 50.
        J : float
            Inertia of the motor [kg m^2], > 0. Table 1 does not give it; A = 61.13 implies
            J = k / (n A) = 6.870e-5 kg m^2.
        nu : float
            Viscous friction coefficient [N m s/rad], >= 0.
        coulomb_torque : float
            Coulomb friction torque at the motor shaft, Gamma_c-hat in eq. (1) [N m], >= 0.
        voltage_limit : float
            Saturation of the servo-amplifier [V], > 0.

        Returns
        -------
        MotorParameters
            A = k / (n J), B = nu / J, mu = coulomb_torque / (n J).

        Raises
        ------
        TypeError
            If an argument is not a real number.
        ValueError
            If an argument is not finite or is out of range.

        Notes
        -----
        Eqs. (2)-(4) of the paper: K = k / n, A = K / J, B = nu / J, and the friction term
        Gamma* = Gamma_c-hat / (n J), whose amplitude is mu (section 2.3).
        """
        owner = f'{cls.__name__}.from_physical'
        k = _real(owner, 'k', k, 0.0, True, 'N m/V')
        n = _real(owner, 'n', n, 0.0, True, 'dimensionless')
        J = _real(owner, 'J', J, 0.0, True, 'kg m^2')
        nu = _real(owner, 'nu', nu, 0.0, False, 'N m s/rad')
        coulomb_torque = _real(owner, 'coulomb_torque', coulomb_torque, 0.0, False, 'N m')
        return cls(A=k / (n * J), B=nu / J, mu=coulomb_torque / (n * J),
                   voltage_limit=voltage_limit)


@dataclass(frozen=True)
class PlantOptions:
    """Departures of the plant from the paper's model; the defaults turn every one off.

    Parameters
    ----------
    electrical_lag : float
        tau_e = L / R, time constant of the first-order lag from the voltage to the torque
        [s], >= 0; 0 means none (the paper's model). Typical DC motors: 0.05-1 ms.
    command_delay : int
        Steps by which the amplifier applies each command late [steps], >= 0; 0 V acts
        before the first delayed command arrives.
    breakaway_ratio : float
        r, breakaway (static) friction over Coulomb friction [dimensionless], >= 1: at rest
        the motor stays while -r mu_- <= drive <= r mu_+. 1 is the paper's stiction.
    friction_asymmetry : float
        alpha, Coulomb friction mu (1 + alpha) moving forwards and mu (1 - alpha) moving
        backwards [dimensionless], in (-1, 1); mu stays the mean of the two.
    offset : float
        c, constant acceleration of a load torque (a weight, a preload) added to the drive
        [rad/s^2], finite, either sign.

    Raises
    ------
    TypeError
        If a field has the wrong type (``command_delay`` must be an integer).
    ValueError
        If a field is not finite or is out of range; the message names the field, the value
        and the allowed range.

    Notes
    -----
    The model with these options is in the docstring of :mod:`dc_motor_sim.motor`. Each
    option is a property of real drives that eq. (4) of the paper leaves out; they exist to
    test the estimator and the controller off the model they were derived from.
    """

    electrical_lag: float = parameter(
        0.0, 'Off-model plant: time constant L/R of the first-order lag from voltage to '
        'torque; 0 = none (the model of the paper); typical DC motors: 5e-5 to 1e-3', 's',
        lower=0.0, upper=1.0)
    command_delay: int = parameter(
        0, 'Off-model plant: samples by which each command is applied late; '
        'applied_voltage still reports the command', 'samples', lower=0, upper=1000)
    breakaway_ratio: float = parameter(
        1.0, 'Off-model plant: breakaway (static) friction over Coulomb friction; at rest '
        'the motor stays until the drive exceeds it; 1 = the stiction of the model',
        'dimensionless', lower=1.0)
    friction_asymmetry: float = parameter(
        0.0, 'Off-model plant: Coulomb friction is mu (1 + value) moving forwards and '
        'mu (1 - value) backwards', 'dimensionless', lower=-1.0, upper=1.0,
        constraints='> -1 and < 1')
    offset: float = parameter(
        0.0, 'Off-model plant: constant acceleration of a load torque added to the drive '
        '(a weight, a preload)', 'rad/s^2', lower=-math.inf, upper=math.inf,
        constraints='finite')

    def __post_init__(self) -> None:
        """Validate and normalize the fields (see the class docstring)."""
        owner = type(self).__name__
        object.__setattr__(self, 'electrical_lag', _real(
            owner, 'electrical_lag', self.electrical_lag, 0.0, False, 's'))
        object.__setattr__(self, 'command_delay', _integer(
            owner, 'command_delay', self.command_delay, 0, 'steps'))
        object.__setattr__(self, 'breakaway_ratio', _real(
            owner, 'breakaway_ratio', self.breakaway_ratio, 1.0, False, 'dimensionless'))
        asymmetry = _real(owner, 'friction_asymmetry', self.friction_asymmetry, -1.0, True,
                          'dimensionless')
        if not asymmetry < 1.0:
            raise ValueError(
                f'{owner}.friction_asymmetry = {self.friction_asymmetry!r} is out of range: '
                'must be > -1 and < 1 [dimensionless]')
        object.__setattr__(self, 'friction_asymmetry', asymmetry)
        object.__setattr__(self, 'offset', _real(
            owner, 'offset', self.offset, -math.inf, True, 'rad/s^2'))


@dataclass(frozen=True)
class EncoderParameters:
    """Parameters of the position sensor.

    Parameters
    ----------
    counts_per_revolution : int
        Counts per revolution of the motor shaft [counts], >= 0; 0 means an ideal sensor
        without quantization.
    gear_ratio : float
        n, motor shaft turns per output turn [dimensionless], > 0. Table 1: 50.
    noise_std : float
        Standard deviation of the zero-mean Gaussian noise added after quantization [rad at
        the output], >= 0. Section 4 of the paper uses 1e-3.
    seed : int
        Seed of the PCG64 generator of the noise [dimensionless], >= 0.
    frozen_from : float
        Fault injection: from this time on the encoder repeats its last reading while the
        motor goes on [s], >= 0; inf (the default) never. ``Encoder.measure`` then needs the
        time of each reading.

    Raises
    ------
    TypeError
        If a field has the wrong type (``counts_per_revolution`` and ``seed`` must be
        integers, 1000.0 is rejected).
    ValueError
        If a field is not finite or is out of range; the message names the field, the value
        and the allowed range.
    """

    counts_per_revolution: int = parameter(
        0, 'Encoder counts per revolution of the motor shaft; 0 = no quantization', 'counts',
        lower=0)
    gear_ratio: float = parameter(
        50.0, 'Gear reduction n, motor turns per output turn', 'dimensionless', lower=0.0,
        constraints='> 0')
    noise_std: float = parameter(
        0.0, 'Standard deviation of the Gaussian noise added to the measured position',
        'rad', lower=0.0)
    seed: int = parameter(0, 'Seed of the PCG64 generator of the encoder noise',
                          'dimensionless', lower=0)
    frozen_from: float = parameter(
        math.inf, 'Fault: from this simulated time on the encoder repeats its last reading '
        'while the motor goes on; .inf = never', 's', lower=0.0)

    def __post_init__(self) -> None:
        """Validate and normalize the fields (see the class docstring)."""
        owner = type(self).__name__
        object.__setattr__(self, 'counts_per_revolution', _integer(
            owner, 'counts_per_revolution', self.counts_per_revolution, 0,
            'counts per motor revolution, 0 = ideal'))
        object.__setattr__(self, 'gear_ratio', _real(
            owner, 'gear_ratio', self.gear_ratio, 0.0, True, 'dimensionless'))
        object.__setattr__(self, 'noise_std', _real(
            owner, 'noise_std', self.noise_std, 0.0, False, 'rad'))
        object.__setattr__(self, 'seed', _integer(owner, 'seed', self.seed, 0, 'PCG64 seed'))
        frozen_from = self.frozen_from
        if isinstance(frozen_from, numbers.Real) and frozen_from == math.inf:
            object.__setattr__(self, 'frozen_from', math.inf)
        else:
            object.__setattr__(self, 'frozen_from', _real(
                owner, 'frozen_from', frozen_from, 0.0, False, 's, inf = never'))

    @property
    def resolution(self) -> float:
        """Step at the output [rad]: 2 pi / (counts_per_revolution n); 0.0 if ideal."""
        if self.counts_per_revolution == 0:
            return 0.0
        return 2.0 * math.pi / (self.counts_per_revolution * self.gear_ratio)
