"""The algebraic estimator on a stream of stamped samples, its period taken from the stamps.

Pure Python: :class:`StampedEstimator` runs :class:`~algebraic_estimator.AlgebraicEstimator`
with the period of :class:`~algebraic_estimator.sample_period.SamplePeriod`.
"""

from collections import deque
from dataclasses import replace
import math
from typing import Any, Deque, Dict, Optional, Tuple

from .base import COUNTERS
from .estimates import Estimate, UNKNOWN_STD
from .estimator import AlgebraicEstimator
from .estimator_settings import EstimatorSettings
from .sample_period import PERIOD_INTERVALS, SamplePeriod

__all__ = ['StampedEstimator']

#: Samples kept at most while the period is not known: a memory bound for a stream whose
#: stamps do not advance (the period needs ``PERIOD_INTERVALS`` + 1 increasing ones).
_MAX_WAITING = 1000


def _finite(sample: Tuple[float, float, float]) -> bool:
    return all(math.isfinite(value) for value in sample)


class StampedEstimator:
    """:class:`AlgebraicEstimator` with the sample period from the stamps unless it is set.

    Parameters
    ----------
    settings : EstimatorSettings, optional
        All settings; keyword arguments override its fields (or build it from the defaults).
        ``sample_time`` 0 (the default): the period is the stamps'.

    Notes
    -----
    Unset, the samples are kept until :class:`SamplePeriod` knows the period (after
    ``PERIOD_INTERVALS`` + 1 samples); each is answered meanwhile with A0, B0, zero states and
    unknown deviations (``UNKNOWN_STD``), status 'waiting for the sample period'. Then the
    core is built for that period and fed the kept samples, so that it identifies from the
    first sample on, as if the period had been set. A change of the driver's rate builds it
    again for the new period, fed the samples of the new rate (identification starts over:
    ``ready`` falls); the counters add up over the cores. Set, the core runs with it from the
    start, and the stamps are only checked against it (``period.problem``).
    """

    def __init__(self, settings: Optional[EstimatorSettings] = None, **overrides: Any) -> None:
        if settings is None:
            settings = EstimatorSettings(**overrides)
        elif overrides:
            settings = replace(settings, **overrides)
        self._settings = settings
        self._period = SamplePeriod(settings.sample_time, settings.time_restart_threshold)
        self._core: Optional[AlgebraicEstimator] = (
            AlgebraicEstimator(settings) if settings.sample_time > 0.0 else None)
        # The newest samples (t [s], position [rad], voltage [V]): until the period is known
        # all of them; then those of the newest steps, which a change of rate is decided on.
        self._recent: Deque[Tuple[float, float, float]] = deque(
            maxlen=_MAX_WAITING if self._core is None else PERIOD_INTERVALS + 1)
        # Counters of the cores replaced after a change of rate.
        self._retired: Dict[str, int] = dict.fromkeys(COUNTERS, 0)
        # Samples taken since the last reset (None: no reset yet). A core built after a reset
        # is fed only these: identification starts over at the reset, whether the period was
        # known then or not.
        self._since_reset: Optional[int] = None
        self.period_changes = 0
        self._problem = ''
        #: What the last sample decided about the period ('' or as ``SamplePeriod.push``).
        self.last_event = ''

    @property
    def settings(self) -> EstimatorSettings:
        """Return the settings, ``sample_time`` as set (0: taken from the stamps)."""
        return self._settings

    @property
    def period(self) -> SamplePeriod:
        """The period of the samples and its checks."""
        return self._period

    @property
    def problem(self) -> str:
        """Why the stamps contradict the settings ('' while they do not)."""
        return self._period.problem or self._problem

    @property
    def core(self) -> Optional[AlgebraicEstimator]:
        """The estimator for the period in effect (None until the period is known)."""
        return self._core

    @property
    def counters(self) -> Dict[str, int]:
        """Return the counts of the core, added over its rebuilds: samples, gaps, ..."""
        current = (self._core.counters if self._core is not None
                   else {'samples': sum(1 for sample in self._recent if _finite(sample))})
        return {key: self._retired[key] + current.get(key, 0) for key in COUNTERS}

    @property
    def last_rejection(self) -> str:
        """Why the core rejected or bridged its last such sample ('' if none)."""
        return self._core.last_rejection if self._core is not None else ''

    def reset(self) -> None:
        """Restart identification from scratch (A0, B0 again); the period and counters stay.

        The samples kept for the period still count towards it, but no core is fed a sample
        taken before the reset.
        """
        if self._core is not None:
            self._core.reset()
        self._since_reset = 0

    def update(self, t: float, position: float, voltage: float) -> Estimate:
        """Take one sample and return the estimate at its time (``AlgebraicEstimator.update``).

        Parameters
        ----------
        t : float
            Time of the sample (its stamp), s.
        position : float
            Measured position at t, rad.
        voltage : float
            Voltage applied over the interval that ends at t, V.

        Returns
        -------
        Estimate
            The core's; while the period is not known yet, A0, B0 and unknown deviations
            (``accepted`` False for a non-finite sample).
        """
        self.last_event = event = self._period.push(t) if math.isfinite(t) else ''
        self._recent.append((t, position, voltage))
        if self._since_reset is not None:
            self._since_reset += 1
        if event == 'inferred' or event == 'changed':
            return self._rebuild()
        if self._core is None:
            return self._waiting(t, position, voltage)
        return self._core.update(t, position, voltage)

    def finish(self) -> None:
        """Identify from the newest sample (``AlgebraicEstimator.finish``), if a core runs."""
        if self._core is not None:
            self._core.finish()

    def _rebuild(self) -> Estimate:
        """Build the core for the period in effect and feed it the samples kept.

        The kept samples since the last reset, if there was one: identification starts over
        at a reset.
        """
        kept = list(self._recent)
        fed = kept if self._since_reset is None else kept[-self._since_reset:]
        if self._core is not None:
            self.period_changes += 1
            for key, value in self._core.counters.items():
                self._retired[key] += value
            # The new core counts the samples it is fed again (this call's one is new).
            self._retired['samples'] -= len(fed) - 1
        else:
            # Samples taken while the period was unknown and before a reset: taken, counted,
            # and fed to no core.
            self._retired['samples'] += sum(1 for sample in kept[:len(kept) - len(fed)]
                                            if _finite(sample))
        try:
            settings = replace(self._settings, sample_time=self._period.period)
        except ValueError as error:
            # The windows are shorter than two periods of these stamps: nothing can run.
            self._core = None
            self._problem = f'the stamps are {self._period.period:.9g} s apart: {error}'
            return self._waiting(*self._recent[-1])
        self._problem = ''
        self._core = core = AlgebraicEstimator(settings)
        self._recent = deque(kept[-(PERIOD_INTERVALS + 1):], maxlen=PERIOD_INTERVALS + 1)
        estimate = None
        for sample in fed:
            estimate = core.update(*sample)
        assert estimate is not None  # noqa: S101 - the sample of this call is the last one
        return estimate

    def _waiting(self, t: float, position: float, voltage: float) -> Estimate:
        s = self._settings
        finite = _finite((t, position, voltage))
        return Estimate(
            t=t if math.isfinite(t) else 0.0, A=s.A0, B=s.B0, mu=0.0, velocity=0.0,
            acceleration=0.0, ready=False, A_std=UNKNOWN_STD, B_std=UNKNOWN_STD,
            noise_std=0.0, identification_time=0.0,
            status=f'waiting for the sample period ({len(self._recent)} of '
                   f'{PERIOD_INTERVALS + 1} samples)',
            accepted=finite, velocity_std=UNKNOWN_STD, position=position,
            position_std=UNKNOWN_STD)
