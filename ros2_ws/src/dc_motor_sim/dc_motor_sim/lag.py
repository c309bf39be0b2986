"""The electrical lag of the simulated drive, integrated exactly between exact events.

Pure Python (``math`` and the pure ``dc_motor_common.hybrid_motion``), no ROS imports.
:class:`dc_motor_sim.motor.DCMotor` steps with :func:`lagged_step` when its ``PlantOptions``
have an ``electrical_lag`` ``tau_e = L / R`` [s]: the torque follows the voltage through a
first order lag, ``tau_e u' = A V - u``, and the drive is ``d = u + c``; ``phi1`` and
``phi2`` are those of :func:`dc_motor_common.hybrid_motion.propagators`.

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

import math
from typing import Callable, Optional

from dc_motor_common.hybrid_motion import propagators

__all__ = ['first_stop', 'lag_propagators', 'lagged_step']

# Below this max(B, lambda) t [dimensionless] psi2 comes from its series (module docstring).
_PSI2_SERIES_LIMIT = 0.5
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


def lag_propagators(viscous_rate: float, lag_rate: float,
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
    if fast * duration < _PSI2_SERIES_LIMIT:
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
        _, phi1_slow, _ = propagators(slow, duration)
        psi2 = (phi1_slow - psi) / fast
    return psi, psi2


def first_stop(velocity: float, direction: float, accel: float, error: float,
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
        decay, phi1, _ = propagators(viscous_rate, t)
        psi, _ = lag_propagators(viscous_rate, lag_rate, t)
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


def lagged_step(position: float, velocity: float, drive: float, target: float, dt: float,
                lag_rate: float, viscous_rate: float, offset: float,
                friction_forward: float, friction_backward: float, static_forward: float,
                static_backward: float) -> tuple[float, float, float]:
    """Advance the state over ``dt`` [s] with the electrical lag, ``A V`` = ``target``.

    Parameters
    ----------
    position, velocity : float
        State at the start [rad, rad/s]; a velocity of exactly 0.0 is at rest.
    drive : float
        Lagged drive u at the start, without the offset [rad/s^2].
    target : float
        w = A V, the value the drive tends to under the held voltage [rad/s^2].
    dt : float
        Length of the step [s], > 0.
    lag_rate : float
        lambda = 1 / tau_e [1/s], > 0.
    viscous_rate : float
        B [1/s], >= 0.
    offset : float
        c, constant acceleration added to the drive [rad/s^2].
    friction_forward, friction_backward : float
        Coulomb friction mu_+ and mu_- [rad/s^2], >= 0.
    static_forward, static_backward : float
        Static friction r mu_+ and r mu_- [rad/s^2]: at rest the motor stays while
        ``-static_backward <= u + c <= static_forward``.

    Returns
    -------
    tuple of float
        Position [rad], velocity [rad/s] (exactly 0.0 at rest) and lagged drive u
        [rad/s^2] at the end of the step.

    Notes
    -----
    The phases (at rest, moving in one direction) and the events between them are those
    of the module docstring; a stop time comes from :func:`first_stop`.
    """
    remaining = dt
    for phase in range(_MAX_PHASES):
        if velocity == 0.0:
            now = drive + offset
            final = target + offset
            forward = static_forward
            backward = static_backward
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
        friction = friction_forward if direction > 0.0 else friction_backward
        accel = target + offset - friction * direction
        error = drive - target
        stop = None
        if phase < _MAX_PHASES - 1:
            stop = first_stop(velocity, direction, accel, error, viscous_rate, lag_rate,
                              remaining)
        span = remaining if stop is None else stop
        decay, phi1, phi2 = propagators(viscous_rate, span)
        psi, psi2 = lag_propagators(viscous_rate, lag_rate, span)
        position += velocity * phi1 + accel * phi2 + error * psi2
        new_velocity = velocity * decay + accel * phi1 + error * psi
        drive = target + error * math.exp(-lag_rate * span)
        if stop is not None or new_velocity * direction < 0.0:
            new_velocity = 0.0
        velocity = new_velocity
        remaining -= span
        if remaining <= 0.0:
            break
    return position, velocity + 0.0, drive
