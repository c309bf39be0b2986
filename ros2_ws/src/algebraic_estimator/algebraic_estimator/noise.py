"""The position noise the estimator assumes, and slopes of equally spaced samples.

Pure numpy: a robust running estimate of white position noise, the lattice of an encoder's
counts (whose quantization the median of differences cannot see at rest), and the
least-squares slope that the standstill and trend tests use.
"""

from collections import deque
from functools import lru_cache
import math
import operator
from typing import Deque, Sequence, Tuple

import numpy as np
# numpy.median consults numpy.ma, which numpy imports on its first use (about 10 ms): with this
# module, rather than on the first sample that takes a median.
import numpy.ma  # noqa: F401

#: The misfit test never assumes less position error than this, rad: on exact data the rows
#: still disagree by rounding that grows with the window (about 1e-9 rad after 0.3 s).
MISFIT_FLOOR = 1e-8
#: A slope (or a trend) of positions shows a motion beyond this many of its deviations
#: (dimensionless): a two-sided test on a Gaussian slope that white position noise alone fails
#: with probability 2 (1 - Phi(4)) = 6.3e-5 per decision, once per 16 s of samples at 1 kHz
#: (one decision per sample). The standstill decision, the motion from rest, the model's
#: velocity since the filters' last estimate and a motion the filters saw clearly are judged
#: by it (``near_rest.py``, ``docs/derivation.md`` section 8).
MOTION_DEVIATIONS = 4.0
#: A decision whose false alarm enters the identification is taken beyond this many
#: deviations (dimensionless): 2 (1 - Phi(5)) = 5.7e-7 per decision, once per 29 min at one
#: decision per sample at 1 kHz. The centered slope's direction of a sample (a false one
#: opens an identification window inside a rest, where the stuck samples are exactly the
#: response of another motor, section 5), the sign of a closed window's A before it is pooled
#: as model error, and a confident window that differs from the reported estimate (a changed
#: motor). Stricter than MOTION_DEVIATIONS, whose false alarm only closes a window early or
#: hands the states to the other estimate for a few samples.
DIRECTION_DEVIATIONS = 5.0
#: Robust scale of the fourth difference of white noise: sqrt(1 + 16 + 36 + 16 + 1).
_DIFF4_GAIN = math.sqrt(70.0)
#: Median of |N(0, 1)|.
_MAD_SCALE = 0.6744897501960817


class NoiseMonitor:
    """Robust running estimate of the white position noise from fourth differences.

    Parameters
    ----------
    capacity : int
        The median is that of the last this many fourth differences, samples. The sample
        median of n independent |N(0, 1)| values has the relative deviation
        1 / (2 f(m) m sqrt(n)) = 1.17 / sqrt(n) (m its median, f its density there): 7 % at
        256 (more for overlapping differences), the precision of the deviations the
        estimator predicts from it.
    every : int
        Once ``4 every`` values are known, the median is recomputed every this many samples
        (its cost, a sort, is then shared by them; it changes by about 1/capacity a sample).
    minimum : int
        The least number of values with a median, samples: the first estimate.
    """

    def __init__(self, capacity: int = 256, every: int = 8, minimum: int = 4) -> None:
        self._values: Deque[float] = deque(maxlen=capacity)
        self._every = every
        self._minimum = minimum
        self._since = 0
        self.std = float('nan')
        self._quantum = math.inf
        self._lattice = True

    def reset(self) -> None:
        self._values.clear()
        self._since = 0
        self.std = float('nan')
        self._quantum = math.inf
        self._lattice = True

    def step(self, change: float) -> None:
        """Follow whether the measured positions lie on a lattice (an encoder's counts).

        ``change`` is the difference between two successive measured positions. On a lattice
        of step q every change is a whole number of q: q is the greatest common step of the
        changes seen. Noise or continuous exact data have none (it would be a thousandth of
        a change, or less), and that decides it for good.
        """
        size = abs(change)
        if size == 0.0 or not self._lattice:
            return
        if not math.isfinite(self._quantum):
            self._quantum = size
            return
        common = common_step(self._quantum, size)
        if common == 0.0:
            self._lattice = False
        else:
            self._quantum = common

    @property
    def quantization(self) -> float:
        """Quantization noise q / sqrt(12) on a lattice of step q (else 0), rad.

        The fourth differences do not see it where the motor rests or crawls behind an
        encoder: the counts stand still, most differences are exactly 0, and their median
        is 0. A positions' error of up to q/2 is there all the same, and deviations
        predicted from a noise of 0 would make a window of creeping counts, whose A is off
        by percents, look exact enough to replace a right identification.
        """
        if self._lattice and math.isfinite(self._quantum):
            return self._quantum / math.sqrt(12.0)
        return 0.0

    def push(self, diff4: float) -> None:
        self._values.append(abs(diff4))
        self._since += 1
        # Every sample while there are few values, then every ``every`` samples.
        due = self._since >= self._every or len(self._values) < 4 * self._every
        if len(self._values) >= self._minimum and due:
            self._since = 0
            self.std = float(np.median(np.fromiter(self._values, float))) / (
                _MAD_SCALE * _DIFF4_GAIN)


def common_step(first: float, second: float) -> float:
    """Greatest common step of two positive steps, to rounding (Euclid's algorithm).

    Two changes of an encoder's position are whole numbers of counts, to the rounding of the
    positions (1e-12 of a count of 6e-5 rad at a few rad; 1e-8 allows positions up to a few
    thousand). 0 where the common step would be below 1e-3 of the smaller one: no lattice.
    Exact, continuous data at a nearly constant speed pass while successive changes agree to
    1e-8, where nothing is identified anyway (a constant voltage leaves A unknown).
    """
    small = min(first, second)
    tolerance = 1e-8 * small
    a, b = max(first, second), small
    while b >= 1e-3 * small:
        r = math.fmod(a, b)
        if r <= tolerance or b - r <= tolerance:
            return b
        a, b = b, r
    return 0.0


def least_squares_slope(values: Sequence[float], h: float) -> Tuple[float, float]:
    """Least-squares slope of equally spaced ``values`` (per s) and its noise gain (1/s).

    Plain floats: the stencils are a few tens of samples, where numpy's per-call cost
    exceeds the arithmetic. The deviations of the sample indices from their mean sum to 0,
    so the slope is the same for the values less any constant: less the first one, which
    keeps the products as small as the values' spread.
    """
    count = len(values)
    if count < 2:
        return 0.0, math.inf
    offsets, denom = _slope_stencil(count)
    first = values[0]
    total = sum(map(operator.mul, offsets, [value - first for value in values]))
    return total / (denom * h), 1.0 / (h * math.sqrt(denom))


@lru_cache(maxsize=64)
def _slope_stencil(count: int) -> Tuple[Tuple[float, ...], float]:
    """Return the index deviations i - (count - 1) / 2 and the sum of their squares."""
    middle = 0.5 * (count - 1)
    offsets = tuple(index - middle for index in range(count))
    return offsets, count * (count * count - 1) / 12.0


def least_squares_slope_reference(values: Sequence[float], h: float) -> Tuple[float, float]:
    """:func:`least_squares_slope` in numpy, as the tests' reference."""
    theta = np.asarray(values, dtype=float)
    dev = np.arange(theta.size, dtype=float)
    dev -= dev.mean()
    denom = float(dev @ dev)
    if denom <= 0.0:
        return 0.0, math.inf
    return float(dev @ (theta - theta.mean())) / (denom * h), 1.0 / (h * math.sqrt(denom))
