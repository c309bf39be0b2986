"""Tests of the sample period from the stamps (pure): inference, checks, the estimator on it."""

import math
import random
from typing import List, Sequence

from algebraic_estimator import AlgebraicEstimator, SamplePeriod, StampedEstimator
from algebraic_estimator.sample_period import (
    PERIOD_INTERVALS, period_of_steps, PERIOD_TOLERANCE)
from dc_motor_sim import DCMotor, MotorParameters
import pytest

PAPER = MotorParameters()


def pushes(period: SamplePeriod, stamps: Sequence[float]) -> List[str]:
    return [period.push(t) for t in stamps]


def grid(h: float, count: int, start: float = 0.0) -> List[float]:
    return [start + k * h for k in range(count)]


@pytest.mark.parametrize('h', [1e-3, 5e-3, 1.0 / 3000.0], ids=['1kHz', '200Hz', '3kHz'])
def test_the_period_is_inferred_after_ten_samples(h: float) -> None:
    period = SamplePeriod()
    events = pushes(period, grid(h, 200))
    assert events[PERIOD_INTERVALS] == 'inferred'
    assert set(events) - {''} == {'inferred'}  # once, and nothing else on exact stamps
    assert period.period == pytest.approx(h, abs=1e-9)  # to the nanosecond of the stamps


def test_lost_samples_among_the_first_count_as_the_periods_they_span() -> None:
    stamps = grid(1e-3, 20)
    for lost in (2, 4, 5, 7):  # four of the first ten stamps lost: steps of 2 and 3 periods
        stamps.remove(lost * 1e-3)
    assert period_of_steps([b - a for a, b in zip(stamps, stamps[1:PERIOD_INTERVALS + 1])]) \
        == pytest.approx(1e-3, abs=1e-12)


def test_jitter_below_half_a_period_is_no_change() -> None:
    """Stamps late by up to 0.24 periods (uniform): never a change, never a contradiction.

    A step is then within a quarter period of the period (no rate change by the median), and
    the mean step within the lateness over the count of periods of the truth.
    """
    rng = random.Random(1)
    stamps = [k * 1e-3 + rng.uniform(0.0, 0.24e-3) for k in range(20000)]
    unset, matching = SamplePeriod(), SamplePeriod(1e-3)
    assert set(pushes(unset, stamps)) == {'', 'inferred'}
    assert set(pushes(matching, stamps)) == {''} and matching.problem == ''
    assert unset.period == pytest.approx(1e-3, rel=PERIOD_TOLERANCE)


@pytest.mark.parametrize('new', [2.5e-3, 0.5e-3, 1e-3 / 1.5], ids=['400Hz', '2kHz', '1500Hz'])
def test_a_rate_change_is_detected_and_taken(new: float) -> None:
    """1 kHz, then a rate off its grid: taken once most of the last nine steps are new."""
    stamps = grid(1e-3, 100) + grid(new, 100, start=0.099 + new)
    period = SamplePeriod()
    events = pushes(period, stamps)
    changed = [k for k, event in enumerate(events) if event == 'changed']
    assert changed == [100 + PERIOD_INTERVALS // 2]  # the fifth step of the new rate
    assert period.period == pytest.approx(new, abs=1e-9)


def test_lost_samples_are_no_rate_change() -> None:
    """A subscriber that keeps only the newest sample and falls behind: whole periods.

    Steps of 1 to 40 periods, most of them more than one (a loaded process), with stamps on
    the driver's grid: never a change, the period stays. A driver that slows to half its rate
    looks the same (every other sample lost) and is taken as lost samples too.
    """
    rng = random.Random(3)
    stamps, k = [], 0
    for _ in range(3000):
        stamps.append(k * 1e-3)
        k += 1 if len(stamps) <= 2 * PERIOD_INTERVALS else rng.choice([1, 2, 2, 3, 5, 17, 40])
    period = SamplePeriod()
    assert set(pushes(period, stamps)) == {'', 'inferred'}
    assert period.period == pytest.approx(1e-3, abs=1e-9)
    halved = SamplePeriod()
    assert set(pushes(halved, grid(1e-3, 100) + grid(2e-3, 100, start=0.101))) == {
        '', 'inferred'}


def test_a_contradicting_sample_time_is_reported_with_both_values() -> None:
    period = SamplePeriod(1e-3)
    events = pushes(period, grid(5e-3, 200))
    assert events.index('contradiction') == PERIOD_INTERVALS and events.count('contradiction') == 1
    assert period.period == 1e-3 and period.measured == pytest.approx(5e-3, abs=1e-9)
    assert 'sample_time = 0.001 s' in period.problem and 'set sample_time to 0.005 s' \
        in period.problem


@pytest.mark.parametrize('error', [0.01, 0.003], ids=['1%', '0.3%'])
def test_a_small_contradiction_is_seen_within_a_second(error: float) -> None:
    """Exact stamps: the bound is PERIOD_TOLERANCE plus 1 ns over the count of periods."""
    h = 1e-3
    period = SamplePeriod(h * (1.0 + error))
    events = pushes(period, grid(h, 1001))
    first = events.index('contradiction')
    assert first <= math.ceil(1.0 / (error - PERIOD_TOLERANCE)) + PERIOD_INTERVALS + 1
    assert first * h < 1.0


def test_within_the_tolerance_is_no_contradiction() -> None:
    period = SamplePeriod(1e-3 * (1.0 + 0.5 * PERIOD_TOLERANCE))
    assert set(pushes(period, grid(1e-3, 10000))) == {''}


def open_loop(h: float, samples: int) -> List[tuple]:
    motor = DCMotor(PAPER)
    rows, applied = [], 0.0
    for k in range(samples):
        rows.append((k * h, motor.position, applied))
        applied = motor.step(5.0 + 2.0 * math.sin(20.0 * k * h), h)
    return rows


@pytest.mark.parametrize('h', [1e-3, 5e-3], ids=['1kHz', '200Hz'])
def test_the_stamped_estimator_is_the_core_once_the_period_is_known(h: float) -> None:
    """Nothing is identified before; from the tenth sample the set-period core, bit for bit."""
    rows = open_loop(h, int(round(0.3 / h)))
    stamped = [StampedEstimator().update(*row) for row in rows[:1]]
    estimator = StampedEstimator()
    stamped = [estimator.update(*row) for row in rows]
    core = AlgebraicEstimator(sample_time=h)
    reference = [core.update(*row) for row in rows]
    assert all(e.status.startswith('waiting for the sample period') and not e.ready
               and e.velocity_std > 1e8 for e in stamped[:PERIOD_INTERVALS])
    assert stamped[PERIOD_INTERVALS:] == reference[PERIOD_INTERVALS:]
    assert estimator.counters == core.counters
    assert stamped[-1].ready
    assert stamped[-1].A == pytest.approx(PAPER.A, rel=1e-6)


@pytest.mark.parametrize('reset_after', [0, 4, PERIOD_INTERVALS - 1])
def test_a_reset_before_the_period_is_known_starts_identification_after_it(
        reset_after: int) -> None:
    """The samples kept for the period before a reset are fed to no core.

    From the reset on, the estimates are those of a set-period core started at the sample
    after it, bit for bit; every sample is still counted.
    """
    h = 1e-3
    rows = open_loop(h, 300)
    estimator = StampedEstimator()
    stamped = []
    for k, row in enumerate(rows):
        stamped.append(estimator.update(*row))
        if k == reset_after:
            estimator.reset()
    core = AlgebraicEstimator(sample_time=h)
    reference = [core.update(*row) for row in rows[reset_after + 1:]]
    assert stamped[PERIOD_INTERVALS:] == reference[PERIOD_INTERVALS - reset_after - 1:]
    assert estimator.counters['samples'] == len(rows)
    assert stamped[-1].ready


def test_the_stamped_estimator_restarts_on_a_rate_change() -> None:
    """1 kHz then the same motor at 400 Hz: rebuilt once, identified again at the new rate."""
    first, second = open_loop(1e-3, 200), open_loop(2.5e-3, 120)
    offset = first[-1][0] + 1.0
    estimator = StampedEstimator()
    for row in first:
        estimator.update(*row)
    assert estimator.core is not None and estimator.core.settings.sample_time == 1e-3
    estimates = [estimator.update(t + offset, p, v) for t, p, v in second]
    assert estimator.period_changes == 1
    assert estimator.core.settings.sample_time == pytest.approx(2.5e-3, abs=1e-9)
    assert estimates[-1].ready and estimates[-1].A == pytest.approx(PAPER.A, rel=1e-3)


def test_windows_shorter_than_two_periods_are_a_problem() -> None:
    estimator = StampedEstimator(state_window=0.05, initial_state_window=0.04)
    for t in grid(0.1, 20):
        assert not estimator.update(t, 0.0, 0.0).ready
    assert estimator.core is None and 'state_window' in estimator.problem
