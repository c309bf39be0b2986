"""The fault that the safety checks latch: which check, when, and why.

Pure Python, no ROS imports. :class:`adaptive_pd.safety.SafetyMonitor` latches a
:class:`Fault` on a breach, :class:`adaptive_pd.control.AdaptivePD` latches one for a motor
that turns opposite to the command, and the node reports its reason.
"""

from dataclasses import dataclass

__all__ = ['CHECKS', 'Fault']

#: Values of the ``check`` field of :class:`Fault`.
CHECKS = ('position', 'velocity', 'tracking', 'motion', 'sign')


@dataclass(frozen=True)
class Fault:
    """A latched breach of a safety limit.

    Attributes
    ----------
    check : str
        Which check: 'position', 'velocity', 'tracking', 'motion' or 'sign'.
    t : float
        Time of the sample that breached it, s.
    reason : str
        What happened, for a person, with the values and their units.
    values : tuple of (str, float)
        The values behind the reason, by name (units in the reason).
    """

    check: str
    t: float
    reason: str
    values: tuple[tuple[str, float], ...] = ()
