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

from dc_motor_common.hybrid_motion import held_step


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
    The simulator's step (:func:`dc_motor_common.hybrid_motion.held_step`) with the
    friction mu in both directions, static and moving: a stop inside the interval is
    located exactly; from there the motor sticks if |drive| <= mu and otherwise breaks away
    in the direction of the drive for the rest of the interval (a reversal).
    """
    position, end = held_step(0.0, velocity, drive, viscous, duration, friction, friction,
                              friction, friction)
    return end, position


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
