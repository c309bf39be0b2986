"""The exact step of the hybrid motor model over one held interval, and its sensitivities.

Pure Python (plain floats). :func:`exact_step` advances

    theta'' + B theta' + mu sign(theta') = A V,    at rest while |A V| <= mu,

over one interval of a held voltage (zero-order hold), through stops, sticking and reversals,
and returns the state at the end with its 2 x 5 Jacobian with respect to (theta, theta', A, B,
mu) at the start; :func:`propagators` gives the coefficients of the linear motion between
switches and their B-derivatives, from their series near B t = 0. The output-error stage
(:mod:`algebraic_estimator.output_error`) carries these sensitivities through the record.
"""

import math
from typing import Tuple

from dc_motor_common.hybrid_motion import time_to_stop

#: Below this |B t| the propagators and their B-derivatives are summed from their series (eight
#: terms: the first neglected one is below 0.05^8 / 10! = 1e-17 of the sum), which needs no
#: division by B and so holds for B = 0; above, the closed forms lose at most eps / 0.05^3 =
#: 2e-12 of the B-derivative of phi2 to cancellation.
_SERIES_LIMIT = 0.05
_TERMS = 8
#: Series coefficients, highest power first for Horner, of phi1 / t, phi2 / t^2 and of
#: -dphi1/dB / t^2, -dphi2/dB / t^3, in powers of -z (z = B t).
_PHI1 = tuple(1.0 / math.factorial(k + 1) for k in range(_TERMS - 1, -1, -1))
_PHI2 = tuple(1.0 / math.factorial(k + 2) for k in range(_TERMS - 1, -1, -1))
_DPHI1 = tuple((k + 1.0) / math.factorial(k + 2) for k in range(_TERMS - 1, -1, -1))
_DPHI2 = tuple((k + 1.0) / math.factorial(k + 3) for k in range(_TERMS - 1, -1, -1))

#: Indices of the unknowns in the state of the filter.
POSITION, VELOCITY, GAIN, VISCOUS, FRICTION = range(5)

Sensitivity = Tuple[float, float, float, float, float]
_STUCK: Sensitivity = (0.0, 0.0, 0.0, 0.0, 0.0)


def _horner(coefficients: Tuple[float, ...], x: float) -> float:
    total = 0.0
    for c in coefficients:
        total = total * x + c
    return total


def propagators(viscous: float, duration: float
                ) -> Tuple[float, float, float, float, float]:
    """Coefficients of the exact solution of v' = a - B v over ``duration``, and their B-slopes.

    Parameters
    ----------
    viscous : float
        B, 1/s (any sign).
    duration : float
        t >= 0, s.

    Returns
    -------
    tuple of float
        exp(-B t) (dimensionless), phi1 = (1 - exp(-B t)) / B (s), phi2 = (t - phi1) / B (s^2),
        d phi1 / dB (s^2) and d phi2 / dB (s^3); exp(-B t)'s B-slope is -t exp(-B t).

    Notes
    -----
    From (x, v) the motion is v(t) = v exp(-B t) + a phi1(t), x(t) = x + v phi1(t) + a phi2(t);
    d phi1 / dt = exp(-B t) and d phi2 / dt = phi1.
    """
    z = viscous * duration
    decay = math.exp(-z)
    if abs(z) < _SERIES_LIMIT:
        tt = duration * duration
        return (decay, duration * _horner(_PHI1, -z), tt * _horner(_PHI2, -z),
                -tt * _horner(_DPHI1, -z), -tt * duration * _horner(_DPHI2, -z))
    phi1 = -math.expm1(-z) / viscous
    phi2 = (duration - phi1) / viscous
    dphi1 = (duration * decay - phi1) / viscous
    return decay, phi1, phi2, dphi1, -(dphi1 + phi2) / viscous


def exact_step(position: float, velocity: float, voltage: float, gain: float,
               viscous: float, friction: float, h: float
               ) -> Tuple[float, float, Sensitivity, Sensitivity]:
    """Advance the hybrid model over one held interval; return the state and its Jacobian.

    Parameters
    ----------
    position, velocity : float
        State at the start of the interval, rad and rad/s.
    voltage : float
        Voltage held over the interval, V.
    gain, viscous, friction : float
        A (rad/(s^2 V)), B (1/s), mu (rad/s^2, >= 0).
    h : float
        Length of the interval, s.

    Returns
    -------
    tuple
        Position and velocity at the end, and the sensitivities of each to (theta, theta', A,
        B, mu) at the start (units: rad or rad/s per unit of each).

    Notes
    -----
    The plant's integration (``dc_motor_sim.motor``): at rest the motor stays while
    |A V| <= mu, otherwise it moves in the direction of A V; a decelerating motion that stops
    within the interval is split at the stop time t_s, and then sticks or reverses. The
    position at t_s does not depend on t_s to first order (the velocity is 0 there), the
    reversed motion does, through the remaining time h - t_s, with dt_s = -dF / a from
    F = v exp(-B t_s) + a phi1(t_s) = 0 (dF/dt_s = a, the acceleration at the stop). At rest
    and after a stop that sticks the velocity is 0 whatever the unknowns nearby: its
    sensitivities are 0, so the filter keeps the velocity at exactly 0 there. The switching
    conditions themselves (|A V| = mu, the stop falling at the interval's end) are not
    differentiated: they move by a sample under a change of the unknowns.
    """
    drive = gain * voltage
    if velocity == 0.0:
        if abs(drive) <= friction:
            return position, 0.0, (1.0, 0.0, 0.0, 0.0, 0.0), _STUCK
        direction = math.copysign(1.0, drive)
    else:
        direction = math.copysign(1.0, velocity)
    accel = drive - friction * direction
    if accel * direction < 0.0:
        stop = time_to_stop(abs(velocity), abs(accel), viscous)
        if stop < h:
            decay, phi1, phi2, dphi1, dphi2 = propagators(viscous, stop)
            moved = position + velocity * phi1 + accel * phi2
            d_moved = (1.0, phi1, voltage * phi2, velocity * dphi1 + accel * dphi2,
                       -direction * phi2)
            if abs(drive) <= friction:
                return moved, 0.0, d_moved, _STUCK
            # dt_s / d(theta, theta', A, B, mu) = -dF / a.
            inv = -1.0 / accel
            d_stop = (0.0, decay * inv, voltage * phi1 * inv,
                      (-stop * decay * velocity + accel * dphi1) * inv,
                      -direction * phi1 * inv)
            back = -direction
            accel2 = drive - friction * back
            decay2, phi1r, phi2r, dphi1r, dphi2r = propagators(viscous, h - stop)
            d_accel2 = (0.0, 0.0, voltage, 0.0, -back)
            end_v = accel2 * phi1r
            end_x = moved + accel2 * phi2r
            jv = [d_accel2[i] * phi1r - accel2 * decay2 * d_stop[i] for i in range(5)]
            jx = [d_moved[i] + d_accel2[i] * phi2r - accel2 * phi1r * d_stop[i]
                  for i in range(5)]
            jv[VISCOUS] += accel2 * dphi1r
            jx[VISCOUS] += accel2 * dphi2r
            return (end_x, end_v, (jx[0], jx[1], jx[2], jx[3], jx[4]),
                    (jv[0], jv[1], jv[2], jv[3], jv[4]))
    decay, phi1, phi2, dphi1, dphi2 = propagators(viscous, h)
    end_v = velocity * decay + accel * phi1
    end_x = position + velocity * phi1 + accel * phi2
    if accel * direction < 0.0 and end_v * direction <= 0.0:
        # The stop falls within rounding of the end of the interval: at rest (the plant's rule).
        return end_x, 0.0, (1.0, phi1, voltage * phi2, velocity * dphi1 + accel * dphi2,
                            -direction * phi2), _STUCK
    return (end_x, end_v,
            (1.0, phi1, voltage * phi2, velocity * dphi1 + accel * dphi2, -direction * phi2),
            (0.0, decay, voltage * phi1, -h * decay * velocity + accel * dphi1,
             -direction * phi1))
