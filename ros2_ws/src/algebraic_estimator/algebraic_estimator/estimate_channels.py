"""What the estimator node publishes of an estimate: ``~/estimate``'s channels and diagnostics.

Pure Python (no ROS): the node publishes ``estimate_values(estimate)`` as the ``position`` of a
JointState whose ``name`` is ``ESTIMATE_CHANNELS`` (a test or an offline replay computes the
same values from the core's output), and ``estimate_diagnostics(estimate)`` among the values
of its /diagnostics status.
"""

import math
from typing import Dict, Optional, Tuple

from .estimator import Estimate, UNKNOWN_STD

__all__ = ['ESTIMATE_CHANNELS', 'estimate_diagnostics', 'estimate_values']


#: Channels of ~/estimate, in order (name[i] labels position[i]); ready as 1.0 / 0.0.
#: Units: rad/(s^2 V), 1/s, rad/s^2, rad/s, rad/s^2, -, rad/(s^2 V), 1/s, rad, rad/s, rad/s^2,
#: rad, rad. ``velocity_std`` (the predicted deviation of ``velocity``), ``position`` (the
#: measured position, averaged at rest) and ``position_std`` are read by the controller; ``c``
#: is the friction offset (0 unless the ``friction_offset`` setting is on).
ESTIMATE_CHANNELS = (
    'A', 'B', 'mu', 'velocity', 'acceleration', 'ready', 'A_std', 'B_std', 'noise_std',
    'velocity_std', 'c', 'position', 'position_std')


def estimate_values(estimate: Estimate) -> Tuple[float, ...]:
    """Return the values of ``ESTIMATE_CHANNELS`` that the node publishes for an estimate.

    Parameters
    ----------
    estimate : Estimate
        Output of the core.

    Returns
    -------
    tuple of float
        A, B, mu, velocity, acceleration, ready (1.0 / 0.0), A_std, B_std, noise_std,
        velocity_std, c, position and position_std, as floats; a deviation that is not finite
        (or that the core does not give) is the core's ``UNKNOWN_STD``.
    """
    def std(value: float) -> float:
        return float(value) if math.isfinite(value) else UNKNOWN_STD

    return (float(estimate.A), float(estimate.B), float(estimate.mu),
            float(estimate.velocity), float(estimate.acceleration),
            1.0 if estimate.ready else 0.0, std(estimate.A_std), std(estimate.B_std),
            float(estimate.noise_std), std(getattr(estimate, 'velocity_std', UNKNOWN_STD)),
            float(getattr(estimate, 'c', 0.0)), float(getattr(estimate, 'position', math.nan)),
            std(getattr(estimate, 'position_std', UNKNOWN_STD)))


def estimate_diagnostics(estimate: Optional[Estimate]) -> Dict[str, str]:
    """Return the entries of the node's /diagnostics values that describe the latest estimate.

    Parameters
    ----------
    estimate : Estimate or None
        The latest output of the core; None before the first.

    Returns
    -------
    dict of str to str
        A, B, mu, c, noise_std and identification_time as ``repr`` of floats ('nan' before
        the first estimate), and model_mismatch ('' before the first estimate).
    """
    def number(name: str) -> str:
        return 'nan' if estimate is None else repr(float(getattr(estimate, name)))

    return {
        'A': number('A'),
        'B': number('B'),
        'mu': number('mu'),
        'c': number('c'),
        'noise_std': number('noise_std'),
        'identification_time': number('identification_time'),
        'model_mismatch': '' if estimate is None else estimate.model_mismatch,
    }
