"""Pooling independent windows' estimates when the model error, not the noise, sets the error.

Pure numpy. Disjoint identification windows give independent estimates x_i of (A, B), each
with its own error covariance V_i. Where the model holds, V_i is the noise's and the windows'
normal equations add (the generalized least-squares estimate of all of them). Where it does
not, each window carries a model error of its own that depends on what excited it, and the
windows scatter beyond their V_i: the random-effects model x_i = x + b_i + e_i, with
cov(e_i) = V_i and cov(b_i) = T, the between-window covariance, estimated from the scatter
itself (``docs/derivation.md``, section 9). Where the scatter itself is estimated from a few
windows, the deviations that cover the error are Student-t's (:func:`small_sample_factor`).
"""

import functools
import math
from typing import List, Sequence, Tuple

import numpy as np

from .kernels import FloatArray

#: At most this many fixed-point iterations of the between-window covariance, a bound on the
#: cost: they stop once T changes by less than 1e-6 of itself (each is a weighted mean of the
#: windows' excess scatter, whose weights change little after the first few). The estimator
#: does one per sample (:class:`PoolIteration`), so this also bounds the samples, less one,
#: by which its pooled result follows a closed window.
ITERATIONS = 20
#: The deviations that must cover an error (issue 13): 3 of them are a Gaussian's 99.73 %.
COVER_DEVIATIONS = 3.0
#: Probability that a Gaussian error lies within COVER_DEVIATIONS of its deviation.
COVER_PROBABILITY = math.erf(COVER_DEVIATIONS / math.sqrt(2.0))


def pool_windows(estimates: Sequence[FloatArray], covariances: Sequence[FloatArray],
                 iterations: int = ITERATIONS) -> Tuple[FloatArray, FloatArray, FloatArray]:
    """Return the random-effects estimate, its covariance and the between-window covariance.

    Parameters
    ----------
    estimates : sequence of ndarray, shape (2,)
        Each window's (A, B), rad/(s^2 V) and 1/s.
    covariances : sequence of ndarray, shape (2, 2)
        Each window's own error covariance V_i (positive definite), same units squared.
    iterations : int
        Fixed-point iterations of T from T = 0 (at least 1); one is
        :func:`one_step_between`.

    Returns
    -------
    (mean, covariance, between)
        The estimate weighted by (V_i + T)^-1, its covariance (sum of the weights)^-1, and
        T. With one window, that window and T = 0.

    Notes
    -----
    T is the moment estimate of the scatter beyond the windows' own errors, the mean of
    r_i r_i^T - V_i (r_i = x_i - mean) times k / (k - 1) for the one degree of freedom the
    mean takes, clipped to be positive semi-definite, over the k windows weighted by
    det(V_i + T)^(-1/2) (a window's precision in both parameters at once, the same in any
    units), iterated from T = 0. Where the windows agree within their own errors T is about
    0 and the estimate the inverse-covariance mean; where the model error dominates, all
    windows of comparable length weigh alike and the covariance is about T / k, the empirical
    covariance of the windows' estimates over their number.
    """
    pool = PoolIteration(estimates, covariances, iterations)
    while not pool.step():
        pass
    return pool.result()


class PoolIteration:
    """The fixed-point iterations of :func:`pool_windows`, one per :meth:`step`.

    The same arithmetic as :func:`pool_windows`, which runs them all at once: a caller with
    a deadline per sample (the estimator's :meth:`finish`) does one iteration per sample, so
    the work of a sample is bounded by one pass over the windows, and the pooled result
    takes effect at a sample fixed by the data (the number of iterations T needs, the same
    whenever and wherever the samples are processed), not by the clock.

    Parameters
    ----------
    estimates, covariances, iterations
        As for :func:`pool_windows` (copied: later changes of the caller's windows do not
        reach the iteration).
    """

    def __init__(self, estimates: Sequence[FloatArray], covariances: Sequence[FloatArray],
                 iterations: int = ITERATIONS) -> None:
        self._xs = np.array(estimates, dtype=float).reshape(-1, 2)
        self._vs = np.array(covariances, dtype=float).reshape(-1, 2, 2)
        if self._xs.shape[0] == 0:
            raise ValueError('pool_windows needs at least one window')
        #: The between-window covariance T of the latest iteration (2, 2), from T = 0.
        self.between = np.zeros((2, 2))
        #: Iterations done so far.
        self.iterations = 0
        # One window has no scatter: T = 0 with no iteration.
        self._left = max(1, iterations) if self._xs.shape[0] > 1 else 0

    @property
    def done(self) -> bool:
        """Whether T has converged or the iterations are used up."""
        return self._left == 0

    def step(self) -> bool:
        """Do one fixed-point iteration of T (none once :attr:`done`); return :attr:`done`."""
        if self._left == 0:
            return True
        xs, vs, count = self._xs, self._vs, self._xs.shape[0]
        total = vs + self.between
        mean, _ = _weighted(xs, total)
        residual = xs - mean
        excess = np.einsum('ki,kj->kij', residual, residual) - vs
        omega = 1.0 / np.sqrt(np.maximum(np.linalg.det(total), 1e-300))
        moment = np.einsum('k,kij->ij', omega, excess) / omega.sum() * count / (count - 1)
        values, vectors = np.linalg.eigh(0.5 * (moment + moment.T))
        updated = (vectors * np.maximum(values, 0.0)) @ vectors.T
        # They stop once T changes by less than 1e-6 of itself.
        converged = np.allclose(updated, self.between, rtol=1e-6, atol=0.0)
        self.between = updated
        self.iterations += 1
        self._left = 0 if converged else self._left - 1
        return self._left == 0

    def result(self) -> Tuple[FloatArray, FloatArray, FloatArray]:
        """Return (mean, covariance, between) as :func:`pool_windows` does, at the latest T."""
        if self._xs.shape[0] == 1:
            return self._xs[0].copy(), self._vs[0].copy(), np.zeros((2, 2))
        mean, covariance = _weighted(self._xs, self._vs + self.between)
        return mean, covariance, self.between


def one_step_between(windows: Sequence[Tuple[float, float, float, float, float]]
                     ) -> FloatArray:
    """Return the one-step moment estimate of the between-window covariance T.

    The first iterate of :func:`pool_windows` from T = 0: the windows' excess scatter about
    their inverse-covariance mean, weighted by det(V_i)^(-1/2), times k / (k - 1), clipped
    to be positive semi-definite (the moment estimate with the windows' own weights, as
    DerSimonian and Laird's). In plain floats, for use at every sample: numpy's per-call
    cost exceeds the arithmetic of a few windows' 2x2 algebra.

    Parameters
    ----------
    windows : sequence of (A, B, V_AA, V_AB, V_BB)
        Each window's estimate and own error covariance (positive definite); at least two.
    """
    count = len(windows)
    mean0, mean1, weights = _weighted_mean(windows)
    total = t00 = t01 = t11 = 0.0
    for (x0, x1, v00, v01, v11), (det, _, _, _) in zip(windows, weights):
        omega = 1.0 / math.sqrt(max(det, 1e-300))
        r0, r1 = x0 - mean0, x1 - mean1
        total += omega
        t00 += omega * (r0 * r0 - v00)
        t01 += omega * (r0 * r1 - v01)
        t11 += omega * (r1 * r1 - v11)
    scale = count / ((count - 1) * total)
    t00, t01, t11 = t00 * scale, t01 * scale, t11 * scale
    # Clipped to positive semi-definite: the eigenvalues of [[t00, t01], [t01, t11]].
    half_trace, half_gap = 0.5 * (t00 + t11), math.hypot(0.5 * (t00 - t11), t01)
    high, low = half_trace + half_gap, half_trace - half_gap
    if low >= 0.0:
        return np.array(((t00, t01), (t01, t11)))
    if high <= 0.0:
        return np.zeros((2, 2))
    # high times the outer product of its unit eigenvector; of the two forms of that
    # vector, the one of the larger norm (the other may vanish).
    first, second = (t01, high - t00), (high - t11, t01)
    vector = first if math.hypot(*first) >= math.hypot(*second) else second
    norm = vector[0] * vector[0] + vector[1] * vector[1]
    return np.asarray(high * np.outer(vector, vector) / norm, dtype=np.float64)


def _weighted_mean(windows: Sequence[Tuple[float, float, float, float, float]],
                   t00: float = 0.0, t01: float = 0.0, t11: float = 0.0
                   ) -> Tuple[float, float, List[Tuple[float, float, float, float]]]:
    """Return the windows' (V_i + T)^-1-weighted mean of (A, B), in plain floats.

    The mean's two components and, per window, det(V_i + T) and the three entries
    (00, 01, 11) of (V_i + T)^-1. T = 0 by default.
    """
    weights = []
    i00 = i01 = i11 = m0 = m1 = 0.0
    for x0, x1, v00, v01, v11 in windows:
        s00, s01, s11 = v00 + t00, v01 + t01, v11 + t11
        det = s00 * s11 - s01 * s01
        w00, w01, w11 = s11 / det, -s01 / det, s00 / det
        weights.append((det, w00, w01, w11))
        i00 += w00
        i01 += w01
        i11 += w11
        m0 += w00 * x0 + w01 * x1
        m1 += w01 * x0 + w11 * x1
    info_det = i00 * i11 - i01 * i01
    return (i11 * m0 - i01 * m1) / info_det, (i00 * m1 - i01 * m0) / info_det, weights


def _weighted(xs: FloatArray, total: FloatArray) -> Tuple[FloatArray, FloatArray]:
    """Inverse-covariance mean of ``xs`` under covariances ``total``, and its covariance."""
    weights = np.linalg.inv(total)
    covariance = np.linalg.inv(weights.sum(axis=0))
    return covariance @ np.einsum('kij,kj->i', weights, xs), covariance


def student_t_within(t: float, dof: int) -> float:
    """Return P(|T| <= t) for Student's T with ``dof`` (>= 1) degrees of freedom.

    The finite series of Abramowitz and Stegun 26.7.3 (odd ``dof``) and 26.7.4 (even), in
    theta = atan(t / sqrt(dof)).
    """
    if dof < 1:
        raise ValueError(f'dof must be >= 1, got {dof}')
    theta = math.atan(abs(t) / math.sqrt(dof))
    sine, cosine2 = math.sin(theta), math.cos(theta) ** 2
    if dof % 2 == 0:
        term = total = 1.0
        for j in range(2, dof, 2):  # term (1 3 ... (j - 1)) / (2 4 ... j) cos^j
            term *= (j - 1) / j * cosine2
            total += term
        return min(1.0, sine * total)
    if dof == 1:
        return 2.0 * theta / math.pi
    term = total = math.cos(theta)
    for j in range(3, dof - 1, 2):  # term (2 4 ... (j - 1)) / (1 3 ... j) cos^j
        term *= (j - 1) / j * cosine2
        total += term
    return min(1.0, 2.0 / math.pi * (theta + sine * total))


@functools.lru_cache(maxsize=None)
def small_sample_factor(dof: int) -> float:
    """Return t_dof / COVER_DEVIATIONS, t_dof Student's quantile at ``COVER_PROBABILITY``.

    A deviation whose variance is a dispersion estimated with ``dof`` degrees of freedom,
    times this factor, covers a Gaussian error within ``COVER_DEVIATIONS`` of it with the
    probability ``COVER_PROBABILITY`` (the error over the estimated deviation is Student's
    T). 78.6 for 1, 6.40 for 2, 2.21 for 4, 1.14 for 20, 1 in the limit; bisection on
    :func:`student_t_within`, once per ``dof``.
    """
    low, high = COVER_DEVIATIONS, COVER_DEVIATIONS
    while student_t_within(high, dof) < COVER_PROBABILITY:
        high *= 2.0
    for _ in range(200):
        middle = 0.5 * (low + high)
        if student_t_within(middle, dof) < COVER_PROBABILITY:
            low = middle
        else:
            high = middle
        if high - low <= 1e-12 * high:
            break
    return high / COVER_DEVIATIONS


def window_dispersion(windows: Sequence[Tuple[float, float, float, float, float]],
                      between: FloatArray) -> float:
    """Return the windows' scatter about their mean per degree of freedom, in their units.

    q = sum_i r_i' (V_i + T)^-1 r_i / (2 (k - 1)), r_i the residual of window i about the
    (V_i + T)^-1-weighted mean: chi-square with 2 (k - 1) degrees of freedom per degree
    where the windows' stated covariances V_i + T are right (mean 1), larger where they
    scatter beyond them. The generalized form of Hartung and Knapp's dispersion
    (``docs/derivation.md``, section 9).

    Parameters
    ----------
    windows : sequence of (A, B, V_AA, V_AB, V_BB)
        As for :func:`one_step_between`; at least two.
    between : ndarray, shape (2, 2)
        The between-window covariance T (positive semi-definite).
    """
    mean0, mean1, weights = _weighted_mean(
        windows, float(between[0, 0]), float(between[0, 1]), float(between[1, 1]))
    total = 0.0
    for (x0, x1, _, _, _), (_, w00, w01, w11) in zip(windows, weights):
        r0, r1 = x0 - mean0, x1 - mean1
        total += w00 * r0 * r0 + 2.0 * w01 * r0 * r1 + w11 * r1 * r1
    return total / (2 * (len(windows) - 1))
