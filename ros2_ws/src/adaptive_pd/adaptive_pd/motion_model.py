r"""The motion of the motor over one held interval, by the model of the motion check.

Pure Python (``math`` only), no ROS imports. :class:`adaptive_pd.safety.SafetyMonitor`
steps this model, with the cautious drive, friction and damping it trusts, to know how far
the motor must have moved. The model is paper eq. 4 with the estimator's constant offset c
inside the drive d = A V - c:
:math:`\ddot\theta = d - B\dot\theta - \mu\,\mathrm{sign}(\dot\theta)`.
"""

import math

__all__ = ['rest_step']


def rest_step(velocity: float, drive: float, friction: float, viscous: float,
              h: float, breakaway: float = 1.0) -> tuple[float, float]:
    """One held interval of theta'' = drive - B theta' - mu sign(theta'), exactly.

    Parameters
    ----------
    velocity : float
        Velocity at the start of the interval, rad/s.
    drive : float
        Drive over the interval, A V - c, rad/s^2.
    friction : float
        Coulomb friction mu, rad/s^2, >= 0.
    viscous : float
        Viscous coefficient B, 1/s, >= 0.
    h : float
        Length of the interval, s.
    breakaway : float
        At rest the motor stays stuck while abs(drive) <= breakaway mu. Default 1.

    Returns
    -------
    tuple of float
        The velocity at the end, rad/s, and the displacement over the interval, rad. A
        motor that decelerates to 0 within the interval sticks there (a restart is left to
        the next interval).
    """
    if velocity == 0.0:
        if abs(drive) <= breakaway * friction:
            return 0.0, 0.0
        direction = math.copysign(1.0, drive)
    else:
        direction = math.copysign(1.0, velocity)
    net = drive - friction * direction
    if viscous * h <= 1e-12:
        end = velocity + net * h
        if end * direction >= 0.0:
            return end, (velocity + end) * h / 2.0
        stop = -velocity / net
        return 0.0, velocity * stop / 2.0
    terminal = net / viscous
    decay = math.exp(-viscous * h)
    end = terminal + (velocity - terminal) * decay
    if end * direction >= 0.0:
        return end, terminal * h + (velocity - terminal) * (1.0 - decay) / viscous
    # Sticks within the interval, at exp(-B t) = -terminal / (velocity - terminal).
    stop = math.log((velocity - terminal) / -terminal) / viscous
    return 0.0, terminal * stop + velocity / viscous
