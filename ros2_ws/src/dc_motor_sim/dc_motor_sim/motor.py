"""DC motor with a saturating servo-amplifier, Coulomb friction with stiction, and an encoder.

This is the pure core of the simulator: it imports numpy and the standard library only, never
ROS. The node in ``dc_motor_sim.node`` adapts it to topics and parameters.

Model
-----
The motor of Mamani, Becedas and Feliu-Batlle, "On-Line Fast Algebraic Parameter and State
Estimation for a DC Motor", eq. (4) with the Coulomb term of section 2.3::

    theta'' = A V - B theta' - mu sign(theta')

with ``theta`` the position of the output of the gear [rad], ``V`` the voltage that the
servo-amplifier applies [V], ``A = k / (n J)`` [rad/(s^2 V)], ``B = nu / J`` [1/s] and
``mu = Gamma_c / (n J)`` [rad/s^2] (eqs. (1)-(4)). The values of Table 1 of the paper are the
defaults: A = 61.13, B = 15.15, mu = 34.74, k = 0.21 N m/V, n = 50. The amplifier accepts
commands in [-10, 10] V (section 4) and clamps anything outside that range.

Integration
-----------
The command is held constant over a step (zero-order hold) and the step is integrated exactly.
While the sign ``s`` of the velocity does not change, the motion obeys the linear ODE
``v' = a - B v`` with the constant acceleration ``a = A V - mu s`` [rad/s^2], whose solution
after ``t`` seconds from ``(x0, v0)`` is::

    v(t) = v0 exp(-B t) + a phi1(t)
    x(t) = x0 + v0 phi1(t) + a phi2(t)
    phi1(t) = (1 - exp(-B t)) / B                 [s],   -> t       as B t -> 0
    phi2(t) = (t - phi1(t)) / B = t^2 g(B t)      [s^2], -> t^2 / 2 as B t -> 0
    g(z) = (z - 1 + exp(-z)) / z^2 = sum_k (-z)^k / (k + 2)!

For ``B t < 0.5`` the series of ``g`` is summed (16 terms: truncation error below 1e-19
relative), which removes both the division by ``B`` and the cancellation in ``t - phi1``;
``B = 0`` (no viscous friction) is therefore exact and needs no special case. Above, the
closed form with ``expm1`` is used.

If ``a`` opposes the motion (``a s < 0``), the velocity reaches zero after::

    t_stop = log(1 + B |v0| / |a|) / B            [s],   -> |v0| / |a| as B -> 0

and the step is split there: the state is advanced to ``t_stop``, the velocity is set to
exactly zero, and the stiction rule below decides what happens during the rest of the step.

Stiction
--------
At rest (velocity exactly zero) the motor stays at rest, with its position unchanged, as long
as the drive does not exceed the friction, ``|A V| <= mu``; otherwise it breaks away in the
direction of ``A V`` with ``a = A V - mu sign(A V)``, which points in the direction of motion
and so cannot bring the motor back to rest within the step. Hence a held step contains at
most one zero crossing: either the motor stops and sticks, or it stops and reverses once.
Several crossings need several steps (a changing command or a changed load).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import numbers

from numpy.random import Generator, PCG64

__all__ = ['DCMotor', 'Encoder', 'EncoderParameters', 'MotorParameters']

# Below this value of B t [dimensionless] phi1 and phi2 come from the series of g(z).
_SERIES_LIMIT = 0.5
# Coefficients 1 / (k + 2)! of the series of g(z) in powers of -z, highest power first for
# Horner. With z < 0.5 the first neglected term is 0.5^16 / 18! < 3e-21, far below the float
# spacing of g (> 0.3).
_G_SERIES = tuple(1.0 / math.factorial(k + 2) for k in range(15, -1, -1))
# Beyond this many counts [dimensionless] the quantization step is below the float spacing of
# the position, so rounding to a count would only add error.
_MAX_EXACT_COUNTS = 2.0 ** 52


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


def _propagators(viscous_rate: float, duration: float) -> tuple[float, float, float]:
    """Coefficients of the exact solution of ``v' = a - B v`` over ``duration``.

    Parameters
    ----------
    viscous_rate : float
        B [1/s], >= 0.
    duration : float
        t [s], >= 0.

    Returns
    -------
    decay : float
        exp(-B t) [dimensionless].
    phi1 : float
        (1 - exp(-B t)) / B [s], equal to t when B = 0.
    phi2 : float
        (t - phi1) / B [s^2], equal to t^2 / 2 when B = 0.

    Notes
    -----
    The module docstring derives the formulas and the choice between series and closed form.
    """
    z = viscous_rate * duration
    decay = math.exp(-z)
    if z < _SERIES_LIMIT:
        g = 0.0
        for coefficient in _G_SERIES:
            g = g * -z + coefficient
        phi2 = duration * duration * g
        phi1 = duration * (1.0 - z * g)
    else:
        phi1 = -math.expm1(-z) / viscous_rate
        phi2 = (duration - phi1) / viscous_rate
    return decay, phi1, phi2


def _time_to_stop(speed: float, deceleration: float, viscous_rate: float) -> float:
    """Time for the speed to fall from ``speed`` to zero under ``v' = -deceleration - B v``.

    Parameters
    ----------
    speed : float
        |v0| [rad/s], > 0.
    deceleration : float
        |a| [rad/s^2], > 0: the constant part of the acceleration, opposing the motion.
    viscous_rate : float
        B [1/s], >= 0.

    Returns
    -------
    float
        log(1 + B |v0| / |a|) / B [s], equal to |v0| / |a| when B = 0; inf if the quotient
        overflows (the motor then does not stop within any representable step).
    """
    ratio = speed / deceleration
    z = viscous_rate * ratio
    if z > 1.0:
        return math.log1p(z) / viscous_rate
    if z > 0.0:
        # log1p(z) / z -> 1 without loss of accuracy as z -> 0, even for subnormal z.
        return ratio * (math.log1p(z) / z)
    return ratio


@dataclass(frozen=True)
class MotorParameters:
    """Parameters of the motor and its servo-amplifier, in the form of eq. (4) of the paper.

    Parameters
    ----------
    A : float
        Gain from the applied voltage to the acceleration of the output, k / (n J)
        [rad/(s^2 V)], > 0. Table 1: 61.13.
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

    A: float = 61.13
    B: float = 15.15
    mu: float = 34.74
    voltage_limit: float = 10.0

    def __post_init__(self) -> None:
        """Validate and normalize the fields (see the class docstring)."""
        owner = type(self).__name__
        checks = (
            ('A', 0.0, True, 'rad/(s^2 V)'),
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

    Raises
    ------
    TypeError
        If a field has the wrong type (``counts_per_revolution`` and ``seed`` must be
        integers, 1000.0 is rejected).
    ValueError
        If a field is not finite or is out of range; the message names the field, the value
        and the allowed range.
    """

    counts_per_revolution: int = 0
    gear_ratio: float = 50.0
    noise_std: float = 0.0
    seed: int = 0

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

    @property
    def resolution(self) -> float:
        """Step at the output [rad]: 2 pi / (counts_per_revolution n); 0.0 if ideal."""
        if self.counts_per_revolution == 0:
            return 0.0
        return 2.0 * math.pi / (self.counts_per_revolution * self.gear_ratio)


class DCMotor:
    """The DC motor of the paper driven through its servo-amplifier, integrated exactly.

    Parameters
    ----------
    params : MotorParameters
        Motor and amplifier parameters.
    position : float
        Initial position of the output [rad], finite.
    velocity : float
        Initial velocity of the output [rad/s], finite.

    Raises
    ------
    TypeError
        If ``params`` is not a MotorParameters.
    ValueError
        If ``position`` or ``velocity`` is not finite.

    Notes
    -----
    Implements eq. (4) of the paper, theta'' + B theta' + mu sign(theta') = A V, with V the
    saturated command, and integrates each step exactly as derived in the module docstring.

    Departures from the paper:

    - The paper defines sign() only for nonzero velocity and gives no model of friction at
      rest (it only notes chattering near zero velocity, eq. (40)). Here the motor sticks:
      at zero velocity it stays exactly at rest while |A V| <= mu, and breaks away in the
      direction of A V otherwise. So a motor decelerating to rest stops exactly, without
      chattering or creeping.
    - The amplifier saturation of section 4 is part of the model: commands are clamped to
      [-voltage_limit, voltage_limit].
    """

    def __init__(self, params: MotorParameters = MotorParameters(), position: float = 0.0,
                 velocity: float = 0.0) -> None:
        self._position = 0.0
        self._velocity = 0.0
        self.set_parameters(params)
        self.reset(position, velocity)

    @property
    def params(self) -> MotorParameters:
        """Parameters in use (read only; change them with ``set_parameters``)."""
        return self._params

    @property
    def position(self) -> float:
        """Position of the output of the gear [rad]."""
        return self._position

    @property
    def velocity(self) -> float:
        """Velocity of the output of the gear [rad/s]; exactly 0.0 when the motor is stuck."""
        return self._velocity

    def set_parameters(self, params: MotorParameters) -> None:
        """Replace the parameters, e.g. for a change of load; the state is kept.

        Parameters
        ----------
        params : MotorParameters
            New parameters; they take effect at the next call of ``step``.

        Raises
        ------
        TypeError
            If ``params`` is not a MotorParameters.
        """
        if not isinstance(params, MotorParameters):
            raise TypeError(f'params must be a MotorParameters, got {type(params).__name__}')
        self._params = params
        # Cached as plain attributes: step() runs at 1 kHz in a Python loop.
        self._gain = params.A
        self._viscous_rate = params.B
        self._friction = params.mu
        self._voltage_limit = params.voltage_limit

    def reset(self, position: float = 0.0, velocity: float = 0.0) -> None:
        """Set the state.

        Parameters
        ----------
        position : float
            Position of the output [rad], finite.
        velocity : float
            Velocity of the output [rad/s], finite. Exactly 0.0 puts the motor at rest, where
            the stiction rule applies.

        Raises
        ------
        ValueError
            If ``position`` or ``velocity`` is not finite.
        """
        if not math.isfinite(position):
            raise ValueError(f'position must be finite [rad], got {position!r}')
        if not math.isfinite(velocity):
            raise ValueError(f'velocity must be finite [rad/s], got {velocity!r}')
        # Adding 0.0 turns -0.0 into 0.0.
        self._position = float(position) + 0.0
        self._velocity = float(velocity) + 0.0

    def saturate(self, voltage: float) -> float:
        """Voltage that the amplifier applies for a command.

        Parameters
        ----------
        voltage : float
            Commanded voltage [V].

        Returns
        -------
        float
            ``voltage`` clamped to [-voltage_limit, voltage_limit] [V].

        Raises
        ------
        ValueError
            If ``voltage`` is NaN or infinite.
        """
        if not math.isfinite(voltage):
            raise ValueError(f'voltage must be finite [V], got {voltage!r}')
        limit = self._voltage_limit
        if voltage > limit:
            return limit
        if voltage < -limit:
            return -limit
        return float(voltage)

    def acceleration(self, voltage: float) -> float:
        """Acceleration of the output now, under a command.

        Parameters
        ----------
        voltage : float
            Commanded voltage [V]; it is saturated first.

        Returns
        -------
        float
            theta'' [rad/s^2]: A V - B theta' - mu sign(theta') when moving; at rest, 0.0 if
            |A V| <= mu (stuck) and A V - mu sign(A V) otherwise (breaking away).

        Raises
        ------
        ValueError
            If ``voltage`` is NaN or infinite.
        """
        drive = self._gain * self.saturate(voltage)
        velocity = self._velocity
        if velocity == 0.0:
            if abs(drive) <= self._friction:
                return 0.0
            return drive - math.copysign(self._friction, drive)
        return drive - self._viscous_rate * velocity - math.copysign(self._friction, velocity)

    def step(self, voltage: float, dt: float) -> float:
        """Hold a command for ``dt`` seconds and advance the state exactly.

        Parameters
        ----------
        voltage : float
            Commanded voltage [V], held constant over the step; it is saturated first.
        dt : float
            Duration of the step [s], finite and > 0.

        Returns
        -------
        float
            Voltage actually applied, ``saturate(voltage)`` [V].

        Raises
        ------
        ValueError
            If ``voltage`` is not finite, or ``dt`` is not finite and > 0. The state is left
            unchanged.

        Notes
        -----
        The result does not depend on how a held command is split into steps, up to rounding.
        A zero crossing of the velocity inside the step is located exactly (module docstring).
        """
        applied = self.saturate(voltage)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be finite and > 0 [s], got {dt!r}')
        drive = self._gain * applied
        friction = self._friction
        viscous_rate = self._viscous_rate
        position = self._position
        velocity = self._velocity
        remaining = dt
        # At most two passes: a stop, then either sticking or a reversal that cannot stop again.
        while True:
            if velocity == 0.0:
                if abs(drive) <= friction:
                    velocity = 0.0
                    break
                direction = math.copysign(1.0, drive)
            else:
                direction = math.copysign(1.0, velocity)
            accel = drive - friction * direction
            decelerating = accel * direction < 0.0
            if decelerating:
                stop_time = _time_to_stop(abs(velocity), abs(accel), viscous_rate)
                if stop_time < remaining:
                    _, phi1, phi2 = _propagators(viscous_rate, stop_time)
                    position += velocity * phi1 + accel * phi2
                    velocity = 0.0
                    remaining -= stop_time
                    continue
            decay, phi1, phi2 = _propagators(viscous_rate, remaining)
            position += velocity * phi1 + accel * phi2
            new_velocity = velocity * decay + accel * phi1
            if decelerating and new_velocity * direction <= 0.0:
                # The stop falls within rounding of the end of the step: the motor is at rest.
                new_velocity = 0.0
            velocity = new_velocity
            break
        self._position = position
        self._velocity = velocity + 0.0
        return applied


class Encoder:
    """Position sensor: quantization to the encoder resolution, then Gaussian noise.

    Parameters
    ----------
    params : EncoderParameters
        Resolution, gear ratio, noise level and seed.

    Raises
    ------
    TypeError
        If ``params`` is not an EncoderParameters.

    Notes
    -----
    Section 4 of the paper corrupts the measured position with zero-mean noise of standard
    deviation 1e-3 and does not model quantization; quantization is an addition here
    (counts_per_revolution = 0 turns it off).
    """

    def __init__(self, params: EncoderParameters = EncoderParameters()) -> None:
        if not isinstance(params, EncoderParameters):
            raise TypeError(
                f'params must be an EncoderParameters, got {type(params).__name__}')
        self._params = params
        self._resolution = params.resolution
        self._noise_std = params.noise_std
        self._rng = Generator(PCG64(params.seed))

    @property
    def params(self) -> EncoderParameters:
        """Parameters in use (read only)."""
        return self._params

    def measure(self, position: float) -> float:
        """Return the reading of the encoder for a true position.

        Parameters
        ----------
        position : float
            True position of the output [rad], finite.

        Returns
        -------
        float
            ``round(position / r) * r + noise_std * z`` [rad], with ``r`` the resolution
            (no quantization if ideal), ``round`` rounding half to even like ``numpy.round``,
            and ``z`` the next ``standard_normal()`` draw of ``Generator(PCG64(seed))``. No
            number is drawn when ``noise_std`` is 0. The sequence is reproducible bit for bit.

        Raises
        ------
        ValueError
            If ``position`` is NaN or infinite.
        """
        if not math.isfinite(position):
            raise ValueError(f'position must be finite [rad], got {position!r}')
        resolution = self._resolution
        reading = float(position)
        if resolution > 0.0:
            counts = reading / resolution
            if abs(counts) < _MAX_EXACT_COUNTS:
                reading = round(counts) * resolution
        if self._noise_std > 0.0:
            reading += self._noise_std * float(self._rng.standard_normal())
        return reading

    def reset(self) -> None:
        """Re-seed the noise generator so that the noise sequence starts again."""
        self._rng = Generator(PCG64(self._params.seed))
