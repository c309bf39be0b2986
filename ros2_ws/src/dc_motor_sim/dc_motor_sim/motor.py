"""DC motor with a saturating servo-amplifier, Coulomb friction with stiction, and an encoder.

This is the pure core of the simulator: it imports numpy, the standard library and the pure
``dc_motor_common.parameters`` (each field of the parameter dataclasses carries the unit,
range and description of its ROS parameter), never ROS. The node in ``dc_motor_sim.node``
adapts it to topics and parameters.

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

Off the paper's model
---------------------
``PlantOptions`` turns on departures from eq. (4) that every real drive has; all are off by
default, and then the motor runs the code above unchanged. With ``d`` the drive acceleration
(``A V`` or its lagged value, plus the offset ``c``)::

    theta'' = d - B theta' - mu_s(theta') sign(theta')
    mu_+ = mu (1 + alpha),  mu_- = mu (1 - alpha)      Coulomb friction, moving + / -
    at rest: stays while -r mu_- <= d <= r mu_+, else breaks away   (r >= 1: breakaway)

- **Offset** ``c`` [rad/s^2]: a constant load torque over n J (a weight, a spring preload).
- **Asymmetric Coulomb friction** ``alpha``: ``mu`` stays the mean of the two directions.
- **Breakaway (static) friction** ``r mu_+-``: at rest the motor stays until the drive
  exceeds it; once moving, Coulomb friction applies. With ``r = 1`` this is the stiction
  rule above.
- **Command delay** of ``n`` steps: the amplifier applies each command ``n`` steps late (0 V
  before the first), while ``step`` still reports the command it was given, as a real drive
  reports its set point.
- **Electrical lag** ``tau_e = L / R`` [s]: the torque follows the voltage through a first
  order lag, ``tau_e u' = A V - u`` and ``d = u + c``.

The lag makes the motion between events a linear system of order three with the poles 0,
``-B`` and ``-lambda = -1 / tau_e``; with ``V`` held it is integrated exactly. Over ``t`` from
``(x0, v0, u0)`` with ``w = A V``, ``delta = u0 - w`` and ``a = w + c - mu_s s``::

    u(t) = w + delta exp(-lambda t)
    v(t) = v0 exp(-B t) + a phi1(t) + delta psi(t)
    x(t) = x0 + v0 phi1(t) + a phi2(t) + delta psi2(t)
    psi(t)  = (exp(-lambda t) - exp(-B t)) / (B - lambda)
            = t exp(-m t) expm1(-D t) / (-D t),   m = min(B, lambda), D = |B - lambda|
    psi2(t) = integral of psi from 0 to t = (phi1_m(t) - psi(t)) / M,   M = max(B, lambda)

``psi`` and ``psi2`` are the divided differences of ``exp(z t)`` over ``{-B, -lambda}`` and
``{0, -B, -lambda}``; the forms above have no cancellation for ``B`` near ``lambda``. For
``M t < 0.5``, ``psi2`` is summed from its series ``t^2 sum_n (-1)^n h_n(B t, lambda t) /
(n + 2)!``, with ``h_n`` the complete homogeneous polynomial of degree n (17 terms:
truncation below 1e-19 relative), which removes the cancellation in ``phi1_m - psi``.

Events stay exact. At rest the drive moves monotonically from ``u0 + c`` to ``w + c``, so the
breakaway time has a closed form, ``tau_e log1p((r mu - d0) / (d_inf - r mu))``. While moving,
``v' exp(B t)`` is monotone (its derivative is ``-lambda delta exp((B - lambda) t)``), so
``v`` has at most one extremum, at ``t* = log1p(k r') / k`` with ``k = B - lambda`` and ``r' =
v'(0) / (lambda delta)``; on each monotone piece a zero of ``v`` is unique and is found by
Newton's method kept inside its bracket, to a few ulps of the time. A step holds at most a
stop, a breakaway in one direction, a stop and a breakaway in the other: a loop of at most
eight phases.
"""

from __future__ import annotations

import collections
from dataclasses import dataclass
import math
import numbers
from typing import Callable, Deque, Optional

from dc_motor_common.parameters import parameter
from numpy.random import Generator, PCG64

__all__ = ['DCMotor', 'Encoder', 'EncoderParameters', 'MotorParameters', 'PlantOptions']

# Below this value of B t [dimensionless] phi1 and phi2 come from the series of g(z).
_SERIES_LIMIT = 0.5
# Coefficients 1 / (k + 2)! of the series of g(z) in powers of -z, highest power first for
# Horner. With z < 0.5 the first neglected term is 0.5^16 / 18! < 3e-21, far below the float
# spacing of g (> 0.3).
_G_SERIES = tuple(1.0 / math.factorial(k + 2) for k in range(15, -1, -1))
# Beyond this many counts [dimensionless] the quantization step is below the float spacing of
# the position, so rounding to a count would only add error.
_MAX_EXACT_COUNTS = 2.0 ** 52
# Coefficients 1 / (n + 2)! of the series of psi2 / t^2 in the h_n, n = 0..16. With
# max(B, lambda) t < 0.5 the first neglected term is below 18 * 0.5^17 / 19! < 1e-21 against
# a sum above 0.3 (module docstring).
_PSI2_SERIES = tuple(1.0 / math.factorial(n + 2) for n in range(17))
# Most phases (moving, at rest) in one held step with the electrical lag: the drive is
# monotone within a step, so at most stop, breakaway, stop, stick, breakaway (module
# docstring); the bound leaves room for phases that rounding splits.
_MAX_PHASES = 8
# Newton iterations for a stop time: quadratic convergence needs about 6 from the bracket,
# and bisection inside the bracket halves it at least every other iteration.
_MAX_ROOT_ITERATIONS = 200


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


def _lag_propagators(viscous_rate: float, lag_rate: float,
                     duration: float) -> tuple[float, float]:
    """Coefficients psi and psi2 of the lagged drive in the exact solution (module docstring).

    Parameters
    ----------
    viscous_rate : float
        B [1/s], >= 0.
    lag_rate : float
        lambda = 1 / tau_e [1/s], > 0.
    duration : float
        t [s], >= 0.

    Returns
    -------
    psi : float
        (exp(-lambda t) - exp(-B t)) / (B - lambda) [s]: the velocity per unit of initial
        drive error u0 - A V.
    psi2 : float
        Integral of psi over [0, t] [s^2]: the position per unit of initial drive error.
    """
    slow = min(viscous_rate, lag_rate)
    fast = max(viscous_rate, lag_rate)
    z = (slow - fast) * duration
    ratio = math.expm1(z) / z if z != 0.0 else 1.0
    psi = duration * math.exp(-slow * duration) * ratio
    if fast * duration < _SERIES_LIMIT:
        b = viscous_rate * duration
        lam = lag_rate * duration
        total = 0.0
        homogeneous = 1.0  # h_n(b, lam) = sum_i b^i lam^(n - i)
        b_power = 1.0
        sign = 1.0
        for n, coefficient in enumerate(_PSI2_SERIES):
            if n:
                b_power *= b
                homogeneous = lam * homogeneous + b_power
                sign = -sign
            total += sign * homogeneous * coefficient
        psi2 = duration * duration * total
    else:
        _, phi1_slow, _ = _propagators(slow, duration)
        psi2 = (phi1_slow - psi) / fast
    return psi, psi2


def _first_stop(velocity: float, direction: float, accel: float, error: float,
                viscous_rate: float, lag_rate: float, duration: float) -> Optional[float]:
    """First time within (0, duration] at which the lagged motion reaches zero velocity.

    Parameters
    ----------
    velocity : float
        v0 [rad/s]: nonzero with the sign ``direction``, or 0.0 at a breakaway in it.
    direction : float
        s, +1.0 or -1.0: the direction of the motion.
    accel : float
        a = A V + c - mu_s s [rad/s^2], the constant part of the acceleration.
    error : float
        delta = u0 - A V [rad/s^2], the lagged drive's initial distance from its target.
    viscous_rate : float
        B [1/s], >= 0.
    lag_rate : float
        lambda = 1 / tau_e [1/s], > 0.
    duration : float
        Length of the phase [s], > 0.

    Returns
    -------
    float or None
        The stop time [s], to a few ulps; None if the motor does not stop within the phase.

    Notes
    -----
    The velocity has at most one extremum (module docstring), at ``t_peak``; it is monotone
    on [0, t_peak] and on [t_peak, duration], so a sign change at the end of a piece brackets
    its only zero. A motion that starts from 0.0 moves away from it on its first piece.
    """
    def speed(t: float) -> float:
        decay, phi1, _ = _propagators(viscous_rate, t)
        psi, _ = _lag_propagators(viscous_rate, lag_rate, t)
        return velocity * decay + accel * phi1 + error * psi

    ends = [duration]
    if error != 0.0:
        ratio = (accel + error - viscous_rate * velocity) / (lag_rate * error)
        z = (viscous_rate - lag_rate) * ratio
        if ratio > 0.0 and z > -1.0:
            peak = ratio * (math.log1p(z) / z if z != 0.0 else 1.0)
            if peak < duration:
                ends.insert(0, peak)
    lower = 0.0
    for upper in ends:
        if lower == 0.0 and velocity == 0.0:
            lower = upper
            continue
        value = speed(upper)
        if value * direction <= 0.0:
            return _bracketed_zero(speed, direction, accel, error, viscous_rate, lag_rate,
                                   lower, upper)
        lower = upper
    return None


def _bracketed_zero(speed: Callable[[float], float], direction: float, accel: float,
                    error: float, viscous_rate: float, lag_rate: float, lower: float,
                    upper: float) -> float:
    """Zero of a monotone ``speed`` on [lower, upper] by Newton's method inside the bracket.

    ``speed(lower) * direction > 0 >= speed(upper) * direction``; the slope is the
    acceleration a + delta exp(-lambda t) - B v. Returns the time [s]: the upper end of a
    bracket a few ulps wide, or the point where a Newton step falls below an ulp.
    """
    t = upper
    for _ in range(_MAX_ROOT_ITERATIONS):
        if not lower < t < upper:
            t = 0.5 * (lower + upper)
        value = speed(t)
        if value * direction > 0.0:
            lower = t
        else:
            upper = t
        if upper - lower <= 4.0 * math.ulp(upper):
            return upper
        slope = accel + error * math.exp(-lag_rate * t) - viscous_rate * value
        if slope == 0.0:
            t = 0.5 * (lower + upper)
            continue
        following = t - value / slope
        if following == t:
            return t
        t = following
    return upper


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
    The model with these options is in the module docstring. Each option is a property of
    real drives that eq. (4) of the paper leaves out; they exist to test the estimator and
    the controller off the model they were derived from.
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
    options : PlantOptions
        Departures from the paper's model (electrical lag, command delay, breakaway and
        asymmetric friction, offset); none by default.

    Raises
    ------
    TypeError
        If ``params`` is not a MotorParameters or ``options`` not a PlantOptions.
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
    - ``options`` adds what eq. (4) leaves out of a real drive (module docstring).
    """

    def __init__(self, params: MotorParameters = MotorParameters(), position: float = 0.0,
                 velocity: float = 0.0, options: PlantOptions = PlantOptions()) -> None:
        if not isinstance(options, PlantOptions):
            raise TypeError(f'options must be a PlantOptions, got {type(options).__name__}')
        self._options = options
        self._offset = options.offset
        self._lag_rate = (1.0 / options.electrical_lag if options.electrical_lag > 0.0
                          else 0.0)
        self._position = 0.0
        self._velocity = 0.0
        self._drive = 0.0
        self._acting_voltage = 0.0
        self._queue: Optional[Deque[float]] = None
        self.set_parameters(params)
        self.reset(position, velocity)

    @property
    def params(self) -> MotorParameters:
        """Parameters in use (read only; change them with ``set_parameters``)."""
        return self._params

    @property
    def options(self) -> PlantOptions:
        """Departures from the paper's model in use (read only)."""
        return self._options

    @property
    def position(self) -> float:
        """Position of the output of the gear [rad]."""
        return self._position

    @property
    def velocity(self) -> float:
        """Velocity of the output of the gear [rad/s]; exactly 0.0 when the motor is stuck."""
        return self._velocity

    @property
    def drive(self) -> float:
        """Drive acceleration u of the torque now, without the offset [rad/s^2].

        A times the voltage that acted over the last step; with an electrical lag, its
        lagged value (the state u of the module docstring, 0 at a reset).
        """
        if self._lag_rate > 0.0:
            return self._drive
        return self._gain * self._acting_voltage

    @property
    def acting_voltage(self) -> float:
        """Voltage that acted on the motor over the last step [V] (the delayed command)."""
        return self._acting_voltage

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
        options = self._options
        # Cached as plain attributes: step() runs at 1 kHz in a Python loop.
        self._gain = params.A
        self._viscous_rate = params.B
        self._voltage_limit = params.voltage_limit
        self._friction_forward = params.mu * (1.0 + options.friction_asymmetry)
        self._friction_backward = params.mu * (1.0 - options.friction_asymmetry)
        self._breakaway_forward = options.breakaway_ratio * self._friction_forward
        self._breakaway_backward = options.breakaway_ratio * self._friction_backward

    def reset(self, position: float = 0.0, velocity: float = 0.0) -> None:
        """Set the state; the lagged torque and the delayed commands start from 0.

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
        self._drive = 0.0
        self._acting_voltage = 0.0
        delay = self._options.command_delay
        self._queue = collections.deque([0.0] * delay) if delay else None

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
        """Acceleration of the output now, with ``voltage`` acting on the motor.

        Parameters
        ----------
        voltage : float
            Voltage acting on the motor now [V]; it is saturated first. With an electrical
            lag the torque is the state ``drive`` and the voltage only enters through it, so
            the value does not depend on ``voltage``.

        Returns
        -------
        float
            theta'' [rad/s^2] with ``d = A V + c`` (or ``u + c`` with a lag): d - B theta' -
            mu_s sign(theta') when moving; at rest, 0.0 while -r mu_- <= d <= r mu_+ (stuck)
            and d - mu_s sign(d) otherwise (breaking away).

        Raises
        ------
        ValueError
            If ``voltage`` is NaN or infinite.
        """
        applied = self.saturate(voltage)
        drive = self._drive if self._lag_rate > 0.0 else self._gain * applied
        if self._offset:
            drive += self._offset
        velocity = self._velocity
        if velocity == 0.0:
            if -self._breakaway_backward <= drive <= self._breakaway_forward:
                return 0.0
            direction = math.copysign(1.0, drive)
        else:
            direction = math.copysign(1.0, velocity)
        friction = self._friction_forward if direction > 0.0 else self._friction_backward
        return drive - self._viscous_rate * velocity - friction * direction

    def step(self, voltage: float, dt: float) -> float:
        """Hold a command for ``dt`` seconds and advance the state exactly.

        Parameters
        ----------
        voltage : float
            Commanded voltage [V], held constant over the step; it is saturated first. With a
            command delay of n steps, the command of n steps before acts instead.
        dt : float
            Duration of the step [s], finite and > 0.

        Returns
        -------
        float
            Voltage the amplifier reports, ``saturate(voltage)`` [V]: the one applied,
            unless a command delay makes ``acting_voltage`` another one.

        Raises
        ------
        ValueError
            If ``voltage`` is not finite, or ``dt`` is not finite and > 0. The state is left
            unchanged.

        Notes
        -----
        The result does not depend on how a held command is split into steps, up to rounding
        (with a command delay, splitting a step shifts the delayed commands). A zero crossing
        of the velocity, and with an electrical lag a breakaway, inside the step is located
        exactly (module docstring).
        """
        applied = self.saturate(voltage)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be finite and > 0 [s], got {dt!r}')
        acting = applied
        queue = self._queue
        if queue is not None:
            queue.append(applied)
            acting = queue.popleft()
        self._acting_voltage = acting
        if self._lag_rate > 0.0:
            self._step_lagged(self._gain * acting, dt)
            return applied
        drive = self._gain * acting
        if self._offset:
            drive += self._offset
        viscous_rate = self._viscous_rate
        position = self._position
        velocity = self._velocity
        remaining = dt
        # At most two passes: a stop, then either sticking or a reversal that cannot stop again.
        while True:
            if velocity == 0.0:
                if -self._breakaway_backward <= drive <= self._breakaway_forward:
                    velocity = 0.0
                    break
                direction = math.copysign(1.0, drive)
            else:
                direction = math.copysign(1.0, velocity)
            friction = self._friction_forward if direction > 0.0 else self._friction_backward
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

    def _step_lagged(self, target: float, dt: float) -> None:
        """Advance the state over ``dt`` [s] with the electrical lag, ``A V`` = ``target``.

        The phases (at rest, moving in one direction) and the events between them are those
        of the module docstring; a stop time comes from ``_first_stop``.
        """
        lag_rate = self._lag_rate
        viscous_rate = self._viscous_rate
        offset = self._offset
        position = self._position
        velocity = self._velocity
        drive = self._drive
        remaining = dt
        for phase in range(_MAX_PHASES):
            if velocity == 0.0:
                now = drive + offset
                final = target + offset
                forward = self._breakaway_forward
                backward = self._breakaway_backward
                start = math.inf
                if now > forward:
                    direction, start = 1.0, 0.0
                elif now < -backward:
                    direction, start = -1.0, 0.0
                elif final > forward:
                    direction = 1.0
                    start = math.log1p((forward - now) / (final - forward)) / lag_rate
                elif final < -backward:
                    direction = -1.0
                    start = math.log1p((now + backward) / (-backward - final)) / lag_rate
                if start >= remaining:
                    drive = target + (drive - target) * math.exp(-lag_rate * remaining)
                    break
                if start > 0.0:
                    drive = target + (drive - target) * math.exp(-lag_rate * start)
                    remaining -= start
            else:
                direction = math.copysign(1.0, velocity)
            friction = self._friction_forward if direction > 0.0 else self._friction_backward
            accel = target + offset - friction * direction
            error = drive - target
            stop = None
            if phase < _MAX_PHASES - 1:
                stop = _first_stop(velocity, direction, accel, error, viscous_rate, lag_rate,
                                   remaining)
            span = remaining if stop is None else stop
            decay, phi1, phi2 = _propagators(viscous_rate, span)
            psi, psi2 = _lag_propagators(viscous_rate, lag_rate, span)
            position += velocity * phi1 + accel * phi2 + error * psi2
            new_velocity = velocity * decay + accel * phi1 + error * psi
            drive = target + error * math.exp(-lag_rate * span)
            if stop is not None or new_velocity * direction < 0.0:
                new_velocity = 0.0
            velocity = new_velocity
            remaining -= span
            if remaining <= 0.0:
                break
        self._position = position
        self._velocity = velocity + 0.0
        self._drive = drive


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
    (counts_per_revolution = 0 turns it off). ``frozen_from`` injects a dead encoder.
    """

    def __init__(self, params: EncoderParameters = EncoderParameters()) -> None:
        if not isinstance(params, EncoderParameters):
            raise TypeError(
                f'params must be an EncoderParameters, got {type(params).__name__}')
        self._params = params
        self._resolution = params.resolution
        self._noise_std = params.noise_std
        self._rng = Generator(PCG64(params.seed))
        self._frozen_from = params.frozen_from
        self._last_reading: Optional[float] = None
        self._frozen = False

    @property
    def params(self) -> EncoderParameters:
        """Parameters in use (read only)."""
        return self._params

    def measure(self, position: float, time: Optional[float] = None) -> float:
        """Return the reading of the encoder for a true position.

        Parameters
        ----------
        position : float
            True position of the output [rad], finite.
        time : float, optional
            Time of the reading [s]; needed only when ``frozen_from`` is finite. From the
            first reading at ``time >= frozen_from`` on, every reading repeats the last one
            before it (the first reading itself if there was none before), whatever the
            position: a dead encoder. No noise is drawn while frozen.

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
            If ``position`` is NaN or infinite, or ``frozen_from`` is finite and ``time`` is
            not given or is NaN.
        """
        if not math.isfinite(position):
            raise ValueError(f'position must be finite [rad], got {position!r}')
        if self._frozen_from < math.inf:
            if time is None or math.isnan(time):
                raise ValueError(
                    f'time must be given [s] for an encoder frozen from '
                    f'{self._frozen_from:g} s, got {time!r}')
            if self._frozen or time >= self._frozen_from:
                self._frozen = True
                if self._last_reading is not None:
                    return self._last_reading
        resolution = self._resolution
        reading = float(position)
        if resolution > 0.0:
            counts = reading / resolution
            if abs(counts) < _MAX_EXACT_COUNTS:
                reading = round(counts) * resolution
        if self._noise_std > 0.0:
            reading += self._noise_std * float(self._rng.standard_normal())
        self._last_reading = reading
        return reading

    def reset(self) -> None:
        """Re-seed the noise generator and thaw a frozen encoder: the sequence starts again."""
        self._rng = Generator(PCG64(self._params.seed))
        self._last_reading = None
        self._frozen = False
