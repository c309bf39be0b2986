"""The random-effects pool of windows' estimates against its closed forms."""

import math

from algebraic_estimator import AlgebraicEstimator
from algebraic_estimator.pooling import (
    COVER_PROBABILITY,
    ITERATIONS,
    one_step_between,
    pool_windows,
    PoolIteration,
    small_sample_factor,
    student_t_within,
    window_dispersion,
)
from dc_motor_sim import DCMotor, Encoder, EncoderParameters, MotorParameters, PlantOptions
import numpy as np
import pytest


def test_one_window_is_its_own_pool() -> None:
    x = np.array([61.0, 15.0])
    v = np.array([[4e-4, 1e-4], [1e-4, 9e-4]])
    mean, covariance, between = pool_windows([x], [v])
    np.testing.assert_array_equal(mean, x)
    np.testing.assert_array_equal(covariance, v)
    np.testing.assert_array_equal(between, np.zeros((2, 2)))


def test_windows_that_agree_are_pooled_by_their_own_covariances() -> None:
    # Identical estimates leave no scatter: T = 0 and the pool is the inverse-covariance
    # mean, whose covariance is the inverse of the summed information.
    x = np.array([61.0, 15.0])
    vs = [np.diag([1e-2, 4e-2]), np.diag([4e-2, 1e-2]), np.array([[2e-2, 5e-3], [5e-3, 2e-2]])]
    mean, covariance, between = pool_windows([x, x, x], vs)
    information = sum(np.linalg.inv(v) for v in vs)
    np.testing.assert_allclose(mean, x, rtol=1e-14)
    np.testing.assert_allclose(covariance, np.linalg.inv(information), rtol=1e-12)
    np.testing.assert_array_equal(between, np.zeros((2, 2)))


def test_scatter_far_beyond_the_windows_errors_is_the_empirical_covariance() -> None:
    # Equal own covariances weigh the windows alike whatever T is: the pool is the plain mean.
    # With own errors 1e-12 of the scatter, T is the sample covariance of the estimates and
    # the pool's covariance that over their number.
    rng = np.random.default_rng(3)
    xs = np.array([61.0, 15.0]) + rng.normal(size=(12, 2)) * [0.5, 0.3]
    vs = [1e-12 * np.eye(2)] * len(xs)
    mean, covariance, between = pool_windows(list(xs), vs)
    sample = np.cov(xs.T)
    np.testing.assert_allclose(mean, xs.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(between, sample, rtol=1e-9)
    np.testing.assert_allclose(covariance, sample / len(xs), rtol=1e-9)


def test_a_short_window_with_a_large_own_error_barely_moves_the_pool() -> None:
    # Ten long windows scattered by model error, and one short window far off whose own
    # covariance says it knows little: the pool stays within the long windows' spread.
    rng = np.random.default_rng(5)
    long = list(np.array([61.0, 15.0]) + rng.normal(size=(10, 2)) * [0.2, 0.1])
    vs = [1e-4 * np.eye(2)] * 10 + [1e4 * np.eye(2)]
    mean, covariance, _ = pool_windows(long + [np.array([20.0, 90.0])], vs)
    plain = np.mean(long, axis=0)
    assert np.all(np.abs(mean - plain) < 3.0 * np.sqrt(np.diag(covariance)))


def test_no_window_is_refused() -> None:
    with pytest.raises(ValueError, match='at least one window'):
        pool_windows([], [])
    with pytest.raises(ValueError, match='at least one window'):
        PoolIteration([], [])


@pytest.mark.parametrize('seed', [0, 1, 2, 3], ids=['seed-0', 'seed-1', 'seed-2', 'seed-3'])
def test_the_iterations_one_per_step_give_the_pool_of_all_at_once(seed: int) -> None:
    # Windows scattered beyond their own errors, so T takes several iterations: stepped one
    # at a time, each step does one (the bound on a sample's work), and the last gives
    # pool_windows' result to the bit (the same arithmetic).
    rng = np.random.default_rng(seed)
    count = 6 + seed
    xs = list(np.array([61.0, 15.0]) + rng.normal(size=(count, 2)) * [0.5, 0.3])
    vs = [np.diag(rng.uniform(1e-3, 0.05, size=2)) for _ in range(count)]
    pool = PoolIteration(xs, vs)
    steps = 0
    while not pool.done:
        pool.step()
        steps += 1
        assert pool.iterations == steps
    assert 1 < steps <= ITERATIONS
    assert pool.step()  # done: no further iteration
    assert pool.iterations == steps
    expected = pool_windows(xs, vs)
    for got, want in zip(pool.result(), expected):
        np.testing.assert_array_equal(got, want)
    _, _, between = pool_windows(xs, vs, iterations=steps - 1)
    assert not np.array_equal(between, expected[2])


def test_one_window_needs_no_iteration() -> None:
    x, v = np.array([61.0, 15.0]), np.diag([1e-2, 4e-2])
    pool = PoolIteration([x], [v])
    assert pool.done and pool.iterations == 0
    mean, covariance, between = pool.result()
    np.testing.assert_array_equal(mean, x)
    np.testing.assert_array_equal(covariance, v)
    np.testing.assert_array_equal(between, np.zeros((2, 2)))


@pytest.mark.parametrize('seed', [0, 1, 2, 3], ids=['seed-0', 'seed-1', 'seed-2', 'seed-3'])
def test_the_one_step_between_covariance_is_the_first_iterate_of_the_pool(seed: int) -> None:
    # Random windows: the plain-float one-step estimate equals pool_windows' first iterate
    # from T = 0 to rounding, whether the moment is definite, semi-definite after clipping
    # or clipped to zero.
    rng = np.random.default_rng(seed)
    for count in range(2, 9):
        xs = np.array([61.0, 15.0]) + rng.normal(size=(count, 2)) * rng.uniform(0.01, 3.0, 2)
        roots = rng.normal(size=(count, 2, 2)) * rng.uniform(0.01, 3.0)
        vs = roots @ roots.transpose(0, 2, 1) + 1e-3 * np.eye(2)
        windows = [(x[0], x[1], v[0, 0], v[0, 1], v[1, 1]) for x, v in zip(xs, vs)]
        _, _, expected = pool_windows(list(xs), list(vs), iterations=1)
        np.testing.assert_allclose(one_step_between(windows), expected, rtol=1e-9,
                                   atol=1e-12 * np.max(np.abs(vs)))


def test_the_one_step_between_covariance_of_agreeing_windows_is_zero() -> None:
    x = (61.0, 15.0)
    windows = [(*x, 1e-2, 0.0, 4e-2), (*x, 4e-2, 0.0, 1e-2), (*x, 2e-2, 5e-3, 2e-2)]
    np.testing.assert_array_equal(one_step_between(windows), np.zeros((2, 2)))


@pytest.mark.parametrize('t', [0.0, 0.5, 3.0, 40.0], ids=['0', '0.5', '3', '40'])
def test_student_t_within_its_closed_forms(t: float) -> None:
    # P(|T| <= t): Cauchy for one degree of freedom, t / sqrt(2 + t^2) for two,
    # 2/pi (atan(u) + u / (1 + u^2)) with u = t / sqrt(3) for three (A&S 26.7.3-4).
    u = t / math.sqrt(3.0)
    assert student_t_within(t, 1) == pytest.approx(2.0 * math.atan(t) / math.pi, rel=1e-14)
    assert student_t_within(t, 2) == pytest.approx(t / math.sqrt(2.0 + t * t), rel=1e-14)
    assert student_t_within(t, 3) == pytest.approx(
        2.0 / math.pi * (math.atan(u) + u / (1.0 + u * u)), rel=1e-14)
    # Many degrees of freedom: the Gaussian, to the order 1/dof of the difference.
    assert student_t_within(t, 20000) == pytest.approx(math.erf(t / math.sqrt(2.0)), abs=1e-4)


def test_the_small_sample_factor_is_students_quantile_over_three() -> None:
    p = COVER_PROBABILITY
    assert p == pytest.approx(0.9973002039, rel=1e-9)
    # The quantiles inverted from the closed forms above.
    assert small_sample_factor(1) == pytest.approx(math.tan(0.5 * math.pi * p) / 3.0, rel=1e-9)
    assert small_sample_factor(2) == pytest.approx(
        math.sqrt(2.0 * p * p / (1.0 - p * p)) / 3.0, rel=1e-9)
    factors = [small_sample_factor(dof) for dof in range(1, 60)]
    assert all(a > b > 1.0 for a, b in zip(factors, factors[1:]))
    assert small_sample_factor(20000) == pytest.approx(1.0, abs=1e-3)
    with pytest.raises(ValueError, match='dof must be >= 1'):
        student_t_within(1.0, 0)


def test_the_dispersion_of_two_windows_is_their_difference_in_their_covariance() -> None:
    # With T = 0 the residuals of two windows about their inverse-covariance mean add up
    # to r' (V_1 + V_2)^-1 r, r = x_1 - x_2, over 2 (k - 1) = 2 degrees of freedom.
    v1, v2 = np.array([[4.0, 1.0], [1.0, 2.0]]), np.array([[1.0, -0.5], [-0.5, 3.0]])
    x1, x2 = np.array([61.0, 15.0]), np.array([64.0, 13.0])
    windows = [(x1[0], x1[1], v1[0, 0], v1[0, 1], v1[1, 1]),
               (x2[0], x2[1], v2[0, 0], v2[0, 1], v2[1, 1])]
    r = x1 - x2
    expected = float(r @ np.linalg.solve(v1 + v2, r)) / 2.0
    assert window_dispersion(windows, np.zeros((2, 2))) == pytest.approx(expected, rel=1e-12)
    # T adds to each window's covariance.
    between = np.array([[0.5, 0.1], [0.1, 0.2]])
    expected = float(r @ np.linalg.solve(v1 + v2 + 2.0 * between, r)) / 2.0
    assert window_dispersion(windows, between) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize('count', [2, 3, 5], ids=['2-windows', '3-windows', '5-windows'])
def test_the_corrected_deviation_covers_a_scatter_the_windows_do_not_state(count: int) -> None:
    # Windows whose errors are 30 times their stated deviations (a model error that no
    # misfit shows): the inverse-covariance mean's deviation, scaled by the dispersion (at
    # least 1) and by Student's factor for 2 (k - 1) degrees of freedom, covers its error
    # within 3 as often as a Gaussian's does (0.27 % beyond; allow 1 % of the draws); the
    # dispersion without the factor does not (9.5 % beyond for two windows).
    rng = np.random.default_rng(count)
    vs = np.array([np.diag([1.0, 0.25]) * (1 + i) for i in range(count)])
    truth = np.array([61.0, 15.0])
    draws = 4000
    weights = np.linalg.inv(vs)
    covariance = np.linalg.inv(weights.sum(axis=0))
    errors = 30.0 * np.einsum('kij,nkj->nki', np.linalg.cholesky(vs),
                              rng.standard_normal((draws, count, 2)))
    xs = truth + errors
    means = np.einsum('ij,nj->ni', covariance, np.einsum('kij,nkj->ni', weights, xs))
    beyond = plain = 0
    for x, mean in zip(xs, means):
        windows = [(w[0], w[1], v[0, 0], v[0, 1], v[1, 1]) for w, v in zip(x, vs)]
        q = max(window_dispersion(windows, np.zeros((2, 2))), 1.0)
        std = np.sqrt(np.diag(covariance) * q)
        beyond += bool(np.any(np.abs(mean - truth) > 3.0 * small_sample_factor(
            2 * (count - 1)) * std))
        plain += bool(np.any(np.abs(mean - truth) > 3.0 * std))
    assert beyond <= 0.01 * draws
    assert plain > 0.02 * draws


def test_the_estimator_refits_its_pool_one_iteration_per_sample() -> None:
    # A motor with an electrical lag of 0.5 ms (off the model) under a 1 Hz square wave of
    # 3 V, pooled under 'scale': each closed window starts a re-fit of T that does one
    # iteration per sample, and where it ends the estimator's T is pool_windows' over the
    # pooled windows, all iterations at once, to the bit; some re-fits need several
    # iterations, so the bound matters.
    h = 1e-3
    motor = DCMotor(MotorParameters(), options=PlantOptions(electrical_lag=5e-4))
    encoder = Encoder(EncoderParameters(noise_std=1e-3, seed=1))
    estimator = AlgebraicEstimator(sample_time=h, misfit_policy='scale')
    applied, landed, longest = 0.0, 0, 0
    pending = None  # the re-fit in progress after the last sample, and its iterations
    newest = None  # the newest pooled window after the last sample
    for k in range(5000):
        t = k * h
        estimator.update(t, encoder.measure(motor.position, t), applied)
        estimator.finish()
        fit = estimator._pool_fit
        closed = bool(estimator._pooled) and estimator._pooled[-1] is not newest
        newest = estimator._pooled[-1] if estimator._pooled else None
        if fit is not None:
            # Started on this sample (one iteration) or one more than on the last one.
            continued = pending is not None and fit is pending[0] and not closed
            assert fit.iterations == (pending[1] + 1 if continued else 1)
            pending = (fit, fit.iterations)
        elif pending is not None or closed:
            pooled = list(estimator._pooled)
            _, _, between = pool_windows([w[0] for w in pooled], [w[1] for w in pooled])
            np.testing.assert_array_equal(estimator._between, between)
            longest = max(longest, pending[1] + 1 if pending is not None and not closed else 1)
            landed += 1
            pending = None
        applied = motor.step(3.0 * math.copysign(1.0, math.sin(2.0 * math.pi * t) + 1e-9), h)
    assert landed >= 3
    assert longest > 1
