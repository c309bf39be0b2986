"""The random-effects pool of windows' estimates against its closed forms."""

from algebraic_estimator.pooling import one_step_between, pool_windows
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
