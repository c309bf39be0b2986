"""The hybrid model of motion, rest and breakaway, one held interval at a time.

Pure Python. The motor of the paper's eq. (4) with Coulomb friction and an optional offset c,

    theta'' + B theta' + mu sign(theta') + c = A V,

is a hybrid system. While it moves in direction s = sign(theta') the friction is the constant
mu s and the motion is linear; at rest (theta' = 0) it stays at rest while the drive
d = A V - c is within the friction, |d| <= mu, and breaks away in the direction of d once
|d| > mu. Under a voltage held over an interval (zero-order hold) the state at the end of the
interval is an exact function of the state at its start: :func:`hybrid_step`. The voltage
may change sign during a rest without moving the motor.

That function is non-decreasing in the initial velocity and in the drive (a scalar motion
cannot overtake another one, and a larger drive never makes it slower), so the velocities
that a set of initial velocities and drives can reach form an interval whose ends are the
images of the set's ends: :class:`VelocityEnvelope` carries such an interval from one
velocity estimate through the following held voltages, and says when the model makes a rest
certain (both ends stuck) or possible (the interval holds 0).
"""

import math
from typing import Optional, Tuple

#: Below this |B t| the coefficients come from the series of g(z) = (z - 1 + exp(-z)) / z^2:
#: its first neglected term is 0.5^16 / 18! < 3e-21, below the float spacing of g (> 0.3).
_SERIES_LIMIT = 0.5
_G_SERIES = tuple(1.0 / math.factorial(k + 2) for k in range(15, -1, -1))


def propagators(viscous: float, duration: float) -> Tuple[float, float, float]:
    """Return exp(-B t), phi1 = (1 - exp(-B t)) / B (s) and phi2 = (t - phi1) / B (s^2).

    The coefficients of the solution of v' = a - B v over t = ``duration``: v(t) = v0
    exp(-B t) + a phi1, x(t) = x0 + v0 phi1 + a phi2. Exact for B = 0 (phi1 = t, phi2 =
    t^2 / 2) and for either sign of B (an identified B may be slightly negative).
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
    """Time for a speed (rad/s, > 0) to fall to 0 under v' = -deceleration - B v, s.

    ``deceleration`` (rad/s^2, > 0) is the constant part opposing the motion:
    log(1 + B speed / deceleration) / B, speed / deceleration for B = 0; inf if the motion
    never stops (a negative B whose viscous drive exceeds the deceleration).
    """
    ratio = speed / deceleration
    z = viscous * ratio
    if z <= -1.0:
        return math.inf
    if abs(z) > 1e-3:
        return math.log1p(z) / viscous
    # log1p(z) / z -> 1 without loss of accuracy as z -> 0.
    return ratio * (math.log1p(z) / z) if z != 0.0 else ratio


def hybrid_step(velocity: float, drive: float, friction: float, viscous: float,
                duration: float) -> Tuple[float, float]:
    """Return the velocity at the end of a held interval and the displacement over it.

    Parameters
    ----------
    velocity : float
        Velocity at the start, rad/s.
    drive : float
        Held drive A V - c over the interval, rad/s^2.
    friction : float
        Coulomb friction mu, rad/s^2 (>= 0).
    viscous : float
        B, 1/s.
    duration : float
        Length of the interval, s.

    Returns
    -------
    (float, float)
        Velocity at the end (exactly 0.0 when the motor is at rest there), rad/s, and the
        displacement over the interval, rad.

    Notes
    -----
    A stop inside the interval is located exactly; from there the motor sticks if
    |drive| <= mu and otherwise breaks away in the direction of the drive for the rest of
    the interval (a reversal). Moving in the direction of the drive beyond the friction it
    cannot stop again within the same held interval, so there are at most two phases.
    """
    position = 0.0
    remaining = duration
    while True:
        if velocity == 0.0:
            if abs(drive) <= friction:
                return 0.0, position
            direction = math.copysign(1.0, drive)
        else:
            direction = math.copysign(1.0, velocity)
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
            end = 0.0  # the stop falls within rounding of the end of the interval
        return end + 0.0, position


def acceleration_at(velocity: float, drive: float, friction: float, viscous: float) -> float:
    """Acceleration of the model at ``velocity`` under ``drive``, rad/s^2 (0 at rest)."""
    if velocity == 0.0:
        return 0.0
    return drive - friction * math.copysign(1.0, velocity) - viscous * velocity


class VelocityEnvelope:
    """The velocities the model allows since an estimate, through the held voltages after it.

    Parameters
    ----------
    velocity : float
        The estimate the envelope starts from (its nominal value), rad/s.
    spread : float
        Half-width of the interval of initial velocities around it, rad/s (>= 0).

    Notes
    -----
    :meth:`step` carries the nominal velocity and both ends through one held interval by
    :func:`hybrid_step`, the lower end under the drive less its uncertainty and the upper end
    under the drive plus it; by monotony every velocity the model allows lies between them.
    ``may_rest`` is whether the interval has held 0 at some time since the start (the motor
    may have stopped, so the friction may not have been mu sign(theta') throughout), and
    ``at_rest`` whether both ends are stuck at 0 now. ``since_nominal_rest`` counts the
    intervals since the nominal motion itself was last at rest or reversed.
    """

    def __init__(self, velocity: float, spread: float) -> None:
        self.nominal = velocity
        self.low = velocity - spread
        self.high = velocity + spread
        self.may_rest = self.low <= 0.0 <= self.high
        self.samples = 0
        # The nominal motion: its displacement since the start (rad), and the intervals since
        # it was last at rest or reversed (None: never since the start).
        self.displacement = 0.0
        self.since_nominal_rest: Optional[int] = None

    @property
    def at_rest(self) -> bool:
        """Whether every velocity the model allows is 0: the motor is at rest."""
        return self.low == 0.0 and self.high == 0.0

    @property
    def half_width(self) -> float:
        """Half the width of the interval of velocities, rad/s."""
        return 0.5 * (self.high - self.low)

    def step(self, drive: float, drive_deviation: float, friction: float, viscous: float,
             duration: float) -> None:
        """Advance through one held interval of ``drive`` +- ``drive_deviation`` (rad/s^2)."""
        low_before, high_before, nominal_before = self.low, self.high, self.nominal
        self.nominal, step = hybrid_step(self.nominal, drive, friction, viscous, duration)
        self.displacement += step
        if self.since_nominal_rest is not None:
            self.since_nominal_rest += 1
        if self.nominal == 0.0 or self.nominal * nominal_before < 0.0:
            self.since_nominal_rest = 0
        self.low, _ = hybrid_step(self.low, drive - drive_deviation, friction, viscous,
                                  duration)
        self.high, _ = hybrid_step(self.high, drive + drive_deviation, friction, viscous,
                                   duration)
        # An end that comes to 0 within the interval ends at 0 or beyond it (it sticks or
        # reverses): the interval excluded 0 throughout only if both its ends kept one sign.
        forward = low_before > 0.0 and self.low > 0.0
        backward = high_before < 0.0 and self.high < 0.0
        if not (forward or backward):
            self.may_rest = True
        self.samples += 1
