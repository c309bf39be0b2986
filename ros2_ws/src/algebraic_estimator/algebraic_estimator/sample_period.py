"""The sample period of a stream of samples, from their stamps, and its checks.

Pure Python. :class:`SamplePeriod` takes the stamps one by one and says when the period is
known, when it contradicts a set ``sample_time`` and when the driver's rate changes.
"""

from collections import deque
import math
import statistics
from typing import Deque, List, Optional

__all__ = ['PERIOD_INTERVALS', 'PERIOD_TOLERANCE', 'RATE_CHANGE', 'SamplePeriod',
           'period_of_steps']

#: Stamp differences the period is first taken from. Their median is the period while at
#: most 4 of the 9 are a lost sample (a step of 2 periods or more) or a late stamp, and a lost
#: sample is counted as the periods it spans, so that the period is the length of the block
#: over its count of periods (its error is the stamps' jitter over 9 periods, not over one).
#: 10 samples are 10 ms at 1 kHz and 50 ms at 200 Hz: about the first state window of the
#: estimator (``initial_state_window``, 40 ms), which is filled before anything is
#: identified anyway; the samples are kept and replayed, so that none is lost.
PERIOD_INTERVALS = 9
#: Relative difference between a set ``sample_time`` and the stamps' period beyond which they
#: contradict each other. A wrong period h scales the identified A by (h_true / h)^2 and B by
#: h_true / h: 1e-3 of the period biases A by 0.2 %, below the 0.35 % deviation at which the
#: default readiness (``ready_rel_std``) certifies it.
PERIOD_TOLERANCE = 1e-3
#: Relative distance of a step from the nearest whole number of periods beyond which it is
#: off the driver's grid; most of the last ``PERIOD_INTERVALS`` steps off it is a change of
#: the driver's rate. Half the margin of the estimator's own sample check, which takes a step
#: within (0.5, 1.5) periods as one period; stamps late by less than a quarter period never
#: make such a step. A step of a whole number of periods is lost samples (a subscriber that
#: keeps only the newest sample and fell behind), not a new rate: the estimator counts it as
#: a gap. So a driver that slows to a whole fraction of its rate shows as lost samples, which
#: ``/diagnostics`` counts as gaps. A smaller change shows in the mean step since the period
#: was decided (see :class:`SamplePeriod`).
RATE_CHANGE = 0.25
#: Resolution of ROS stamps, s: the periods are rounded to it.
STAMP_RESOLUTION = 1e-9


def period_of_steps(steps: List[float]) -> float:
    """Return the period of a block of stamp differences, robust to lost samples.

    Parameters
    ----------
    steps : list of float
        Differences of consecutive stamps, s, all > 0.

    Returns
    -------
    float
        The length of the steps within ``RATE_CHANGE`` of a whole number of median steps
        over that count of periods, rounded to the nanosecond, s.
    """
    median = statistics.median(steps)
    length, periods = 0.0, 0
    for step in steps:
        count = max(1, round(step / median))
        if abs(step - count * median) <= RATE_CHANGE * median:
            length += step
            periods += count
    return _to_stamp(length / periods)


def _to_stamp(value: float) -> float:
    return round(value / STAMP_RESOLUTION) * STAMP_RESOLUTION


class SamplePeriod:
    """The period of the samples from their stamps, or a set one checked against them.

    Parameters
    ----------
    sample_time : float
        The set period, s; 0 (unset): the period is taken from the stamps.
    time_restart_threshold : float
        A stamp this much before the newest or more starts a new time base, s, > 0: the
        stamps' block starts over (the period stays).

    Notes
    -----
    The period of the stamps is the mean step of the block from the first stamp, each step
    counted as the whole number of periods nearest to it (the median of the first
    ``PERIOD_INTERVALS`` steps: a lost sample counts as the periods it spans). The lateness of
    the inner stamps cancels in it; the first's and the last's, at most the largest
    difference of a step from its periods, do not: the period is decided once that over the
    count of periods is within half ``PERIOD_TOLERANCE`` (after ``PERIOD_INTERVALS`` steps on
    a simulator's exact stamps, later on jittery ones). Unset, that is the period from then
    on. Then every step is checked, in two ways. Most of the last ``PERIOD_INTERVALS`` steps
    more than ``RATE_CHANGE`` periods away from every whole number of periods is a change of
    the driver's rate (a step of whole periods is lost samples).
    The mean step of the block since the period was decided differing from the period by
    more than ``PERIOD_TOLERANCE`` plus twice the largest lateness over the block's count of
    periods is a smaller change: jitter alone does not exceed that bound, and the bound falls
    as the block grows. Unset, ``push`` says 'changed' and the new period is taken. Set, the
    same bound around the set value decides: beyond it ``problem`` says that the stamps
    contradict it, with both values and what to set. A step back (a duplicate or an
    out-of-order stamp) is left to the estimator's own checks; a
    stamp late by more than half a period is a lost sample and an out-of-order one for them.
    """

    def __init__(self, sample_time: float = 0.0,
                 time_restart_threshold: float = math.inf) -> None:
        if not (math.isfinite(sample_time) and sample_time >= 0.0):
            raise ValueError(f'sample_time must be >= 0 s (0: from the stamps), '
                             f'got {sample_time!r}')
        self._set = float(sample_time)
        self._restart = time_restart_threshold
        self._period = self._set
        self._measured = 0.0
        self._problem = ''
        self._last: Optional[float] = None
        self._steps: Deque[float] = deque(maxlen=PERIOD_INTERVALS)
        self._off = 0  # steps in self._steps off the grid of whole self._measured
        # The block of steps the period is decided on, or since it was decided: its first
        # stamp [s], its count of periods and the largest difference of a step from its
        # periods [s] (a bound on the stamps' lateness, which moves the block's mean).
        self._block_start = math.nan
        self._block_periods: float = 0
        self._lateness = 0.0

    @property
    def sample_time(self) -> float:
        """The set period, s (0: unset)."""
        return self._set

    @property
    def period(self) -> float:
        """The period in effect, s: the set one, or the stamps' once known (0 before)."""
        return self._period

    @property
    def measured(self) -> float:
        """The period of the stamps, s (0 until ``PERIOD_INTERVALS`` steps are known)."""
        return self._measured

    @property
    def problem(self) -> str:
        """Why the stamps contradict the set ``sample_time`` ('' while they do not)."""
        return self._problem

    def push(self, t: float) -> str:
        """Take the stamp of the next sample and say what it decided.

        Parameters
        ----------
        t : float
            Stamp of the sample, s (finite).

        Returns
        -------
        str
            '' (nothing new), 'inferred' (the period is known from now on; unset only),
            'changed' (the rate changed and the period is the new one; unset only) or
            'contradiction' (the stamps contradict the set period: see ``problem``; once).
        """
        last = self._last
        if last is not None and t <= last:
            if t <= last - self._restart:
                self._last = t
                self._steps.clear()
                self._off = 0
                self._block_start = t
                self._block_periods = 0
            return ''
        self._last = t
        if last is None:
            self._block_start = t
            return ''
        step = t - last
        measured = self._measured
        if measured == 0.0:
            return self._infer(t, step)
        steps = self._steps
        if len(steps) == PERIOD_INTERVALS and self._is_off(steps[0], measured):
            self._off -= 1
        steps.append(step)
        off = self._is_off(step, measured)
        if off:
            self._off += 1
        if 2 * self._off > PERIOD_INTERVALS:
            # Most of the last steps are off the grid, so is their median: the rate changed. The
            # block starts anew at the new rate.
            self._block_start, self._block_periods, self._lateness = t, 0, 0.0
            return self._decide(t, period_of_steps(list(steps)), 'changed', restart=True)
        if off:
            # A step off the grid is the median's to judge: in the mean it counts as the
            # periods it spans, which leaves the mean where it is.
            self._block_periods += step / measured
        else:
            periods = max(1, round(step / measured))
            self._block_periods += periods
            self._lateness = max(self._lateness, abs(step - periods * measured))
        mean = (t - self._block_start) / self._block_periods
        if self._set == 0.0 and abs(mean - measured) > self._bound(measured):
            return self._decide(t, _to_stamp(mean), 'changed')
        if self._set > 0.0 and not self._problem and abs(mean - self._set) > self._bound(
                self._set):
            return self._decide(t, _to_stamp(mean), 'changed')
        return ''

    def _infer(self, t: float, step: float) -> str:
        """Collect the first steps; decide once the block's mean step is known well enough."""
        self._steps.append(step)
        if len(self._steps) < PERIOD_INTERVALS:
            self._block_periods = 0
            return ''
        median = statistics.median(self._steps)
        if self._block_periods == 0:
            steps = list(self._steps)
        else:
            steps = [step]
        for one in steps:
            periods = max(1, round(one / median))
            self._block_periods += periods
            self._lateness = max(self._lateness, abs(one - periods * median))
        # The mean step is off by at most the lateness over the count of periods (the
        # lateness of the inner stamps cancels): wait until that is within half the
        # tolerance (the largest lateness seen may be short of the true one).
        if 2.0 * self._lateness > PERIOD_TOLERANCE * median * self._block_periods:
            return ''
        return self._decide(t, _to_stamp((t - self._block_start) / self._block_periods),
                            'inferred')

    @staticmethod
    def _is_off(step: float, period: float) -> bool:
        """Whether ``step`` is off the grid of whole numbers of periods (lost samples)."""
        periods = max(1, round(step / period))
        return abs(step - periods * period) > RATE_CHANGE * period

    def _bound(self, reference: float) -> float:
        """Largest difference of the block's mean step from ``reference`` that is no change, s.

        ``PERIOD_TOLERANCE`` of it, plus twice the largest lateness seen over the block's
        count of periods (the first and the last stamp of the block may each be late).
        """
        return PERIOD_TOLERANCE * reference + (2.0 * self._lateness + STAMP_RESOLUTION) / max(
            1, self._block_periods)

    def _decide(self, t: float, measured: float, what: str, restart: bool = False) -> str:
        """Take ``measured`` as the stamps' period from ``t`` on, and check a set one.

        The block goes on (its lateness stays) unless ``restart``: then it starts at ``t``.
        """
        steps = list(self._steps)
        self._measured = measured
        if not restart:
            self._block_start = t - sum(steps)
            self._block_periods = sum(max(1, round(step / measured)) for step in steps)
        self._off = sum(1 for step in steps if self._is_off(step, measured))
        if self._set == 0.0:
            self._period = measured
            return what
        if self._problem or abs(measured - self._set) <= self._bound(self._set):
            return ''
        self._problem = (
            f'the stamps are {measured:.9g} s apart ({1.0 / measured:.6g} Hz), not '
            f'sample_time = {self._set:.9g} s: set sample_time to {measured:.9g} s, or to 0 '
            'to take it from the stamps')
        return 'contradiction'
