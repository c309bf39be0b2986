"""The motor's motion under a held drive, integrated exactly: moving, stopping, sticking.

Pure Python (``math`` only), no ROS imports. The model is eq. (4) of Mamani, Becedas and
Feliu-Batlle with Coulomb friction and stiction::

    theta'' = d - B theta' - mu_s sign(theta')

with the drive ``d`` [rad/s^2] held over a step (zero-order hold: ``A V``, plus an offset
where there is one), ``B`` [1/s] and the Coulomb friction ``mu_s`` [rad/s^2] of the direction
``s`` of the motion (``mu_+`` forward, ``mu_-`` backward; both ``mu`` in the paper's model).
The simulator (``dc_motor_sim.motor``) steps the plant with :func:`held_step`; the estimator
(``algebraic_estimator.hybrid``) carries its model of the plant through the held voltages
with it. One function for both keeps the estimator's model the simulator's, bit for bit.

Moving
------
While the sign ``s`` of the velocity does not change, the motion obeys the linear ODE
``v' = a - B v`` with the constant acceleration ``a = d - mu_s s`` [rad/s^2], whose solution
after ``t`` seconds from ``(x0, v0)`` is::

    v(t) = v0 exp(-B t) + a phi1(t)
    x(t) = x0 + v0 phi1(t) + a phi2(t)
    phi1(t) = (1 - exp(-B t)) / B                 [s],   -> t       as B t -> 0
    phi2(t) = (t - phi1(t)) / B = t^2 g(B t)      [s^2], -> t^2 / 2 as B t -> 0
    g(z) = (z - 1 + exp(-z)) / z^2 = sum_k (-z)^k / (k + 2)!

For ``|B t| < 0.5`` the series of ``g`` is summed (16 terms: truncation error below 1e-19
relative), which removes both the division by ``B`` and the cancellation in ``t - phi1``;
``B = 0`` (no viscous friction) is therefore exact and needs no special case, and so is a
slightly negative B (an identified one). Above, the closed form with ``expm1`` is used.

Stopping
--------
If ``a`` opposes the motion (``a s < 0``), the velocity reaches zero after::

    t_stop = log(1 + B |v0| / |a|) / B            [s],   -> |v0| / |a| as B -> 0

and the step is split there: the state is advanced to ``t_stop``, the velocity is set to
exactly zero, and the stiction rule decides what happens during the rest of the step.

Sticking
--------
At rest (velocity exactly zero) the motor stays at rest, with its position unchanged, while
the drive does not exceed the static friction, ``-r mu_- <= d <= r mu_+`` (``r = 1``: the
Coulomb friction itself, ``|A V| <= mu``); otherwise it breaks away in the direction of
``d`` with ``a = d - mu_s sign(d)``, which points in the direction of motion and so cannot
bring the motor back to rest within the step. Hence a held step contains at most one zero
crossing: either the motor stops and sticks, or it stops and reverses once.
"""

from functools import lru_cache
import math
from typing import Tuple

__all__ = ['held_step', 'propagators', 'time_to_stop']

#: Below this |B t| [dimensionless] phi1 and phi2 come from the series of g(z).
_SERIES_LIMIT = 0.5
#: Coefficients 1 / (k + 2)! of the series of g(z) in powers of -z, highest power first for
#: Horner. With |z| < 0.5 the first neglected term is 0.5^16 / 18! < 3e-21, far below the
#: float spacing of g (> 0.3).
_G_SERIES = tuple(1.0 / math.factorial(k + 2) for k in range(15, -1, -1))


# Cached: the simulator steps with one B and one step, and the estimator's velocity envelope
# carries three velocities through the same interval, every sample; the series costs ten
# times the lookup.
@lru_cache(maxsize=16)
def propagators(viscous: float, duration: float) -> Tuple[float, float, float]:
    """Coefficients of the exact solution of ``v' = a - B v`` over ``duration``.

    Parameters
    ----------
    viscous : float
        B [1/s], any sign.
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
    z = viscous * duration
    decay = math.exp(-z)
    if abs(z) < _SERIES_LIMIT:
        g = 0.0
        for coefficient in _G_SERIES:
            g = g * -z + coefficient
        phi2 = duration * duration * g
        return decay, duration * (1.0 - z * g), phi2
    phi1 = -math.expm1(-z) / viscous
    return decay, phi1, (duration - phi1) / viscous


def time_to_stop(speed: float, deceleration: float, viscous: float) -> float:
    """Time for the speed to fall from ``speed`` to zero under ``v' = -deceleration - B v``.

    Parameters
    ----------
    speed : float
        |v0| [rad/s], > 0.
    deceleration : float
        |a| [rad/s^2], > 0: the constant part of the acceleration, opposing the motion.
    viscous : float
        B [1/s], any sign.

    Returns
    -------
    float
        log(1 + B |v0| / |a|) / B [s], equal to |v0| / |a| when B = 0; inf if the quotient
        overflows (the motor then does not stop within any representable step) or if the
        motion never stops (a negative B whose viscous drive exceeds the deceleration).
    """
    ratio = speed / deceleration
    z = viscous * ratio
    if z > 1.0:
        return math.log1p(z) / viscous
    if z > 0.0 or -1.0 < z < 0.0:
        # log1p(z) / z -> 1 without loss of accuracy as z -> 0, even for subnormal z.
        return ratio * (math.log1p(z) / z)
    if z <= -1.0:
        return math.inf
    return ratio  # B = 0 (z is 0, or NaN for an overflowed ratio): |v0| / |a|


def held_step(position: float, velocity: float, drive: float, viscous: float,
              duration: float, friction_forward: float, friction_backward: float,
              static_forward: float, static_backward: float) -> Tuple[float, float]:
    """Advance the state over a step of held ``drive``, exactly, stops and stiction included.

    Parameters
    ----------
    position : float
        Position at the start [rad].
    velocity : float
        Velocity at the start [rad/s]; exactly 0.0 is at rest, where stiction applies.
    drive : float
        Held drive d over the step [rad/s^2] (A V, plus an offset where there is one).
    viscous : float
        B [1/s].
    duration : float
        Length of the step [s], > 0.
    friction_forward, friction_backward : float
        Coulomb friction mu_+ and mu_- of the motion forward and backward [rad/s^2], >= 0.
    static_forward, static_backward : float
        Static friction r mu_+ and r mu_- [rad/s^2]: at rest the motor stays while
        ``-static_backward <= drive <= static_forward``.

    Returns
    -------
    tuple of float
        Position [rad] and velocity [rad/s] at the end of the step; the velocity is exactly
        0.0 (never -0.0) when the motor is at rest there.

    Notes
    -----
    A stop inside the step is located exactly (module docstring); from there the motor
    sticks or breaks away in the direction of the drive for the rest of the step (a
    reversal). Moving in the direction of the drive beyond the friction it cannot stop again
    within the same step, so there are at most two passes.
    """
    remaining = duration
    while True:
        if velocity == 0.0:
            if -static_backward <= drive <= static_forward:
                return position, 0.0
            direction = math.copysign(1.0, drive)
        else:
            direction = math.copysign(1.0, velocity)
        friction = friction_forward if direction > 0.0 else friction_backward
        accel = drive - friction * direction
        decelerating = accel * direction < 0.0
        if decelerating:
            stop = time_to_stop(abs(velocity), abs(accel), viscous)
            if stop < remaining:
                _, phi1, phi2 = propagators(viscous, stop)
                position += velocity * phi1 + accel * phi2
                velocity = 0.0
                remaining -= stop
                continue
        decay, phi1, phi2 = propagators(viscous, remaining)
        position += velocity * phi1 + accel * phi2
        end = velocity * decay + accel * phi1
        if decelerating and end * direction <= 0.0:
            end = 0.0  # the stop falls within rounding of the end of the step: at rest
        return position, end + 0.0
