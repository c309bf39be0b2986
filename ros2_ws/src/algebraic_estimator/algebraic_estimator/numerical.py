"""Backward finite-difference differentiation: the paper's comparison method.

Pure numpy. The paper compares its algebraic state estimates with "numerical derivatives of
fifth order"; here that is read as the backward differentiation formulas of order five: the
first derivative from the last six samples and the second from the last seven, each exact for
polynomials of degree five. They are causal like the algebraic estimates, and their noise gain
is what the comparison is about.
"""

from collections import deque
from typing import Deque, Optional, Tuple

import numpy as np

from .kernels import FloatArray


def backward_difference_weights(derivative: int, accuracy: int) -> FloatArray:
    """Weights w so that sum_m w[m] f(t - m h) h^-derivative approximates f^(derivative)(t).

    Parameters
    ----------
    derivative : int
        Order of the derivative (1 or 2 here).
    accuracy : int
        Order of accuracy; ``derivative + accuracy`` samples are used, newest first.

    Returns
    -------
    ndarray
        The weights, newest sample first.

    """
    count = derivative + accuracy
    offsets = -np.arange(count, dtype=float)
    vandermonde = np.vander(offsets, count, increasing=True).T
    rhs = np.zeros(count)
    factorial = float(np.prod(np.arange(1, derivative + 1)))
    rhs[derivative] = factorial
    return np.asarray(np.linalg.solve(vandermonde, rhs), dtype=float)


class NumericalDifferentiator:
    """Velocity and acceleration by fifth-order backward differences of the position.

    Parameters
    ----------
    sample_time : float
        h, s.
    accuracy : int
        Order of the formulas (5 in the paper's comparison).

    """

    def __init__(self, sample_time: float, accuracy: int = 5) -> None:
        if not sample_time > 0.0:
            raise ValueError(f'sample_time must be > 0 s, got {sample_time!r}')
        self._h = float(sample_time)
        self._w1 = backward_difference_weights(1, accuracy) / self._h
        self._w2 = backward_difference_weights(2, accuracy) / self._h ** 2
        self._buf: Deque[float] = deque(maxlen=self._w2.size)

    def reset(self) -> None:
        """Forget the samples."""
        self._buf.clear()

    @property
    def velocity_noise_gain(self) -> float:
        """Velocity standard deviation per unit white position noise, 1/s."""
        return float(np.linalg.norm(self._w1))

    def push(self, theta: float) -> None:
        """Add the newest position sample (rad)."""
        self._buf.appendleft(theta)

    def estimate(self) -> Optional[Tuple[float, float]]:
        """Return (velocity rad/s, acceleration rad/s^2), or None until the buffer is full."""
        if len(self._buf) < self._w2.size:
            return None
        samples = np.fromiter(self._buf, dtype=float, count=len(self._buf))
        rel = samples - samples[0]
        return (float(self._w1 @ rel[:self._w1.size]), float(self._w2 @ rel))
