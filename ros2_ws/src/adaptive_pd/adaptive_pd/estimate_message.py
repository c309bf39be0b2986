"""The estimator's output as the controller node reads it: named channels of a JointState.

The estimator publishes its estimate as ``sensor_msgs/JointState`` whose ``name[i]`` is the
channel of ``position[i]``; :func:`estimate_from_message` reads the channels the law uses
into an :class:`EstimateSample` (an ``adaptive_pd.signals.EstimateLike``).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Dict

from sensor_msgs.msg import JointState

__all__ = ['ESTIMATE_CHANNELS', 'EstimateSample', 'estimate_from_message']

#: Channels of the estimate the law reads (the estimator publishes more).
ESTIMATE_CHANNELS = (
    'A', 'B', 'mu', 'velocity', 'acceleration', 'ready', 'noise_std', 'velocity_std',
    'position', 'position_std', 'A_std')


@dataclass(frozen=True)
class EstimateSample:
    """The estimator's output for one sample, as the law reads it (an ``EstimateLike``).

    Attributes
    ----------
    A : float
        Gain [rad/(V s^2)]; NaN when the message lacks it.
    B : float
        Viscous coefficient [1/s]; NaN when missing.
    mu : float
        Coulomb friction over inertia [rad/s^2]; NaN when missing.
    velocity : float
        Velocity [rad/s]; NaN when missing.
    acceleration : float
        Acceleration [rad/s^2]; NaN when missing (not used by the law).
    ready : bool
        True when the ``ready`` channel is finite and >= 0.5; False when missing.
    noise_std : float
        Estimated position noise [rad]; NaN when missing.
    velocity_std : float
        Predicted deviation of ``velocity`` [rad/s]; NaN when missing.
    c : float
        Constant friction offset [rad/s^2]; 0 when missing (an estimator without an offset
        model), and a non-finite one is taken as 0 by the law.
    position : float
        Estimated position [rad]; NaN when missing (the law then uses the measured one).
    position_std : float
        Predicted deviation of ``position`` [rad]; NaN when missing.
    A_std : float
        Predicted deviation of ``A`` [rad/(V s^2)]; NaN when missing (the safety's
        dead-encoder check is then not armed).

    Notes
    -----
    Missing or non-finite values are passed through as they are: the law falls back to the
    initial gains for a ready estimate with a non-finite field, uses 0 rad/s for a
    non-finite velocity, treats a NaN ``velocity_std`` as an unknown velocity (the velocity
    gain before the switch drops to 0) and does not widen its bands on a NaN deviation, so
    its command stays finite and bounded.
    """

    A: float
    B: float
    mu: float
    velocity: float
    acceleration: float
    ready: bool
    noise_std: float = math.nan
    velocity_std: float = math.nan
    c: float = 0.0
    position: float = math.nan
    position_std: float = math.nan
    A_std: float = math.nan


def estimate_from_message(msg: JointState) -> EstimateSample:
    """Read the named channels of an estimate message.

    Parameters
    ----------
    msg : sensor_msgs.msg.JointState
        ``name[i]`` is the channel of ``position[i]``; extra channels are ignored, and names
        without a value (``position`` shorter than ``name``) count as missing.

    Returns
    -------
    EstimateSample
        With NaN for each missing channel and ``ready`` False if it is missing or
        non-finite.
    """
    values: Dict[str, float] = {}
    for name, value in zip(msg.name, msg.position):
        values.setdefault(name, float(value))
    ready = values.get('ready', math.nan)
    return EstimateSample(
        A=values.get('A', math.nan), B=values.get('B', math.nan),
        mu=values.get('mu', math.nan), velocity=values.get('velocity', math.nan),
        acceleration=values.get('acceleration', math.nan),
        ready=math.isfinite(ready) and ready >= 0.5,
        noise_std=values.get('noise_std', math.nan),
        velocity_std=values.get('velocity_std', math.nan), c=values.get('c', 0.0),
        position=values.get('position', math.nan),
        position_std=values.get('position_std', math.nan),
        A_std=values.get('A_std', math.nan))
